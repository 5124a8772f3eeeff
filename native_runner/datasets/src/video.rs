//! Video through the `ffmpeg` and `ffprobe` programs (Debian's `ffmpeg` package): probing a
//! file, decoding a run of frames to RGB, encoding RGB frames, and joining files without
//! re-encoding. Frames stream through pipes one at a time, so memory stays bounded.

use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use crate::DatasetError;

/// What `ffprobe` says about a video's first stream.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoInfo {
    pub codec: String,
    pub width: u32,
    pub height: u32,
    pub pix_fmt: String,
}

fn missing_tool(tool: &str, e: std::io::Error) -> DatasetError {
    DatasetError::invalid(format!(
        "cannot run {tool} ({e}); LeRobot videos need ffmpeg: install it (apt-get install ffmpeg, or bash scripts/install-prereqs.sh)"
    ))
}

/// Probes a video file.
pub fn probe(path: &Path) -> Result<VideoInfo, DatasetError> {
    let output = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries", "stream=codec_name,width,height,pix_fmt"])
        .args(["-of", "json"])
        .arg(path)
        .output()
        .map_err(|e| missing_tool("ffprobe", e))?;
    if !output.status.success() {
        return Err(DatasetError::file(
            path,
            format!("not a readable video: {}", String::from_utf8_lossy(&output.stderr).trim()),
        ));
    }
    let value: serde_json::Value =
        serde_json::from_slice(&output.stdout).map_err(|e| DatasetError::file(path, format!("ffprobe: {e}")))?;
    let stream = &value["streams"][0];
    let (Some(codec), Some(width), Some(height)) =
        (stream["codec_name"].as_str(), stream["width"].as_u64(), stream["height"].as_u64())
    else {
        return Err(DatasetError::file(path, "holds no video stream"));
    };
    Ok(VideoInfo {
        codec: codec.to_string(),
        width: width as u32,
        height: height as u32,
        pix_fmt: stream["pix_fmt"].as_str().unwrap_or("yuv420p").to_string(),
    })
}

/// `count` frames of `path` from `start_s` on, as packed RGB (`width × height × 3` bytes each).
pub struct FrameReader {
    child: Child,
    stdout: BufReader<ChildStdout>,
    frame_bytes: usize,
    left: usize,
    path: PathBuf,
}

