//! One camera's frames as pixels or JPEG files, from every kind of dataset: what `volt frames`
//! exports, what the VLM labeller sends and what the writers re-encode. MCAP images that are
//! JPEG already are copied as they are; PNG, raw pixels, video frames and HDF5 image stacks
//! are encoded.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use volt_core::episode::{Camera, Episode};

use super::h5::H5;
use super::lerobot_read::parse_video_ref;
use super::mcap_read::{for_each_image, parse_frame_ref, McapRecording};
use super::messages::{Picture, PictureFormat};
use super::video::{probe, FrameReader};
use super::Dataset;
use crate::DatasetError;

/// JPEG bytes of frames `picks` (episode frame numbers, increasing) of one camera of episode
/// number `episode` (its place in [`Dataset::episodes`]). MCAP images that are JPEG already
/// are copied; every other image is encoded.
pub fn jpeg_frames(
    dataset: &Dataset,
    episode: usize,
    camera: &str,
    picks: &[usize],
    quality: u8,
) -> Result<Vec<Vec<u8>>, DatasetError> {
    let Dataset::Mcap(recordings) = dataset else {
        let images = rgb_frames(dataset, episode, camera, picks)?;
        let path = dataset.path_of(episode);
        return images.iter().map(|i| encode_jpeg(i, quality).map_err(|e| DatasetError::file(&path, e))).collect();
    };
    mcap_pictures(recordings, episode, camera, picks, |picture| to_jpeg(picture, quality))
}

/// The pixels of frames `picks` (episode frame numbers, increasing) of one camera of episode
/// number `episode`, from any kind of dataset.
pub fn rgb_frames(
    dataset: &Dataset,
    episode: usize,
    camera: &str,
    picks: &[usize],
) -> Result<Vec<image::RgbImage>, DatasetError> {
    let camera_of = |e: &Episode| -> Result<Camera, DatasetError> {
        e.cameras
            .iter()
            .find(|c| c.name == camera)
            .cloned()
            .ok_or_else(|| DatasetError::file(&dataset.path_of(episode), no_such_camera(e, camera)))
    };
    match dataset {
        Dataset::Mcap(recordings) => mcap_pictures(recordings, episode, camera, picks, to_rgb),
        Dataset::LeRobot(d) => {
            let camera = camera_of(&d.episodes[episode].episode)?;
            let (file, first) = parse_video_ref(&camera.frames[0]).expect("video frame references");
            let path = d.root.join(file);
            let info = probe(&path)?;
            // Decode the episode's run of frames once and keep the picked ones.
            let last = picks.iter().copied().max().unwrap_or(0);
            let mut reader = FrameReader::open(&path, &info, first as f64 / d.fps, last + 1)?;
            let mut frame = Vec::new();
            let mut out = Vec::with_capacity(picks.len());
            let mut next = picks.iter().peekable();
            for i in 0..=last {
                reader.next_frame(&mut frame)?;
                while next.peek() == Some(&&i) {
                    out.push(image::RgbImage::from_raw(info.width, info.height, frame.clone()).expect("frame size"));
                    next.next();
                }
            }
            reader.finish()?;
            Ok(out)
        }
        Dataset::Robomimic(f) => {
            let camera = camera_of(&f.demos[episode].episode)?;
            hdf5_frames(&f.path, &camera, picks)
        }
        Dataset::Aloha(d) => {
            let camera = camera_of(&d.episodes[episode].episode)?;
            hdf5_frames(&d.episodes[episode].path, &camera, picks)
        }
    }
}

/// Why a camera cannot be read from an episode: it has none of that name.
fn no_such_camera(episode: &Episode, camera: &str) -> String {
    let names: Vec<&str> = episode.cameras.iter().map(|c| c.name.as_str()).collect();
    format!(
        "episode {} has no camera \"{camera}\" (it has: {}); choose a camera that every episode has",
        episode.id,
        if names.is_empty() { "none".to_string() } else { names.join(", ") }
    )
}

