//! A small W3C WebDriver client over chromedriver, for the browser end-to-end test: a
//! headless Chromium session, navigation, screenshots and input actions (pointer and keys,
//! as a user would produce them; nothing is injected into the page).

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

/// A chromedriver process and one browser session; both end when dropped.
pub struct Browser {
    driver: Child,
    port: u16,
    session: String,
}

/// A free local port.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// One HTTP/1.1 exchange with chromedriver, which answers HTTP/1.0 requests with nothing and
/// keeps connections open: the reply is read up to its Content-Length.
fn exchange(port: u16, method: &str, path: &str, body: &[u8]) -> (u16, Vec<u8>) {
    use std::io::{BufRead, BufReader, Read, Write};
    let mut stream = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).unwrap();
    stream.write_all(body).unwrap();
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    reader.read_line(&mut line).unwrap();
    let status = line.split_whitespace().nth(1).and_then(|s| s.parse().ok()).expect("an HTTP status line");
    let mut length = 0;
    loop {
        line.clear();
        reader.read_line(&mut line).unwrap();
        if line.trim().is_empty() {
            break;
        }
        if let Some((name, value)) = line.split_once(':') {
            if name.eq_ignore_ascii_case("content-length") {
                length = value.trim().parse().unwrap();
            }
        }
    }
    let mut reply = vec![0; length];
    reader.read_exact(&mut reply).unwrap();
    (status, reply)
}

fn call(port: u16, method: &str, path: &str, body: &Value) -> Value {
    let bytes = if body.is_null() { Vec::new() } else { serde_json::to_vec(body).unwrap() };
    let (status, reply) = exchange(port, method, path, &bytes);
    let value: Value = serde_json::from_slice(&reply).unwrap_or(Value::Null);
    assert!(status < 300, "WebDriver {method} {path}: HTTP {status}: {value}");
    value["value"].clone()
}

impl Browser {
    /// Starts chromedriver (`$CHROMEDRIVER` or `chromedriver` on the PATH) and a headless
    /// Chromium window of `width` × `height` CSS pixels.
    pub fn start(width: u32, height: u32, profile: &std::path::Path) -> Browser {
        let binary = std::env::var("CHROMEDRIVER").unwrap_or_else(|_| "chromedriver".into());
        let port = free_port();
        let driver = Command::new(&binary)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("cannot start {binary}: {e} (scripts/install-prereqs.sh --test installs chromium-driver)")
            });
        let started = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(started.elapsed() < Duration::from_secs(20), "chromedriver did not listen on port {port}");
            std::thread::sleep(Duration::from_millis(100));
        }
        let args = [
            "--headless",
            "--no-sandbox",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-dev-shm-usage",
            &format!("--window-size={width},{height}"),
            &format!("--user-data-dir={}", profile.display()),
        ];
        // Extra switches, e.g. to compare renderers: VOLT_CHROMIUM_ARGS="--disable-features=WebGPU".
        let extra = std::env::var("VOLT_CHROMIUM_ARGS").unwrap_or_default();
        let args: Vec<&str> = args.iter().copied().chain(extra.split_whitespace()).collect();
        let capabilities = json!({"capabilities": {"alwaysMatch": {
            "goog:chromeOptions": {"args": args},
            "goog:loggingPrefs": {"browser": "ALL"},
        }}});
        let mut browser = Browser { driver, port, session: String::new() };
        let session = call(port, "POST", "/session", &capabilities);
        browser.session = session["sessionId"].as_str().expect("a session id").to_string();
        browser
    }

    fn command(&self, method: &str, what: &str, body: &Value) -> Value {
        call(self.port, method, &format!("/session/{}/{what}", self.session), body)
    }

    pub fn goto(&self, url: &str) {
        self.command("POST", "url", &json!({"url": url}));
    }

    /// The viewport as an image.
    pub fn screenshot(&self) -> image::RgbaImage {
        use base64::Engine;
        let encoded = self.command("GET", "screenshot", &Value::Null);
        let png = base64::engine::general_purpose::STANDARD.decode(encoded.as_str().expect("base64 PNG")).unwrap();
        image::load_from_memory(&png).unwrap().to_rgba8()
    }

    /// Runs `script` in the page as an async function (its last argument is the callback
    /// that returns the result); for measurements such as frame counts.
    pub fn execute_async(&self, script: &str) -> Value {
        self.command("POST", "execute/async", &json!({"script": script, "args": []}))
    }

    /// The page's console messages since the last call.
    pub fn console(&self) -> Vec<String> {
        let entries = self.command("POST", "se/log", &json!({"type": "browser"}));
        entries.as_array().into_iter().flatten().filter_map(|e| e["message"].as_str().map(str::to_string)).collect()
    }

    /// Runs input action sequences (the W3C "Perform Actions" command).
    pub fn actions(&self, sources: Value) {
        self.command("POST", "actions", &json!({"actions": sources}));
    }

    /// A click at (x, y) CSS pixels: the release follows the press at once, so both usually
    /// reach the app in one frame (egui times a click by its frames: press and release in frames
    /// further apart than its click time, as when the machine is busy, make a long press).
    pub fn click(&self, x: f32, y: f32) {
        self.actions(json!([pointer(&[
            json!({"type": "pointerMove", "duration": 50, "x": x as i64, "y": y as i64}),
            json!({"type": "pointerDown", "button": 0}),
            json!({"type": "pointerUp", "button": 0}),
        ])]));
    }

    /// A press-move-release drag from one point to another in `steps` moves.
    pub fn drag(&self, from: (f32, f32), to: (f32, f32), steps: usize) {
        let mut moves = vec![
            json!({"type": "pointerMove", "duration": 50, "x": from.0 as i64, "y": from.1 as i64}),
            json!({"type": "pointerDown", "button": 0}),
            json!({"type": "pause", "duration": 80}),
        ];
        for k in 1..=steps {
            let t = k as f32 / steps as f32;
            let (x, y) = (from.0 + (to.0 - from.0) * t, from.1 + (to.1 - from.1) * t);
            moves.push(json!({"type": "pointerMove", "duration": 40, "x": x as i64, "y": y as i64}));
        }
        moves.push(json!({"type": "pause", "duration": 80}));
        moves.push(json!({"type": "pointerUp", "button": 0}));
        self.actions(json!([pointer(&moves)]));
    }

    /// Presses and releases keys (WebDriver key values, e.g. "s" or "\u{E009}" for Control);
    /// the modifiers are held around them.
    pub fn keys(&self, modifiers: &[&str], keys: &[&str]) {
        let mut events = Vec::new();
        for m in modifiers {
            events.push(json!({"type": "keyDown", "value": m}));
        }
        for k in keys {
            events.push(json!({"type": "keyDown", "value": k}));
            events.push(json!({"type": "pause", "duration": 40}));
            events.push(json!({"type": "keyUp", "value": k}));
            events.push(json!({"type": "pause", "duration": 60}));
        }
        for m in modifiers.iter().rev() {
            events.push(json!({"type": "keyUp", "value": m}));
        }
        self.actions(json!([{"type": "key", "id": "keyboard", "actions": events}]));
    }
}

fn pointer(actions: &[Value]) -> Value {
    json!({"type": "pointer", "id": "mouse", "parameters": {"pointerType": "mouse"}, "actions": actions})
}

impl Drop for Browser {
    fn drop(&mut self) {
        if !self.session.is_empty() {
            let _ = std::panic::catch_unwind(|| {
                call(self.port, "DELETE", &format!("/session/{}", self.session), &Value::Null);
            });
        }
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// The control key's WebDriver value.
pub const CONTROL: &str = "\u{E009}";
