//! Per-environment controller parameters and gain scheduling
//! (docs/model.md §12.2): a zero action is the unscheduled baseline bit for
//! bit, a lane with given parameters steps as it would alone and as
//! `evaluate` does with them, randomised parameters follow the seed, and
//! the scheduled values stay within the range.

use std::collections::BTreeMap;

use hydroarm_control::{
    BaselineConfig, Gains, LimiterParams, ObserverParams, Param, SlidingModeParams,
};
use hydroarm_env::{
    evaluate, Buffers, Control, EnvConfig, EvaluateConfig, InstructionSet, Randomization,
    ScheduleConfig, VecEnv,
};

/// Random tracking with sensor noise, short episodes that autoreset.
fn config(control: Control) -> EnvConfig {
    EnvConfig {
        control,
        duration: 0.3,
        frame_skip: 20,
        sensor_noise: 1e-4,
        ..EnvConfig::default()
    }
}

/// Observations, rewards and reward terms of every step of `steps` with
/// `action(k, i, c)` for component `c` of environment `i` at step `k`.
fn rollout(
    env: &mut VecEnv,
    steps: usize,
    seed: u64,
    action: impl Fn(usize, usize, usize) -> f64,
) -> Vec<(Vec<f32>, Vec<f64>, Vec<f64>)> {
    let mut buf = Buffers::for_env(env);
    env.reset(Some(seed), None, None, buf.outputs()).unwrap();
    let (n, a) = (env.num_envs(), env.action_dim());
    let mut out = vec![(
        buf.obs.clone(),
        buf.rewards.clone(),
        buf.reward_terms.clone(),
    )];
    for k in 0..steps {
        let actions: Vec<f64> = (0..n * a).map(|x| action(k, x / a, x % a)).collect();
        env.step(&actions, buf.outputs()).unwrap();
        out.push((
            buf.obs.clone(),
            buf.rewards.clone(),
            buf.reward_terms.clone(),
        ));
    }
    out
}

/// A bounded, varied action.
fn wiggle(k: usize, i: usize, c: usize) -> f64 {
    ((k * 7 + i * 3 + c * 5) as f64 * 0.37).sin() * 0.9
}

#[test]
fn a_zero_action_in_the_gains_modes_is_the_residual_modes_zero_action() {
    let steps = 40; // past an episode's end, through an autoreset
    let run = |control: Control| {
        let mut env = VecEnv::new(config(control), 5).unwrap();
        let rows = rollout(&mut env, steps, 7, |_, _, _| 0.0);
        let states: Vec<[f64; 4]> = (0..5).map(|i| env.state(i).to_array()).collect();
        let metrics: Vec<_> = (0..5).map(|i| env.episode_metrics(i)).collect();
        (rows, states, metrics, env.action_dim())
    };
    let (residual, s_r, m_r, a_r) = run(Control::Residual);
    for control in [Control::Gains, Control::GainsResidual] {
        let (rows, s, m, a) = run(control);
        assert_eq!(s, s_r, "{control:?}");
        assert_eq!(m, m_r, "{control:?}");
        assert!(a > a_r);
        for (k, ((obs, rew, terms), (obs_r, rew_r, terms_r))) in
            rows.iter().zip(&residual).enumerate()
        {
            assert_eq!(rew, rew_r, "{control:?} step {k}");
            assert_eq!(terms, terms_r, "{control:?} step {k}");
            // The observations agree but for the previous action's extra zeros.
            let (d, d_r) = (obs.len() / 5, obs_r.len() / 5);
            for i in 0..5 {
                assert_eq!(
                    obs[d * i..d * i + 20],
                    obs_r[d_r * i..d_r * i + 20],
                    "step {k}"
                );
            }
        }
    }
}

