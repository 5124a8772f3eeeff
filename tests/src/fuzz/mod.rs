//! The mutation harness over every reader (`volt-fuzz`, `scripts/fuzz.sh`).
//!
//! A case is (format, seed, number): a fixture copied into the work directory, one file of it
//! mutated (seeded: the same case is the same bytes on every run), and the format's reader run
//! on it in-process under `catch_unwind`. The outcome is *read* (the reader accepted it),
//! *refused* (it returned an error) or *crashed*: a panic, an abort or a signal (the worker
//! process died; the driver notices and starts a new one after that case), a peak of live heap
//! over [`MEMORY_LIMIT_BYTES`], or a reader running over [`TIME_LIMIT`] (wall time: run the long
//! run on an otherwise idle machine).
//!
//! The driver ([`drive`]) runs workers (`volt-fuzz worker …`, the same binary) one after another
//! and keeps each crashing case's files for a regression fixture.

pub mod alloc;
pub mod formats;
pub mod mutate;

use std::io::{BufRead, BufReader, Write};
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use formats::{fixture_path, Format, FORMATS};

/// Peak live heap a case may reach.
pub const MEMORY_LIMIT_BYTES: usize = 1 << 30;
/// Time a case may take (fixture-sized files read in well under a second).
pub const TIME_LIMIT: Duration = Duration::from_secs(10);

/// What became of one case.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    Read,
    Refused,
    Crashed(String),
}

/// Checks that every fixture of `format` reads as it is: a harness whose fixtures are refused
/// unmutated would count refusals that say nothing.
pub fn check_fixtures(format: &Format, work: &Path) -> Result<(), String> {
    for (k, fixture) in format.fixtures.iter().enumerate() {
        let dir = work.join(format!("pristine-{k}"));
        let input = copy_fixture(fixture, &dir).map_err(|e| format!("{fixture}: {e}"))?;
        let (outcome, message) = run_reader(format, &input);
        if outcome != Outcome::Read {
            return Err(format!(
                "the {} fixture {fixture} does not read as it is ({outcome:?}): {message}",
                format.name
            ));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(())
}

/// Copies `fixture` into a fresh `dir`; returns the copy's path.
fn copy_fixture(fixture: &str, dir: &Path) -> std::io::Result<PathBuf> {
    let source = fixture_path(fixture);
    let input = dir.join(source.file_name().expect("fixtures have names"));
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir)?;
    if source.is_dir() {
        crate::copy_dir(&source, &input)?;
    } else {
        std::fs::copy(&source, &input)?;
    }
    Ok(input)
}

/// The files of case `number` of `format` under `dir`: the fixture copied, one file mutated.
/// Returns the path to hand the reader and what was done to it.
pub fn prepare(format: &Format, seed: u64, number: u64, dir: &Path) -> std::io::Result<(PathBuf, String)> {
    let mut rng = fastrand::Rng::with_seed(seed ^ number.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ name_hash(format.name));
    let fixture = format.fixtures[(number as usize) % format.fixtures.len()];
    let input = copy_fixture(fixture, dir)?;
    let target = if input.is_dir() {
        let mut files = Vec::new();
        list_files(&input, &mut files)?;
        files.sort();
        files.swap_remove(rng.usize(..files.len()))
    } else {
        input.clone()
    };
    let bytes = std::fs::read(&target)?;
    let extension = target.extension().and_then(|e| e.to_str()).unwrap_or("");
    let (mutated, what) = match extension {
        // At least a quarter of the MCAP cases change a record or chunk header.
        "mcap" if rng.u8(0..10) < 4 => mutate::mcap_header(&bytes, &mut rng),
        "json" if rng.bool() => mutate::json_value(&bytes, &mut rng),
        _ => mutate::blind(&bytes, &mut rng),
    };
    std::fs::write(&target, mutated)?;
    let inside = target.strip_prefix(dir).unwrap_or(&target).display().to_string();
    Ok((input, format!("{fixture} → {inside}: {what}")))
}

fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

fn list_files(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            list_files(&path, out)?;
        } else {
            out.push(path);
        }
    }
    Ok(())
}

