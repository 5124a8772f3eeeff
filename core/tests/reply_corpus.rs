//! The reply corpus: realistic VLM replies, good and malformed, each with the outcome the
//! documented rules give (`reply_corpus.json`). Every case goes through
//! [`volt_core::vlm::reply::parse_reply`] with the default normalisation; all cases are checked
//! before the test fails, and the failure lists each wrong case with what it actually gave.
//!
//! Each case: `name`, `categories` (what it covers), `about`, the episode (`fps`,
//! `frame_count`), the request (`video_fps`, `finish_reason`), the raw `reply`, and `expect`:
//! `{"ok": true, "segments": [[start_frame, end_frame, kind], ...], "warnings": [code, ...]}`
//! (warnings are a multiset of `WarningCode`s, order-insensitive; a clean reply has `[]`) or
//! `{"ok": false, "error_contains": "..."}`.

wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);

use std::collections::BTreeSet;

use serde::Deserialize;
use volt_core::labels::normalize::{is_cover, NormalizeOptions, Normalized, WarningCode};
use volt_core::labels::schema::{LabelError, Segment};
use volt_core::vlm::reply::{parse_reply, ReplyContext};

const CORPUS: &str = include_str!("reply_corpus.json");

/// Categories the issue and its brief require the corpus to cover, at least one case each.
const REQUIRED_CATEGORIES: &[&str] = &[
    // The issue.
    "truncated",
    "past-end",
    "mm:ss:ff",
    "frame-number",
    "wrapper",
    "overlap",
    "unknown-kind",
    "garbage",
    // The forms models actually send.
    "fence",
    "prose",
    "think",
    "think-close-only",
    "single-object",
    "trailing-comma",
    "smart-quotes",
    "single-quotes",
    "field-spelling",
    "kind-spelling",
    "plain-seconds",
    "hh:mm:ss.ff",
    "m:ss.f",
    // What the normaliser repairs.
    "one-frame-gap",
    "large-gap",
    "zero-length",
    "reversed",
    "out-of-order",
    "missing-text",
    // What cannot be read.
    "missing-end",
    "empty-list",
    "empty-reply",
    "prose-only",
    // The paper's own reply format (its prompt, word for word, asks for it).
    "paper-format",
    // Realistic episodes.
    "clean",
    "plug-insertion",
    "tower-transfer",
    "pick-and-place",
    "fps-15",
    "fps-20",
    "fps-30",
    "fps-29.97",
];

const MIN_CASES: usize = 30;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    name: String,
    categories: Vec<String>,
    about: String,
    fps: f64,
    frame_count: u64,
    video_fps: Option<f64>,
    finish_reason: Option<String>,
    reply: String,
    expect: Expect,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Expect {
    ok: bool,
    #[serde(default)]
    segments: Vec<(u64, u64, String)>,
    #[serde(default)]
    warnings: Vec<String>,
    #[serde(default)]
    error_contains: Option<String>,
}

fn corpus() -> Vec<Case> {
    serde_json::from_str(CORPUS).unwrap_or_else(|e| panic!("reply_corpus.json does not read: {e}"))
}

fn code_name(code: WarningCode) -> String {
    match serde_json::to_value(code) {
        Ok(serde_json::Value::String(name)) => name,
        other => panic!("{code:?} serialised as {other:?}"),
    }
}

fn spans(segments: &[Segment]) -> Vec<(u64, u64, String)> {
    segments.iter().map(|s| (s.start_frame, s.end_frame, s.kind.as_str().to_string())).collect()
}

fn sorted(mut names: Vec<String>) -> Vec<String> {
    names.sort();
    names
}

fn describe_actual(result: &Result<Normalized<Vec<Segment>>, LabelError>) -> String {
    match result {
        Ok(n) => {
            let warnings: Vec<String> =
                n.warnings.iter().map(|w| format!("      {}: {}", code_name(w.code), w.message)).collect();
            format!(
                "    actual: ok, segments {:?}\n    warnings ({}):\n{}",
                spans(&n.labels),
                n.warnings.len(),
                if warnings.is_empty() { "      (none)".to_string() } else { warnings.join("\n") }
            )
        }
        Err(e) => format!("    actual: error \"{e}\""),
    }
}