#[test]
fn scheduling_changes_the_run_and_the_factors_stay_in_the_range() {
    let mut env = VecEnv::new(config(Control::Gains), 3).unwrap();
    let base = *env.baseline().gains();
    let keys = env.schedule().keys();
    assert_eq!(
        keys,
        ["observer.bandwidth", "law.k1", "law.psi", "law.varpi"]
    );
    assert_eq!(env.action_dim(), 8);
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(1), None, None, buf.outputs()).unwrap();
    let range = env.schedule().range();
    let within = |v: f64, b: f64, r: f64| v >= b / r && v <= b * r;
    let mut moved = false;
    for k in 0..12 {
        // Beyond [−1, 1] too: the action is clipped first.
        let actions: Vec<f64> = (0..24).map(|x| 3.0 * wiggle(k, x / 8, x % 8)).collect();
        env.step(&actions, buf.outputs()).unwrap();
        for i in 0..3 {
            let g = env.controller(i);
            for j in 0..2 {
                for (p, power) in [
                    (Param::ObserverK1, 1),
                    (Param::ObserverK2, 2),
                    (Param::ObserverK3, 3),
                    (Param::K1, 1),
                    (Param::Psi, 1),
                    (Param::Varpi, 1),
                ] {
                    let (v, b) = (g.get(p)[j], base.get(p)[j]);
                    assert!(within(v, b, range.powi(power)), "{p:?} {v} vs {b}");
                    moved |= v != b;
                }
                // Unscheduled parameters are untouched.
                assert_eq!(g.get(Param::Epsilon), base.get(Param::Epsilon));
                assert_eq!(g.get(Param::Mu), base.get(Param::Mu));
            }
            // The episode's values stay the configuration's.
            assert_eq!(env.episode_controller(i), base);
        }
    }
    assert!(moved);
    // A scheduled run differs from the unscheduled one once the start's
    // saturated transient (the same clamped torque either way) is over.
    let mut a = VecEnv::new(config(Control::Gains), 1).unwrap();
    let mut b = VecEnv::new(config(Control::Gains), 1).unwrap();
    let ra = rollout(&mut a, 14, 3, |_, _, _| 0.0);
    let rb = rollout(&mut b, 14, 3, |_, _, c| if c == 0 { -0.5 } else { 0.0 });
    assert_ne!(ra[14].1, rb[14].1);
    assert_ne!(a.state(0).to_array(), b.state(0).to_array());
}

/// Environment `i`'s own parameters.
fn values(i: usize) -> Vec<(String, [f64; 2])> {
    let f = 1.0 + 0.3 * i as f64;
    vec![
        ("observer.k1".into(), [180.0 / f, 160.0 * f]),
        ("law.varpi".into(), [80.0 * f, 70.0]),
        ("law.k2".into(), [60.0, 60.0 / f]),
        ("limiter.mu".into(), [5000.0 / f, 4000.0]),
        ("limiter.phi_max".into(), [50.0, 45.0 - i as f64]),
    ]
}

#[test]
fn a_batch_of_mixed_parameters_equals_each_environment_run_alone() {
    // 26 environments: a block of 16, a full block of 8 and two single
    // lanes, so every path of the step sees mixed parameters; threads and
    // instruction sets must not matter either.
    let n = 26;
    for control in [Control::Gains, Control::GainsResidual, Control::Residual] {
        for (threads, isa) in [(1, InstructionSet::Auto), (2, InstructionSet::Baseline)] {
            let mut batch = VecEnv::new(
                EnvConfig {
                    num_threads: threads,
                    instruction_set: isa,
                    ..config(control)
                },
                n,
            )
            .unwrap();
            let entries: Vec<_> = (0..n).map(|i| (i, values(i))).collect();
            batch.set_controllers(&entries).unwrap();
            let rows = rollout(&mut batch, 30, 100, wiggle);
            let (d, r) = (batch.obs_dim(), 4);
            for i in [0, 3, 15, 16, 23, 24, 25] {
                let mut alone = VecEnv::new(config(control), 1).unwrap();
                alone.set_controller_values(0, &values(i)).unwrap();
                let own = rollout(&mut alone, 30, 100 + i as u64, |k, _, c| wiggle(k, i, c));
                for (k, (b, a)) in rows.iter().zip(&own).enumerate() {
                    assert_eq!(
                        b.0[d * i..d * (i + 1)],
                        a.0[..],
                        "{control:?} env {i} step {k}"
                    );
                    assert_eq!(b.1[i], a.1[0], "{control:?} env {i} step {k}");
                    assert_eq!(
                        b.2[r * i..r * (i + 1)],
                        a.2[..],
                        "{control:?} env {i} step {k}"
                    );
                }
                assert_eq!(batch.episode_controller(i), alone.episode_controller(0));
            }
        }
    }
}

