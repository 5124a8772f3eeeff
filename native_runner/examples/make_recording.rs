//! Writes a synthetic recording shaped like a real teleoperation bag, for the `volt resample`
//! benchmark (scripts/bench-resample.sh): ROS 2 joint states and commands at 20 Hz, three
//! JPEG cameras of about 40 KB a frame, zstd chunks.
//!
//!     cargo run --release -p volt --example make_recording -- OUT.mcap MEGABYTES

use std::collections::BTreeMap;
use std::io::BufWriter;

use volt_datasets::cdr::{CompressedImage, JointState, Time, COMPRESSED_IMAGE_MSG, JOINT_STATE_MSG};

/// A noisy 320×240 JPEG of roughly 40 KB, different for every seed.
fn jpeg(seed: u64) -> Vec<u8> {
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    let image = image::RgbImage::from_fn(320, 240, |x, y| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
        let noise = (state >> 58) as u8;
        image::Rgb([(x / 2) as u8 ^ noise, (y as u8).wrapping_add(noise), ((x + y) / 3) as u8])
    });
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 80).encode_image(&image).unwrap();
    out
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(path), Some(megabytes)) = (args.get(1), args.get(2).and_then(|m| m.parse::<u64>().ok())) else {
        eprintln!("usage: make_recording OUT.mcap MEGABYTES");
        std::process::exit(2);
    };
    let cameras =
        ["/cam_high/image_raw/compressed", "/cam_low/image_raw/compressed", "/wrist_cam/image_raw/compressed"];
    let frames: Vec<Vec<Vec<u8>>> =
        (0..cameras.len()).map(|c| (0..32).map(|k| jpeg((c * 100 + k) as u64)).collect()).collect();
    let mean_kb = frames.iter().flatten().map(Vec::len).sum::<usize>() as f64 / (3.0 * 32.0) / 1000.0;
    let file = std::fs::File::create(path).unwrap();
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("ros2")
        .create(BufWriter::new(file))
        .unwrap();
    let js = writer.add_schema("sensor_msgs/msg/JointState", "ros2msg", JOINT_STATE_MSG.as_bytes()).unwrap();
    let img = writer.add_schema("sensor_msgs/msg/CompressedImage", "ros2msg", COMPRESSED_IMAGE_MSG.as_bytes()).unwrap();
    let state_ch = writer.add_channel(js, "/joint_states", "cdr", &BTreeMap::new()).unwrap();
    let command_ch = writer.add_channel(js, "/joint_command", "cdr", &BTreeMap::new()).unwrap();
    let camera_ch: Vec<u16> =
        cameras.iter().map(|t| writer.add_channel(img, t, "cdr", &BTreeMap::new()).unwrap()).collect();
    let names: Vec<String> =
        (1..=7).map(|j| format!("fr3_joint{j}")).chain(["fr3_finger_joint1".to_string()]).collect();
    let start_ns = 1_700_000_000_000_000_000u64;
    let (mut written, mut step) = (0u64, 0u64);
    while written < megabytes * 1_000_000 {
        let t_ns = start_ns + step * 50_000_000;
        let t = step as f64 * 0.05;
        let stamp = Time::from_ns(t_ns);
        let position: Vec<f64> = (0..8).map(|j| 0.3 * (0.5 * t + j as f64).sin()).collect();
        let state = JointState {
            stamp,
            frame_id: "fr3_link0".into(),
            name: names.clone(),
            position,
            velocity: vec![0.0; 8],
            effort: vec![0.0; 8],
        };
        for (channel, data) in [(state_ch, state.encode()), (command_ch, state.encode())] {
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: step as u32,
                log_time: t_ns,
                publish_time: t_ns,
            };
            writer.write_to_known_channel(&header, &data).unwrap();
            written += data.len() as u64;
        }
        for (c, &channel) in camera_ch.iter().enumerate() {
            let image = CompressedImage {
                stamp,
                frame_id: cameras[c].into(),
                format: "jpeg".into(),
                data: frames[c][(step % 32) as usize].clone(),
            };
            let data = image.encode();
            let at = t_ns + 2_000_000 + c as u64 * 1_000_000;
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: step as u32,
                log_time: at,
                publish_time: at,
            };
            writer.write_to_known_channel(&header, &data).unwrap();
            written += data.len() as u64;
        }
        step += 1;
    }
    writer.finish().unwrap();
    println!("{path}: {step} steps ({:.0} s at 20 Hz), 3 cameras of {mean_kb:.1} KB JPEG frames, {written} bytes of messages", step as f64 / 20.0);
}
