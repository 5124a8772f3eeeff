//! The label schema: segments, the labels of one episode, and their two JSON forms.
//!
//! - The **VLM form** ([`VlmSegment`]) is what the paper's prompt asks the model for:
//!   `start_time`/`end_time` as `mm:ss.ff`, `subtask`, `reasoning`, `segment_type`.
//! - The **canonical form** ([`Labels::to_json`], [`Labels::from_json`]) is what a labels
//!   directory holds, one `<episode_id>.labels.json` per episode: inclusive frame ranges and
//!   their stamps in seconds, side by side, plus provenance. Frames are authoritative; the
//!   seconds are there for people and tools that think in time.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::labels::timecode::{format_frame, frame_to_time};

/// The `format` field of a canonical label file.
pub const LABELS_FORMAT: &str = "volt-labels/1";

/// The file name suffix of a canonical label file: `<episode_id>.labels.json`.
pub const LABELS_FILE_SUFFIX: &str = ".labels.json";

/// The labeller name of ground-truth phases (the simulated demonstrator's, in provenance).
pub const GROUND_TRUTH_LABELLER: &str = "ground-truth";

/// The file name of an episode's labels in a labels directory: `<episode_id>.labels.json`.
/// Ids that could escape the directory or are not portable file names are refused.
///
/// ```
/// assert_eq!(volt_core::labels::schema::labels_file_name("run_2#0").unwrap(), "run_2#0.labels.json");
/// assert!(volt_core::labels::schema::labels_file_name("../x").is_err());
/// ```
pub fn labels_file_name(episode_id: &str) -> Result<String, LabelError> {
    let bad = episode_id.is_empty()
        || episode_id.starts_with('.')
        || episode_id
            .chars()
            .any(|c| matches!(c, '/' | '\\' | ':' | '*' | '?' | '"' | '<' | '>' | '|') || c.is_control());
    if bad {
        return Err(LabelError::field(
            "episode_id",
            format!("\"{episode_id}\" cannot be a file name; use letters, digits, '_', '-', '#' (e.g. episode_000003)"),
        ));
    }
    Ok(format!("{episode_id}{LABELS_FILE_SUFFIX}"))
}

/// Whether a stretch of a demonstration may be accelerated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SegmentKind {
    /// Unconstrained motion: downsample harder.
    SpeedUp,
    /// Precise motion (alignment, contact, carrying something fragile): keep slower.
    MaintainSpeed,
}

impl SegmentKind {
    /// Both kinds, in the order lanes and tables list them.
    pub const ALL: [SegmentKind; 2] = [SegmentKind::SpeedUp, SegmentKind::MaintainSpeed];

    /// The spelling used in every JSON form: `speed-up` or `maintain-speed`.
    pub fn as_str(self) -> &'static str {
        match self {
            SegmentKind::SpeedUp => "speed-up",
            SegmentKind::MaintainSpeed => "maintain-speed",
        }
    }

    /// Reads a kind, forgiving case, spaces and underscores (`Speed_Up`, `maintain speed`,
    /// `speedup`). Returns the kind and whether the text was already canonical; `None` for
    /// anything else (`slow-down` is not a kind: the caller reports it).
    pub fn parse_lenient(text: &str) -> Option<(SegmentKind, bool)> {
        let folded: String =
            text.trim().chars().filter(|c| !matches!(c, '-' | '_' | ' ')).collect::<String>().to_ascii_lowercase();
        let kind = match folded.as_str() {
            "speedup" => SegmentKind::SpeedUp,
            "maintainspeed" | "maintain" => SegmentKind::MaintainSpeed,
            _ => return None,
        };
        Some((kind, text == kind.as_str()))
    }
}

impl fmt::Display for SegmentKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One labelled stretch of an episode. Frames are inclusive at both ends.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Segment {
    pub start_frame: u64,
    pub end_frame: u64,
    pub kind: SegmentKind,
    /// What the robot is doing, e.g. "align the plug with the socket".
    pub subtask: String,
    /// Why this kind was chosen (the VLM writes it before deciding).
    pub reasoning: String,
}

impl Segment {
    /// Number of frames covered.
    pub fn len_frames(&self) -> u64 {
        self.end_frame + 1 - self.start_frame
    }

    /// Whether `frame` lies inside the segment.
    pub fn contains(&self, frame: u64) -> bool {
        (self.start_frame..=self.end_frame).contains(&frame)
    }
}

/// Who or what made a labelling, so labellings can be compared and reproduced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// `volt`, `sail`, `demospeedup`, `human`, …
    pub labeller: String,
    /// Version of the labeller (for VOLT-rs labellers, the crate version).
    pub labeller_version: String,
    /// The model that produced the labels, e.g. `Qwen/Qwen3-VL-32B-Instruct-FP8`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// `sha256:<hex>` of the rendered prompt (see [`crate::vlm::prompts`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prompt_hash: Option<String>,
    /// Labeller parameters (sampling settings, thresholds, rates, …).
    #[serde(default)]
    pub parameters: BTreeMap<String, serde_json::Value>,
    /// Creation time as given by the caller (RFC 3339); the core has no clock.
    pub created_at: String,
}

