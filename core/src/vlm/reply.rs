//! Reading a VLM's reply into segments.
//!
//! Models do not always answer with the bare JSON list the prompt asks for. [`parse_reply`]
//! copes with what they actually send: `<think>` blocks, markdown fences, prose before and
//! after, a single object or a `{"segments": [...]}` wrapper instead of a list, trailing
//! commas, smart or single quotes, other spellings of the field names, kinds and times, and
//! replies cut off by `finish_reason: length` (read up to the last complete segment). The
//! segments then go through [`crate::labels::normalize`]. What cannot be read is an error naming the
//! segment and field.

use serde_json::{Map, Value};

use crate::labels::normalize::{normalize, NormalizeOptions, Normalized, Proposal, Warning, WarningCode};
use crate::labels::schema::{check_timebase, LabelError, Segment, SegmentKind};
use crate::labels::timecode::{parse_timecode, time_to_frame, TimeForm};

/// What the parser needs to know about the episode and the request.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplyContext {
    /// Frame rate of the episode (the data, not the video sent).
    pub fps: f64,
    pub frame_count: u64,
    /// Frame rate of the video the model saw (e.g. 2 fps): frame numbers in a reply count
    /// those frames. `None`: frame numbers count frames of the episode.
    pub video_fps: Option<f64>,
    /// `finish_reason` of the chat completion, if known (`length` means cut off).
    pub finish_reason: Option<String>,
}

impl ReplyContext {
    /// A context for an episode at `fps` with `frame_count` frames.
    pub fn new(fps: f64, frame_count: u64) -> Self {
        ReplyContext { fps, frame_count, video_fps: None, finish_reason: None }
    }
}

const START_KEYS: [&str; 6] = ["start_time", "start", "start_s", "begin", "from", "start_timestamp"];
const END_KEYS: [&str; 6] = ["end_time", "end", "end_s", "stop", "to", "end_timestamp"];
const KIND_KEYS: [&str; 5] = ["segment_type", "type", "kind", "label", "speed"];
const SUBTASK_KEYS: [&str; 5] = ["subtask", "sub_task", "task", "description", "action"];
const REASONING_KEYS: [&str; 5] = ["reasoning", "reason", "rationale", "explanation", "thought"];

/// Parses and normalises a reply: the segments that cover the episode, and every repair.
pub fn parse_reply(
    reply: &str,
    context: &ReplyContext,
    options: &NormalizeOptions,
) -> Result<Normalized<Vec<Segment>>, LabelError> {
    let extracted = extract_proposals(reply, context)?;
    let mut normalized = normalize(extracted.labels, context.fps, context.frame_count, options)?;
    let mut warnings = extracted.warnings;
    warnings.append(&mut normalized.warnings);
    normalized.warnings = warnings;
    Ok(normalized)
}

/// Reads the segments of a reply without normalising them.
pub fn extract_proposals(reply: &str, context: &ReplyContext) -> Result<Normalized<Vec<Proposal>>, LabelError> {
    check_timebase(context.fps, context.frame_count)?;
    let mut warnings = Vec::new();
    let cut_off_by_server = context.finish_reason.as_deref() == Some("length");
    let (value, cut_off) = find_json(reply, &mut warnings).map_err(|e| match e {
        LabelError::NotJson { .. } if cut_off_by_server => LabelError::NotJson {
            reason: "the reply was cut off (finish_reason: length) before its first complete segment; raise max_tokens and label again".into(),
        },
        other => other,
    })?;
    if cut_off || cut_off_by_server {
        let how = if cut_off { "its JSON is incomplete" } else { "the server reported finish_reason: length" };
        warnings.push(Warning::new(
            WarningCode::Truncated,
            format!("the reply was cut off ({how}); read up to the last complete segment — raise max_tokens and label again"),
        ));
    }
    let items = segment_list(value, &mut warnings)?;
    if items.is_empty() {
        return Err(LabelError::Empty { reason: "the reply's list of segments is empty".into() });
    }
    let mut reader = SegmentReader {
        context,
        warnings,
        saw_colon_hundredths: false,
        saw_frame_numbers: false,
        missing_text: Default::default(),
    };
    let mut proposals = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        if let Some(p) = reader.read(i + 1, item)? {
            proposals.push(p);
        }
    }
    if proposals.is_empty() {
        return Err(LabelError::Empty { reason: "every segment in the reply has zero length".into() });
    }
    Ok(Normalized { labels: proposals, warnings: reader.finish() })
}

