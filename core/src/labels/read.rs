//! Reading a label file: its JSON parsed strictly ([`schema`](super::schema)'s file form), then
//! its segments run through the normaliser, so a file that needs any repair comes back with
//! the repairs listed. Kept apart from the schema so the schema needs no normaliser.

use crate::labels::normalize::{self, NormalizeOptions, Normalized, Proposal};
use crate::labels::schema::{check_timebase, LabelError, Labels, LabelsFile, Segment, SegmentKind, LABELS_FORMAT};
use crate::labels::timecode::{format_frame, frame_to_time};

impl Labels {
    /// Reads a canonical label file and checks it strictly: a file that needs any repair is
    /// returned with the repairs listed (use [`Normalized::labels`] as the fixed version).
    /// Structural problems (not JSON, wrong format, unknown kind, bad numbers) are errors.
    pub fn from_json(text: &str) -> Result<Normalized<Labels>, LabelError> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| LabelError::NotJson { reason: e.to_string() })?;
        Self::from_value(&value)
    }

    /// As [`Labels::from_json`], from parsed JSON.
    pub fn from_value(value: &serde_json::Value) -> Result<Normalized<Labels>, LabelError> {
        let format = value.get("format").and_then(|f| f.as_str());
        if format != Some(LABELS_FORMAT) {
            return Err(LabelError::field(
                "format",
                match format {
                    Some(other) => format!("is \"{other}\"; this version reads \"{LABELS_FORMAT}\""),
                    None => format!("missing; a label file starts with \"format\": \"{LABELS_FORMAT}\""),
                },
            ));
        }
        let file: LabelsFile = serde_json::from_value(value.clone())
            .map_err(|e| LabelError::NotJson { reason: format!("not a {LABELS_FORMAT} file: {e}") })?;
        check_timebase(file.fps, file.frame_count)?;
        if file.episode_id.trim().is_empty() {
            return Err(LabelError::field("episode_id", "is empty; name the episode (e.g. the file stem)"));
        }
        let mut segments = Vec::with_capacity(file.segments.len());
        for (index, record) in file.segments.iter().enumerate() {
            let number = index + 1;
            let (kind, canonical) = SegmentKind::parse_lenient(&record.kind).ok_or_else(|| {
                LabelError::segment(
                    number,
                    "kind",
                    format!("\"{}\" is not a kind; use \"speed-up\" or \"maintain-speed\"", record.kind),
                )
            })?;
            if !canonical {
                return Err(LabelError::segment(
                    number,
                    "kind",
                    format!("\"{}\" must be written \"{}\" in a label file", record.kind, kind.as_str()),
                ));
            }
            for (field, seconds, frame) in
                [("start_s", record.start_s, record.start_frame), ("end_s", record.end_s, record.end_frame)]
            {
                let expected = frame_to_time(frame, file.fps);
                if (seconds - expected).abs() > 0.5 / file.fps {
                    return Err(LabelError::segment(
                        number,
                        field,
                        format!(
                            "{seconds} s disagrees with frame {frame} ({} at {} fps); frames are authoritative: fix or drop the seconds",
                            format_frame(frame, file.fps),
                            file.fps
                        ),
                    ));
                }
            }
            segments.push(Segment {
                start_frame: record.start_frame,
                end_frame: record.end_frame,
                kind,
                subtask: record.subtask.clone(),
                reasoning: record.reasoning.clone(),
            });
        }
        let labels = Labels {
            episode_id: file.episode_id,
            fps: file.fps,
            frame_count: file.frame_count,
            segments,
            provenance: file.provenance,
        };
        labels.renormalized(&NormalizeOptions::strict())
    }

    /// These labels run through the normaliser again, e.g. to apply a slow-down margin or a
    /// minimum maintain-speed length. A valid cover comes back unchanged with no warnings
    /// (under [`NormalizeOptions::strict`] and no margin or minimum).
    pub fn renormalized(&self, options: &NormalizeOptions) -> Result<Normalized<Labels>, LabelError> {
        let proposals = self
            .segments
            .iter()
            .enumerate()
            .map(|(i, s)| Proposal {
                index: i + 1,
                start_frame: s.start_frame as i64,
                end_frame: s.end_frame as i64,
                kind: s.kind,
                subtask: s.subtask.clone(),
                reasoning: s.reasoning.clone(),
            })
            .collect();
        let normalized = normalize::normalize(proposals, self.fps, self.frame_count, options)?;
        Ok(Normalized { labels: Labels { segments: normalized.labels, ..self.clone() }, warnings: normalized.warnings })
    }
}
