//! The step loop allocates nothing: a counting global allocator watches
//! `VecEnv::step` within an episode and `evaluate` beyond its trace buffers.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use hydroarm_env::{evaluate, Buffers, Control, EnvConfig, EvaluateConfig, VecEnv};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts on the side.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn stepping_within_an_episode_allocates_nothing() {
    for control in [Control::Direct, Control::Residual] {
        // Random references and the full disturbance sum, with sensor noise.
        let config = EnvConfig {
            control,
            sensor_noise: 1e-4,
            ..EnvConfig::default()
        };
        let mut env = VecEnv::new(config, 3).unwrap();
        let mut buf = Buffers::for_env(&env);
        env.reset(Some(0), None, None, buf.outputs()).unwrap();
        let actions = vec![0.0; 6];
        let before = allocations();
        for _ in 0..10 {
            env.step(&actions, buf.outputs()).unwrap();
        }
        let after = allocations();
        // A new episode builds a new scenario (and may allocate); none ended here.
        assert!(
            !buf.terminated.iter().chain(&buf.truncated).any(|&d| d),
            "{control:?}"
        );
        assert_eq!(after - before, 0, "{control:?}");
    }
}

#[test]
fn evaluate_allocates_only_its_trace_buffers() {
    let count = |duration: f64| {
        let before = allocations();
        evaluate(&EvaluateConfig {
            duration,
            ..Default::default()
        })
        .unwrap();
        allocations() - before
    };
    // The same number of allocations whatever the length of the run.
    assert_eq!(count(0.1), count(1.0));
}
