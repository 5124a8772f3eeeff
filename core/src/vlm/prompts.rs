//! Prompt templates and in-context examples: embedded from `prompts/` at build time,
//! replaceable by texts the caller read from a directory, rendered for one episode and
//! hashed for provenance.
//!
//! A user template has two placeholders, `{task}` and `{video_length}` (`mm:ss.ff`). Only
//! those exact tokens are replaced, so templates may contain JSON braces freely.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::labels::schema::VlmSegment;
use crate::labels::timecode::format_timecode;

/// A system prompt and a user prompt template.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct PromptSet {
    /// `paper`, `volt-rs`, `simple`, or the name of a directory it was read from.
    pub name: String,
    pub system: String,
    pub user_template: String,
}

/// Why a prompt or an example cannot be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PromptError {
    #[error("{file}: the template lacks the placeholder {placeholder}; add it where the value belongs")]
    MissingPlaceholder { file: String, placeholder: &'static str },
    #[error("{file}: is empty")]
    Empty { file: String },
    #[error("{file}: {reason}")]
    BadExample { file: String, reason: String },
}

impl PromptSet {
    /// The VOLT paper's prompts, word for word (`prompts/system.md`, `prompts/user.md`; see
    /// `prompts/README.md` for the source).
    pub fn paper() -> Self {
        Self::embedded("paper", include_str!("../../../prompts/system.md"), include_str!("../../../prompts/user.md"))
    }

    /// VOLT-rs's own wording of the paper's rules, from before the paper's text was at hand
    /// (`prompts/volt-rs/`): the comparison's other prompt.
    pub fn volt_rs() -> Self {
        Self::embedded(
            "volt-rs",
            include_str!("../../../prompts/volt-rs/system.md"),
            include_str!("../../../prompts/volt-rs/user.md"),
        )
    }

    /// The ablation's goal-only prompt (`prompts/simple/`).
    pub fn simple() -> Self {
        Self::embedded(
            "simple",
            include_str!("../../../prompts/simple/system.md"),
            include_str!("../../../prompts/simple/user.md"),
        )
    }

    fn embedded(name: &str, system: &str, user: &str) -> Self {
        Self::from_texts(name, system, user).expect("the embedded prompts are checked by the tests")
    }

    /// A prompt set from texts (e.g. read from a directory by the native runner).
    pub fn from_texts(name: &str, system: &str, user_template: &str) -> Result<Self, PromptError> {
        if system.trim().is_empty() {
            return Err(PromptError::Empty { file: format!("{name}/system.md") });
        }
        for placeholder in ["{task}", "{video_length}"] {
            if !user_template.contains(placeholder) {
                return Err(PromptError::MissingPlaceholder { file: format!("{name}/user.md"), placeholder });
            }
        }
        Ok(PromptSet {
            name: name.to_string(),
            system: system.trim_end().to_string(),
            user_template: user_template.trim_end().to_string(),
        })
    }

    /// The user prompt for a task and a video of `video_length_s` seconds.
    ///
    /// ```
    /// let user = volt_core::vlm::prompts::PromptSet::paper().render_user("Insert the plug.", 19.5);
    /// assert!(user.contains("Insert the plug.") && user.contains("00:00.00 - 00:19.50"));
    /// ```
    pub fn render_user(&self, task: &str, video_length_s: f64) -> String {
        self.user_template.replace("{task}", task.trim()).replace("{video_length}", &format_timecode(video_length_s))
    }
}

/// One in-context example: a demonstration of another task and its answer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Example {
    pub task: String,
    /// Path of its video, relative to the examples directory; `None` for a text-only example.
    pub video: Option<String>,
    pub fps: f64,
    pub frame_count: u64,
    pub segments: Vec<VlmSegment>,
}