/// Anything that gives the pixels of an episode's camera frames: a dataset, or demos just
/// rendered.
pub trait FrameSource {
    /// Frames `picks` (increasing) of camera `camera` of episode number `episode`.
    fn rgb_frames(&self, episode: usize, camera: &str, picks: &[usize]) -> Result<Vec<image::RgbImage>, DatasetError>;
    /// The file (or directory) holding the episode, for error messages.
    fn path_of(&self, episode: usize) -> std::path::PathBuf;
}

impl FrameSource for Dataset {
    fn rgb_frames(&self, episode: usize, camera: &str, picks: &[usize]) -> Result<Vec<image::RgbImage>, DatasetError> {
        rgb_frames(self, episode, camera, picks)
    }

    fn path_of(&self, episode: usize) -> std::path::PathBuf {
        Dataset::path_of(self, episode)
    }
}

/// The picked images of an MCAP episode's camera, each converted by `convert`, in one pass
/// over the recording.
fn mcap_pictures<T: Clone>(
    recordings: &[McapRecording],
    episode: usize,
    camera: &str,
    picks: &[usize],
    convert: impl Fn(Picture) -> Result<T, String>,
) -> Result<Vec<T>, DatasetError> {
    let (recording, refs) = mcap_refs(recordings, episode, camera, picks)?;
    let wanted: HashSet<MessageRef> = refs.iter().cloned().collect();
    let mut converted: HashMap<MessageRef, T> = HashMap::new();
    for_each_image(recording, &wanted, |topic, ordinal, picture| {
        let value = convert(picture)
            .map_err(|e| DatasetError::file(&recording.path, format!("topic {topic}, message {ordinal}: {e}")))?;
        converted.insert((topic.to_string(), ordinal), value);
        Ok(())
    })?;
    refs.iter()
        .map(|r| {
            converted.get(r).cloned().ok_or_else(|| {
                DatasetError::file(&recording.path, format!("topic {}: message {} is missing or unreadable", r.0, r.1))
            })
        })
        .collect()
}

/// A message of an MCAP recording: its topic and its place among the topic's messages.
type MessageRef = (String, u64);

/// The MCAP recording holding episode number `episode` and the (topic, ordinal) of each pick.
fn mcap_refs<'a>(
    recordings: &'a [McapRecording],
    episode: usize,
    camera: &str,
    picks: &[usize],
) -> Result<(&'a McapRecording, Vec<MessageRef>), DatasetError> {
    let (recording, e) = recordings
        .iter()
        .flat_map(|r| r.episodes.iter().map(move |e| (r, e)))
        .nth(episode)
        .expect("episode numbers come from Dataset::episodes");
    let camera = e
        .episode
        .cameras
        .iter()
        .find(|c| c.name == camera)
        .ok_or_else(|| DatasetError::file(&recording.path, no_such_camera(&e.episode, camera)))?;
    let refs = picks
        .iter()
        .map(|&f| {
            let (topic, ordinal) = parse_frame_ref(&camera.frames[f]).expect("MCAP frame references");
            (topic.to_string(), ordinal)
        })
        .collect();
    Ok((recording, refs))
}

/// Frames of a uint8 image stack in an HDF5 file (references `<dataset path>#<index>`).
fn hdf5_frames(path: &Path, camera: &Camera, picks: &[usize]) -> Result<Vec<image::RgbImage>, DatasetError> {
    let file = H5::open(path)?;
    picks
        .iter()
        .map(|&f| {
            let (dataset, index) = parse_h5_ref(&camera.frames[f]).expect("HDF5 frame references");
            let stack = file.image_stack(dataset)?;
            let pixels = file.image(dataset, index)?;
            Ok(image::RgbImage::from_raw(stack.width as u32, stack.height as u32, pixels).expect("frame size"))
        })
        .collect()
}

