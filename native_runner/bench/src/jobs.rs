//! The bench's jobs: `volt` calls run in order as child processes of the running executable,
//! a few jobs at a time, each call's standard output written whole or not at all; and which
//! outputs are fresh enough to reuse.

use std::collections::VecDeque;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::BenchError;

/// One `volt` call of a job: its arguments, and the file its standard output is written to
/// (whole, or not at all) instead of the job's log.
pub struct Call {
    pub args: Vec<String>,
    pub stdout: Option<PathBuf>,
}

/// `volt` calls that run in order, their output in `log`.
pub struct Job {
    pub log: PathBuf,
    pub calls: VecDeque<Call>,
}

/// A job whose current call runs as a child process.
pub struct Running {
    pub job: Job,
    pub call: Call,
    pub child: std::process::Child,
}

/// Where a call's standard output is written before it is complete.
pub fn partial(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".partial");
    PathBuf::from(name)
}

/// Runs `jobs` as child processes of this executable, `parallel` at a time: each training or
/// rollout batch runs on about one core, so two cores run two at once. A job listed twice (the
/// same log: rows that share a run, [`crate::rows::share_repeated_trainings`]) runs once.
pub fn run_jobs(jobs: Vec<Job>, parallel: usize, out: &mut dyn Write) -> Result<(), BenchError> {
    let exe =
        std::env::current_exe().map_err(|e| BenchError::invalid(format!("cannot find the volt executable: {e}")))?;
    let mut waiting: VecDeque<Job> = VecDeque::new();
    for job in jobs {
        if !waiting.iter().any(|listed| listed.log == job.log) {
            waiting.push_back(job);
        }
    }
    let mut running: Vec<Running> = Vec::new();
    let start = |mut job: Job, out: &mut dyn Write| -> Result<Option<Running>, BenchError> {
        let Some(call) = job.calls.pop_front() else { return Ok(None) };
        let log_path = job.log.clone();
        if let Some(dir) = log_path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| BenchError::file(dir, e))?;
        }
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .map_err(|e| BenchError::file(&log_path, e))?;
        let stdout = match &call.stdout {
            Some(file) => {
                let file = partial(file);
                std::fs::File::create(&file).map_err(|e| BenchError::file(&file, e))?
            }
            None => log.try_clone().map_err(|e| BenchError::file(&log_path, e))?,
        };
        let _ = writeln!(out, "\n$ volt {}   (log: {})", call.args.join(" "), log_path.display());
        let _ = out.flush();
        let child = std::process::Command::new(&exe)
            .args(&call.args)
            .stdout(stdout)
            .stderr(log)
            .spawn()
            .map_err(|e| BenchError::invalid(format!("cannot start `volt {}`: {e}", call.args.join(" "))))?;
        Ok(Some(Running { job, call, child }))
    };
    while !waiting.is_empty() || !running.is_empty() {
        while running.len() < parallel.max(1) {
            let Some(job) = waiting.pop_front() else { break };
            running.extend(start(job, out)?);
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
        let mut k = 0;
        while k < running.len() {
            let status =
                running[k].child.try_wait().map_err(|e| BenchError::invalid(format!("waiting for volt: {e}")))?;
            let Some(status) = status else {
                k += 1;
                continue;
            };
            let done = running.swap_remove(k);
            if !status.success() {
                // The calls still running finish, and what they complete is kept for the next
                // run to reuse (an interrupted training would resume from its checkpoint).
                let _ = writeln!(
                    out,
                    "`volt {}` failed; waiting for the {} call(s) still running",
                    done.call.args.join(" "),
                    running.len()
                );
                for other in &mut running {
                    let finished = other.child.wait().is_ok_and(|s| s.success());
                    if let Some(file) = &other.call.stdout {
                        let _ = if finished {
                            std::fs::rename(partial(file), file)
                        } else {
                            std::fs::remove_file(partial(file))
                        };
                    }
                }
                if let Some(file) = &done.call.stdout {
                    let _ = std::fs::remove_file(partial(file));
                }
                return Err(BenchError::file(
                    &done.job.log,
                    format!("`volt {}` failed ({status}); its output is in this log", done.call.args.join(" ")),
                ));
            }
            if let Some(file) = &done.call.stdout {
                std::fs::rename(partial(file), file).map_err(|e| BenchError::file(file, e))?;
            }
            running.extend(start(done.job, out)?);
        }
    }
    Ok(())
}

/// When a file was last written; None when it is not there.
pub fn modified(path: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// Whether `output` is there and at least as new as each of the `inputs` that is (what is
/// reused; an older one is made again).
pub fn fresh(output: &Path, inputs: &[&Path]) -> bool {
    modified(output).is_some_and(|made| inputs.iter().filter_map(|i| modified(i)).all(|input| made >= input))
}
