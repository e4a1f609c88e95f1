//! The disturbance recovery time in closed loop (docs/model.md §13): finite
//! under impulses, NaN without them, the same bits in `evaluate`, in any
//! batch and through a snapshot.

use hydroarm_env::{
    evaluate, Buffers, Control, EnvConfig, EvaluateConfig, Metrics, RecoveryConfig, VecEnv,
};
use hydroarm_scenario::{DisturbanceConfig, ImpulsesConfig, ScenarioConfig, UniformRange};

/// The paper's scenario with contact loads added (about one per second).
fn with_impulses() -> DisturbanceConfig {
    DisturbanceConfig::Sum {
        terms: vec![
            DisturbanceConfig::Paper {},
            DisturbanceConfig::Impulses(ImpulsesConfig {
                rate: 1.0,
                amplitude: UniformRange::new(-5.0, 5.0),
                pulse_duration: UniformRange::new(0.02, 0.2),
                step_probability: 0.2,
            }),
        ],
    }
}

fn config(disturbance: DisturbanceConfig) -> EnvConfig {
    EnvConfig {
        disturbance,
        duration: 8.0,
        ..EnvConfig::paper(Control::Residual)
    }
}

/// Every environment's episode metrics after one episode of zero residuals.
fn episodes(config: &EnvConfig, n: usize, seed: u64) -> Vec<Metrics> {
    let mut env = VecEnv::new(config.clone(), n).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(seed), None, None, buf.outputs()).unwrap();
    for _ in 0..env.episode_steps() {
        env.step(&vec![0.0; 2 * n], buf.outputs()).unwrap();
    }
    assert!(buf.truncated.iter().all(|&t| t));
    (0..n).map(|i| env.episode_metrics(i)).collect()
}

#[test]
fn impulses_give_finite_recovery_times() {
    let ms = episodes(&config(with_impulses()), 4, 3);
    let impulses: f64 = ms.iter().map(|m| m.recovery_impulses[0]).sum();
    assert!(impulses >= 10.0, "{impulses}");
    for m in &ms {
        assert_eq!(m.recovery_impulses[0], m.recovery_impulses[1]);
        if m.recovery_impulses[0] == 0.0 {
            continue;
        }
        for j in 0..2 {
            let (mean, max) = (m.recovery_mean[j], m.recovery_max[j]);
            assert!(mean.is_finite() && mean >= 0.0 && mean <= max && max <= 8.0);
            assert!(m.recovery_unrecovered[j] <= m.recovery_impulses[j]);
            assert_eq!(m.recovery_overflow[j], 0.0);
        }
    }
    // The baseline recovers from most loads well within the episode.
    let unrecovered: f64 = ms.iter().map(|m| m.recovery_unrecovered[0]).sum();
    assert!(unrecovered < impulses / 2.0, "{unrecovered} of {impulses}");
    // A tighter tolerance takes longer (or as long).
    let tight = EnvConfig {
        recovery: RecoveryConfig {
            tolerance: 5e-4,
            ..Default::default()
        },
        ..config(with_impulses())
    };
    for (a, b) in ms.iter().zip(episodes(&tight, 4, 3)) {
        if a.recovery_impulses[0] > 0.0 {
            assert!(b.recovery_mean[0] >= a.recovery_mean[0]);
        }
    }
}

#[test]
fn the_paper_scenario_has_no_impulse_and_reports_nan() {
    let m = &episodes(&config(DisturbanceConfig::Paper {}), 1, 0)[0];
    assert_eq!(m.recovery_impulses, [0.0; 2]);
    assert_eq!(m.recovery_unrecovered, [0.0; 2]);
    assert!(m
        .recovery_mean
        .iter()
        .chain(&m.recovery_max)
        .all(|v| v.is_nan()));
    let eval = evaluate(&EvaluateConfig::default())
        .unwrap()
        .traces
        .metrics(0.0);
    assert!(eval.recovery_mean[0].is_nan() && eval.recovery_impulses == [0.0; 2]);
}

#[test]
fn the_same_bits_in_evaluate_in_any_batch_and_through_a_snapshot() {
    let config = config(with_impulses());
    let batch = episodes(&config, 3, 5);
    for (i, m) in batch.iter().enumerate() {
        assert_eq!(*m, episodes(&config, 1, 5 + i as u64)[0], "env {i}");
    }
    // `evaluate` of the same scenario and seed, over the episode's ticks [0, T).
    let eval = evaluate(&EvaluateConfig {
        scenario: ScenarioConfig {
            disturbance: with_impulses(),
            ..ScenarioConfig::paper()
        },
        duration: config.duration,
        seed: 5,
        ..Default::default()
    })
    .unwrap();
    let mut trimmed = eval.traces.clone();
    let n = trimmed.len() - 1;
    trimmed.truncate(n);
    assert!(batch[0].recovery_impulses[0] > 0.0);
    assert_eq!(batch[0], trimmed.metrics(0.0));
    // A snapshot taken mid-episode carries the recovery state with the sums.
    let mut env = VecEnv::new(config.clone(), 1).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(5), None, None, buf.outputs()).unwrap();
    let steps = env.episode_steps();
    for _ in 0..steps / 2 {
        env.step(&[0.0; 2], buf.outputs()).unwrap();
    }
    let snapshot = env.snapshot(0).unwrap().to_bytes();
    let mut other = VecEnv::new(config, 1).unwrap();
    let mut other_buf = Buffers::for_env(&other);
    other
        .reset(Some(99), None, None, other_buf.outputs())
        .unwrap();
    let snapshot = hydroarm_env::EnvSnapshot::from_bytes(&snapshot).unwrap();
    other.restore(0, &snapshot, other_buf.outputs()).unwrap();
    for _ in steps / 2..steps {
        other.step(&[0.0; 2], other_buf.outputs()).unwrap();
    }
    assert_eq!(other.episode_metrics(0), batch[0]);
}

#[test]
fn bad_recovery_settings_are_refused_with_the_field() {
    for (recovery, msg) in [
        (
            RecoveryConfig {
                tolerance: 0.0,
                hold: 0.5,
            },
            "recovery.tolerance",
        ),
        (
            RecoveryConfig {
                tolerance: 1e-3,
                hold: f64::NAN,
            },
            "recovery.hold",
        ),
    ] {
        let err = VecEnv::new(
            EnvConfig {
                recovery,
                ..EnvConfig::default()
            },
            1,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains(msg), "{err}");
        let err = evaluate(&EvaluateConfig {
            recovery,
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
        assert!(err.contains(msg), "{err}");
    }
}
