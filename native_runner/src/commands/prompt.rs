//! `volt prompt`: the VLM prompt for a task as it would be sent, with its hash.

use super::prelude::*;

/// `volt prompt`.
pub(crate) fn run(args: &PromptArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let set = match &args.prompts {
        Some(dir) => crate::prompt_dir::load_prompt_set(dir)?,
        None => args.prompt.embedded(),
    };
    let examples = match args.examples {
        ExamplesChoice::Text | ExamplesChoice::Video => crate::prompt_dir::load_examples(args.prompts.as_deref())?,
        ExamplesChoice::None => Vec::new(),
    };
    let (kept, left_out) = volt_core::prompts::examples_for(&examples, &args.task);
    for name in &left_out {
        let _ = writeln!(err, "note: example {name} is of the target task itself; left out");
    }
    let rendered = volt_core::prompts::RenderedPrompt::new(&set, &kept, &args.task, args.video_length);
    if args.json {
        let report = json!({"prompt": set.name, "hash": rendered.hash(), "left_out": left_out, "rendered": rendered});
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&report).expect("prompt serialises"));
        return Ok(0);
    }
    let _ = writeln!(out, "=== system ({})\n{}", set.name, rendered.system);
    for (i, turn) in rendered.examples.iter().enumerate() {
        let _ = writeln!(
            out,
            "\n=== example {} · user\n{}\n=== example {} · assistant\n{}",
            i + 1,
            turn.user,
            i + 1,
            turn.answer
        );
    }
    let _ = writeln!(out, "\n=== user\n{}\n\n{}", rendered.user, rendered.hash());
    Ok(0)
}