impl Example {
    /// Reads an example file; `file` names it in errors.
    pub fn from_json(file: &str, text: &str) -> Result<Self, PromptError> {
        let example: Example = serde_json::from_str(text)
            .map_err(|e| PromptError::BadExample { file: file.to_string(), reason: e.to_string() })?;
        if example.segments.is_empty() {
            return Err(PromptError::BadExample { file: file.to_string(), reason: "`segments` is empty".into() });
        }
        if !(example.fps.is_finite() && example.fps > 0.0) || example.frame_count == 0 {
            return Err(PromptError::BadExample {
                file: file.to_string(),
                reason: "`fps` and `frame_count` must be positive".into(),
            });
        }
        Ok(example)
    }

    /// Duration of its video.
    pub fn duration_s(&self) -> f64 {
        self.frame_count as f64 / self.fps
    }

    /// The answer as the assistant turn: the JSON list, compact.
    pub fn answer_json(&self) -> String {
        serde_json::to_string(&self.segments).expect("segments serialise")
    }
}

/// The examples shipped in `prompts/examples/`, sorted by file name: three written ones (text)
/// and the bundled simulated demos with their ground-truth labels (with videos; each is left
/// out for its own task by [`examples_for`]).
pub fn builtin_examples() -> Vec<(String, Example)> {
    let files = [
        ("drawer.json", include_str!("../../../prompts/examples/drawer.json")),
        ("hang_mug.json", include_str!("../../../prompts/examples/hang_mug.json")),
        ("pick-and-place-0000.json", include_str!("../../../prompts/examples/pick-and-place-0000.json")),
        ("plug-insertion-0000.json", include_str!("../../../prompts/examples/plug-insertion-0000.json")),
        ("push-cup-0000.json", include_str!("../../../prompts/examples/push-cup-0000.json")),
        ("stack_blocks.json", include_str!("../../../prompts/examples/stack_blocks.json")),
        ("tower-transfer-0000.json", include_str!("../../../prompts/examples/tower-transfer-0000.json")),
    ];
    files
        .iter()
        .map(|(name, text)| {
            (name.to_string(), Example::from_json(name, text).expect("the embedded examples are checked by the tests"))
        })
        .collect()
}

/// Whether two task descriptions name the same task (case, punctuation and spacing ignored).
pub fn same_task(a: &str, b: &str) -> bool {
    let fold = |s: &str| {
        s.split(|c: char| !c.is_alphanumeric()).filter(|w| !w.is_empty()).map(str::to_lowercase).collect::<Vec<_>>()
    };
    fold(a) == fold(b)
}

/// The examples that may be shown for `task`: never one of the task itself. Returns the kept
/// examples and the names of those left out, for the run log.
pub fn examples_for<'a>(examples: &'a [(String, Example)], task: &str) -> (Vec<&'a (String, Example)>, Vec<String>) {
    let (left_out, kept): (Vec<_>, Vec<_>) = examples.iter().partition(|(_, e)| same_task(&e.task, task));
    (kept, left_out.into_iter().map(|(name, _)| name.clone()).collect())
}

/// A prompt as it will be sent, in turn order, ready for hashing.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct RenderedPrompt {
    pub system: String,
    /// (user turn, assistant turn) per example; the user turn is the example's user prompt.
    pub examples: Vec<ExampleTurn>,
    pub user: String,
}

/// One example as a user turn (with its video reference) and the assistant's answer.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct ExampleTurn {
    pub user: String,
    pub video: Option<String>,
    pub answer: String,
}

impl RenderedPrompt {
    /// Renders the prompt of one episode.
    pub fn new(set: &PromptSet, examples: &[&(String, Example)], task: &str, video_length_s: f64) -> Self {
        RenderedPrompt {
            system: set.system.clone(),
            examples: examples
                .iter()
                .map(|(_, e)| ExampleTurn {
                    user: set.render_user(&e.task, e.duration_s()),
                    video: e.video.clone(),
                    answer: e.answer_json(),
                })
                .collect(),
            user: set.render_user(task, video_length_s),
        }
    }

