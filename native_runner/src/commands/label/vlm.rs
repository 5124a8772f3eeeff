//! `volt label --method volt`: the VLM labeller's settings from its arguments, and which run
//! they ask for: live (`--endpoint URL`), `--write-batch FILE.jsonl` for `vllm run-batch`, or
//! `--read-batch RESULTS.jsonl` (its output). The runs are `volt_label::vlm`.

use volt_core::vlm::request::Sampling;
use volt_datasets::Dataset;
use volt_label::prompts::PromptSource;
use volt_label::vlm::{Live, LiveSettings, VlmSettings};

use super::{LabelArgs, VoltArgs};
use crate::commands::prelude::*;

impl VoltArgs {
    fn settings(&self) -> VlmSettings {
        let d = Sampling::default();
        let sampling = Sampling {
            seed: self.seed.unwrap_or(d.seed),
            top_p: self.top_p.unwrap_or(d.top_p),
            top_k: self.top_k.unwrap_or(d.top_k),
            temperature: self.temperature.unwrap_or(d.temperature),
            repetition_penalty: self.repetition_penalty.unwrap_or(d.repetition_penalty),
            presence_penalty: self.presence_penalty.unwrap_or(d.presence_penalty),
            max_tokens: self.max_tokens.unwrap_or(d.max_tokens),
        };
        VlmSettings {
            model: self.model.clone(),
            camera: self.camera.clone(),
            video_fps: self.fps,
            video: self.video,
            max_side_px: self.max_side,
            prompt: PromptSource { wording: self.prompt, dir: self.prompts.clone(), examples: self.examples },
            task: self.task.clone(),
            tasks_file: self.tasks.clone(),
            chunk_frames: self.chunk_frames,
            chunk_overlap_frames: self.chunk_overlap,
            structured: self.structured,
            sampling,
            gap_tolerance_s: self.gap_tolerance,
        }
    }

    fn live_settings(&self) -> LiveSettings {
        LiveSettings {
            endpoints: self.endpoint.clone(),
            concurrency: self.concurrency,
            timeout_s: self.timeout,
            retries: self.retries,
            reasks: self.reasks,
        }
    }
}

/// `volt label --method volt`: exit 1 when episodes (or batch lines) failed.
pub(crate) fn run(args: &LabelArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<i32, CliError> {
    let volt = &args.volt;
    let settings = volt.settings();
    let open = || -> Result<Dataset, CliError> { Ok(Dataset::open(&args.path, &args.recording.read_options()?)?) };
    let failed = match (&volt.write_batch, &volt.read_batch, volt.endpoint.is_empty()) {
        (Some(batch), None, true) => volt_label::vlm::write_batch(&open()?, &args.path, &settings, batch, out, err)?,
        (None, Some(results), true) => {
            let spec = args.spec()?;
            let manifest = volt.manifest.as_deref();
            volt_label::vlm::read_batch(&open()?, &spec, &settings, results, manifest, out, err)?
        }
        (None, None, false) => {
            let spec = args.spec()?;
            // The servers must answer, and serve the model, before any work.
            let live = Live::connect(&volt.live_settings(), &volt.model)?;
            live.label(&open()?, &spec, &settings, out, err)?
        }
        _ => return Err(CliError::usage(
            "--method volt needs one of --endpoint URL (live), --write-batch FILE.jsonl (requests for vllm run-batch) or --read-batch RESULTS.jsonl (its output)",
        )),
    };
    Ok(i32::from(failed > 0))
}