impl FrameReader {
    pub fn open(path: &Path, info: &VideoInfo, start_s: f64, count: usize) -> Result<Self, DatasetError> {
        let mut child = Command::new("ffmpeg")
            .args(["-v", "error", "-nostdin"])
            .args(["-ss", &format!("{start_s:.6}")])
            .arg("-i")
            .arg(path)
            .args(["-frames:v", &count.to_string(), "-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| missing_tool("ffmpeg", e))?;
        let stdout = BufReader::with_capacity(1 << 20, child.stdout.take().unwrap());
        Ok(FrameReader {
            child,
            stdout,
            frame_bytes: info.width as usize * info.height as usize * 3,
            left: count,
            path: path.to_path_buf(),
        })
    }

    /// The next frame, or an error naming the file if the video ends early.
    pub fn next_frame(&mut self, frame: &mut Vec<u8>) -> Result<(), DatasetError> {
        if self.left == 0 {
            return Err(DatasetError::file(&self.path, "read past the requested frames"));
        }
        frame.resize(self.frame_bytes, 0);
        if let Err(e) = self.stdout.read_exact(frame) {
            let mut stderr = String::new();
            if let Some(mut s) = self.child.stderr.take() {
                let _ = s.read_to_string(&mut stderr);
            }
            let _ = self.child.kill();
            let _ = self.child.wait();
            return Err(DatasetError::file(
                &self.path,
                format!("the video ends early or cannot be decoded ({e}) {}", stderr.trim()),
            ));
        }
        self.left -= 1;
        Ok(())
    }

    /// Waits for ffmpeg (stopping it if frames were left unread).
    pub fn finish(mut self) -> Result<(), DatasetError> {
        if self.left > 0 {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
        Ok(())
    }
}

/// Encodes packed RGB frames into a video file.
pub struct FrameWriter {
    child: Child,
    stdin: Option<BufWriter<ChildStdin>>,
    path: PathBuf,
    pub frames: usize,
}

/// The encoder ffmpeg uses for a codec name as LeRobot writes it in info.json.
pub fn encoder_for(codec: &str) -> Result<(&'static str, Vec<&'static str>), String> {
    // The same settings as LeRobot's own encoder: a key frame every 2 frames, CRF 30.
    match codec {
        "av1" | "libsvtav1" => Ok(("libsvtav1", vec!["-g", "2", "-crf", "30"])),
        "h264" | "libx264" => Ok(("libx264", vec!["-g", "2", "-crf", "23"])),
        "hevc" | "h265" | "libx265" => Ok(("libx265", vec!["-g", "2", "-crf", "30"])),
        "vp9" => Ok(("libvpx-vp9", vec!["-g", "2", "-crf", "30", "-b:v", "0"])),
        other => Err(format!("video codec {other:?} cannot be written (av1, h264, hevc, vp9)")),
    }
}

impl FrameWriter {
    pub fn create(
        path: &Path,
        width: u32,
        height: u32,
        fps: f64,
        codec: &str,
        pix_fmt: &str,
    ) -> Result<Self, DatasetError> {
        let (encoder, options) = encoder_for(codec).map_err(|e| DatasetError::file(path, e))?;
        let mut child = Command::new("ffmpeg")
            .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24"])
            .args(["-s", &format!("{width}x{height}"), "-r", &format!("{fps}"), "-i", "pipe:0"])
            .args(["-c:v", encoder])
            .args(options)
            .args(["-pix_fmt", pix_fmt, "-movflags", "+faststart"])
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| missing_tool("ffmpeg", e))?;
        let stdin = BufWriter::with_capacity(1 << 20, child.stdin.take().unwrap());
        Ok(FrameWriter { child, stdin: Some(stdin), path: path.to_path_buf(), frames: 0 })
    }

    pub fn write_frame(&mut self, frame: &[u8]) -> Result<(), DatasetError> {
        let stdin = self.stdin.as_mut().expect("open until finish");
        if let Err(e) = stdin.write_all(frame) {
            // The encoder quit: say why.
            drop(self.stdin.take());
            let mut stderr = String::new();
            if let Some(mut s) = self.child.stderr.take() {
                let _ = s.read_to_string(&mut stderr);
            }
            let _ = self.child.wait();
            return Err(DatasetError::file(&self.path, format!("the video encoder stopped ({e}): {}", stderr.trim())));
        }
        self.frames += 1;
        Ok(())
    }

    pub fn finish(mut self) -> Result<usize, DatasetError> {
        drop(self.stdin.take());
        let output = self.child.wait_with_output().map_err(|e| DatasetError::file(&self.path, e))?;
        if !output.status.success() {
            return Err(DatasetError::file(
                &self.path,
                format!("ffmpeg could not encode: {}", String::from_utf8_lossy(&output.stderr).trim()),
            ));
        }
        Ok(self.frames)
    }
}

/// Joins videos of identical parameters into one, copying the streams (no re-encoding).
pub fn concat_copy(inputs: &[PathBuf], output: &Path) -> Result<(), DatasetError> {
    if inputs.len() == 1 {
        std::fs::copy(&inputs[0], output).map_err(|e| DatasetError::file(output, format!("cannot write: {e}")))?;
        return Ok(());
    }
    let list = tempfile::NamedTempFile::new().map_err(|e| DatasetError::file(output, e))?;
    let mut text = String::new();
    for input in inputs {
        let absolute = std::fs::canonicalize(input).map_err(|e| DatasetError::file(input, e))?;
        text.push_str(&format!("file '{}'\n", absolute.display().to_string().replace('\'', "'\\''")));
    }
    std::fs::write(list.path(), text).map_err(|e| DatasetError::file(output, e))?;
    let result = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-nostdin", "-f", "concat", "-safe", "0", "-i"])
        .arg(list.path())
        .args(["-c", "copy", "-movflags", "+faststart"])
        .arg(output)
        .output()
        .map_err(|e| missing_tool("ffmpeg", e))?;
    if !result.status.success() {
        return Err(DatasetError::file(
            output,
            format!("ffmpeg could not join: {}", String::from_utf8_lossy(&result.stderr).trim()),
        ));
    }
    Ok(())
}