/// The reference of frame `index` of the image stack at `dataset` inside an HDF5 file.
pub fn h5_ref(dataset: &str, index: usize) -> String {
    format!("{dataset}#{index}")
}

/// The dataset path and index of an HDF5 frame reference.
pub fn parse_h5_ref(reference: &str) -> Option<(&str, usize)> {
    let (dataset, index) = reference.rsplit_once('#')?;
    Some((dataset, index.parse().ok()?))
}

fn encode_jpeg(image: &image::RgbImage, quality: u8) -> Result<Vec<u8>, String> {
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, quality)
        .encode_image(image)
        .map_err(|e| format!("cannot encode JPEG: {e}"))?;
    Ok(jpeg)
}

/// JPEG bytes of a picture: JPEG is copied, PNG and raw pixels are encoded.
pub fn to_jpeg(picture: Picture, quality: u8) -> Result<Vec<u8>, String> {
    match picture {
        Picture::Encoded { format: PictureFormat::Jpeg, bytes } => Ok(bytes),
        other => encode_jpeg(&to_rgb(other)?, quality),
    }
}

/// The pixels of a picture.
pub fn to_rgb(picture: Picture) -> Result<image::RgbImage, String> {
    match picture {
        Picture::Encoded { format, bytes } => {
            let format = match format {
                PictureFormat::Jpeg => image::ImageFormat::Jpeg,
                PictureFormat::Png => image::ImageFormat::Png,
            };
            Ok(image::load_from_memory_with_format(&bytes, format).map_err(|e| format!("bad image: {e}"))?.to_rgb8())
        }
        Picture::Raw { width, height, encoding, step, pixels } => raw_to_rgb(width, height, &encoding, step, &pixels),
    }
}

fn raw_to_rgb(width: u32, height: u32, encoding: &str, step: u32, pixels: &[u8]) -> Result<image::RgbImage, String> {
    let channels = match encoding {
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" => 4,
        "mono8" => 1,
        other => {
            return Err(format!("raw image encoding {other:?} is not supported (rgb8, bgr8, rgba8, bgra8, mono8)"))
        }
    };
    let needed = step as usize * height.saturating_sub(1) as usize + width as usize * channels;
    if pixels.len() < needed || (step as usize) < width as usize * channels {
        return Err(format!("raw image of {width}×{height} {encoding} needs {needed} bytes but has {}", pixels.len()));
    }
    Ok(image::RgbImage::from_fn(width, height, |x, y| {
        let at = y as usize * step as usize + x as usize * channels;
        let p = &pixels[at..at + channels];
        match encoding {
            "mono8" => image::Rgb([p[0], p[0], p[0]]),
            "bgr8" | "bgra8" => image::Rgb([p[2], p[1], p[0]]),
            _ => image::Rgb([p[0], p[1], p[2]]),
        }
    }))
}

/// Which episode frame each exported frame shows: output frame k is the episode at `k / fps`.
pub fn picks_at(frame_count: usize, episode_fps: f64, fps: f64) -> Vec<usize> {
    let duration_s = frame_count as f64 / episode_fps;
    let count = ((duration_s * fps) - 1e-9).ceil().max(1.0) as usize;
    (0..count)
        .map(|k| {
            (volt_core::labels::timecode::nearest_frame(k as f64 * episode_fps / fps) as usize).min(frame_count - 1)
        })
        .collect()
}

/// Writes `frames` as `frame_000000.jpg`, … into `dir`.
pub fn write_jpegs(dir: &Path, frames: &[Vec<u8>]) -> Result<Vec<String>, DatasetError> {
    frames
        .iter()
        .enumerate()
        .map(|(k, bytes)| {
            let name = format!("frame_{k:06}.jpg");
            std::fs::write(dir.join(&name), bytes)
                .map_err(|e| DatasetError::file(dir, format!("cannot write: {e}")))?;
            Ok(name)
        })
        .collect()
}
