//! Camera frames as textures: requested from the data source as JPEG, decoded, uploaded and
//! kept (least recently used go first). While a frame is on its way the camera keeps showing
//! the last one it showed, so playback does not flicker.

use std::collections::{HashMap, HashSet, VecDeque};

use egui::{ColorImage, TextureHandle, TextureOptions};

use crate::api::{DataSource, Request};

/// (episode, camera, frame).
pub type FrameKey = (String, String, usize);

/// Decoded frames kept at most.
const CAPACITY: usize = 400;
/// Frame requests in flight at most (more would only queue up behind the playhead).
const IN_FLIGHT: usize = 12;

#[derive(Default)]
pub struct FrameCache {
    textures: HashMap<FrameKey, TextureHandle>,
    order: VecDeque<FrameKey>,
    in_flight: HashSet<FrameKey>,
    failed: HashMap<FrameKey, String>,
    /// Camera → the frame it showed last.
    shown: HashMap<(String, String), FrameKey>,
}

/// Decodes a JPEG (or PNG) into an image egui can upload.
pub fn decode(bytes: &[u8]) -> Result<ColorImage, String> {
    let image = image::load_from_memory(bytes).map_err(|e| format!("cannot decode the frame: {e}"))?.to_rgba8();
    let size = [image.width() as usize, image.height() as usize];
    Ok(ColorImage::from_rgba_unmultiplied(size, image.as_raw()))
}

impl FrameCache {
    /// Forgets every frame (another episode was opened).
    pub fn clear(&mut self) {
        *self = FrameCache::default();
    }

    /// Requests `key` unless it is here, on its way, or failed; returns whether it is here.
    pub fn want(&mut self, source: &mut dyn DataSource, key: &FrameKey) -> bool {
        if self.textures.contains_key(key) {
            return true;
        }
        if !self.in_flight.contains(key) && !self.failed.contains_key(key) && self.in_flight.len() < IN_FLIGHT {
            self.in_flight.insert(key.clone());
            source.send(Request::Frame { episode: key.0.clone(), camera: key.1.clone(), frame: key.2 });
        }
        false
    }

    /// The texture to show for `key`: the frame itself, or the camera's last shown frame.
    pub fn show(&mut self, key: &FrameKey) -> Option<&TextureHandle> {
        let camera = (key.0.clone(), key.1.clone());
        if self.textures.contains_key(key) {
            self.touch(key);
            self.shown.insert(camera, key.clone());
            return self.textures.get(key);
        }
        let last = self.shown.get(&camera)?;
        self.textures.get(last)
    }

    /// Why `key` could not be shown, if it failed.
    pub fn failure(&self, key: &FrameKey) -> Option<&str> {
        self.failed.get(key).map(String::as_str)
    }

    /// Takes a reply: decodes and uploads the frame, or records why it failed.
    pub fn receive(&mut self, ctx: &egui::Context, key: FrameKey, reply: Result<Vec<u8>, String>) {
        self.in_flight.remove(&key);
        match reply.and_then(|bytes| decode(&bytes)) {
            Ok(image) => {
                let name = format!("{}/{}/{}", key.0, key.1, key.2);
                let texture = ctx.load_texture(name, image, TextureOptions::LINEAR);
                self.textures.insert(key.clone(), texture);
                self.order.push_back(key);
                self.evict();
            }
            Err(message) => {
                self.failed.insert(key, message);
            }
        }
    }

    /// Forgets failures, so that the frames are asked for again (after a server came back).
    pub fn retry_failed(&mut self) {
        self.failed.clear();
    }

    pub fn is_empty(&self) -> bool {
        self.textures.is_empty()
    }

    fn touch(&mut self, key: &FrameKey) {
        if let Some(at) = self.order.iter().rposition(|k| k == key) {
            if at + 1 != self.order.len() {
                let k = self.order.remove(at).expect("index in range");
                self.order.push_back(k);
            }
        }
    }

    fn evict(&mut self) {
        while self.order.len() > CAPACITY {
            let Some(oldest) = self.order.pop_front() else { break };
            if self.shown.values().any(|k| *k == oldest) {
                self.order.push_back(oldest);
                continue;
            }
            self.textures.remove(&oldest);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory_source::MemorySource;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn jpeg(shade: u8) -> Vec<u8> {
        let image = image::RgbImage::from_pixel(8, 6, image::Rgb([shade, shade, shade]));
        let mut bytes = Vec::new();
        image::codecs::jpeg::JpegEncoder::new(&mut bytes).encode_image(&image).unwrap();
        bytes
    }

    #[wasm_bindgen_test(unsupported = test)]
    fn requests_once_decodes_and_falls_back_to_the_last_frame() {
        let ctx = egui::Context::default();
        let mut source = MemorySource::default();
        let mut cache = FrameCache::default();
        let key = |f: usize| ("e".to_string(), "front".to_string(), f);
        assert!(!cache.want(&mut source, &key(0)));
        assert!(!cache.want(&mut source, &key(0)));
        assert_eq!(source.sent.len(), 1, "one request per frame");
        cache.receive(&ctx, key(0), Ok(jpeg(200)));
        assert!(cache.want(&mut source, &key(0)));
        assert_eq!(cache.show(&key(0)).unwrap().size(), [8, 6]);
        // Frame 1 is not here yet: frame 0 stays on screen.
        assert!(!cache.want(&mut source, &key(1)));
        assert!(cache.show(&key(1)).is_some());
        cache.receive(&ctx, key(1), Ok(b"not a jpeg".to_vec()));
        assert!(cache.failure(&key(1)).unwrap().contains("cannot decode"));
        assert!(!cache.want(&mut source, &key(1)));
        assert_eq!(source.sent.len(), 2, "a failed frame is not asked for again");
        cache.retry_failed();
        cache.want(&mut source, &key(1));
        assert_eq!(source.sent.len(), 3);
    }
}