/// The message content and `finish_reason` of an OpenAI-style chat completion response.
pub fn completion_content(response: &Value) -> Result<(String, Option<String>), LabelError> {
    let choice = response
        .get("choices")
        .and_then(|c| c.get(0))
        .ok_or_else(|| LabelError::field("choices", "the response has no choices[0]"))?;
    let content = choice
        .pointer("/message/content")
        .and_then(Value::as_str)
        .ok_or_else(|| LabelError::field("choices[0].message.content", "missing or not text"))?;
    let finish = choice.get("finish_reason").and_then(Value::as_str).map(str::to_string);
    Ok((content.to_string(), finish))
}

// ---- Finding the JSON -------------------------------------------------------------------

/// Finds the first JSON value in the reply that holds segments. Returns it and whether the
/// reply was cut off inside it.
fn find_json(reply: &str, warnings: &mut Vec<Warning>) -> Result<(Value, bool), LabelError> {
    let text = strip_thinking(reply);
    // Code fences first: the model's own statement of where the answer is.
    let mut regions: Vec<&str> = fenced_blocks(text);
    regions.push(text);
    for region in &regions {
        if let Some(found) = first_segment_json(region, None, warnings) {
            return Ok(found);
        }
        let straightened = straighten_quotes(region);
        if straightened != *region {
            if let Some(found) = first_segment_json(&straightened, Some("curly quotes straightened"), warnings) {
                return Ok(found);
            }
        }
    }
    // A list with nothing in it is an answer, an empty one: say so rather than "no JSON".
    if regions.iter().any(|region| holds_empty_list(region)) {
        return Err(LabelError::Empty { reason: "the reply's list of segments is empty".into() });
    }
    let opening: String = text.trim().chars().take(60).collect();
    Err(LabelError::NotJson {
        reason: if opening.is_empty() {
            "the reply is empty".into()
        } else {
            format!("no JSON list of segments in the reply (it begins \"{opening}\")")
        },
    })
}

fn strip_thinking(reply: &str) -> &str {
    // Everything up to the last `</think>` is reasoning (Qwen's templates may drop the opener).
    let after = match reply.rfind("</think>") {
        Some(at) => &reply[at + "</think>".len()..],
        None => reply,
    };
    // An unclosed `<think>`: the answer, if any, can only be inside it.
    match after.find("<think>") {
        Some(at) if !after[at..].contains("</think>") => &after[at + "<think>".len()..],
        _ => after,
    }
}

fn fenced_blocks(text: &str) -> Vec<&str> {
    let mut blocks = Vec::new();
    let mut rest = text;
    while let Some(open) = rest.find("```") {
        let after_fence = &rest[open + 3..];
        let body_start = after_fence.find('\n').map_or(after_fence.len(), |n| n + 1);
        let body = &after_fence[body_start..];
        match body.find("```") {
            Some(close) => {
                blocks.push(&body[..close]);
                rest = &body[close + 3..];
            }
            None => {
                blocks.push(body); // an unclosed fence: a cut-off reply
                break;
            }
        }
    }
    blocks
}

fn straighten_quotes(text: &str) -> String {
    text.chars()
        .map(|c| match c {
            '\u{201C}' | '\u{201D}' | '\u{201E}' | '\u{2033}' => '"',
            '\u{2018}' | '\u{2019}' | '\u{201A}' | '\u{2032}' => '\'',
            other => other,
        })
        .collect()
}

/// Tries each `[` or `{` in turn as the start of the answer. `prior_repair` names a repair
/// already made to `text` (it is reported with the others if the answer is found in it).
fn first_segment_json(text: &str, prior_repair: Option<&str>, warnings: &mut Vec<Warning>) -> Option<(Value, bool)> {
    for (start, c) in text.char_indices() {
        if c != '[' && c != '{' {
            continue;
        }
        let candidate = &text[start..];
        let (end, complete) = balanced_end(candidate);
        let mut repairs: Vec<String> = prior_repair.map(str::to_string).into_iter().collect();
        let value = if complete {
            parse_lenient(&candidate[..end], &mut repairs)
        } else {
            close_cut_off(candidate).and_then(|closed| parse_lenient(&closed, &mut repairs))
        };
        if let Some(value) = value.filter(holds_segments) {
            if !repairs.is_empty() {
                warnings.push(Warning::new(
                    WarningCode::JsonRepaired,
                    format!("the JSON needed repair: {}", repairs.join(", ")),
                ));
            }
            return Some((value, !complete));
        }
    }
    None
}

