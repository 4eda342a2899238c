//! Independent runs spread over every core: the Monte Carlo's draws and the
//! transmissibility's points. Results come back in job order whatever the
//! order they finished in, so what is printed does not depend on the
//! scheduler.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// `work(job)` for every job, on as many threads as there are cores (at most
/// one per job), each taking the next job when it is free: give the longest
/// jobs first. `done` is called after each job (a progress bar). The result
/// of job n is at n.
pub fn on_all_cores<J: Sync, R: Send>(
    jobs: &[J],
    work: impl Fn(&J) -> R + Sync,
    done: impl Fn() + Sync,
) -> Vec<R> {
    let workers = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(jobs.len().max(1));
    let next = AtomicUsize::new(0);
    let finished: Mutex<Vec<(usize, R)>> = Mutex::new(Vec::with_capacity(jobs.len()));
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let n = next.fetch_add(1, Ordering::Relaxed);
                let Some(job) = jobs.get(n) else {
                    break;
                };
                let r = work(job);
                // A worker that panicked poisons the lock; the scope then
                // panics on its own, so a poisoned lock is only ever seen
                // on the way out.
                if let Ok(mut f) = finished.lock() {
                    f.push((n, r));
                }
                done();
            });
        }
    });
    let mut finished = finished.into_inner().unwrap_or_else(|p| p.into_inner());
    finished.sort_by_key(|(n, _)| *n);
    finished.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_back_in_job_order() {
        let jobs: Vec<u64> = (0..50).collect();
        let count = AtomicUsize::new(0);
        let out = on_all_cores(
            &jobs,
            |j| {
                // Uneven work, so jobs finish out of order.
                std::thread::sleep(std::time::Duration::from_micros((50 - j) * 20));
                j * j
            },
            || {
                count.fetch_add(1, Ordering::Relaxed);
            },
        );
        assert_eq!(out, jobs.iter().map(|j| j * j).collect::<Vec<_>>());
        assert_eq!(count.load(Ordering::Relaxed), 50);
        assert!(on_all_cores(&[] as &[u64], |j| *j, || {}).is_empty());
    }
}