#[test]
fn a_lane_with_given_parameters_steps_like_evaluate_with_them() {
    let observer_params = ObserverParams {
        k1: 120.0,
        k2: 5132.0,
        k3: 62_518.0,
        ..Default::default()
    };
    let law_params = SlidingModeParams {
        k1: [63.1, 231.8],
        k2: [20.9, 81.3],
        epsilon: 11.5,
        psi: 7.07,
        varpi: 70.9,
        ..Default::default()
    };
    let limiter = LimiterParams {
        mu: 12_425.0,
        ..Default::default()
    };
    let paper = EnvConfig {
        duration: 0.4,
        frame_skip: 40,
        ..EnvConfig::paper(Control::Gains)
    };
    let baseline = BaselineConfig {
        observer_params,
        law_params,
        limiter,
        ..Default::default()
    };
    let want = Gains::new(
        &observer_params,
        &law_params,
        &Default::default(),
        baseline.law,
        &limiter,
    );
    // Lane 2 of 3 gets the values per environment; the others keep the paper's.
    let mut env = VecEnv::new(paper.clone(), 3).unwrap();
    let named: Vec<(String, [f64; 2])> = Param::ALL
        .into_iter()
        .filter(|&p| env.baseline().uses(p))
        .map(|p| (p.key(), want.get(p)))
        .collect();
    env.set_controller_values(2, &named).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(0), None, None, buf.outputs()).unwrap();
    assert_eq!(env.controller(2), want);
    assert_ne!(env.controller(1), want);
    let eval = evaluate(&EvaluateConfig {
        baseline,
        scenario: paper.scenario(),
        duration: paper.duration,
        seed: 0,
        ..Default::default()
    })
    .unwrap();
    let theta = eval.traces.get("theta").unwrap();
    let skip = paper.frame_skip as usize;
    let zeros = vec![0.0; 3 * env.action_dim()];
    for k in 0..env.episode_steps() as usize {
        env.step(&zeros, buf.outputs()).unwrap();
        let tick = (k + 1) * skip;
        let s = env.state(2).to_array();
        assert_eq!(
            [s[0], s[1]],
            [theta[2 * tick], theta[2 * tick + 1]],
            "step {k}"
        );
    }
}

#[test]
fn randomised_parameters_follow_the_seed_and_their_ranges() {
    let ranges = BTreeMap::from([
        ("law.varpi".to_owned(), [40.0, 120.0]),
        ("observer.k3".to_owned(), [1e4, 6e4]),
    ]);
    let config = EnvConfig {
        randomize: Randomization {
            controller: ranges,
            ..Default::default()
        },
        ..config(Control::Gains)
    };
    let draws = |seed| {
        let mut env = VecEnv::new(config.clone(), 4).unwrap();
        let rows = rollout(&mut env, 20, seed, wiggle);
        let g: Vec<Gains> = (0..4).map(|i| env.episode_controller(i)).collect();
        (rows, g)
    };
    let (rows_a, a) = draws(5);
    let (rows_b, b) = draws(5);
    let (_, c) = draws(6);
    assert_eq!(a, b);
    assert_eq!(rows_a, rows_b);
    assert_ne!(a, c);
    let base = Gains::default();
    for g in a.iter().chain(&c) {
        for j in 0..2 {
            assert!((40.0..=120.0).contains(&g.get(Param::Varpi)[j]));
            assert!((1e4..=6e4).contains(&g.get(Param::ObserverK3)[j]));
            assert_eq!(g.get(Param::K1)[j], base.get(Param::K1)[j]);
        }
        // The joints are drawn on their own.
        assert_ne!(g.get(Param::Varpi)[0], g.get(Param::Varpi)[1]);
    }
    // Episode to episode the draws change: environment 0 after an autoreset.
    let mut env = VecEnv::new(config.clone(), 1).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(5), None, None, buf.outputs()).unwrap();
    let first = env.episode_controller(0);
    let zeros = vec![0.0; env.action_dim()];
    for _ in 0..=env.episode_steps() {
        env.step(&zeros, buf.outputs()).unwrap();
    }
    assert_ne!(env.episode_controller(0), first);
}