/// Whether the text holds an empty list, `[]` (possibly with spaces inside, or in a wrapper).
fn holds_empty_list(text: &str) -> bool {
    text.match_indices('[').any(|(at, _)| text[at + 1..].trim_start().starts_with(']'))
}

/// The characters of `text` outside JSON string literals, with their byte offsets. A string's
/// opening quote is included; its contents and closing quote are not.
fn outside_strings(text: &str) -> impl Iterator<Item = (usize, char)> + '_ {
    let mut in_string = false;
    let mut escaped = false;
    text.char_indices().filter(move |&(_, c)| {
        if !in_string {
            in_string = c == '"';
            return true;
        }
        if escaped {
            escaped = false;
        } else if c == '\\' {
            escaped = true;
        } else if c == '"' {
            in_string = false;
        }
        false
    })
}

/// Byte length of the bracketed value at the start of `text`, and whether it closes.
fn balanced_end(text: &str) -> (usize, bool) {
    let mut depth = 0usize;
    for (i, c) in outside_strings(text) {
        match c {
            '[' | '{' => depth += 1,
            ']' | '}' => {
                depth = depth.saturating_sub(1);
                if depth == 0 {
                    return (i + 1, true);
                }
            }
            _ => {}
        }
    }
    (text.len(), false)
}

/// For a cut-off list, keeps the complete objects and closes the brackets.
fn close_cut_off(text: &str) -> Option<String> {
    let mut closers: Vec<char> = Vec::new();
    let mut last_complete: Option<(usize, Vec<char>)> = None;
    for (i, c) in outside_strings(text) {
        match c {
            '[' => closers.push(']'),
            '{' => closers.push('}'),
            ']' | '}' => {
                closers.pop();
                // An object just closed directly inside a list: a complete segment.
                if c == '}' && closers.last() == Some(&']') {
                    last_complete = Some((i + 1, closers.clone()));
                }
            }
            _ => {}
        }
    }
    let (end, open) = last_complete?;
    let mut closed = text[..end].to_string();
    closed.extend(open.iter().rev());
    Some(closed)
}

/// serde_json first; then with trailing commas removed; then JSON5 (single quotes, comments,
/// unquoted keys). Each repair that was needed is named in `repairs`.
fn parse_lenient(text: &str, repairs: &mut Vec<String>) -> Option<Value> {
    if let Ok(value) = serde_json::from_str(text) {
        return Some(value);
    }
    let without_commas = remove_trailing_commas(text);
    if let Ok(value) = serde_json::from_str(&without_commas) {
        repairs.push("trailing commas removed".into());
        return Some(value);
    }
    if let Ok(value) = json5::from_str::<Value>(&without_commas) {
        repairs.push("read as JSON5 (single quotes, comments or unquoted keys)".into());
        return Some(value);
    }
    None
}

fn remove_trailing_commas(text: &str) -> String {
    let mut trailing = Vec::new();
    let mut comma: Option<usize> = None;
    for (i, c) in outside_strings(text).filter(|(_, c)| !c.is_whitespace()) {
        if let Some(at) = comma.take() {
            if c == ']' || c == '}' {
                trailing.push(at);
            }
        }
        if c == ',' {
            comma = Some(i);
        }
    }
    let mut out = String::with_capacity(text.len());
    let mut from = 0;
    for at in trailing {
        out.push_str(&text[from..at]);
        from = at + 1;
    }
    out.push_str(&text[from..]);
    out
}

fn looks_like_segment(map: &Map<String, Value>) -> bool {
    START_KEYS.iter().chain(KIND_KEYS.iter()).chain(["start_frame"].iter()).any(|k| map.contains_key(*k))
}

fn holds_segments(value: &Value) -> bool {
    match value {
        Value::Array(items) => items.iter().any(|item| item.as_object().is_some_and(looks_like_segment)),
        Value::Object(map) => looks_like_segment(map) || map.values().any(holds_segments),
        _ => false,
    }
}

