//! Building the chat-completion request the VLM labeller sends to a vLLM server (OpenAI
//! schema), without any transport: the body, its cache key, and the line `vllm run-batch`
//! reads.
//!
//! The video goes in as a `video_url` content part: JPEG frames
//! (`data:video/jpeg;base64,<f1>,<f2>,…`) with `media_io_kwargs.video.fps` and
//! `frames_indices`, so the model's time stamps are real time, or an mp4 data URL with
//! `mm_processor_kwargs` `{fps, do_sample_frames}`. Sampling defaults are the
//! paper's: seed 3047, top_p 0.8, top_k 20, temperature 0.4, repetition_penalty 1.0,
//! presence_penalty 0.5. Structured output, when asked for, uses `response_format`
//! `json_schema` (vLLM ignores the old `guided_json` silently).

use serde::Serialize;
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

use crate::vlm::prompts::RenderedPrompt;

/// Sampling settings, the paper's by default.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Sampling {
    pub seed: u64,
    pub top_p: f64,
    pub top_k: i64,
    pub temperature: f64,
    pub repetition_penalty: f64,
    pub presence_penalty: f64,
    pub max_tokens: u32,
}

impl Default for Sampling {
    fn default() -> Self {
        Sampling {
            seed: 3047,
            top_p: 0.8,
            top_k: 20,
            temperature: 0.4,
            repetition_penalty: 1.0,
            presence_penalty: 0.5,
            max_tokens: 4096,
        }
    }
}

/// A video as the request carries it.
#[derive(Clone, Debug, PartialEq)]
pub enum Video {
    /// JPEG frames (base64), sampled at `fps`; `indices` are their source frame numbers
    /// scaled to that rate, so time stamps stay real when frames are skipped.
    JpegFrames { frames_base64: Vec<String>, fps: f64, indices: Vec<u64> },
    /// A whole mp4 file (base64), which the model samples at `sample_fps`.
    Mp4 { base64: String, sample_fps: f64 },
}

impl Video {
    fn content_part(&self) -> Value {
        match self {
            Video::JpegFrames { frames_base64, .. } => {
                json!({"type": "video_url", "video_url": {"url": format!("data:video/jpeg;base64,{}", frames_base64.join(","))}})
            }
            Video::Mp4 { base64, .. } => {
                json!({"type": "video_url", "video_url": {"url": format!("data:video/mp4;base64,{base64}")}})
            }
        }
    }

    /// The per-request media settings for this video: for frames, their rate and indices
    /// (`media_io_kwargs`); for an mp4, the rate the processor samples it at
    /// (`mm_processor_kwargs`).
    fn kwargs(&self) -> (&'static str, Value) {
        match self {
            Video::JpegFrames { fps, indices, .. } => {
                ("media_io_kwargs", json!({"video": {"fps": fps, "frames_indices": indices}}))
            }
            Video::Mp4 { sample_fps, .. } => {
                ("mm_processor_kwargs", json!({"fps": sample_fps, "do_sample_frames": true}))
            }
        }
    }
}

/// The JSON schema of the answer: the segment list the prompts ask for.
pub fn answer_schema() -> Value {
    json!({
        "type": "array",
        "items": {
            "type": "object",
            "properties": {
                "start_time": {"type": "string", "pattern": "^[0-9]{2}:[0-9]{2}\\.[0-9]{2}$"},
                "end_time": {"type": "string", "pattern": "^[0-9]{2}:[0-9]{2}\\.[0-9]{2}$"},
                "subtask": {"type": "string"},
                "reasoning": {"type": "string"},
                "segment_type": {"type": "string", "enum": ["speed-up", "maintain-speed"]}
            },
            "required": ["start_time", "end_time", "subtask", "reasoning", "segment_type"]
        }
    })
}

/// What goes into one request besides the prompt.
#[derive(Clone, Debug, PartialEq)]
pub struct RequestOptions {
    pub model: String,
    pub sampling: Sampling,
    /// Ask for `response_format` json_schema output.
    pub structured: bool,
}

