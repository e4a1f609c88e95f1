//! Scenario sampling of one block of 16 lanes at the defaults (random
//! splines; sines + Ornstein–Uhlenbeck + impulses), one control tick per
//! iteration: lane by lane from each scenario against
//! [`ScenarioLanes`], side by side in one run.
//!
//! `cargo bench -p hydroarm-bench --no-default-features --bench lanes`

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use hydroarm_numerics::{Lanes, Mask};
use hydroarm_scenario::{stream_rng, Scenario, ScenarioConfig, ScenarioLanes};

const L: usize = 16;
const DT: f64 = 1e-3;
/// Scenario length: the ticks of a timing loop start over on fresh copies
/// of the scenarios after this many seconds.
const DURATION: f64 = 100.0;

fn scenarios() -> Vec<Scenario> {
    let config = ScenarioConfig::random_tracking();
    (0..L as u64)
        .map(|i| Scenario::new(&config, DURATION, &mut stream_rng(3, i)).unwrap())
        .collect()
}

/// Times `iters` ticks of `tick(scenarios, k)`, on copies of `fresh` that
/// start over at tick 0 every `DURATION`.
fn ticks(fresh: &[Scenario], iters: u64, mut tick: impl FnMut(&mut [Scenario], u64)) -> Duration {
    let per_copy = (DURATION / DT) as u64;
    let mut total = Duration::ZERO;
    let mut left = iters;
    while left > 0 {
        let n = left.min(per_copy);
        let mut s = fresh.to_vec();
        let start = Instant::now();
        for k in 0..n {
            tick(&mut s, k);
        }
        total += start.elapsed();
        left -= n;
    }
    total
}

/// `(t_{k−1}, t_k]` of tick `k` in every lane.
fn times(k: u64) -> (Lanes<L>, Lanes<L>) {
    let after = if k == 0 {
        f64::NEG_INFINITY
    } else {
        (k - 1) as f64 * DT
    };
    (Lanes::splat(after), Lanes::splat(k as f64 * DT))
}

fn bench(c: &mut Criterion) {
    let fresh = scenarios();
    let on = Mask::splat(true);
    let mut group = c.benchmark_group("16 lanes");
    group.bench_function("reference, lane by lane", |b| {
        b.iter_custom(|iters| {
            ticks(&fresh, iters, |s, k| {
                for scenario in s.iter() {
                    black_box(scenario.sample_reference(k as f64 * DT));
                }
            })
        })
    });
    group.bench_function("reference, in lanes", |b| {
        b.iter_custom(|iters| {
            let mut lanes = ScenarioLanes::<L>::new(&fresh);
            let mut out = [[Lanes::splat(0.0); 2]; 3];
            ticks(&fresh, iters, |s, k| {
                lanes.reference.sample(s, times(k).1, on, &mut out);
                black_box(&out);
            })
        })
    });
    group.bench_function("disturbance and onsets, lane by lane", |b| {
        b.iter_custom(|iters| {
            ticks(&fresh, iters, |s, k| {
                let (after, t) = times(k);
                for scenario in s.iter_mut() {
                    black_box(scenario.sample_disturbance(t.0[0]));
                    black_box(scenario.impulse_onsets(after.0[0], t.0[0]));
                }
            })
        })
    });
    group.bench_function("disturbance and onsets, in lanes", |b| {
        b.iter_custom(|iters| {
            let mut lanes = ScenarioLanes::<L>::new(&fresh);
            let mut d = [Lanes::splat(0.0); 2];
            let mut onsets = [0; L];
            ticks(&fresh, iters, |s, k| {
                let (after, t) = times(k);
                lanes
                    .disturbance
                    .sample(s, t, after, on, &mut d, &mut onsets);
                black_box((&d, &onsets));
            })
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