/// The list of segment objects in the value: the list itself, a wrapper's list, or one object.
fn segment_list(value: Value, warnings: &mut Vec<Warning>) -> Result<Vec<Value>, LabelError> {
    match value {
        Value::Array(items) => Ok(items),
        Value::Object(map) => {
            // A list of segments inside the object wins over reading the object as a segment
            // (a wrapper may carry its own "type" or "label" keys).
            if let Some(key) = map.iter().find(|(_, v)| holds_segments(v)).map(|(k, _)| k.clone()) {
                let inner = map.into_iter().find(|(k, _)| *k == key).map(|(_, v)| v).expect("key found above");
                warnings.push(Warning::new(
                    WarningCode::Unwrapped,
                    format!("the segments were wrapped in an object (key \"{key}\"); unwrapped"),
                ));
                return segment_list(inner, warnings);
            }
            if looks_like_segment(&map) {
                warnings.push(Warning::new(
                    WarningCode::Unwrapped,
                    "the reply is one segment object, not a list; read as a list of one",
                ));
                return Ok(vec![Value::Object(map)]);
            }
            Err(LabelError::NotJson { reason: "the reply's JSON holds no segments".into() })
        }
        _ => Err(LabelError::NotJson { reason: "the reply's JSON is not a list of segments".into() }),
    }
}

// ---- Reading one segment ---------------------------------------------------------------

struct SegmentReader<'a> {
    context: &'a ReplyContext,
    warnings: Vec<Warning>,
    saw_colon_hundredths: bool,
    saw_frame_numbers: bool,
    /// Field name → the segments that lack it (reported once per field).
    missing_text: std::collections::BTreeMap<&'static str, Vec<usize>>,
}

impl SegmentReader<'_> {
    fn finish(mut self) -> Vec<Warning> {
        for (field, segments) in std::mem::take(&mut self.missing_text) {
            let list: Vec<String> = segments.iter().map(usize::to_string).collect();
            let which = if segments.len() == 1 { "segment" } else { "segments" };
            self.warnings.push(Warning::new(
                WarningCode::MissingText,
                format!("{which} {} ha{} no `{field}`", list.join(", "), if segments.len() == 1 { "s" } else { "ve" }),
            ));
        }
        self.warnings
    }
}

enum Time {
    Seconds(f64),
    Frame(f64),
}