/// Runs `format`'s reader on `input` in this process: a panic, a peak heap over the limit or a
/// run over the time limit is a crash. Returns the outcome and the reader's message.
pub fn run_reader(format: &Format, input: &Path) -> (Outcome, String) {
    alloc::reset_peak();
    let started = Instant::now();
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| (format.read)(input)));
    let (elapsed, peak) = (started.elapsed(), alloc::peak_bytes());
    let (outcome, message) = match result {
        Ok(Ok(summary)) => (Outcome::Read, summary),
        Ok(Err(message)) => (Outcome::Refused, message),
        Err(panic) => {
            let message = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "a panic".into());
            (Outcome::Crashed(format!("panicked: {message}")), message)
        }
    };
    if peak > MEMORY_LIMIT_BYTES {
        return (Outcome::Crashed(format!("peak heap {} MiB", peak >> 20)), message);
    }
    if elapsed > TIME_LIMIT * format.readers {
        return (Outcome::Crashed(format!("took {:.1} s", elapsed.as_secs_f64())), message);
    }
    (outcome, message)
}

/// Makes the fixtures the repository does not hold, under `dir` (kept between runs).
pub fn generate_fixtures(dir: &Path, volt: &Path) -> Result<(), String> {
    let lz4 = dir.join("ros2_fr3_lz4.mcap");
    if !lz4.is_file() {
        rewrite_mcap(&crate::repo().join("tests/fixtures/datasets/ros2_fr3.mcap"), &lz4, mcap::Compression::Lz4)?;
    }
    let run = dir.join("run");
    if !run.join("policy.onnx").is_file() {
        let demos = crate::repo().join("assets/demos/sim");
        let steps: &[&[&str]] = &[
            &["train", &demos.display().to_string(), "--out", &run.display().to_string(), "--preset", "cpu"],
            &["export", &run.display().to_string(), "--onnx", &run.join("policy.onnx").display().to_string()],
        ];
        for (k, args) in steps.iter().enumerate() {
            let extra: &[&str] = if k == 0 { &["--steps", "2", "--batch-size", "4", "--quiet"] } else { &[] };
            let output =
                Command::new(volt).args(*args).args(extra).output().map_err(|e| format!("{}: {e}", volt.display()))?;
            if !output.status.success() {
                return Err(format!("volt {}: {}", args[0], String::from_utf8_lossy(&output.stderr)));
            }
        }
    }
    Ok(())
}

/// Copies every message of an MCAP file into a new one with another chunk compression.
fn rewrite_mcap(from: &Path, to: &Path, compression: mcap::Compression) -> Result<(), String> {
    let fail = |e: mcap::McapError| format!("{}: {e}", from.display());
    let bytes = std::fs::read(from).map_err(|e| format!("{}: {e}", from.display()))?;
    let part = to.with_extension("part");
    let file = std::io::BufWriter::new(std::fs::File::create(&part).map_err(|e| format!("{}: {e}", part.display()))?);
    let mut writer = mcap::WriteOptions::new().compression(Some(compression)).create(file).map_err(fail)?;
    for message in mcap::MessageStream::new(&bytes).map_err(fail)? {
        writer.write(&message.map_err(fail)?).map_err(fail)?;
    }
    writer.finish().map_err(fail)?;
    drop(writer);
    std::fs::rename(&part, to).map_err(|e| format!("{}: {e}", to.display()))
}

