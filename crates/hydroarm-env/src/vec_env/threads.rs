//! How many threads step a batch when `num_threads` is 0 (automatic).
//!
//! Splitting a call across threads costs a fork and a join, about what 500
//! env-ticks cost on one core, so a thread is added per [`WORK_PER_THREAD`]
//! units of work, where one environment's agent step is `frame_skip + 3`
//! units (the observation, reward and bookkeeping of a step cost about three
//! ticks). The count is capped by:
//! - the cores the process may use (`std::thread::available_parallelism`,
//!   which follows the CPU affinity mask and cgroup quotas);
//! - `RAYON_NUM_THREADS` and `OMP_NUM_THREADS` when set to a positive integer;
//!   Ray sets `OMP_NUM_THREADS` to a task's or actor's CPU share, so a Tune
//!   trial with one CPU steps on one thread;
//! - one block of environments per thread.
//!
//! Results are the same bits whatever the count.

use super::BLOCK;

/// Work units per thread before another thread pays for its fork and join.
pub(super) const WORK_PER_THREAD: usize = 512;

/// The variables that cap a worker's threads, in the order they are read.
pub const THREAD_CAP_VARIABLES: [&str; 2] = ["RAYON_NUM_THREADS", "OMP_NUM_THREADS"];

/// The thread count for `num_envs` environments of `frame_skip` ticks per step,
/// given the cores available and the caps set (`None` when unset or invalid).
pub(super) fn choose(
    num_envs: usize,
    frame_skip: usize,
    cores: usize,
    caps: &[Option<usize>],
) -> usize {
    let work = num_envs.saturating_mul(frame_skip.saturating_add(3));
    let cap = caps
        .iter()
        .flatten()
        .fold(cores, |c, &x| c.min(x))
        .min(num_envs.div_ceil(BLOCK));
    (work / WORK_PER_THREAD).clamp(1, cap.max(1))
}

/// [`choose`] for this process: its available cores and the variables of
/// [`THREAD_CAP_VARIABLES`].
pub(super) fn automatic(num_envs: usize, frame_skip: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let caps: Vec<Option<usize>> = THREAD_CAP_VARIABLES
        .iter()
        .map(|name| {
            std::env::var(name)
                .ok()
                .and_then(|v| v.trim().parse::<usize>().ok())
                .filter(|&n| n > 0)
        })
        .collect();
    choose(num_envs, frame_skip, cores, &caps)
}

#[cfg(test)]
mod tests {
    use super::{choose, BLOCK};

    #[test]
    fn small_work_stays_on_one_thread_and_large_work_uses_the_cores() {
        // 16 environments of one tick: a fork and join costs more than the work.
        assert_eq!(choose(16, 1, 2, &[]), 1);
        assert_eq!(choose(64, 1, 2, &[]), 1);
        // 1024 × 10 ticks: every core.
        assert_eq!(choose(1024, 10, 2, &[None, None]), 2);
        assert_eq!(choose(1024, 10, 8, &[]), 8);
        assert_eq!(choose(1 << 20, 10, 64, &[]), 64);
    }

    #[test]
    fn caps_and_blocks_bound_the_count() {
        // OMP_NUM_THREADS=1 (a one-CPU Ray trial) keeps one thread.
        assert_eq!(choose(4096, 10, 2, &[None, Some(1)]), 1);
        assert_eq!(choose(4096, 10, 8, &[Some(3), Some(5)]), 3);
        // Three blocks of environments: at most 3 threads.
        assert_eq!(choose(3 * BLOCK, 1000, 8, &[]), 3);
        assert_eq!(choose(2 * BLOCK + 1, 1000, 8, &[]), 3);
        assert_eq!(choose(1, 1000, 8, &[]), 1);
    }
}