/// What is wrong with the outcome of one case, if anything.
fn check(case: &Case) -> Option<String> {
    let context = ReplyContext {
        fps: case.fps,
        frame_count: case.frame_count,
        video_fps: case.video_fps,
        finish_reason: case.finish_reason.clone(),
    };
    let result = parse_reply(&case.reply, &context, &NormalizeOptions::default());
    let expect = &case.expect;
    let problem = match (&result, expect.ok) {
        (Ok(n), true) => {
            let mut problems = Vec::new();
            if spans(&n.labels) != expect.segments {
                problems.push(format!("segments differ: expected {:?}", expect.segments));
            }
            let actual_codes = sorted(n.warnings.iter().map(|w| code_name(w.code)).collect());
            let expected_codes = sorted(expect.warnings.clone());
            if actual_codes != expected_codes {
                problems.push(format!("warnings differ: expected {expected_codes:?}, got {actual_codes:?}"));
            }
            // Whatever the expectation says, the output must be a valid labelling.
            if !is_cover(&n.labels, case.frame_count) {
                problems.push(format!("not a gap-free cover of 0..{}", case.frame_count));
            }
            if n.labels.windows(2).any(|w| w[0].kind == w[1].kind) {
                problems.push("two touching segments share a kind (should have been merged)".to_string());
            }
            (!problems.is_empty()).then(|| problems.join("; "))
        }
        (Err(e), false) => {
            let wanted = expect.error_contains.as_deref().unwrap_or("");
            (!e.to_string().contains(wanted)).then(|| format!("the error should contain \"{wanted}\""))
        }
        (Ok(_), false) => {
            Some(format!("expected an error containing \"{}\"", expect.error_contains.as_deref().unwrap_or("")))
        }
        (Err(_), true) => {
            Some(format!("expected ok with segments {:?} and warnings {:?}", expect.segments, expect.warnings))
        }
    };
    problem.map(|p| format!("  {}: {p}\n    ({})\n{}", case.name, case.about, describe_actual(&result)))
}

#[wasm_bindgen_test::wasm_bindgen_test(unsupported = test)]
fn every_reply_in_the_corpus_gives_its_expected_outcome() {
    let cases = corpus();
    let failures: Vec<String> = cases.iter().filter_map(check).collect();
    assert!(failures.is_empty(), "{} of {} corpus cases failed:\n{}", failures.len(), cases.len(), failures.join("\n"));
}

#[wasm_bindgen_test::wasm_bindgen_test(unsupported = test)]
fn the_corpus_is_large_enough_and_covers_every_category() {
    let cases = corpus();
    assert!(cases.len() >= MIN_CASES, "the corpus has {} cases; it needs at least {MIN_CASES}", cases.len());

    let mut names = BTreeSet::new();
    let mut problems = Vec::new();
    for case in &cases {
        if !names.insert(case.name.as_str()) {
            problems.push(format!("case name \"{}\" is used twice", case.name));
        }
        if case.categories.is_empty() || case.about.trim().is_empty() {
            problems.push(format!("case \"{}\" needs categories and an about", case.name));
        }
        let e = &case.expect;
        if e.ok == e.error_contains.is_some() || (!e.ok && (!e.segments.is_empty() || !e.warnings.is_empty())) {
            problems.push(format!("case \"{}\": expect is either ok with segments or an error_contains", case.name));
        }
        if e.error_contains.as_deref() == Some("") {
            problems.push(format!("case \"{}\": error_contains is empty", case.name));
        }
        for kind in e.segments.iter().map(|s| s.2.as_str()) {
            if kind != "speed-up" && kind != "maintain-speed" {
                problems.push(format!("case \"{}\": \"{kind}\" is not a kind", case.name));
            }
        }
    }
    let covered: BTreeSet<&str> = cases.iter().flat_map(|c| c.categories.iter().map(String::as_str)).collect();
    for category in REQUIRED_CATEGORIES {
        if !covered.contains(category) {
            problems.push(format!("no case covers the category \"{category}\""));
        }
    }
    // The categories that name a property of the input must be true of it.
    for case in &cases {
        for category in &case.categories {
            let holds = match category.as_str() {
                "truncated" => case.finish_reason.as_deref() == Some("length"),
                "fps-15" => case.fps == 15.0,
                "fps-20" => case.fps == 20.0,
                "fps-30" => case.fps == 30.0,
                "fps-29.97" => case.fps == 29.97,
                "think" => case.reply.contains("</think>") || case.reply.contains("<think>"),
                "think-close-only" => case.reply.contains("</think>") && !case.reply.contains("<think>"),
                "fence" => case.reply.contains("```"),
                "clean" => case.expect.ok && case.expect.warnings.is_empty(),
                "error" => !case.expect.ok,
                _ => true,
            };
            if !holds {
                problems
                    .push(format!("case \"{}\" is tagged \"{category}\" but does not have that property", case.name));
            }
        }
    }
    let known_codes: BTreeSet<String> = [
        WarningCode::Dropped,
        WarningCode::Clamped,
        WarningCode::Reordered,
        WarningCode::Overlap,
        WarningCode::GapFilled,
        WarningCode::SlowdownMargin,
        WarningCode::MinLength,
        WarningCode::Merged,
        WarningCode::Truncated,
        WarningCode::JsonRepaired,
        WarningCode::Unwrapped,
        WarningCode::Spelling,
        WarningCode::MissingText,
    ]
    .into_iter()
    .map(code_name)
    .collect();
    for case in &cases {
        for code in &case.expect.warnings {
            if !known_codes.contains(code) {
                problems.push(format!("case \"{}\": \"{code}\" is not a warning code", case.name));
            }
        }
    }
    assert!(problems.is_empty(), "the corpus itself is malformed:\n  {}", problems.join("\n  "));
}
