//! The HTTP side of the VLM labeller: chat completions against one or more vLLM servers
//! (OpenAI-compatible API), balanced by requests in flight, with timeouts and retries.
//!
//! Retried, with exponential backoff and jitter: connection errors, timeouts, HTTP 429 (after
//! its `Retry-After` when given) and 5xx. Not retried: other 4xx, which mean the request
//! itself is wrong (vLLM's message is passed on, e.g. an unknown model's 404).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::Value;

/// How hard to try.
#[derive(Clone, Debug, PartialEq)]
pub struct ClientOptions {
    /// `Authorization: Bearer …` (from the environment).
    pub api_key: Option<String>,
    /// Per request, from sending to the last byte of the answer.
    pub timeout: Duration,
    /// Retries after the first attempt.
    pub retries: u32,
    /// The first backoff; each retry doubles it, up to `max_delay`.
    pub base_delay: Duration,
    pub max_delay: Duration,
}

impl Default for ClientOptions {
    fn default() -> Self {
        ClientOptions {
            api_key: None,
            timeout: Duration::from_secs(600),
            retries: 5,
            base_delay: Duration::from_millis(500),
            max_delay: Duration::from_secs(30),
        }
    }
}

struct Endpoint {
    base: String,
    in_flight: AtomicUsize,
}

/// A finished chat completion.
#[derive(Clone, Debug)]
pub struct Completion {
    pub response: Value,
    pub attempts: u32,
    pub latency: Duration,
    pub endpoint: String,
}

/// Why a request did not get an answer.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SendError {
    /// The server refused the request (4xx other than 429): retrying cannot help.
    #[error("{endpoint} answered HTTP {status}: {message}")]
    Refused { endpoint: String, status: u16, message: String },
    /// Every attempt failed with a retryable error.
    #[error("no answer after {attempts} attempts; last: {last}")]
    GaveUp { attempts: u32, last: String },
}

/// A client for a set of endpoints.
pub struct VlmClient {
    http: reqwest::Client,
    endpoints: Vec<Arc<Endpoint>>,
    options: ClientOptions,
}

/// `http://host:8000` or `http://host:8000/v1` → `http://host:8000/v1`.
fn api_base(url: &str) -> String {
    let trimmed = url.trim_end_matches('/');
    if trimmed.ends_with("/v1") {
        trimmed.to_string()
    } else {
        format!("{trimmed}/v1")
    }
}

/// The error text of a vLLM/OpenAI error body, or the body itself.
fn error_message(body: &str) -> String {
    let value: Option<Value> = serde_json::from_str(body).ok();
    let message = value.as_ref().and_then(|v| {
        v.get("message").or_else(|| v.pointer("/error/message")).and_then(Value::as_str).map(str::to_string)
    });
    message.unwrap_or_else(|| body.chars().take(300).collect())
}

impl VlmClient {
    pub fn new(urls: &[String], options: ClientOptions) -> Result<Self, String> {
        if urls.is_empty() {
            return Err("give at least one --endpoint URL (e.g. http://127.0.0.1:8000/v1)".into());
        }
        for url in urls {
            if !(url.starts_with("http://") || url.starts_with("https://")) {
                return Err(format!("--endpoint {url}: give an http:// or https:// URL"));
            }
        }
        let http = reqwest::Client::builder().timeout(options.timeout).build().map_err(|e| e.to_string())?;
        let endpoints =
            urls.iter().map(|u| Arc::new(Endpoint { base: api_base(u), in_flight: AtomicUsize::new(0) })).collect();
        Ok(VlmClient { http, endpoints, options })
    }

    fn authorized(&self, request: reqwest::RequestBuilder) -> reqwest::RequestBuilder {
        match &self.options.api_key {
            Some(key) => request.bearer_auth(key),
            None => request,
        }
    }

    /// Checks, before any work, that every endpoint answers and serves `model`.
    pub async fn check(&self, model: &str) -> Result<(), String> {
        for endpoint in &self.endpoints {
            let url = format!("{}/models", endpoint.base);
            let response =
                self.authorized(self.http.get(&url)).timeout(Duration::from_secs(10)).send().await.map_err(|e| {
                    format!("endpoint {} does not answer ({e}); is `vllm serve` running there?", endpoint.base)
                })?;
            let status = response.status();
            let text = response.text().await.unwrap_or_default();
            if !status.is_success() {
                return Err(format!(
                    "endpoint {}: GET /models answered HTTP {status}: {}",
                    endpoint.base,
                    error_message(&text)
                ));
            }
            let served: Vec<String> = serde_json::from_str::<Value>(&text)
                .ok()
                .and_then(|v| v["data"].as_array().cloned())
                .unwrap_or_default()
                .iter()
                .filter_map(|m| m["id"].as_str().map(str::to_string))
                .collect();
            if !served.iter().any(|m| m == model) {
                return Err(format!(
                    "endpoint {} does not serve {model} (it serves: {}); pass --model",
                    endpoint.base,
                    served.join(", ")
                ));
            }
        }
        Ok(())
    }