    /// `sha256:<hex>` of the prompt's canonical JSON.
    pub fn hash(&self) -> String {
        let json = serde_json::to_vec(self).expect("prompts serialise");
        let digest = Sha256::digest(&json);
        let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        format!("sha256:{hex}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labels::normalize::NormalizeOptions;
    use crate::vlm::reply::{parse_reply, ReplyContext};
    use wasm_bindgen_test::wasm_bindgen_test;

    #[wasm_bindgen_test(unsupported = test)]
    fn embedded_prompts_have_their_placeholders() {
        for set in [PromptSet::paper(), PromptSet::volt_rs(), PromptSet::simple()] {
            let user = set.render_user("Push the cup.", 46.1);
            assert!(user.contains("Push the cup.") && user.contains("00:46.10"), "{user}");
            assert!(!user.contains('{'), "{user}");
            assert!(set.system.contains("segment_type"));
        }
        assert!(PromptSet::paper().system.contains("maintain-speed"));
    }

    /// `prompts/` holds the paper's text: the committed copy of `../shared/paper-prompts/`
    /// with its placeholders filled in renders the same, whitespace aside.
    #[wasm_bindgen_test(unsupported = test)]
    fn the_default_prompt_is_the_papers_word_for_word() {
        let words = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
        let paper = PromptSet::paper();
        assert_eq!(words(&paper.system), words(include_str!("../../../tests/fixtures/paper-prompts/system.md")));
        let expected = include_str!("../../../tests/fixtures/paper-prompts/user.md")
            .replace("<|video-description|>", "push the cup")
            .replace("<|video-length|>", "00:20.00");
        assert_eq!(words(&paper.render_user("push the cup", 20.0)), words(&expected));
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn templates_without_placeholders_are_refused() {
        let err = PromptSet::from_texts("mine", "system", "Task: {task}").unwrap_err();
        assert!(err.to_string().contains("{video_length}"), "{err}");
        assert!(PromptSet::from_texts("mine", " ", "{task} {video_length}").is_err());
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn examples_are_valid_answers_and_never_shown_for_their_own_task() {
        let examples = builtin_examples();
        assert_eq!(examples.len(), 7);
        for (name, example) in &examples {
            let context = ReplyContext::new(example.fps, example.frame_count);
            let parsed = parse_reply(&example.answer_json(), &context, &NormalizeOptions::default()).unwrap();
            assert!(parsed.warnings.is_empty(), "{name}: {:?}", parsed.warnings);
            // The simulated demos carry videos; each is left out when labelling its own task.
            assert_eq!(example.video.is_some(), name.ends_with("-0000.json"), "{name}");
            let (kept, left_out) = examples_for(&examples, &example.task);
            assert_eq!(left_out, vec![name.clone()]);
            assert_eq!(kept.len(), examples.len() - 1);
        }
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn the_target_task_is_never_its_own_example() {
        let examples = builtin_examples();
        let (kept, left_out) = examples_for(&examples, "stack the green block on top of the RED block");
        assert_eq!(left_out, vec!["stack_blocks.json".to_string()]);
        assert_eq!(kept.len(), examples.len() - 1);
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn hash_changes_with_any_part_of_the_prompt() {
        let examples = builtin_examples();
        let all: Vec<_> = examples.iter().collect();
        let base = RenderedPrompt::new(&PromptSet::paper(), &all, "Insert the plug.", 20.0);
        assert!(base.hash().starts_with("sha256:") && base.hash().len() == 7 + 64);
        assert_eq!(base.hash(), RenderedPrompt::new(&PromptSet::paper(), &all, "Insert the plug.", 20.0).hash());
        let others = [
            RenderedPrompt::new(&PromptSet::simple(), &all, "Insert the plug.", 20.0),
            RenderedPrompt::new(&PromptSet::volt_rs(), &all, "Insert the plug.", 20.0),
            RenderedPrompt::new(&PromptSet::paper(), &all[1..], "Insert the plug.", 20.0),
            RenderedPrompt::new(&PromptSet::paper(), &all, "Insert the peg.", 20.0),
            RenderedPrompt::new(&PromptSet::paper(), &all, "Insert the plug.", 21.0),
        ];
        for other in others {
            assert_ne!(other.hash(), base.hash());
        }
        assert!(base.examples[0].user.contains("00:26.00"));
    }
}
