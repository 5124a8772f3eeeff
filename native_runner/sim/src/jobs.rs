//! Running many independent simulations on a few threads, with a progress bar.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressStyle};

/// Runs `job` on every item on `threads` threads, keeping the input order.
fn parallel<T: Sync, R: Send>(items: &[T], threads: usize, bar: &ProgressBar, job: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<R>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.min(items.len()).max(1) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else { break };
                let result = job(item);
                results.lock().expect("no worker panicked")[i] = Some(result);
                bar.inc(1);
            });
        }
    });
    results.into_inner().expect("no worker panicked").into_iter().map(|r| r.expect("every item ran")).collect()
}

/// A progress bar over `len` jobs of `what`.
fn progress(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template(&format!("{{bar:30}} {{pos}}/{{len}} {what} ({{elapsed}}, {{eta}} left)"))
            .expect("a valid template"),
    );
    bar
}

/// Runs `job` over `items` on `threads` threads behind a progress bar of `what`.
pub(crate) fn run_all<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    what: &str,
    job: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let bar = progress(items.len(), what);
    let results = parallel(items, threads, &bar, job);
    bar.finish_and_clear();
    results
}