/// One line per case on the worker's standard output, which the driver reads.
pub fn worker(format: &Format, seed: u64, first: u64, cases: u64, work: &Path) -> std::io::Result<()> {
    // Panics are outcomes here, reported on the case's line, not printed.
    std::panic::set_hook(Box::new(|_| {}));
    if first == 0 {
        if let Err(problem) = check_fixtures(format, work) {
            eprintln!("{problem}");
            std::process::exit(3);
        }
    }
    let stdout = std::io::stdout();
    for number in first..first + cases {
        let dir = work.join(format!("case-{number}"));
        let (input, what) = prepare(format, seed, number, &dir)?;
        writeln!(stdout.lock(), "start {number} {what}")?;
        stdout.lock().flush()?;
        let (outcome, message) = run_reader(format, &input);
        let line = |s: &str| s.replace(['\n', '\r'], " ");
        let verdict = match &outcome {
            Outcome::Read => "read".to_string(),
            Outcome::Refused => "refused".to_string(),
            Outcome::Crashed(why) => format!("crashed {}", line(why)),
        };
        writeln!(stdout.lock(), "done {number} {verdict} | {}", line(&message))?;
        stdout.lock().flush()?;
        if !matches!(outcome, Outcome::Crashed(_)) {
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
    Ok(())
}

/// The counts of one format's run.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Tally {
    pub read: u64,
    pub refused: u64,
    pub crashed: u64,
    /// The first crashing case: its files (kept), what was done and what happened.
    pub first_crash: Option<(PathBuf, String, String)>,
}

impl Tally {
    /// The cases run.
    pub fn cases(&self) -> u64 {
        self.read + self.refused + self.crashed
    }
}

/// Runs `cases` cases of `format` in worker processes of `harness` (this binary), a new worker
/// after every one that dies; crashing cases' files are kept under `work`/<format>.
pub fn drive(harness: &Path, format: &Format, seed: u64, cases: u64, work: &Path) -> Result<Tally, String> {
    let case_dir = work.join(format.name);
    let mut tally = Tally::default();
    let mut next = 0;
    while next < cases {
        let mut child = Command::new(harness)
            .args(["worker", "--format", format.name, "--seed", &seed.to_string()])
            .args(["--first", &next.to_string(), "--cases", &(cases - next).to_string()])
            .arg("--work")
            .arg(work)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("{}: {e}", harness.display()))?;
        let (lines_in, lines) = mpsc::channel();
        let stdout = child.stdout.take().expect("piped");
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if lines_in.send(line).is_err() {
                    break;
                }
            }
        });
        let mut started: Option<(u64, String)> = None;
        let died = loop {
            // A case over the time limit (with room for a loaded machine) is killed.
            match lines.recv_timeout(TIME_LIMIT * 3 * format.readers) {
                Ok(line) => {
                    if let Some(rest) = line.strip_prefix("start ") {
                        let (number, what) = rest.split_once(' ').unwrap_or((rest, ""));
                        started = Some((number.parse().map_err(|_| format!("worker said {line:?}"))?, what.into()));
                    } else if let Some(rest) = line.strip_prefix("done ") {
                        let (number, verdict) = rest.split_once(' ').unwrap_or((rest, ""));
                        let number: u64 = number.parse().map_err(|_| format!("worker said {line:?}"))?;
                        let what = started.take().map(|(_, w)| w).unwrap_or_default();
                        next = number + 1;
                        if verdict.starts_with("read") {
                            tally.read += 1;
                        } else if verdict.starts_with("refused") {
                            tally.refused += 1;
                        } else {
                            record_crash(&mut tally, &case_dir, number, what, verdict.to_string());
                        }
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    let _ = child.kill();
                    break Some("no answer within the time limit (killed)".to_string());
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => break None,
            }
        };
        let status = child.wait().map_err(|e| e.to_string())?;
        let mut stderr = String::new();
        if let Some(mut err) = child.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut err, &mut stderr);
        }
        match started {
            // The worker died inside a case: an abort, a signal or the kill above.
            Some((number, what)) => {
                let why = died.unwrap_or_else(|| format!("the worker died ({status}): {}", last_line(&stderr)));
                record_crash(&mut tally, &case_dir, number, what, why);
                next = number + 1;
            }
            None if !status.success() => {
                return Err(format!(
                    "the {} worker failed between cases ({status}): {}",
                    format.name,
                    last_line(&stderr)
                ))
            }
            None => {}
        }
    }
    Ok(tally)
}

fn record_crash(tally: &mut Tally, work: &Path, number: u64, what: String, why: String) {
    tally.crashed += 1;
    if tally.first_crash.is_none() {
        tally.first_crash = Some((work.join(format!("case-{number}")), what, why));
    }
}

/// The last line of `text` that is not blank (a process's closing error).
pub(crate) fn last_line(text: &str) -> String {
    text.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").to_string()
}

/// The format called `name`.
pub fn format(name: &str) -> Option<&'static Format> {
    FORMATS.iter().find(|f| f.name == name)
}
