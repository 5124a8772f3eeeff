//! `volt examples`: in-context examples for the VLM from labelled episodes. Each example is
//! the episode's task, one camera as an H.264 mp4 sampled as the labeller samples (`--fps`,
//! `--max-side`), and its labels in the VLM's JSON form as the answer: `<id>.json` and
//! `<id>.mp4`, the layout of `prompts/examples/` (use them with `--prompts DIR`).

use volt_core::vlm::prompts::Example;

use super::{cameras_of, fit, mp4_of};
use crate::commands::prelude::*;
use crate::commands::prompt::ExamplesArgs;
use volt_datasets::frames::{jpeg_frames, picks_at};
use volt_datasets::output_dir::OutputDir;
use volt_datasets::Dataset;

/// `volt examples`.
pub(crate) fn run(args: &ExamplesArgs, out: &mut dyn Write) -> Result<i32, CliError> {
    if !(args.fps.is_finite() && args.fps > 0.0) {
        return Err(CliError::usage("--fps must be a positive frame rate, e.g. 2"));
    }
    let dataset = Dataset::open(&args.path, &args.recording.read_options()?)?;
    let target = OutputDir::create(&args.out, args.force)?;
    let mut written = 0;
    for (number, episode) in dataset.episodes().into_iter().enumerate() {
        let labels_path = args.labels.join(labels_file_name(&episode.id).map_err(CliError::usage)?);
        if !labels_path.is_file() {
            continue;
        }
        let labels = read_episode_labels(&labels_path, episode)?;
        let fail = |e: String| CliError::file(&dataset.path_of(number), format!("episode {}: {e}", episode.id));
        if episode.task.trim().is_empty() {
            return Err(fail("has no task description; an example needs the task it shows".into()));
        }
        let camera = cameras_of(episode, args.camera.as_deref()).map_err(fail)?;
        let picks = picks_at(episode.frame_count(), episode.fps, args.fps);
        let jpegs = jpeg_frames(&dataset, number, &camera[0], &picks, 90)?;
        let jpegs = jpegs.into_iter().map(|j| fit(j, args.max_side)).collect::<Result<Vec<_>, _>>().map_err(fail)?;
        let video = format!("{}.mp4", episode.id);
        write_atomic(&target.path().join(&video), &mp4_of(&jpegs, args.fps).map_err(fail)?)?;
        let example = Example {
            task: episode.task.trim().to_string(),
            video: Some(video),
            fps: episode.fps,
            frame_count: episode.frame_count() as u64,
            segments: labels.to_vlm_segments(),
        };
        let text = serde_json::to_string_pretty(&example).expect("examples serialise");
        write_atomic(&target.path().join(format!("{}.json", episode.id)), format!("{text}\n").as_bytes())?;
        written += 1;
    }
    if written == 0 {
        return Err(CliError::file(&args.labels, "labels none of the dataset's episodes (<episode id>.labels.json)"));
    }
    let path = target.commit()?;
    let _ = writeln!(out, "{}: {written} examples (video of {} frames a second)", path.display(), args.fps);
    Ok(0)
}
