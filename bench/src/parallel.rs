//! Independent benchmark runs spread over worker threads. Every run is
//! seeded, so the results do not depend on the scheduling; they come back in
//! job order.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Runs `run` on every job with `workers` threads, calling
/// `progress(done, total, result)` as each finishes; results in job order.
pub fn run_parallel<J: Sync, R: Send + Clone>(
    jobs: &[J],
    workers: usize,
    run: impl Fn(&J) -> R + Sync,
    progress: &mut (dyn FnMut(usize, usize, &R) + Send),
) -> Vec<R> {
    let total = jobs.len();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<R>>> = Mutex::new(vec![None; total]);
    let progress = Mutex::new((0usize, progress));
    std::thread::scope(|scope| {
        for _ in 0..workers.max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    let r = run(job);
                    {
                        let mut p = progress.lock().expect("progress lock");
                        p.0 += 1;
                        let done = p.0;
                        (p.1)(done, total, &r);
                    }
                    results.lock().expect("results lock")[i] = Some(r);
                }
            });
        }
    });
    results
        .into_inner()
        .expect("results")
        .into_iter()
        .flatten()
        .collect()
}

/// The machine's cores.
pub fn cores() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}