impl Provenance {
    /// A provenance with no model, prompt or parameters.
    pub fn new(labeller: &str, labeller_version: &str, created_at: &str) -> Self {
        Provenance {
            labeller: labeller.to_string(),
            labeller_version: labeller_version.to_string(),
            model: None,
            prompt_hash: None,
            parameters: BTreeMap::new(),
            created_at: created_at.to_string(),
        }
    }
}

/// The labels of one episode: a gap-free, ordered cover of its frames.
#[derive(Clone, Debug, PartialEq)]
pub struct Labels {
    /// See docs/guide/labels.md, "Episode ids" (file stem, `<stem>#<k>`, `episode_000003`, `demo_3`).
    pub episode_id: String,
    pub fps: f64,
    pub frame_count: u64,
    pub segments: Vec<Segment>,
    pub provenance: Provenance,
}

/// A label file or reply that cannot be used, with the field at fault and what to do.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LabelError {
    #[error("not JSON: {reason}")]
    NotJson { reason: String },
    #[error("no segments: {reason}")]
    Empty { reason: String },
    #[error("field `{field}`: {reason}")]
    BadField { field: String, reason: String },
    #[error("segment {index}: field `{field}`: {reason}")]
    BadSegment { index: usize, field: String, reason: String },
}

impl LabelError {
    pub(crate) fn field(field: &str, reason: impl Into<String>) -> Self {
        LabelError::BadField { field: field.to_string(), reason: reason.into() }
    }

    pub(crate) fn segment(index: usize, field: &str, reason: impl Into<String>) -> Self {
        LabelError::BadSegment { index, field: field.to_string(), reason: reason.into() }
    }
}

/// Checks a frame rate and frame count before any conversion uses them.
pub fn check_timebase(fps: f64, frame_count: u64) -> Result<(), LabelError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(LabelError::field("fps", format!("{fps} is not a positive frame rate (e.g. 20)")));
    }
    if frame_count == 0 {
        return Err(LabelError::field("frame_count", "the episode has no frames; it must be at least 1"));
    }
    Ok(())
}

impl Labels {
    /// Duration of the episode: `frame_count / fps`.
    pub fn duration_s(&self) -> f64 {
        self.frame_count as f64 / self.fps
    }

    /// The segment holding `frame`, if any.
    pub fn segment_at(&self, frame: u64) -> Option<&Segment> {
        self.segments.iter().find(|s| s.contains(frame))
    }

    /// The kind of every frame, in order. Frames left uncovered (only possible in labels that
    /// were built by hand and not validated) count as maintain-speed, the safe choice.
    pub fn kind_per_frame(&self) -> Vec<SegmentKind> {
        let mut kinds = vec![SegmentKind::MaintainSpeed; self.frame_count as usize];
        for segment in &self.segments {
            let end = (segment.end_frame as usize).min(kinds.len().saturating_sub(1));
            for kind in kinds.iter_mut().take(end + 1).skip(segment.start_frame as usize) {
                *kind = segment.kind;
            }
        }
        kinds
    }

    /// The canonical on-disk JSON (pretty-printed, ends with a newline).
    pub fn to_json(&self) -> String {
        let file = LabelsFile {
            format: LABELS_FORMAT.to_string(),
            episode_id: self.episode_id.clone(),
            fps: self.fps,
            frame_count: self.frame_count,
            duration_s: round_micro(self.duration_s()),
            provenance: self.provenance.clone(),
            segments: self
                .segments
                .iter()
                .map(|s| SegmentRecord {
                    start_frame: s.start_frame,
                    end_frame: s.end_frame,
                    start_s: round_micro(frame_to_time(s.start_frame, self.fps)),
                    end_s: round_micro(frame_to_time(s.end_frame, self.fps)),
                    kind: s.kind.as_str().to_string(),
                    subtask: s.subtask.clone(),
                    reasoning: s.reasoning.clone(),
                })
                .collect(),
        };
        let mut text = serde_json::to_string_pretty(&file).expect("labels always serialise");
        text.push('\n');
        text
    }

    /// The segments in the VLM's JSON form (used for in-context examples and exports).
    pub fn to_vlm_segments(&self) -> Vec<VlmSegment> {
        self.segments
            .iter()
            .map(|s| VlmSegment {
                start_time: format_frame(s.start_frame, self.fps),
                end_time: format_frame(s.end_frame, self.fps),
                subtask: s.subtask.clone(),
                reasoning: s.reasoning.clone(),
                segment_type: s.kind.as_str().to_string(),
            })
            .collect()
    }
}

fn round_micro(seconds: f64) -> f64 {
    (seconds * 1e6).round() / 1e6
}

