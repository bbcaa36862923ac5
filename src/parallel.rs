//! Order-preserving parallel map over independent files: reading 594
//! MAT-files is the slow part of most commands, and each read is
//! independent of the others.

use std::sync::atomic::{AtomicUsize, Ordering};

/// `f` applied to every item on up to `available_parallelism` threads; the
/// results come back in the items' order, so output does not depend on the
/// thread count.
pub fn map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    map_jobs(items, default_jobs(), f)
}

/// One thread per core.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `f` applied to every item on exactly `jobs` threads (fewer only when
/// there are fewer items), results in the items' order. Suites and sweeps
/// run one child process per item (libsumo allows one simulation per
/// process), so there the thread count is the process count the user asked
/// for, not the core count.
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
        // A worker only panics if `f` does; re-raise it here rather than
        // lose results silently.
        workers.into_iter().map(|w| w.join().unwrap_or_else(|p| std::panic::resume_unwind(p))).collect()
    });
    let mut all: Vec<(usize, R)> = parts.into_iter().flatten().collect();
    all.sort_by_key(|(i, _)| *i);
    all.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn keeps_order_whatever_the_jobs() {
        let items: Vec<u32> = (0..50).collect();
        for jobs in [1, 3, 100] {
            assert_eq!(super::map_jobs(&items, jobs, |x| x * 2), items.iter().map(|x| x * 2).collect::<Vec<_>>());
        }
        assert_eq!(super::map(&items, |x| x + 1), items.iter().map(|x| x + 1).collect::<Vec<_>>());
        assert!(super::map_jobs(&Vec::<u32>::new(), 4, |x| *x).is_empty());
    }
}