    /// The endpoint with the fewest requests in flight.
    fn pick(&self) -> Arc<Endpoint> {
        self.endpoints.iter().min_by_key(|e| e.in_flight.load(Ordering::Relaxed)).unwrap().clone()
    }

    fn backoff(&self, attempt: u32) -> Duration {
        let doubled = self.options.base_delay.saturating_mul(1u32 << attempt.min(16));
        let capped = doubled.min(self.options.max_delay);
        capped.mul_f64(0.5 + 0.5 * fastrand::f64())
    }

    /// Sends one chat completion, retrying what can be retried.
    pub async fn complete(&self, body: &Value) -> Result<Completion, SendError> {
        let started = Instant::now();
        let mut last = String::new();
        for attempt in 0..=self.options.retries {
            let endpoint = self.pick();
            endpoint.in_flight.fetch_add(1, Ordering::Relaxed);
            let url = format!("{}/chat/completions", endpoint.base);
            let result = self.authorized(self.http.post(&url)).json(body).send().await;
            let outcome = match result {
                Err(e) => Err((format!("{}: {e}", endpoint.base), None)),
                Ok(response) => {
                    let status = response.status();
                    let retry_after = response
                        .headers()
                        .get(reqwest::header::RETRY_AFTER)
                        .and_then(|v| v.to_str().ok())
                        .and_then(|v| v.trim().parse::<f64>().ok())
                        .map(Duration::from_secs_f64);
                    match response.text().await {
                        Err(e) => Err((format!("{}: reading the answer: {e}", endpoint.base), None)),
                        Ok(text) if status.is_success() => match serde_json::from_str::<Value>(&text) {
                            Ok(response) => Ok(response),
                            Err(e) => Err((format!("{}: the answer is not JSON: {e}", endpoint.base), None)),
                        },
                        Ok(text) if status.as_u16() == 429 || status.is_server_error() => Err((
                            format!("{} answered HTTP {status}: {}", endpoint.base, error_message(&text)),
                            retry_after,
                        )),
                        Ok(text) => {
                            endpoint.in_flight.fetch_sub(1, Ordering::Relaxed);
                            return Err(SendError::Refused {
                                endpoint: endpoint.base.clone(),
                                status: status.as_u16(),
                                message: error_message(&text),
                            });
                        }
                    }
                }
            };
            endpoint.in_flight.fetch_sub(1, Ordering::Relaxed);
            match outcome {
                Ok(response) => {
                    return Ok(Completion {
                        response,
                        attempts: attempt + 1,
                        latency: started.elapsed(),
                        endpoint: endpoint.base.clone(),
                    })
                }
                Err((message, retry_after)) => {
                    last = message;
                    if attempt < self.options.retries {
                        tokio::time::sleep(retry_after.unwrap_or_else(|| self.backoff(attempt))).await;
                    }
                }
            }
        }
        Err(SendError::GaveUp { attempts: self.options.retries + 1, last })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bases_and_error_messages() {
        assert_eq!(api_base("http://h:8000"), "http://h:8000/v1");
        assert_eq!(api_base("http://h:8000/v1/"), "http://h:8000/v1");
        assert_eq!(
            error_message(r#"{"object":"error","message":"The model `x` does not exist."}"#),
            "The model `x` does not exist."
        );
        assert_eq!(error_message(r#"{"error":{"message":"bad"}}"#), "bad");
        assert_eq!(error_message("plain"), "plain");
        assert!(VlmClient::new(&[], ClientOptions::default()).is_err());
        assert!(VlmClient::new(&["ftp://x".into()], ClientOptions::default()).is_err());
    }

    #[test]
    fn backoff_doubles_within_jitter_and_caps() {
        let client = VlmClient::new(&["http://127.0.0.1:1".into()], ClientOptions::default()).unwrap();
        for attempt in 0..4 {
            let d = client.backoff(attempt).as_secs_f64();
            let full = 0.5 * 2f64.powi(attempt as i32);
            assert!(d >= full / 2.0 - 1e-9 && d <= full + 1e-9, "{attempt}: {d}");
        }
        assert!(client.backoff(30).as_secs_f64() <= 30.0);
    }
}