/// One segment as the paper's prompt asks the VLM to write it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct VlmSegment {
    pub start_time: String,
    pub end_time: String,
    pub subtask: String,
    pub reasoning: String,
    pub segment_type: String,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LabelsFile {
    pub(crate) format: String,
    pub(crate) episode_id: String,
    pub(crate) fps: f64,
    pub(crate) frame_count: u64,
    /// Redundant (`frame_count / fps`); written for readers, ignored when read.
    #[serde(default)]
    pub(crate) duration_s: f64,
    pub(crate) provenance: Provenance,
    pub(crate) segments: Vec<SegmentRecord>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SegmentRecord {
    pub(crate) start_frame: u64,
    pub(crate) end_frame: u64,
    /// Stamp of the first frame, `start_frame / fps`.
    pub(crate) start_s: f64,
    /// Stamp of the last frame, `end_frame / fps`.
    pub(crate) end_s: f64,
    pub(crate) kind: String,
    #[serde(default)]
    pub(crate) subtask: String,
    #[serde(default)]
    pub(crate) reasoning: String,
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    pub(crate) fn sample_labels() -> Labels {
        Labels {
            episode_id: "demo_pick#0".into(),
            fps: 20.0,
            frame_count: 200,
            segments: vec![
                Segment {
                    start_frame: 0,
                    end_frame: 79,
                    kind: SegmentKind::SpeedUp,
                    subtask: "reach".into(),
                    reasoning: "free space".into(),
                },
                Segment {
                    start_frame: 80,
                    end_frame: 199,
                    kind: SegmentKind::MaintainSpeed,
                    subtask: "grasp".into(),
                    reasoning: "alignment is precise".into(),
                },
            ],
            provenance: Provenance::new("human", "0.1.0", "2026-12-14T00:00:00Z"),
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn canonical_json_round_trips_with_frames_and_seconds() {
        let labels = sample_labels();
        let text = labels.to_json();
        assert!(text.contains("\"start_s\": 4.0") && text.contains("\"end_s\": 9.95"), "{text}");
        let read = Labels::from_json(&text).unwrap();
        assert!(read.warnings.is_empty(), "{:?}", read.warnings);
        assert_eq!(read.labels, labels);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn kind_spellings() {
        assert_eq!(SegmentKind::parse_lenient("speed-up"), Some((SegmentKind::SpeedUp, true)));
        assert_eq!(SegmentKind::parse_lenient("Speed_Up"), Some((SegmentKind::SpeedUp, false)));
        assert_eq!(SegmentKind::parse_lenient("maintain speed"), Some((SegmentKind::MaintainSpeed, false)));
        assert_eq!(SegmentKind::parse_lenient("slow-down"), None);
        assert_eq!(serde_json::to_string(&SegmentKind::MaintainSpeed).unwrap(), "\"maintain-speed\"");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn file_errors_name_the_field() {
        let good = sample_labels().to_json();
        let cases = [
            (good.replace("volt-labels/1", "volt-labels/9"), "`format`"),
            (good.replace("\"fps\": 20.0", "\"fps\": 0.0"), "`fps`"),
            (good.replacen("\"speed-up\"", "\"slow-down\"", 1), "segment 1: field `kind`"),
            (good.replacen("\"speed-up\"", "\"Speed Up\"", 1), "segment 1: field `kind`"),
            (good.replace("\"end_s\": 9.95", "\"end_s\": 12.0"), "segment 2: field `end_s`"),
            (good.replace("\"episode_id\": \"demo_pick#0\"", "\"episode_id\": \" \""), "`episode_id`"),
            ("{".to_string(), "not JSON"),
        ];
        for (text, expected) in cases {
            let err = Labels::from_json(&text).expect_err(expected).to_string();
            assert!(err.contains(expected), "{err} should mention {expected}");
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn a_file_with_a_gap_is_reported_and_fixed() {
        let text = sample_labels()
            .to_json()
            .replace("\"start_frame\": 80", "\"start_frame\": 85")
            .replace("\"start_s\": 4.0", "\"start_s\": 4.25");
        let read = Labels::from_json(&text).unwrap();
        assert_eq!(read.warnings.len(), 1, "{:?}", read.warnings);
        assert!(read.warnings[0].message.contains("not covered"), "{}", read.warnings[0].message);
        assert_eq!(read.labels.segments.len(), 2);
        assert_eq!(read.labels.segments[1].start_frame, 80);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn vlm_form_uses_time_codes() {
        let vlm = sample_labels().to_vlm_segments();
        assert_eq!(vlm[1].start_time, "00:04.00");
        assert_eq!(vlm[1].end_time, "00:09.95");
        assert_eq!(vlm[1].segment_type, "maintain-speed");
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn kind_per_frame_defaults_to_maintain() {
        let mut labels = sample_labels();
        labels.segments.remove(1);
        let kinds = labels.kind_per_frame();
        assert_eq!(kinds[79], SegmentKind::SpeedUp);
        assert_eq!(kinds[80], SegmentKind::MaintainSpeed);
    }
}