impl SegmentReader<'_> {
    fn read(&mut self, index: usize, item: &Value) -> Result<Option<Proposal>, LabelError> {
        let map = item
            .as_object()
            .ok_or_else(|| LabelError::segment(index, "(segment)", format!("is {}, not an object", kind_of(item))))?;
        let start = self.time(index, map, &START_KEYS, "start_frame")?;
        let end = self.time(index, map, &END_KEYS, "end_frame")?;
        let kind = self.kind(index, map)?;
        let subtask = self.text(index, map, &SUBTASK_KEYS);
        let reasoning = self.text(index, map, &REASONING_KEYS);
        let (start_s, end_s) = (self.seconds(start), self.seconds(end));
        if end_s == start_s {
            self.warnings.push(Warning::new(
                WarningCode::Dropped,
                format!(
                    "segment {index} (\"{subtask}\") has zero length (it starts and ends at the same time); dropped"
                ),
            ));
            return Ok(None);
        }
        let fps = self.context.fps;
        Ok(Some(Proposal {
            index,
            start_frame: time_to_frame(start_s, fps) as i64,
            // A reversed segment keeps its order so that the normaliser drops and reports it.
            end_frame: if end_s < start_s { -1 } else { time_to_frame(end_s, fps) as i64 },
            kind,
            subtask,
            reasoning,
        }))
    }

    fn seconds(&self, time: Time) -> f64 {
        match time {
            Time::Seconds(s) => s,
            Time::Frame(frame) => frame / self.context.video_fps.unwrap_or(self.context.fps),
        }
    }

    fn time(
        &mut self,
        index: usize,
        map: &Map<String, Value>,
        keys: &[&str],
        frame_key: &str,
    ) -> Result<Time, LabelError> {
        if let Some(value) = map.get(frame_key) {
            let frame = value
                .as_f64()
                .filter(|f| *f >= 0.0)
                .ok_or_else(|| LabelError::segment(index, frame_key, format!("{value} is not a frame number")))?;
            self.note_frame_numbers();
            return Ok(Time::Frame(frame));
        }
        let (key, value) = keys.iter().find_map(|k| map.get(*k).map(|v| (*k, v))).ok_or_else(|| {
            LabelError::segment(index, keys[0], format!("missing; each segment needs {} as mm:ss.ff", keys[0]))
        })?;
        match value {
            Value::Number(n) => n
                .as_f64()
                .filter(|s| *s >= 0.0)
                .map(Time::Seconds)
                .ok_or_else(|| LabelError::segment(index, key, format!("{n} is not a time"))),
            Value::String(text) => {
                let parsed = parse_timecode(text).map_err(|e| LabelError::segment(index, key, e.to_string()))?;
                match parsed.form {
                    TimeForm::FrameNumber => {
                        self.note_frame_numbers();
                        Ok(Time::Frame(parsed.value))
                    }
                    TimeForm::ColonHundredths => {
                        if !self.saw_colon_hundredths {
                            self.saw_colon_hundredths = true;
                            self.warnings.push(Warning::new(
                                WarningCode::Spelling,
                                format!(
                                    "times are written mm:ss:ff (e.g. \"{text}\"); read the last field as hundredths"
                                ),
                            ));
                        }
                        Ok(Time::Seconds(parsed.value))
                    }
                    _ => Ok(Time::Seconds(parsed.value)),
                }
            }
            other => {
                Err(LabelError::segment(index, key, format!("is {}, not a time such as \"00:03.50\"", kind_of(other))))
            }
        }
    }

    fn note_frame_numbers(&mut self) {
        if self.saw_frame_numbers {
            return;
        }
        self.saw_frame_numbers = true;
        let basis = match self.context.video_fps {
            Some(rate) => format!("frames of the {rate} fps video the model saw"),
            None => format!("frames of the episode at {} fps", self.context.fps),
        };
        self.warnings.push(Warning::new(
            WarningCode::Spelling,
            format!("the reply gives frame numbers, not times; read as {basis}"),
        ));
    }

    fn kind(&mut self, index: usize, map: &Map<String, Value>) -> Result<SegmentKind, LabelError> {
        let (key, value) = KIND_KEYS.iter().find_map(|k| map.get(*k).map(|v| (*k, v))).ok_or_else(|| {
            LabelError::segment(index, "segment_type", "missing; use \"speed-up\" or \"maintain-speed\"")
        })?;
        let text = value.as_str().ok_or_else(|| {
            LabelError::segment(index, key, format!("is {}; use \"speed-up\" or \"maintain-speed\"", kind_of(value)))
        })?;
        // The paper's prompt calls maintain-speed segments "precise" in its rules, and its format
        // line offers "speed-up/maintain-speed": the first is a choice, the second is none.
        let precise = text.trim().eq_ignore_ascii_case("precise");
        let parsed = if precise { Some((SegmentKind::MaintainSpeed, false)) } else { SegmentKind::parse_lenient(text) };
        let (kind, canonical) = parsed.ok_or_else(|| {
            let why = if text.contains('/') {
                format!("\"{text}\" is the prompt's list of choices, not a choice")
            } else {
                format!("\"{text}\" is not a segment type")
            };
            LabelError::segment(index, key, format!("{why}; use \"speed-up\" or \"maintain-speed\""))
        })?;
        if !canonical {
            self.warnings
                .push(Warning::new(WarningCode::Spelling, format!("segment {index}: \"{text}\" read as \"{kind}\"")));
        }
        Ok(kind)
    }

    fn text(&mut self, index: usize, map: &Map<String, Value>, keys: &[&'static str]) -> String {
        let found = keys.iter().find_map(|k| map.get(*k)).map(|v| match v {
            Value::String(s) => s.trim().to_string(),
            Value::Null => String::new(), // `"reasoning": null` is no reasoning, not the word "null"
            other => other.to_string(),
        });
        match found {
            Some(text) if !text.is_empty() => text,
            _ => {
                self.missing_text.entry(keys[0]).or_default().push(index);
                String::new()
            }
        }
    }
}

