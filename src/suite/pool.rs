//! An order-preserving map on exactly `jobs` threads. Suites and sweeps
//! run one child process per item (libsumo allows one simulation per
//! process), so the thread count is the process count the user asked for,
//! not the core count.

use std::sync::atomic::{AtomicUsize, Ordering};

pub fn map_jobs<T: Sync, R: Send>(items: &[T], jobs: usize, f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = jobs.clamp(1, items.len().max(1));
    let next = AtomicUsize::new(0);
    let parts: Vec<Vec<(usize, R)>> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(item) = items.get(i) else { break };
                        done.push((i, f(item)));
                    }
                    done
                })
            })
            .collect();
        // Only a panic in `f` ends a worker early; re-raise it here.
        workers.into_iter().map(|w| w.join().unwrap_or_else(|p| std::panic::resume_unwind(p))).collect()
    });
    let mut all: Vec<(usize, R)> = parts.into_iter().flatten().collect();
    all.sort_by_key(|(i, _)| *i);
    all.into_iter().map(|(_, r)| r).collect()
}

/// `--jobs` default: one process per core.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The last non-empty line of a child's stderr: where `b4c` prints its
/// `error: ...`.
pub fn last_line(stderr: &[u8]) -> String {
    let text = String::from_utf8_lossy(stderr);
    text.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("(no output)").trim().to_string()
}

#[cfg(test)]
mod tests {
    #[test]
    fn keeps_order_whatever_the_jobs() {
        let items: Vec<u32> = (0..50).collect();
        for jobs in [1, 3, 100] {
            assert_eq!(super::map_jobs(&items, jobs, |x| x * 2), items.iter().map(|x| x * 2).collect::<Vec<_>>());
        }
        assert!(super::map_jobs(&Vec::<u32>::new(), 4, |x| *x).is_empty());
    }
}
