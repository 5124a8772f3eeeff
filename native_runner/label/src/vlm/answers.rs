//! From replies to label files: a chat-completion response read into the labels of its
//! episode or chunk (parsed, repaired, with provenance), and the chunks of an episode merged
//! into the episode's labels once all are in.

use serde_json::{json, Value};
use volt_core::episode::Episode;
use volt_core::labels::normalize::NormalizeOptions;
use volt_core::labels::schema::{Labels, Provenance, Segment};
use volt_core::vlm::chunks::{merge_chunks, ChunkSpan};
use volt_core::vlm::reply::{completion_content, parse_reply, ReplyContext};
use volt_core::vlm::request::request_key;

/// The request key of a whole episode: its only request's, or a hash of its chunks' keys.
pub(crate) fn episode_key(request_keys: &[Value]) -> String {
    match request_keys {
        [one] => one.as_str().unwrap_or_default().to_string(),
        many => request_key(&Value::Array(many.to_vec())),
    }
}

/// The frames a manifest entry's request covers (the whole episode when it is not chunked).
pub(crate) fn span_of(entry: &Value, episode: &Episode) -> ChunkSpan {
    let chunk = &entry["chunk"];
    match (chunk["start_frame"].as_u64(), chunk["end_frame"].as_u64()) {
        (Some(start_frame), Some(end_frame)) => ChunkSpan { start_frame, end_frame },
        _ => ChunkSpan { start_frame: 0, end_frame: episode.frame_count() as u64 - 1 },
    }
}

/// (index, count) of a manifest entry's chunk.
pub(crate) fn chunk_index(entry: &Value) -> (usize, usize) {
    (entry["chunk"]["index"].as_u64().unwrap_or(0) as usize, entry["chunk"]["count"].as_u64().unwrap_or(1) as usize)
}

/// The labels of one request's span (chunk-local frames) from a chat-completion response, and
/// the repairs made.
pub(crate) fn labels_from_response(
    episode: &Episode,
    response: &Value,
    entry: &Value,
    gap_tolerance_s: f64,
    now: &str,
) -> Result<(Labels, Vec<String>), String> {
    let normalize = NormalizeOptions { gap_tolerance_s, min_maintain_frames: 0, slowdown_margin_frames: 0 };
    let (reply, finish_reason) = completion_content(response).map_err(|e| e.to_string())?;
    let span = span_of(entry, episode);
    let context = ReplyContext {
        fps: episode.fps,
        frame_count: span.len_frames(),
        video_fps: entry["video_fps"].as_f64(),
        finish_reason,
    };
    let parsed = parse_reply(&reply, &context, &normalize).map_err(|e| e.to_string())?;
    let mut provenance = Provenance::new("volt", env!("CARGO_PKG_VERSION"), now);
    provenance.model = response["model"].as_str().or(entry["model"].as_str()).map(str::to_string);
    provenance.prompt_hash = entry["prompt_hash"].as_str().map(str::to_string);
    for key in ["camera", "video_fps", "prompt", "sampling", "structured", "request_key"] {
        if !entry[key].is_null() {
            provenance.parameters.insert(key.to_string(), entry[key].clone());
        }
    }
    let labels = Labels {
        episode_id: episode.id.clone(),
        fps: episode.fps,
        frame_count: span.len_frames(),
        segments: parsed.labels,
        provenance,
    };
    Ok((labels, parsed.warnings.into_iter().map(|w| w.message).collect()))
}

/// The labels of a whole episode from its chunks' (chunk-local) labels, merged by
/// `volt_core::vlm::chunks`'s rule.
pub(crate) fn assemble(episode: &Episode, parts: Vec<(ChunkSpan, Labels)>, key: String) -> Labels {
    if parts.len() == 1 {
        let (_, mut labels) = parts.into_iter().next().unwrap();
        labels.provenance.parameters.insert("request_key".into(), json!(key));
        return labels;
    }
    let chunks: Vec<Value> = parts
        .iter()
        .map(|(span, l)| json!({"start_frame": span.start_frame, "end_frame": span.end_frame, "request_key": l.provenance.parameters.get("request_key")}))
        .collect();
    let shifted: Vec<(ChunkSpan, Vec<Segment>)> = parts
        .iter()
        .map(|(span, l)| {
            let segments = l
                .segments
                .iter()
                .map(|s| Segment {
                    start_frame: s.start_frame + span.start_frame,
                    end_frame: s.end_frame + span.start_frame,
                    ..s.clone()
                })
                .collect();
            (*span, segments)
        })
        .collect();
    let mut provenance = parts[0].1.provenance.clone();
    provenance.parameters.insert("request_key".into(), json!(key));
    provenance.parameters.insert("chunks".into(), Value::Array(chunks));
    Labels {
        episode_id: episode.id.clone(),
        fps: episode.fps,
        frame_count: episode.frame_count() as u64,
        segments: merge_chunks(&shifted),
        provenance,
    }
}

/// The parts of an episode, collected until all its chunks are in.
pub(crate) struct Pending {
    pub(crate) parts: Vec<Option<(ChunkSpan, Labels)>>,
    pub(crate) warnings: Vec<String>,
    /// Chunks that came back without usable labels, and why.
    pub(crate) failed: usize,
    pub(crate) errors: Vec<String>,
    /// Every part came from a saved reply.
    pub(crate) cached_all: bool,
}

impl Pending {
    pub(crate) fn new(count: usize) -> Self {
        Pending { parts: vec![None; count], warnings: vec![], failed: 0, errors: vec![], cached_all: true }
    }

    /// Every chunk has come back, with labels or not.
    pub(crate) fn finished(&self) -> bool {
        self.parts.iter().filter(|p| p.is_some()).count() + self.failed == self.parts.len()
    }

    /// The key of the whole episode from its parts' request keys.
    pub(crate) fn key(&self) -> String {
        let keys: Vec<Value> = self
            .parts
            .iter()
            .flatten()
            .map(|(_, l)| l.provenance.parameters.get("request_key").cloned().unwrap_or(Value::Null))
            .collect();
        episode_key(&keys)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_episode_of_one_request_keeps_its_key_and_chunks_hash_theirs() {
        assert_eq!(episode_key(&[json!("abc")]), "abc");
        let chunks = [json!("a"), json!("b")];
        assert_eq!(episode_key(&chunks), request_key(&Value::Array(chunks.to_vec())));
        assert_ne!(episode_key(&chunks), episode_key(&[json!("b"), json!("a")]));
    }

    #[test]
    fn entries_without_a_chunk_are_the_whole_episode() {
        assert_eq!(chunk_index(&json!({"episode": "ep"})), (0, 1));
        assert_eq!(chunk_index(&json!({"chunk": {"index": 2, "count": 3}})), (2, 3));
    }

    #[test]
    fn an_episode_is_finished_when_every_chunk_came_back() {
        let mut pending = Pending::new(2);
        pending.failed = 1;
        assert!(!pending.finished());
        let labels = Labels {
            episode_id: "ep".into(),
            fps: 10.0,
            frame_count: 5,
            segments: vec![],
            provenance: Provenance::new("volt", "0", "2025-01-01T00:00:00Z"),
        };
        pending.parts[0] = Some((ChunkSpan { start_frame: 0, end_frame: 4 }, labels));
        assert!(pending.finished());
    }
}