fn kind_of(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "text",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn context() -> ReplyContext {
        ReplyContext::new(20.0, 200)
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn a_clean_reply_reads_without_warnings() {
        let reply = r#"[{"start_time":"00:00.00","end_time":"00:03.95","subtask":"reach","reasoning":"free space","segment_type":"speed-up"},
                        {"start_time":"00:04.00","end_time":"00:10.00","subtask":"grasp","reasoning":"alignment","segment_type":"maintain-speed"}]"#;
        let n = parse_reply(reply, &context(), &NormalizeOptions::default()).unwrap();
        assert!(n.warnings.is_empty(), "{:?}", n.warnings);
        assert_eq!(n.labels.len(), 2);
        assert_eq!((n.labels[1].start_frame, n.labels[1].end_frame), (80, 199));
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn cut_off_lists_keep_complete_segments() {
        let closed = close_cut_off(r#"[{"a":1},{"b":"x]"},{"c":"#).unwrap();
        assert_eq!(closed, r#"[{"a":1},{"b":"x]"}]"#);
        assert_eq!(close_cut_off(r#"{"segments":[{"a":1},{"#).unwrap(), r#"{"segments":[{"a":1}]}"#);
        assert_eq!(close_cut_off(r#"[{"a":"#), None);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn trailing_commas_are_removed_outside_strings_only() {
        assert_eq!(remove_trailing_commas(r#"[{"a":"x, ]",},]"#), r#"[{"a":"x, ]"}]"#);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn frame_numbers_use_the_video_rate_when_known() {
        let reply = r#"[{"start_frame":0,"end_frame":9,"subtask":"a","reasoning":"b","segment_type":"speed-up"}]"#;
        let mut ctx = context();
        ctx.video_fps = Some(2.0);
        let n = extract_proposals(reply, &ctx).unwrap();
        assert_eq!(n.labels[0].end_frame, 90); // 9 / 2 fps = 4.5 s = frame 90 at 20 fps
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn completion_response_gives_content_and_finish_reason() {
        let response: Value = serde_json::json!({"choices":[{"message":{"content":"[]"},"finish_reason":"length"}]});
        assert_eq!(completion_content(&response).unwrap(), ("[]".to_string(), Some("length".to_string())));
        assert!(completion_content(&serde_json::json!({})).unwrap_err().to_string().contains("choices"));
    }

    /// What the paper's prompt asks for: a concise analysis, then the segments in a ```json
    /// fence, pretty-printed, each with reasoning before its "speed-up/maintain-speed" choice.
    const PAPER_STYLE: &str = "The robot first moves through free space toward the cup, then pushes it; \
pushing moves an object that is not grasped, so it keeps its speed.\n\n**Segments:**\n\n```json\n[\n    {\n        \
\"start_time\": \"00:00.00\",\n        \"end_time\": \"00:03.95\",\n        \"subtask\": \"Moving towards the cup\",\n        \
\"reasoning\": \"No contact: speed-up.\",\n        \"segment_type\": \"speed-up\"\n    },\n    {\n        \
\"start_time\": \"00:04.00\",\n        \"end_time\": \"00:09.95\",\n        \"subtask\": \"Pushing the cup\",\n        \
\"reasoning\": \"Not grasped; fast motion would tip it.\",\n        \"segment_type\": \"maintain-speed\"\n    }\n]\n```\n\n\
These labels keep the push at demonstrated speed.";

    #[wasm_bindgen_test(unsupported = test)]
    fn the_papers_reply_format_reads_without_warnings() {
        let n = parse_reply(PAPER_STYLE, &context(), &NormalizeOptions::default()).unwrap();
        assert!(n.warnings.is_empty(), "{:?}", n.warnings);
        let kinds: Vec<_> = n.labels.iter().map(|s| (s.start_frame, s.end_frame, s.kind)).collect();
        assert_eq!(kinds, vec![(0, 79, SegmentKind::SpeedUp), (80, 199, SegmentKind::MaintainSpeed)]);
        assert_eq!(n.labels[1].subtask, "Pushing the cup");
        // The same inside a chat completion's content.
        let response = serde_json::json!({"choices": [{"message": {"content": PAPER_STYLE}, "finish_reason": "stop"}]});
        let (content, _) = completion_content(&response).unwrap();
        assert_eq!(parse_reply(&content, &context(), &NormalizeOptions::default()).unwrap().labels, n.labels);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn the_papers_words_for_the_kinds_are_read_or_refused_clearly() {
        let precise = PAPER_STYLE.replacen("\"maintain-speed\"", "\"precise\"", 1);
        let n = parse_reply(&precise, &context(), &NormalizeOptions::default()).unwrap();
        assert_eq!(n.labels[1].kind, SegmentKind::MaintainSpeed);
        assert!(
            n.warnings.iter().any(|w| w.message.contains("\"precise\" read as \"maintain-speed\"")),
            "{:?}",
            n.warnings
        );
        let echoed = PAPER_STYLE.replacen("\"speed-up\"\n", "\"speed-up/maintain-speed\"\n", 1);
        let err = parse_reply(&echoed, &context(), &NormalizeOptions::default()).unwrap_err().to_string();
        assert!(err.contains("segment 1:") && err.contains("list of choices"), "{err}");
    }
}
