//! A stand-in for a vLLM server, for the VLM labeller's tests: it speaks the OpenAI chat
//! completions protocol as vLLM does (`GET /v1/models`, `POST /v1/chat/completions` with
//! `usage` and `finish_reason`; vLLM's error bodies for unknown models and bad requests),
//! checks each request body, and answers from a script: replies (including malformed ones),
//! HTTP errors, 429 with Retry-After, dropped connections and slow answers. It is written
//! here, not taken from vLLM: its request check covers what VOLT sends, not vLLM's whole model.

use std::collections::{HashMap, VecDeque};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde_json::{json, Value};

/// What the stand-in does with one chat request.
#[derive(Clone, Debug)]
pub enum Behavior {
    /// Answer with this text as the assistant's message.
    Reply(String),
    /// Answer with this HTTP status and body.
    Status(u16, String),
    /// HTTP 429 with `Retry-After: seconds`.
    TooMany(u32),
    /// Close the connection without answering.
    Drop,
    /// Wait, then answer.
    Slow(Duration, String),
}

#[derive(Default)]
struct State {
    model: String,
    /// Behaviours per task text (matched against the last user turn), used in order.
    script: HashMap<String, VecDeque<Behavior>>,
    /// Every chat body received.
    received: Vec<Value>,
    /// Delay of every default answer.
    latency: Duration,
}

/// A running stand-in on 127.0.0.1.
pub struct StandIn {
    pub url: String,
    state: Arc<Mutex<State>>,
}

/// The answer the stand-in gives when nothing is scripted: the whole video, speed-up, then
/// its last second (the second half of videos under 2 s) maintain-speed; times taken from the
/// prompt's `mm:ss.ff - mm:ss.ff`.
pub fn default_answer(user_text: &str) -> String {
    let end =
        user_text.split(" - ").nth(1).map(|rest| rest.chars().take(8).collect::<String>()).unwrap_or("00:01.00".into());
    let seconds: f64 = {
        let (m, s) = end.split_once(':').unwrap_or(("0", "1"));
        m.parse::<f64>().unwrap_or(0.0) * 60.0 + s.parse::<f64>().unwrap_or(1.0)
    };
    let cut = if seconds > 2.0 { seconds - 1.0 } else { seconds / 2.0 };
    let code = |t: f64| format!("{:02}:{:05.2}", (t / 60.0) as u64, t % 60.0);
    json!([
        {"start_time": "00:00.00", "end_time": code((cut - 0.05).max(0.0)), "subtask": "approach", "reasoning": "free space", "segment_type": "speed-up"},
        {"start_time": code(cut), "end_time": end, "subtask": "place", "reasoning": "precise contact", "segment_type": "maintain-speed"}
    ])
    .to_string()
}

fn last_user_text(body: &Value) -> String {
    let last = body["messages"]
        .as_array()
        .and_then(|m| m.iter().rev().find(|m| m["role"] == "user"))
        .cloned()
        .unwrap_or_default();
    match &last["content"] {
        Value::String(s) => s.clone(),
        Value::Array(parts) => parts.iter().filter_map(|p| p["text"].as_str()).collect::<Vec<_>>().join("\n"),
        _ => String::new(),
    }
}

/// The first user turn with a video: the episode's own (re-asks append text turns after it).
fn episode_text(body: &Value) -> String {
    body["messages"]
        .as_array()
        .into_iter()
        .flatten()
        .rfind(|m| m["role"] == "user" && m["content"].is_array())
        .map(|m| {
            m["content"].as_array().unwrap().iter().filter_map(|p| p["text"].as_str()).collect::<Vec<_>>().join("\n")
        })
        .unwrap_or_default()
}

/// Checks a chat body the way vLLM would refuse it; `Err` is the 400 message.
pub fn check_request(body: &Value) -> Result<(), String> {
    let messages = body["messages"].as_array().ok_or("messages: must be a list")?;
    if messages.first().map(|m| m["role"].clone()) != Some(json!("system")) {
        return Err("messages[0] must be the system prompt".into());
    }
    for (i, m) in messages.iter().enumerate() {
        if !["system", "user", "assistant"].contains(&m["role"].as_str().unwrap_or("")) {
            return Err(format!("messages[{i}].role is not system, user or assistant"));
        }
        if !(m["content"].is_string() || m["content"].is_array()) {
            return Err(format!("messages[{i}].content must be text or a list of parts"));
        }
        for part in m["content"].as_array().into_iter().flatten() {
            match part["type"].as_str() {
                Some("text") if part["text"].is_string() => {}
                Some("video_url") => {
                    let url = part["video_url"]["url"].as_str().unwrap_or("");
                    if !(url.starts_with("data:video/jpeg;base64,") || url.starts_with("data:video/mp4;base64,")) {
                        return Err(format!("messages[{i}]: a video_url must be a data URL"));
                    }
                }
                other => return Err(format!("messages[{i}]: unknown content part {other:?}")),
            }
        }
    }
    if body.get("guided_json").is_some() {
        return Err("guided_json is not a request field any more; use response_format".into());
    }
    for (field, number) in [("temperature", true), ("top_p", true), ("seed", true), ("max_tokens", true)] {
        if number && body.get(field).is_some_and(|v| !v.is_number()) {
            return Err(format!("{field} must be a number"));
        }
    }
    Ok(())
}

