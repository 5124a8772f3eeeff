//! In-context examples for the VLM from labelled episodes (`volt examples`). Each example is
//! the episode's task, one camera as an H.264 mp4 sampled as the labeller samples, and its
//! labels in the VLM's JSON form as the answer: `<id>.json` and `<id>.mp4`, the layout of
//! `prompts/examples/`.

use std::io::Write;
use std::path::{Path, PathBuf};

use volt_core::episode::Episode;
use volt_core::labels::schema::labels_file_name;
use volt_core::vlm::prompts::Example;
use volt_datasets::frames::{jpeg_frames, picks_at};
use volt_datasets::labels_input::read_episode_labels;
use volt_datasets::output_dir::OutputDir;
use volt_datasets::Dataset;
use volt_files::output::write_atomic;

use crate::vlm::video::{cameras_of, fit, mp4_of};
use crate::{check_video_fps, LabelError};

#[derive(Clone, Debug)]
pub struct ExamplesSettings {
    /// The labels directory (`<episode id>.labels.json`); episodes without one are left out.
    pub labels_dir: PathBuf,
    /// The examples directory to write (whole, or not at all).
    pub out_dir: PathBuf,
    /// Replace an existing one.
    pub force: bool,
    /// The camera shown (`None`: the first fixed one).
    pub camera: Option<String>,
    /// Frames per second of the video (the labeller's).
    pub video_fps: f64,
    /// Frames scaled down to at most this many pixels on their longer side.
    pub max_side_px: u32,
}

/// Writes an example of every labelled episode of `dataset` and names the directory on `out`.
pub fn write_examples(dataset: &Dataset, settings: &ExamplesSettings, out: &mut dyn Write) -> Result<(), LabelError> {
    check_video_fps(settings.video_fps)?;
    let target = OutputDir::create(&settings.out_dir, settings.force)?;
    let mut written = 0;
    for (number, episode) in dataset.episodes().into_iter().enumerate() {
        let labels_path = settings.labels_dir.join(labels_file_name(&episode.id).map_err(LabelError::invalid)?);
        if labels_path.is_file() {
            write_example(dataset, number, episode, &labels_path, settings, target.path())?;
            written += 1;
        }
    }
    if written == 0 {
        return Err(LabelError::file(
            &settings.labels_dir,
            "labels none of the dataset's episodes (<episode id>.labels.json)",
        ));
    }
    let path = target.commit()?;
    let _ = writeln!(out, "{}: {written} examples (video of {} frames a second)", path.display(), settings.video_fps);
    Ok(())
}

/// The example of one episode, labelled by `labels_path`, into `dir`.
fn write_example(
    dataset: &Dataset,
    number: usize,
    episode: &Episode,
    labels_path: &Path,
    settings: &ExamplesSettings,
    dir: &Path,
) -> Result<(), LabelError> {
    let labels = read_episode_labels(labels_path, episode)?;
    let fail = |e: String| LabelError::file(&dataset.path_of(number), format!("episode {}: {e}", episode.id));
    if episode.task.trim().is_empty() {
        return Err(fail("has no task description; an example needs the task it shows".into()));
    }
    let camera = cameras_of(episode, settings.camera.as_deref()).map_err(fail)?;
    let picks = picks_at(episode.frame_count(), episode.fps, settings.video_fps);
    let jpegs = jpeg_frames(dataset, number, &camera[0], &picks, 90)?;
    let jpegs = jpegs.into_iter().map(|j| fit(j, settings.max_side_px)).collect::<Result<Vec<_>, _>>().map_err(fail)?;
    let video = format!("{}.mp4", episode.id);
    write_atomic(&dir.join(&video), &mp4_of(&jpegs, settings.video_fps).map_err(fail)?)?;
    let example = Example {
        task: episode.task.trim().to_string(),
        video: Some(video),
        fps: episode.fps,
        frame_count: episode.frame_count() as u64,
        segments: labels.to_vlm_segments(),
    };
    let text = serde_json::to_string_pretty(&example).expect("examples serialise");
    write_atomic(&dir.join(format!("{}.json", episode.id)), format!("{text}\n").as_bytes())?;
    Ok(())
}
