//! The video the VLM sees: the cameras chosen, frames tiled side by side, scaled down to a
//! longest side, and encoded as an H.264 mp4 when it is sent as one.

use volt_core::episode::{CameraRole, Episode};

/// The cameras the VLM sees: `wanted` (comma-separated, tiled side by side), else the first
/// fixed one.
pub(crate) fn cameras_of(episode: &Episode, wanted: Option<&str>) -> Result<Vec<String>, String> {
    let names = || episode.cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ");
    match wanted {
        Some(list) => list
            .split(',')
            .map(str::trim)
            .filter(|n| !n.is_empty())
            .map(|name| match episode.cameras.iter().find(|c| c.name == name) {
                Some(c) => Ok(c.name.clone()),
                None => Err(format!("has no camera {name} (cameras: {})", names())),
            })
            .collect(),
        None => episode
            .cameras
            .iter()
            .find(|c| c.role == CameraRole::Fixed)
            .or(episode.cameras.first())
            .map(|c| vec![c.name.clone()])
            .ok_or_else(|| "has no camera".to_string()),
    }
}

fn decode(jpeg: &[u8]) -> Result<image::DynamicImage, String> {
    image::load_from_memory_with_format(jpeg, image::ImageFormat::Jpeg).map_err(|e| format!("bad JPEG: {e}"))
}

fn encode(image: &image::RgbImage) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90).encode_image(image).map_err(|e| e.to_string())?;
    Ok(out)
}

/// A JPEG no larger than `max_side_px` pixels on its longer side.
pub(crate) fn fit(jpeg: Vec<u8>, max_side_px: u32) -> Result<Vec<u8>, String> {
    let image = decode(&jpeg)?;
    if image.width().max(image.height()) <= max_side_px {
        return Ok(jpeg);
    }
    encode(&image.resize(max_side_px, max_side_px, image::imageops::FilterType::Triangle).to_rgb8())
}

/// Frames of several cameras side by side, each scaled to the first one's height.
pub(crate) fn tile(frames: &[Vec<u8>]) -> Result<Vec<u8>, String> {
    let images = frames.iter().map(|j| decode(j).map(|i| i.to_rgb8())).collect::<Result<Vec<_>, _>>()?;
    let height = images[0].height();
    let scaled: Vec<image::RgbImage> = images
        .into_iter()
        .map(|i| {
            if i.height() == height {
                i
            } else {
                let width = (i.width() as f64 * height as f64 / i.height() as f64).round().max(1.0) as u32;
                image::imageops::resize(&i, width, height, image::imageops::FilterType::Triangle)
            }
        })
        .collect();
    let mut canvas = image::RgbImage::new(scaled.iter().map(|i| i.width()).sum(), height);
    let mut x = 0;
    for i in &scaled {
        image::imageops::replace(&mut canvas, i, x as i64, 0);
        x += i.width();
    }
    encode(&canvas)
}

/// The frames as an H.264 mp4 at `fps` (sides rounded down to even, as yuv420p needs).
pub(crate) fn mp4_of(jpegs: &[Vec<u8>], fps: f64) -> Result<Vec<u8>, String> {
    let file = tempfile::Builder::new().suffix(".mp4").tempfile().map_err(|e| e.to_string())?;
    let mut writer: Option<(volt_datasets::video::FrameWriter, u32, u32)> = None;
    for jpeg in jpegs {
        let image =
            image::load_from_memory_with_format(jpeg, image::ImageFormat::Jpeg).map_err(|e| e.to_string())?.to_rgb8();
        let (w, h) = (image.width() & !1, image.height() & !1);
        let image = image::imageops::crop_imm(&image, 0, 0, w, h).to_image();
        let (writer, width, height) = match &mut writer {
            Some(open) => open,
            None => {
                let open = volt_datasets::video::FrameWriter::create(file.path(), w, h, fps, "h264", "yuv420p")
                    .map_err(|e| e.to_string())?;
                writer.insert((open, w, h))
            }
        };
        if (w, h) != (*width, *height) {
            return Err("the camera's frames change size".into());
        }
        writer.write_frame(image.as_raw()).map_err(|e| e.to_string())?;
    }
    let (writer, _, _) = writer.ok_or("no frames to encode")?;
    writer.finish().map_err(|e| e.to_string())?;
    std::fs::read(file.path()).map_err(|e| e.to_string())
}