fn respond(stream: &mut TcpStream, status: u16, extra_headers: &str, body: &str) {
    let reason = match status {
        200 => "OK",
        400 => "Bad Request",
        404 => "Not Found",
        429 => "Too Many Requests",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        _ => "Status",
    };
    let _ = write!(
        stream,
        "HTTP/1.1 {status} {reason}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n{extra_headers}\r\n{body}",
        body.len()
    );
    let _ = stream.flush();
}

fn serve(mut stream: TcpStream, state: Arc<Mutex<State>>) {
    let mut reader = BufReader::new(stream.try_clone().unwrap());
    let mut request_line = String::new();
    if reader.read_line(&mut request_line).is_err() {
        return;
    }
    let mut length = 0usize;
    loop {
        let mut line = String::new();
        if reader.read_line(&mut line).is_err() || line == "\r\n" || line.is_empty() {
            break;
        }
        if let Some((name, value)) = line.split_once(':') {
            if name.eq_ignore_ascii_case("content-length") {
                length = value.trim().parse().unwrap_or(0);
            }
        }
    }
    let mut body = vec![0u8; length];
    if reader.read_exact(&mut body).is_err() {
        return;
    }
    let model = state.lock().unwrap().model.clone();
    if request_line.starts_with("GET /v1/models") {
        respond(
            &mut stream,
            200,
            "",
            &json!({"object": "list", "data": [{"id": model, "object": "model"}]}).to_string(),
        );
        return;
    }
    if !request_line.starts_with("POST /v1/chat/completions") {
        respond(&mut stream, 404, "", r#"{"detail":"Not Found"}"#);
        return;
    }
    let Ok(request) = serde_json::from_slice::<Value>(&body) else {
        respond(
            &mut stream,
            400,
            "",
            r#"{"object":"error","message":"body is not JSON","type":"BadRequestError","code":400}"#,
        );
        return;
    };
    let behavior = {
        let mut s = state.lock().unwrap();
        s.received.push(request.clone());
        let text = episode_text(&request);
        let latency = s.latency;
        let scripted =
            s.script.iter_mut().find(|(task, _)| text.contains(task.as_str())).and_then(|(_, q)| q.pop_front());
        scripted.unwrap_or_else(|| Behavior::Slow(latency, default_answer(&text)))
    };
    if request["model"] != json!(model) {
        let message = format!("The model `{}` does not exist.", request["model"].as_str().unwrap_or(""));
        respond(
            &mut stream,
            404,
            "",
            &json!({"object": "error", "message": message, "type": "NotFoundError", "param": null, "code": 404})
                .to_string(),
        );
        return;
    }
    if let Err(message) = check_request(&request) {
        respond(
            &mut stream,
            400,
            "",
            &json!({"object": "error", "message": message, "type": "BadRequestError", "code": 400}).to_string(),
        );
        return;
    }
    let completion = |text: &str| {
        json!({
            "id": "chatcmpl-standin", "object": "chat.completion", "created": 0, "model": model,
            "choices": [{"index": 0, "message": {"role": "assistant", "content": text}, "finish_reason": "stop"}],
            "usage": {"prompt_tokens": body.len() / 4, "completion_tokens": text.len() / 4, "total_tokens": body.len() / 4 + text.len() / 4}
        })
        .to_string()
    };
    match behavior {
        Behavior::Reply(text) => respond(&mut stream, 200, "", &completion(&text)),
        Behavior::Slow(delay, text) => {
            std::thread::sleep(delay);
            respond(&mut stream, 200, "", &completion(&text));
        }
        Behavior::Status(status, body) => respond(&mut stream, status, "", &body),
        Behavior::TooMany(seconds) => respond(
            &mut stream,
            429,
            &format!("Retry-After: {seconds}\r\n"),
            r#"{"object":"error","message":"Too many requests","type":"RateLimitError","code":429}"#,
        ),
        Behavior::Drop => drop(stream),
    }
}

impl StandIn {
    /// Starts a stand-in serving `model` on a free port.
    pub fn start(model: &str) -> StandIn {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!("http://{}/v1", listener.local_addr().unwrap());
        let state = Arc::new(Mutex::new(State { model: model.to_string(), ..State::default() }));
        let shared = state.clone();
        std::thread::spawn(move || {
            for stream in listener.incoming().flatten() {
                let state = shared.clone();
                std::thread::spawn(move || serve(stream, state));
            }
        });
        StandIn { url, state }
    }

    /// What to do, in order, with the requests whose episode prompt contains `task`.
    pub fn script(&self, task: &str, behaviors: Vec<Behavior>) {
        self.state.lock().unwrap().script.insert(task.to_string(), behaviors.into());
    }

    /// The delay of every unscripted answer.
    pub fn set_latency(&self, latency: Duration) {
        self.state.lock().unwrap().latency = latency;
    }

    /// Every chat body received so far.
    pub fn requests(&self) -> Vec<Value> {
        self.state.lock().unwrap().received.clone()
    }

    /// The last user turn's text of a request.
    pub fn user_text(body: &Value) -> String {
        last_user_text(body)
    }
}