#[test]
fn bad_schedules_and_values_are_refused_with_the_field() {
    let bad = |config: EnvConfig| VecEnv::new(config, 1).unwrap_err().to_string();
    let msg = bad(EnvConfig {
        schedule: ScheduleConfig {
            law: Some(vec!["epsilon".into(), "kd".into()]),
            ..Default::default()
        },
        ..config(Control::Gains)
    });
    assert!(msg.contains("`schedule.law` = \"kd\""), "{msg}");
    let msg = bad(EnvConfig {
        schedule: ScheduleConfig {
            range: 0.5,
            ..Default::default()
        },
        ..config(Control::GainsResidual)
    });
    assert!(msg.contains("`schedule.range` = 0.5"), "{msg}");
    // A range that takes a gain outside its domain: ψ = 5 · 1e4 > 1e4.
    let msg = bad(EnvConfig {
        schedule: ScheduleConfig {
            observer: Some(vec![]),
            law: Some(vec!["psi".into()]),
            range: 1e4,
            ..Default::default()
        },
        ..config(Control::Gains)
    });
    assert!(msg.contains("schedule.law.psi"), "{msg}");
    // The schedule is not checked outside the gains modes.
    VecEnv::new(
        EnvConfig {
            schedule: ScheduleConfig {
                law: Some(vec!["kd".into()]),
                ..Default::default()
            },
            ..config(Control::Residual)
        },
        1,
    )
    .unwrap();
    // Per-environment values: unknown or unused keys and values outside the
    // domain, with nothing changed.
    let mut env = VecEnv::new(config(Control::Gains), 2).unwrap();
    let before = env.pinned_controller(1);
    for (values, want) in [
        (
            vec![("law.gain".to_owned(), [1.0, 1.0])],
            "`controller.law.gain`",
        ),
        (
            vec![("law.kp".to_owned(), [1.0, 1.0])],
            "not a parameter of the baseline",
        ),
        (
            vec![("law.k1".to_owned(), [1.0, -1.0])],
            "`controller.law.k1[1]` = -1",
        ),
    ] {
        let entries = vec![
            (0, values.clone()),
            (1, vec![("law.k1".to_owned(), [9.0, 9.0])]),
        ];
        let msg = env.set_controllers(&entries).unwrap_err().to_string();
        assert!(msg.contains(want), "{msg}");
        assert_eq!(env.pinned_controller(1), before);
    }
    // k1 = 1e5 is in its domain, but the range of 4 takes it past it.
    let msg = env
        .set_controller_values(0, &[("law.k1".to_owned(), [1e5, 1.0])])
        .unwrap_err()
        .to_string();
    assert!(msg.contains("schedule.law.k1"), "{msg}");
    assert!(env.set_controller_values(5, &[]).is_err());
}

#[test]
fn the_mean_error_observation_averages_the_measured_error_over_the_step() {
    let base = EnvConfig {
        frame_skip: 1,
        ..config(Control::Residual)
    };
    let mut config = base.clone();
    config.observation.mean_error = true;
    let mut env = VecEnv::new(config.clone(), 1).unwrap();
    let d = env.obs_dim();
    assert_eq!(d, 24);
    // With one tick per step the mean is the sample the step's tick measured:
    // the previous observation's tracking error.
    let rows = rollout(&mut env, 10, 3, |_, _, _| 0.0);
    assert_eq!(rows[0].0[22..24], rows[0].0[0..2]);
    for k in 1..rows.len() {
        assert_eq!(rows[k].0[22..24], rows[k - 1].0[0..2], "step {k}");
    }
    // Over 20 ticks it is the mean of the 20 measured samples.
    let mut long = config.clone();
    long.frame_skip = 20;
    let mut env = VecEnv::new(long, 1).unwrap();
    let mut each = VecEnv::new(config, 1).unwrap();
    let rows = rollout(&mut env, 3, 9, |_, _, _| 0.0);
    let single = rollout(&mut each, 60, 9, |_, _, _| 0.0);
    for step in 0..3 {
        for j in 0..2 {
            let mean: f64 = (1..=20)
                .map(|t| single[20 * step + t].0[22 + j] as f64)
                .sum::<f64>()
                / 20.0;
            let got = rows[step + 1].0[22 + j] as f64;
            assert!(
                (got - mean).abs() < 1e-5 * mean.abs().max(1e-3),
                "step {step}: {got} vs {mean}"
            );
        }
    }
}
