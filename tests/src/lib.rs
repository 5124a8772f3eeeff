//! Helpers of the end-to-end tests in `tests/tests/`: running the `volt` binary that
//! `cargo test --workspace` builds (target/<profile>/volt) from the repository root; and the
//! mutation harness over every reader ([`fuzz`], the `volt-fuzz` binary).

pub mod fuzz;
pub mod standin;
pub mod webdriver;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// target/<profile>/volt, next to the running test's deps/ folder.
pub fn volt_binary() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let binary = exe.parent().and_then(Path::parent).unwrap().join(format!("volt{}", std::env::consts::EXE_SUFFIX));
    assert!(
        binary.exists(),
        "{} is missing: run `cargo test --workspace` (it builds the volt binary) or `cargo build -p volt`",
        binary.display()
    );
    binary
}

/// Copies the directory `from` (and everything under it) to `to`.
pub fn copy_dir(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(to)?;
    for entry in std::fs::read_dir(from)? {
        let entry = entry?;
        let target = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            copy_dir(&entry.path(), &target)?;
        } else {
            std::fs::copy(entry.path(), target)?;
        }
    }
    Ok(())
}

/// Runs `volt` with `args` in the repository root.
pub fn volt(args: &[&str]) -> Output {
    Command::new(volt_binary()).args(args).current_dir(repo()).output().unwrap()
}

/// `volt resample INPUT --labels LABELS --rates RATES --out OUT`, which must succeed; its stdout.
pub fn resample_ok(input: &Path, labels: &Path, rates: &str, out: &Path) -> String {
    resample_ok_with(input, labels, rates, out, &[])
}

/// [`resample_ok`] with more arguments (e.g. `--format robomimic`).
pub fn resample_ok_with(input: &Path, labels: &Path, rates: &str, out: &Path, extra: &[&str]) -> String {
    let args = [
        "resample",
        input.to_str().unwrap(),
        "--labels",
        labels.to_str().unwrap(),
        "--rates",
        rates,
        "--out",
        out.to_str().unwrap(),
    ];
    let args = [&args[..], extra].concat();
    let output = volt(&args);
    assert_eq!(output.status.code(), Some(0), "{}", stderr(&output));
    stdout(&output)
}

pub fn stdout(output: &Output) -> String {
    String::from_utf8(output.stdout.clone()).unwrap()
}

pub fn stderr(output: &Output) -> String {
    String::from_utf8(output.stderr.clone()).unwrap()
}

/// The frame index painted into a fixture image (see tests/fixtures/datasets/make_*.py): ten
/// 8×8 blocks along the top edge, white = bit set, least significant bit first.
pub fn painted_index(encoded: &[u8]) -> u32 {
    let image = image::load_from_memory(encoded).unwrap().to_luma8();
    (0..10)
        .filter(|bit| {
            let block = (2..6).flat_map(|x| (2..6).map(move |y| (x, y)));
            let sum: u32 = block.map(|(x, y)| image.get_pixel(bit * 8 + x, y)[0] as u32).sum();
            sum / 16 > 128
        })
        .fold(0, |acc, bit| acc | (1 << bit))
}

/// Writes labels in thirds (speed-up, maintain-speed, speed-up) for each `(id, frames)` into
/// `dir` as `<id>.labels.json`, at 20 fps.
pub fn write_thirds_labels(episodes: &[(String, u64)], dir: &Path) {
    write_thirds_labels_at(episodes, 20.0, dir)
}

/// [`write_thirds_labels`] for episodes recorded at `fps`.
pub fn write_thirds_labels_at(episodes: &[(String, u64)], fps: f64, dir: &Path) {
    use volt_core::labels::schema::{labels_file_name, Labels, Provenance, Segment, SegmentKind};
    std::fs::create_dir_all(dir).unwrap();
    for (id, n) in episodes {
        let cuts = [0, n / 3, 2 * n / 3, *n];
        let segments = (0..3)
            .map(|i| Segment {
                start_frame: cuts[i],
                end_frame: cuts[i + 1] - 1,
                kind: if i == 1 { SegmentKind::MaintainSpeed } else { SegmentKind::SpeedUp },
                subtask: format!("part {i}"),
                reasoning: "test".into(),
            })
            .collect();
        let labels = Labels {
            episode_id: id.clone(),
            fps,
            frame_count: *n,
            segments,
            provenance: Provenance::new("human", "0", "2026-12-14T00:00:00Z"),
        };
        std::fs::write(dir.join(labels_file_name(id).unwrap()), labels.to_json()).unwrap();
    }
}

/// A float64 .npy file of the given shape.
pub fn npy(shape: &[usize], values: &[f64]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({},), }}", dims.join(", "));
    let padding = 64 - (10 + header.len() + 1) % 64;
    let header = format!("{header}{}\n", " ".repeat(padding));
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((header.len() as u16).to_le_bytes());
    bytes.extend(header.as_bytes());
    values.iter().for_each(|v| bytes.extend(v.to_le_bytes()));
    bytes
}

/// One HTTP/1.0 request to 127.0.0.1:`port` (no keep-alive, so no chunked replies): the
/// status, the headers (lower-case names) and the body.
pub fn http(
    method: &str,
    port: u16,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> (u16, Vec<(String, String)>, Vec<u8>) {
    use std::io::{Read, Write};
    let mut stream = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    let mut request = format!("{method} {path} HTTP/1.0\r\nHost: 127.0.0.1\r\nContent-Length: {}\r\n", body.len());
    for (name, value) in headers {
        request.push_str(&format!("{name}: {value}\r\n"));
    }
    request.push_str("\r\n");
    stream.write_all(request.as_bytes()).unwrap();
    stream.write_all(body).unwrap();
    let mut reply = Vec::new();
    stream.read_to_end(&mut reply).unwrap();
    let split = reply.windows(4).position(|w| w == b"\r\n\r\n").expect("a header block");
    let head = String::from_utf8_lossy(&reply[..split]).to_string();
    let mut lines = head.lines();
    let status = lines.next().unwrap().split_whitespace().nth(1).unwrap().parse().unwrap();
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(n, v)| (n.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    (status, headers, reply[split + 4..].to_vec())
}

/// A running `volt serve` and its port; killed when dropped.
pub struct Server {
    child: Child,
    pub port: u16,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts `volt serve ARGS --port 0` in the repository root and waits until it listens.
pub fn serve(args: &[&str]) -> Server {
    let mut child = Command::new(volt_binary())
        .arg("serve")
        .args(args)
        .args(["--port", "0"])
        .current_dir(repo())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // "serving PATH at http://127.0.0.1:PORT/ (Ctrl-C stops)", after any notes.
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    while !line.starts_with("serving ") {
        line.clear();
        assert!(stdout.read_line(&mut line).unwrap() > 0, "volt serve stopped before serving");
    }
    let port = line.split("127.0.0.1:").nth(1).and_then(|r| r.split('/').next()).unwrap().parse().unwrap();
    Server { child, port }
}