/// The chat-completion body. `example_videos` holds one entry per example turn of the prompt:
/// its video, or `None` to send that example as text only.
pub fn chat_request(
    prompt: &RenderedPrompt,
    example_videos: &[Option<Video>],
    video: &Video,
    options: &RequestOptions,
) -> Value {
    let mut messages = vec![json!({"role": "system", "content": prompt.system})];
    for (k, turn) in prompt.examples.iter().enumerate() {
        let content = match example_videos.get(k).and_then(Option::as_ref) {
            Some(v) => json!([v.content_part(), {"type": "text", "text": turn.user}]),
            None => json!(turn.user),
        };
        messages.push(json!({"role": "user", "content": content}));
        messages.push(json!({"role": "assistant", "content": turn.answer}));
    }
    messages.push(json!({"role": "user", "content": [video.content_part(), {"type": "text", "text": prompt.user}]}));
    let s = &options.sampling;
    let mut body = json!({
        "model": options.model,
        "messages": messages,
        "seed": s.seed,
        "top_p": s.top_p,
        "top_k": s.top_k,
        "temperature": s.temperature,
        "repetition_penalty": s.repetition_penalty,
        "presence_penalty": s.presence_penalty,
        "max_tokens": s.max_tokens,
    });
    let (field, kwargs) = video.kwargs();
    body[field] = kwargs;
    if options.structured {
        body["response_format"] =
            json!({"type": "json_schema", "json_schema": {"name": "segments", "schema": answer_schema()}});
    }
    body
}

/// `sha256:<hex>` of the body's canonical JSON: the cache key of a request (it covers the
/// video bytes, prompt, examples, model and parameters).
pub fn request_key(body: &Value) -> String {
    let digest = Sha256::digest(serde_json::to_vec(body).expect("JSON serialises"));
    format!("sha256:{}", digest.iter().map(|b| format!("{b:02x}")).collect::<String>())
}

/// One line of an OpenAI batch file, as `vllm run-batch` reads it.
pub fn batch_line(custom_id: &str, body: &Value) -> String {
    json!({"custom_id": custom_id, "method": "POST", "url": "/v1/chat/completions", "body": body}).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vlm::prompts::{ExampleTurn, RenderedPrompt};
    use wasm_bindgen_test::wasm_bindgen_test;

    fn prompt() -> RenderedPrompt {
        RenderedPrompt {
            system: "system text".into(),
            examples: vec![ExampleTurn { user: "example user".into(), video: None, answer: "[]".into() }],
            user: "Task: pick. Video: 00:00.00 - 00:10.00".into(),
        }
    }

    fn frames() -> Video {
        Video::JpegFrames { frames_base64: vec!["AAA".into(), "BBB".into()], fps: 2.0, indices: vec![0, 1] }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn the_body_has_the_papers_sampling_and_the_video_last() {
        let options = RequestOptions {
            model: "Qwen/Qwen3-VL-32B-Instruct-FP8".into(),
            sampling: Sampling::default(),
            structured: false,
        };
        let body = chat_request(&prompt(), &[None], &frames(), &options);
        assert_eq!(body["seed"], 3047);
        assert_eq!(body["top_k"], 20);
        assert_eq!(body["temperature"], 0.4);
        assert_eq!(body["presence_penalty"], 0.5);
        let messages = body["messages"].as_array().unwrap();
        assert_eq!(messages.len(), 4);
        assert_eq!(messages[1]["content"], "example user");
        assert_eq!(messages[2]["role"], "assistant");
        let last = &messages[3]["content"];
        assert_eq!(last[0]["video_url"]["url"], "data:video/jpeg;base64,AAA,BBB");
        assert_eq!(last[1]["text"], "Task: pick. Video: 00:00.00 - 00:10.00");
        assert_eq!(body["media_io_kwargs"]["video"]["fps"], 2.0);
        assert!(body.get("response_format").is_none() && body.get("guided_json").is_none());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn structured_output_uses_response_format_and_keys_follow_the_content() {
        let mut options = RequestOptions { model: "m".into(), sampling: Sampling::default(), structured: true };
        let with_video_example =
            chat_request(&prompt(), &[Some(Video::Mp4 { base64: "CCC".into(), sample_fps: 2.0 })], &frames(), &options);
        assert_eq!(with_video_example["response_format"]["type"], "json_schema");
        assert_eq!(with_video_example["messages"][1]["content"][0]["video_url"]["url"], "data:video/mp4;base64,CCC");
        let a = request_key(&with_video_example);
        options.sampling.seed = 1;
        let b = request_key(&chat_request(
            &prompt(),
            &[Some(Video::Mp4 { base64: "CCC".into(), sample_fps: 2.0 })],
            &frames(),
            &options,
        ));
        assert_ne!(a, b);
        assert!(a.starts_with("sha256:") && a.len() == 7 + 64);
        let mp4 = chat_request(&prompt(), &[None], &Video::Mp4 { base64: "DDD".into(), sample_fps: 2.0 }, &options);
        assert_eq!(mp4["mm_processor_kwargs"], json!({"fps": 2.0, "do_sample_frames": true}));
        assert!(mp4.get("media_io_kwargs").is_none());
        let line: Value = serde_json::from_str(&batch_line("episode_000001", &with_video_example)).unwrap();
        assert_eq!(line["url"], "/v1/chat/completions");
        assert_eq!(line["custom_id"], "episode_000001");
    }
}
