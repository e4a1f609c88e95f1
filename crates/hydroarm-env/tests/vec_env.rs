//! The vectorised environment: determinism across batch sizes and threads,
//! parity with `evaluate`, autoreset, bad input, divergence.

use hydroarm_control::{
    BaselineConfig, LimiterParams, ObserverParams, SlidingModeParams, Velocity,
};
use hydroarm_env::{
    evaluate, Autoreset, Buffers, Control, Divergence, EnvConfig, EvaluateConfig, InstructionSet,
    Randomization, VecEnv,
};
use hydroarm_scenario::{CurrentConfig, DisturbanceConfig, NoiseGenerator};

fn rollout(config: &EnvConfig, n: usize, steps: usize, seed: u64) -> Vec<(Vec<f32>, Vec<f64>)> {
    let mut env = VecEnv::new(config.clone(), n).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(seed), None, None, buf.outputs()).unwrap();
    let mut out = vec![(buf.obs.clone(), buf.rewards.clone())];
    for k in 0..steps {
        let actions: Vec<f64> = (0..2 * n)
            .map(|i| ((k * 7 + i * 3) as f64 * 0.37).sin() * 0.3)
            .collect();
        env.step(&actions, buf.outputs()).unwrap();
        out.push((buf.obs.clone(), buf.rewards.clone()));
    }
    out
}

fn short(control: Control) -> EnvConfig {
    EnvConfig {
        control,
        duration: 0.2,
        frame_skip: 20,
        ..EnvConfig::default()
    }
}

/// Randomised plants and sensor noise: every lane of a block differs.
fn varied(control: Control) -> EnvConfig {
    EnvConfig {
        sensor_noise: 1e-4,
        randomize: Randomization {
            cd: Some([0.8, 1.6]),
            m2: Some([1.5, 2.5]),
            payload_mass: Some([0.0, 0.5]),
            ..Default::default()
        },
        ..short(control)
    }
}

/// `config` with its Ornstein–Uhlenbeck noise and its sensor noise drawn
/// from `generator`.
fn with_noise(mut config: EnvConfig, generator: NoiseGenerator) -> EnvConfig {
    config.disturbance.set_noise_generator(generator);
    config.sensor_noise_generator = generator;
    config
}

/// The noise generators, and the controls of [`varied`] to run each with.
const NOISES: [(NoiseGenerator, Control); 3] = [
    (NoiseGenerator::Chacha8, Control::Direct),
    (NoiseGenerator::Chacha8, Control::Residual),
    (NoiseGenerator::Splitmix, Control::Residual),
];

#[test]
fn thread_count_does_not_change_a_bit() {
    // 34 environments: two blocks of 16 and two single lanes, split unevenly.
    for (generator, control) in NOISES {
        let run = |num_threads| {
            rollout(
                &EnvConfig {
                    num_threads,
                    ..with_noise(varied(control), generator)
                },
                34,
                25,
                3,
            )
        };
        let serial = run(1);
        assert_eq!(serial, run(2));
        assert_eq!(serial, run(0));
    }
}

#[test]
fn the_noise_generator_is_the_configurations() {
    // The same seeds give other rollouts with the other generator.
    let [chacha, splitmix] = [NoiseGenerator::Chacha8, NoiseGenerator::Splitmix]
        .map(|generator| rollout(&with_noise(varied(Control::Residual), generator), 3, 10, 2));
    assert_ne!(chacha, splitmix);
}

#[test]
fn every_instruction_set_gives_the_same_bits() {
    // 26 environments: a block of 16, a block of 8 and two single lanes.
    let supported: Vec<InstructionSet> = InstructionSet::ALL
        .into_iter()
        .filter(|isa| isa.is_supported())
        .collect();
    assert!(supported.contains(&InstructionSet::Baseline));
    for (generator, control) in NOISES {
        let run = |instruction_set| {
            rollout(
                &EnvConfig {
                    instruction_set,
                    ..with_noise(varied(control), generator)
                },
                26,
                25,
                5,
            )
        };
        let reference = run(InstructionSet::Baseline);
        for &isa in &supported {
            assert_eq!(reference, run(isa), "{isa:?} {generator:?}");
        }
    }
    for isa in InstructionSet::ALL {
        let built = VecEnv::new(
            EnvConfig {
                instruction_set: isa,
                ..EnvConfig::default()
            },
            1,
        );
        if isa.is_supported() {
            // The kernel runs on the set asked for; `auto` on the fastest one.
            let best = [InstructionSet::Avx512, InstructionSet::Avx2]
                .into_iter()
                .find(|i| i.is_supported())
                .unwrap_or(InstructionSet::Baseline);
            let want = if isa == InstructionSet::Auto {
                best
            } else {
                isa
            };
            assert_eq!(built.unwrap().instruction_set(), want);
        } else {
            let err = built.unwrap_err().to_string();
            assert!(
                err.contains("instruction_set") && err.contains(isa.name()),
                "{err}"
            );
        }
    }
}

#[test]
fn masked_reset_picks_the_same_environments_on_every_thread() {
    let run = |num_threads| {
        let config = EnvConfig {
            num_threads,
            ..varied(Control::Residual)
        };
        let n = 40;
        let mut env = VecEnv::new(config, n).unwrap();
        let mut buf = Buffers::for_env(&env);
        env.reset(Some(1), None, None, buf.outputs()).unwrap();
        env.step(&vec![0.1; 2 * n], buf.outputs()).unwrap();
        let mask: Vec<bool> = (0..n).map(|i| i % 3 == 0).collect();
        env.reset(Some(9), None, Some(&mask), buf.outputs())
            .unwrap();
        (0..n).map(|i| env.state(i)).collect::<Vec<_>>()
    };
    let serial = run(1);
    assert_eq!(serial, run(2));
    // The unselected environments kept their stepped state.
    let fresh = {
        let mut env = VecEnv::new(varied(Control::Residual), 40).unwrap();
        let mut buf = Buffers::for_env(&env);
        env.reset(Some(1), None, None, buf.outputs()).unwrap();
        env.step(&[0.1; 80], buf.outputs()).unwrap();
        (0..40).map(|i| env.state(i)).collect::<Vec<_>>()
    };
    for i in 0..40 {
        assert_eq!(serial[i] == fresh[i], i % 3 != 0, "environment {i}");
    }
}

#[test]
fn environment_i_of_a_batch_equals_a_single_env_seeded_seed_plus_i() {
    let config = short(Control::Residual);
    let n = 4;
    let batch = rollout(&config, n, 25, 10);
    let d = VecEnv::new(config.clone(), 1).unwrap().obs_dim();
    for i in 0..n {
        // The single env gets the same actions as env i of the batch did.
        let mut env = VecEnv::new(config.clone(), 1).unwrap();
        let mut buf = Buffers::for_env(&env);
        env.reset(Some(10 + i as u64), None, None, buf.outputs())
            .unwrap();
        assert_eq!(&batch[0].0[d * i..d * (i + 1)], &buf.obs[..]);
        for k in 0..25 {
            let actions: Vec<f64> = (2 * i..2 * i + 2)
                .map(|c| ((k * 7 + c * 3) as f64 * 0.37).sin() * 0.3)
                .collect();
            env.step(&actions, buf.outputs()).unwrap();
            assert_eq!(
                &batch[k + 1].0[d * i..d * (i + 1)],
                &buf.obs[..],
                "env {i} step {k}"
            );
            assert_eq!(batch[k + 1].1[i], buf.rewards[0]);
        }
    }
}

#[test]
fn different_seeds_differ() {
    let a = rollout(&short(Control::Direct), 2, 5, 1);
    let b = rollout(&short(Control::Direct), 2, 5, 2);
    assert_ne!(a, b);
}

/// Steps a one-environment residual batch of `config` with zero actions and
/// checks it tick for tick against `evaluate` of `baseline` on the paper scenario.
fn assert_zero_residual_matches_evaluate(config: EnvConfig, baseline: BaselineConfig) {
    let mut env = VecEnv::new(config.clone(), 1).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(0), None, None, buf.outputs()).unwrap();
    let eval = evaluate(&EvaluateConfig {
        baseline,
        scenario: config.scenario(),
        duration: config.duration,
        seed: 0,
        sensor_noise: config.sensor_noise,
        sensor_noise_generator: config.sensor_noise_generator,
        ..Default::default()
    })
    .unwrap();
    let theta = eval.traces.get("theta").unwrap();
    let theta_dot = eval.traces.get("theta_dot").unwrap();
    let skip = config.frame_skip as usize;
    for k in 0..env.episode_steps() as usize {
        env.step(&[0.0, 0.0], buf.outputs()).unwrap();
        let s = env.state(0).to_array();
        let tick = (k + 1) * skip;
        assert_eq!(
            s,
            [
                theta[2 * tick],
                theta[2 * tick + 1],
                theta_dot[2 * tick],
                theta_dot[2 * tick + 1]
            ],
            "step {k}"
        );
    }
    assert!(buf.truncated[0]);
    // The episode's metrics cover its ticks, [0, T).
    let m = env.episode_metrics(0);
    assert_eq!(m.samples, env.episode_steps() * config.frame_skip as u64);
    let mut trimmed = eval.traces.clone();
    trimmed.truncate(trimmed.len() - 1);
    assert_eq!(m, trimmed.metrics(0.0));
}

#[test]
fn residual_with_zero_action_reproduces_evaluate() {
    let config = EnvConfig {
        duration: 0.5,
        frame_skip: 50,
        ..EnvConfig::paper(Control::Residual)
    };
    assert_zero_residual_matches_evaluate(config, BaselineConfig::default());
}

#[test]
fn sensor_noise_from_either_generator_reproduces_evaluate() {
    for generator in [NoiseGenerator::Chacha8, NoiseGenerator::Splitmix] {
        let config = EnvConfig {
            duration: 0.5,
            frame_skip: 50,
            sensor_noise: 1e-3,
            sensor_noise_generator: generator,
            ..EnvConfig::paper(Control::Residual)
        };
        assert_zero_residual_matches_evaluate(config, BaselineConfig::default());
    }
}

#[test]
fn configured_baseline_parameters_reproduce_evaluate_with_the_same_parameters() {
    let observer_params = ObserverParams {
        k1: 90.0,
        k2: 4220.0,
        k3: 3750.0,
        ..Default::default()
    };
    let law_params = SlidingModeParams {
        k1: [40.0, 25.0],
        epsilon: 3.0,
        psi: 12.0,
        varpi: 30.0,
        ..Default::default()
    };
    let limiter = LimiterParams {
        mu: 800.0,
        phi_max: 45.0,
    };
    let config = EnvConfig {
        duration: 0.5,
        frame_skip: 50,
        observer_params,
        law_params,
        limiter,
        velocity: Velocity::Xhat2,
        ..EnvConfig::paper(Control::Residual)
    };
    let baseline = BaselineConfig {
        observer_params,
        law_params,
        limiter,
        velocity: Velocity::Xhat2,
        ..Default::default()
    };
    assert_eq!(config.baseline_config().unwrap(), baseline);
    assert_zero_residual_matches_evaluate(config, baseline);
    // And the parameters change the run: the defaults give another trajectory.
    let mut a = VecEnv::new(EnvConfig::paper(Control::Residual), 1).unwrap();
    let mut b = VecEnv::new(
        EnvConfig {
            law_params,
            ..EnvConfig::paper(Control::Residual)
        },
        1,
    )
    .unwrap();
    let (mut ba, mut bb) = (Buffers::for_env(&a), Buffers::for_env(&b));
    a.reset(Some(0), None, None, ba.outputs()).unwrap();
    b.reset(Some(0), None, None, bb.outputs()).unwrap();
    a.step(&[0.0, 0.0], ba.outputs()).unwrap();
    b.step(&[0.0, 0.0], bb.outputs()).unwrap();
    assert_ne!(a.state(0).to_array(), b.state(0).to_array());
}

#[test]
fn invalid_baseline_parameters_are_refused_with_their_dotted_path() {
    let cases: [(EnvConfig, &str); 6] = [
        (
            EnvConfig {
                law_params: SlidingModeParams {
                    varpi: 1e9,
                    ..Default::default()
                },
                ..EnvConfig::default()
            },
            "law_params.varpi",
        ),
        (
            EnvConfig {
                observer_params: ObserverParams {
                    k1: 1e300,
                    ..Default::default()
                },
                ..EnvConfig::default()
            },
            "observer_params.k1",
        ),
        (
            EnvConfig {
                observer_params: ObserverParams {
                    k2: -1.0,
                    ..Default::default()
                },
                ..EnvConfig::default()
            },
            "observer_params.k2",
        ),
        (
            EnvConfig {
                law_params: SlidingModeParams {
                    epsilon: f64::NAN,
                    ..Default::default()
                },
                ..EnvConfig::default()
            },
            "law_params.epsilon",
        ),
        (
            EnvConfig {
                law_params: SlidingModeParams {
                    k1: [60.0, 0.0],
                    ..Default::default()
                },
                ..EnvConfig::default()
            },
            "law_params.k1[1]",
        ),
        (
            EnvConfig {
                limiter: LimiterParams {
                    mu: 0.0,
                    phi_max: 50.0,
                },
                ..EnvConfig::default()
            },
            "limiter.mu",
        ),
    ];
    for (config, field) in cases {
        let err = VecEnv::new(config, 1).expect_err(field).to_string();
        assert!(err.contains(&format!("`{field}`")), "{field}: {err}");
    }
}

#[test]
fn non_finite_or_misshapen_actions_leave_the_state_untouched() {
    let mut env = VecEnv::new(short(Control::Direct), 2).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(0), None, None, buf.outputs()).unwrap();
    let before = (env.state(0), env.state(1), buf.obs.clone());
    for bad in [
        vec![0.0, f64::NAN, 0.0, 0.0],
        vec![0.0, 0.0, f64::INFINITY, 0.0],
        vec![0.0; 3],
    ] {
        let err = env.step(&bad, buf.outputs()).unwrap_err().to_string();
        assert!(err.contains("action"), "{err}");
        assert_eq!((env.state(0), env.state(1), buf.obs.clone()), before);
    }
    // Out of range is clipped, not rejected.
    let mut clipped = VecEnv::new(short(Control::Direct), 2).unwrap();
    let mut cbuf = Buffers::for_env(&clipped);
    clipped.reset(Some(0), None, None, cbuf.outputs()).unwrap();
    env.step(&[5.0, -7.0, 1.0, 0.2], buf.outputs()).unwrap();
    clipped
        .step(&[1.0, -1.0, 1.0, 0.2], cbuf.outputs())
        .unwrap();
    assert_eq!(buf.obs, cbuf.obs);
}

#[test]
fn huge_disturbance_terminates_with_a_flag_and_finite_observations() {
    let config = EnvConfig {
        control: Control::Direct,
        disturbance: DisturbanceConfig::Sines(hydroarm_scenario::SinesConfig {
            count: 1,
            amplitude: hydroarm_scenario::UniformRange { lo: 1e4, hi: 1e4 },
            ..Default::default()
        }),
        ..short(Control::Direct)
    };
    let mut env = VecEnv::new(config, 2).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(0), None, None, buf.outputs()).unwrap();
    let mut ended = false;
    for _ in 0..10 {
        env.step(&[0.0; 4], buf.outputs()).unwrap();
        assert!(buf.obs.iter().all(|v| v.is_finite()));
        if buf.terminated[0] {
            ended = true;
            assert_ne!(buf.diverged[0], Divergence::None as u8);
            break;
        }
    }
    assert!(ended, "the episode should have terminated");
}

#[test]
fn same_step_autoreset_keeps_the_final_observation() {
    let config = EnvConfig {
        autoreset: Autoreset::SameStep,
        duration: 0.04,
        frame_skip: 200,
        ..EnvConfig::default()
    };
    let mut env = VecEnv::new(config, 1).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(5), None, None, buf.outputs()).unwrap();
    env.step(&[0.1, 0.1], buf.outputs()).unwrap();
    assert!(!buf.truncated[0] && !buf.has_final[0]);
    env.step(&[0.1, 0.1], buf.outputs()).unwrap();
    assert!(buf.truncated[0] && buf.has_final[0]);
    assert_ne!(buf.final_obs, buf.obs);
    // The observation is the next episode's first: its clock is back at zero.
    assert_eq!(buf.render_state[8], 0.0);
    assert_eq!(env.episode_metrics(0).samples, 400);
}

/// Environment `i` of two full blocks, whose lanes (and episode metric
/// sums) are kept from one agent step to the next, or of a full and a
/// padded block, equals a single environment that is given the same
/// actions, resets and restores, step for step, in its outputs and its
/// snapshot, through episode ends in every autoreset mode, a masked reset
/// with new seeds and a restore.
#[test]
fn full_blocks_step_each_environment_as_it_steps_alone() {
    // Two full blocks; one and a padded block of 13, whose lanes are not kept.
    for n in [32, 29] {
        for generator in [NoiseGenerator::Chacha8, NoiseGenerator::Splitmix] {
            blocks_step_each_environment_as_it_steps_alone(n, generator);
        }
    }
}

fn blocks_step_each_environment_as_it_steps_alone(n: usize, generator: NoiseGenerator) {
    let (staggered, restored) = ([2, 17, 30], 5);
    let actions =
        |k: usize, i: usize| [0, 1].map(|c| ((k * 7 + (2 * i + c) * 3) as f64 * 0.37).sin() * 0.3);
    for autoreset in [
        Autoreset::SameStep,
        Autoreset::NextStep,
        Autoreset::Disabled,
    ] {
        let config = EnvConfig {
            autoreset,
            // Seven agent steps per episode.
            duration: 7.0 * 5.0 * EnvConfig::default().dt_ctrl,
            frame_skip: 5,
            ..with_noise(varied(Control::Residual), generator)
        };
        // What a run shows of environment `i` after each step, and its
        // complete state (the running episode's metric sums among it).
        type View = (
            Vec<f32>,
            f64,
            [bool; 3],
            Vec<f32>,
            Vec<f64>,
            hydroarm_plant::State,
            Vec<u8>,
        );
        let view = |env: &VecEnv, buf: &Buffers, d: usize, i: usize| -> View {
            let w = hydroarm_env::RENDER_WIDTH;
            (
                buf.obs[d * i..d * (i + 1)].to_vec(),
                buf.rewards[i],
                [buf.terminated[i], buf.truncated[i], buf.has_final[i]],
                buf.final_obs[d * i..d * (i + 1)].to_vec(),
                buf.render_state[w * i..w * (i + 1)].to_vec(),
                env.state(i),
                env.snapshot(i).unwrap().to_bytes(),
            )
        };
        // Steps `env` (environments `ids` of the batch) for 24 steps: a
        // masked reset of `staggered` before step 3 and a restore of
        // `restored` before step 11, from the batch's snapshot of
        // environment 20 after step 4.
        let run =
            |env: &mut VecEnv, ids: &[usize], snapshot: &mut Option<hydroarm_env::EnvSnapshot>| {
                let mut buf = Buffers::for_env(env);
                let d = env.obs_dim();
                let seeds: Vec<u64> = ids.iter().map(|&i| 5 + i as u64).collect();
                env.reset(None, Some(&seeds), None, buf.outputs()).unwrap();
                let mut views = vec![];
                for k in 0..24 {
                    if k == 3 {
                        let mask: Vec<bool> = ids.iter().map(|i| staggered.contains(i)).collect();
                        let seeds: Vec<u64> = ids.iter().map(|&i| 100 + i as u64).collect();
                        env.reset(None, Some(&seeds), Some(&mask), buf.outputs())
                            .unwrap();
                    }
                    if k == 11 {
                        if let Some(j) = ids.iter().position(|&i| i == restored) {
                            env.restore(j, snapshot.as_ref().unwrap(), buf.outputs())
                                .unwrap();
                        }
                    }
                    let a: Vec<f64> = ids.iter().flat_map(|&i| actions(k, i)).collect();
                    env.step(&a, buf.outputs()).unwrap();
                    if k == 4 && ids.len() == n {
                        *snapshot = Some(env.snapshot(20).unwrap());
                    }
                    views.push(
                        (0..ids.len())
                            .map(|j| view(env, &buf, d, j))
                            .collect::<Vec<_>>(),
                    );
                    if autoreset == Autoreset::Disabled {
                        // The ended episodes reset, each environment
                        // continuing its stream.
                        let ended: Vec<bool> = (0..ids.len())
                            .map(|j| buf.terminated[j] || buf.truncated[j])
                            .collect();
                        if ended.contains(&true) {
                            env.reset(None, None, Some(&ended), buf.outputs()).unwrap();
                        }
                    }
                }
                views
            };
        let mut snapshot = None;
        let mut batch = VecEnv::new(config.clone(), n).unwrap();
        let ids: Vec<usize> = (0..n).collect();
        let batch_views = run(&mut batch, &ids, &mut snapshot);
        // Every environment's episode ends at least twice, and some steps
        // end only some of a block's.
        let ended = |k: usize, i: usize| batch_views[k][i].2[0] || batch_views[k][i].2[1];
        let ends = |i| (0..24).filter(|&k| ended(k, i)).count();
        assert!((0..n).all(|i| ends(i) >= 2), "{autoreset:?}");
        let some = |k| (0..n).any(|i| ended(k, i)) && !(0..n).all(|i| ended(k, i));
        assert!((0..24).any(some), "{autoreset:?}");
        for i in 0..n {
            let mut single = VecEnv::new(config.clone(), 1).unwrap();
            let alone = run(&mut single, &[i], &mut snapshot);
            for (k, views) in alone.iter().enumerate() {
                assert_eq!(
                    batch_views[k][i], views[0],
                    "{autoreset:?}, {generator:?}, {n} environments: env {i} step {k}"
                );
            }
        }
    }
}

#[test]
fn a_continuous_disturbance_in_lanes_steps_each_environment_as_it_steps_alone() {
    // Sines and a bias, smooth, sampled at the RK4 stage times: each tick's
    // stage samples move every lane's oscillator on from the block's sine
    // lanes, which load it again at the next tick.
    let smooth = DisturbanceConfig::Sum {
        terms: vec![
            DisturbanceConfig::Sines(Default::default()),
            DisturbanceConfig::Bias(Default::default()),
        ],
    };
    let config = EnvConfig {
        disturbance: smooth,
        continuous_disturbance: true,
        ..varied(Control::Residual)
    };
    // Environments `ids` of the batch, each seeded `40 + i` and given the
    // actions of its own index.
    let run = |ids: &[usize]| {
        let mut env = VecEnv::new(config.clone(), ids.len()).unwrap();
        let mut buf = Buffers::for_env(&env);
        let seeds: Vec<u64> = ids.iter().map(|&i| 40 + i as u64).collect();
        env.reset(None, Some(&seeds), None, buf.outputs()).unwrap();
        let d = env.obs_dim();
        let mut views = vec![];
        for k in 0..12 {
            let a: Vec<f64> = ids
                .iter()
                .flat_map(|&i| [0, 1].map(|c| ((k * 5 + 2 * i + c) as f64).sin() * 0.2))
                .collect();
            env.step(&a, buf.outputs()).unwrap();
            let view = |j: usize| {
                let obs = buf.obs[d * j..d * (j + 1)].to_vec();
                (obs, env.snapshot(j).unwrap().to_bytes())
            };
            views.push((0..ids.len()).map(view).collect::<Vec<_>>());
        }
        views
    };
    let batch = run(&(0..16).collect::<Vec<_>>());
    for i in 0..16 {
        let alone = run(&[i]);
        for (k, views) in alone.iter().enumerate() {
            assert_eq!(batch[k][i], views[0], "env {i} step {k}");
        }
    }
    // The stage samples matter: the disturbance held over each tick gives
    // other observations.
    let held = EnvConfig {
        continuous_disturbance: false,
        ..config.clone()
    };
    assert_ne!(rollout(&held, 1, 12, 40), rollout(&config, 1, 12, 40));
}

#[test]
fn next_step_autoreset_and_disabled() {
    let base = EnvConfig {
        duration: 0.02,
        frame_skip: 200,
        ..EnvConfig::default()
    };
    let mut env = VecEnv::new(
        EnvConfig {
            autoreset: Autoreset::NextStep,
            ..base.clone()
        },
        1,
    )
    .unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(1), None, None, buf.outputs()).unwrap();
    env.step(&[0.0, 0.0], buf.outputs()).unwrap();
    assert!(buf.truncated[0]);
    env.step(&[0.0, 0.0], buf.outputs()).unwrap();
    assert!(
        !buf.truncated[0] && buf.rewards[0] == 0.0,
        "the step after the end only resets"
    );
    assert_eq!(buf.render_state[8], 0.0);

    let mut env = VecEnv::new(
        EnvConfig {
            autoreset: Autoreset::Disabled,
            ..base
        },
        1,
    )
    .unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(1), None, None, buf.outputs()).unwrap();
    env.step(&[0.0, 0.0], buf.outputs()).unwrap();
    assert!(env
        .step(&[0.0, 0.0], buf.outputs())
        .unwrap_err()
        .to_string()
        .contains("reset"));
    env.reset(None, None, Some(&[true]), buf.outputs()).unwrap();
    env.step(&[0.0, 0.0], buf.outputs()).unwrap();
}

#[test]
fn invalid_config_names_the_field() {
    let cases = [
        (
            EnvConfig {
                frame_skip: 0,
                ..EnvConfig::default()
            },
            "frame_skip",
        ),
        (
            EnvConfig {
                dt_ctrl: -1.0,
                ..EnvConfig::default()
            },
            "dt_ctrl",
        ),
        (
            EnvConfig {
                baseline: "pid".into(),
                ..EnvConfig::default()
            },
            "pid",
        ),
        (
            EnvConfig {
                randomize: hydroarm_env::Randomization {
                    cd: Some([1.0, 0.5]),
                    ..Default::default()
                },
                ..EnvConfig::default()
            },
            "randomize.cd",
        ),
        (
            EnvConfig {
                randomize: hydroarm_env::Randomization {
                    m1: Some([-1.0, 1.0]),
                    ..Default::default()
                },
                ..EnvConfig::default()
            },
            "plant.m1",
        ),
        (
            // The default disturbance holds Ornstein–Uhlenbeck noise: no stage values.
            EnvConfig {
                continuous_disturbance: true,
                ..EnvConfig::default()
            },
            "continuous_disturbance",
        ),
        (
            EnvConfig {
                dt_ctrl: 0.5,
                ..EnvConfig::default()
            },
            "dt_ctrl",
        ),
    ];
    for (config, field) in cases {
        let msg = VecEnv::new(config, 1).unwrap_err().to_string();
        assert!(msg.contains(field), "{msg}");
    }
}

#[test]
fn values_outside_their_domain_are_refused_naming_field_and_domain() {
    let mut huge_theta = EnvConfig::default();
    huge_theta.initial_state.theta = [-0.05, 1e300];
    let mut huge_scale = EnvConfig::default();
    huge_scale.observation.error_scale = 1e-300;
    let cases: [(EnvConfig, &str, &str); 8] = [
        (
            EnvConfig {
                sensor_noise: 1e300,
                ..EnvConfig::default()
            },
            "sensor_noise",
            "[0, 0.1] rad",
        ),
        (
            EnvConfig {
                dt_ctrl: 5e-324,
                ..EnvConfig::default()
            },
            "dt_ctrl",
            "[1e-6, 0.1] s",
        ),
        (
            EnvConfig {
                frame_skip: 2_000_000,
                ..EnvConfig::default()
            },
            "frame_skip",
            "[1, 1000000]",
        ),
        (
            EnvConfig {
                n_sub: 5000,
                ..EnvConfig::default()
            },
            "n_sub",
            "[1, 1000]",
        ),
        (
            EnvConfig {
                duration: 1e9,
                ..EnvConfig::default()
            },
            "duration",
            "(0, 1e5] s",
        ),
        (
            EnvConfig {
                duration: 1e5,
                dt_ctrl: 1e-6,
                frame_skip: 1,
                ..EnvConfig::default()
            },
            "duration",
            "at most 1e9 agent steps",
        ),
        (huge_theta, "initial_state.theta[1]", "[-6.28"),
        (huge_scale, "observation.error_scale", "[1e-9, 1e9]"),
    ];
    for (config, field, domain) in cases {
        let err = VecEnv::new(config, 1).expect_err(field).to_string();
        assert!(err.contains(&format!("`{field}`")), "{field}: {err}");
        assert!(err.contains(domain), "{field}: {err}");
    }
}

/// Steps environment `i` of `env` `steps` times with fixed actions and
/// returns its observations and rewards.
fn continue_env(
    env: &mut VecEnv,
    buf: &mut Buffers,
    i: usize,
    steps: usize,
) -> Vec<(Vec<f32>, f64)> {
    let (n, d) = (env.num_envs(), env.obs_dim());
    (0..steps)
        .map(|k| {
            let actions: Vec<f64> = (0..2 * n)
                .map(|j| ((k * 5 + j % 2) as f64 * 0.61).cos() * 0.4)
                .collect();
            env.step(&actions, buf.outputs()).unwrap();
            (buf.obs[d * i..d * (i + 1)].to_vec(), buf.rewards[i])
        })
        .collect()
}

#[test]
fn a_restored_snapshot_continues_bit_for_bit_in_any_batch() {
    for generator in [NoiseGenerator::Chacha8, NoiseGenerator::Splitmix] {
        restored_snapshot_continues_bit_for_bit(generator);
    }
}

fn restored_snapshot_continues_bit_for_bit(generator: NoiseGenerator) {
    // Randomised plants, sensor noise, and the default random splines with
    // sines + Ornstein–Uhlenbeck + impulses: every part of the state matters.
    let config = EnvConfig {
        autoreset: Autoreset::SameStep,
        // 50 agent steps per episode.
        duration: 50.0 * 10.0 * EnvConfig::default().dt_ctrl,
        frame_skip: 10,
        ..with_noise(varied(Control::Residual), generator)
    };
    let mut env = VecEnv::new(config.clone(), 3).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(11), None, None, buf.outputs()).unwrap();
    continue_env(&mut env, &mut buf, 1, 37);
    let snapshot = env.snapshot(1).unwrap();
    let bytes = snapshot.to_bytes();
    let expected = continue_env(&mut env, &mut buf, 1, 60);

    // The same environment, restored; then a fresh batch of another size and
    // thread count, restored at index 0 from the bytes.
    env.restore(1, &snapshot, buf.outputs()).unwrap();
    assert_eq!(continue_env(&mut env, &mut buf, 1, 60), expected);
    let other = EnvConfig {
        num_threads: 2,
        ..config.clone()
    };
    let mut fresh = VecEnv::new(other, 9).unwrap();
    let mut fbuf = Buffers::for_env(&fresh);
    fresh.reset(Some(999), None, None, fbuf.outputs()).unwrap();
    let decoded = hydroarm_env::EnvSnapshot::from_bytes(&bytes).unwrap();
    fresh.restore(0, &decoded, fbuf.outputs()).unwrap();
    assert_eq!(continue_env(&mut fresh, &mut fbuf, 0, 60), expected);
    // The 60 steps after the snapshot cross an episode end and its reset.
    assert_eq!(env.episode_steps(), 50);
}

#[test]
fn snapshots_of_another_configuration_or_garbage_are_refused_untouched() {
    let config = varied(Control::Direct);
    let mut env = VecEnv::new(config.clone(), 2).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(3), None, None, buf.outputs()).unwrap();
    let snapshot = env.snapshot(0).unwrap();

    let other = EnvConfig {
        sensor_noise: 2e-4,
        ..config
    };
    let mut env2 = VecEnv::new(other, 2).unwrap();
    let mut buf2 = Buffers::for_env(&env2);
    env2.reset(Some(3), None, None, buf2.outputs()).unwrap();
    let before = (buf2.obs.clone(), env2.state(0));
    let err = env2.restore(0, &snapshot, buf2.outputs()).unwrap_err();
    assert!(err.to_string().contains("another configuration"), "{err}");
    assert_eq!((buf2.obs.clone(), env2.state(0)), before);

    let mut bytes = snapshot.to_bytes();
    assert!(hydroarm_env::EnvSnapshot::from_bytes(&bytes[..bytes.len() / 2]).is_err());
    bytes[0] ^= 0xff;
    let err = hydroarm_env::EnvSnapshot::from_bytes(&bytes).unwrap_err();
    assert!(
        err.to_string().contains("not a hydroarm environment state"),
        "{err}"
    );
    assert!(env.snapshot(2).is_err());
}

/// The classical baselines (docs/model.md §10.5–§10.9), with and without the FTESO.
const CLASSICAL: [&str; 6] = [
    "fteso-pd",
    "fteso-pid",
    "fteso-ctc",
    "none-pd",
    "none-pid",
    "none-ctc",
];

#[test]
fn classical_baselines_reproduce_evaluate_bit_for_bit() {
    for name in CLASSICAL {
        let config = EnvConfig {
            duration: 0.3,
            frame_skip: 50,
            baseline: name.into(),
            ..EnvConfig::paper(Control::Residual)
        };
        assert_zero_residual_matches_evaluate(config, BaselineConfig::from_name(name).unwrap());
    }
}

#[test]
fn classical_baselines_give_the_same_bits_on_every_thread_count_and_instruction_set() {
    let supported: Vec<InstructionSet> = InstructionSet::ALL
        .into_iter()
        .filter(|isa| isa.is_supported())
        .collect();
    for name in ["fteso-pid", "none-pid", "none-ctc", "none-pd"] {
        let run = |num_threads, instruction_set| {
            rollout(
                &EnvConfig {
                    baseline: name.into(),
                    num_threads,
                    instruction_set,
                    ..varied(Control::Residual)
                },
                11,
                15,
                5,
            )
        };
        let reference = run(1, InstructionSet::Baseline);
        assert_eq!(reference, run(2, InstructionSet::Baseline), "{name}");
        for &isa in &supported {
            assert_eq!(reference, run(1, isa), "{name} {isa:?}");
        }
        // Environment i of a batch of 11 is the single environment seeded 5 + i.
        let config = EnvConfig {
            baseline: name.into(),
            ..varied(Control::Residual)
        };
        let zero_rollout = |n: usize, seed: u64, i: usize| {
            let mut env = VecEnv::new(config.clone(), n).unwrap();
            let mut buf = Buffers::for_env(&env);
            env.reset(Some(seed), None, None, buf.outputs()).unwrap();
            let d = env.obs_dim();
            (0..15)
                .map(|_| {
                    env.step(&vec![0.0; 2 * n], buf.outputs()).unwrap();
                    buf.obs[d * i..d * (i + 1)].to_vec()
                })
                .collect::<Vec<_>>()
        };
        for i in [0usize, 7, 10] {
            assert_eq!(
                zero_rollout(11, 5, i),
                zero_rollout(1, 5 + i as u64, 0),
                "{name} env {i}"
            );
        }
    }
}

#[test]
fn the_pid_integral_resets_with_the_episode_and_round_trips_through_a_snapshot() {
    let config = EnvConfig {
        baseline: "none-pid".into(),
        autoreset: Autoreset::SameStep,
        duration: 50.0 * 10.0 * EnvConfig::default().dt_ctrl,
        frame_skip: 10,
        ..varied(Control::Residual)
    };
    // A reset clears the integral: a used environment reset with a seed
    // continues as a fresh one reset with it.
    let mut used = VecEnv::new(config.clone(), 2).unwrap();
    let mut ubuf = Buffers::for_env(&used);
    used.reset(Some(4), None, None, ubuf.outputs()).unwrap();
    continue_env(&mut used, &mut ubuf, 1, 30);
    used.reset(Some(4), None, None, ubuf.outputs()).unwrap();
    let mut fresh = VecEnv::new(config.clone(), 2).unwrap();
    let mut fbuf = Buffers::for_env(&fresh);
    fresh.reset(Some(4), None, None, fbuf.outputs()).unwrap();
    assert_eq!(
        continue_env(&mut used, &mut ubuf, 1, 20),
        continue_env(&mut fresh, &mut fbuf, 1, 20)
    );

    // A snapshot holds it: restoring continues bit for bit, in another batch too.
    let snapshot = used.snapshot(1).unwrap();
    let bytes = snapshot.to_bytes();
    let expected = continue_env(&mut used, &mut ubuf, 1, 40);
    let mut other = VecEnv::new(config.clone(), 9).unwrap();
    let mut obuf = Buffers::for_env(&other);
    other.reset(Some(99), None, None, obuf.outputs()).unwrap();
    let decoded = hydroarm_env::EnvSnapshot::from_bytes(&bytes).unwrap();
    other.restore(4, &decoded, obuf.outputs()).unwrap();
    assert_eq!(continue_env(&mut other, &mut obuf, 4, 40), expected);

    // And the integral matters: the same run with another clamp differs.
    let mut clamped = config.clone();
    clamped.classical_params.pid.integral_limit = [1e-9, 1e-9];
    let mut env = VecEnv::new(clamped, 2).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(4), None, None, buf.outputs()).unwrap();
    let mut base = VecEnv::new(config, 2).unwrap();
    let mut bbuf = Buffers::for_env(&base);
    base.reset(Some(4), None, None, bbuf.outputs()).unwrap();
    assert_ne!(
        continue_env(&mut env, &mut buf, 1, 20),
        continue_env(&mut base, &mut bbuf, 1, 20)
    );
}

#[test]
fn invalid_classical_gains_are_refused_with_their_dotted_path() {
    let mut config = EnvConfig::default();
    config.classical_params.pid.integral_limit[0] = -0.5;
    let err = VecEnv::new(config, 1).unwrap_err().to_string();
    assert!(
        err.contains("classical_params.pid.integral_limit[0]") && err.contains("-0.5"),
        "{err}"
    );
    let mut config = EnvConfig {
        baseline: "fteso-pd".into(),
        ..EnvConfig::default()
    };
    config.classical_params.pd.kd[1] = f64::NAN;
    let err = VecEnv::new(config, 1).unwrap_err().to_string();
    assert!(err.contains("classical_params.pd.kd[1]"), "{err}");
}

/// A steady current, gusts and a wave, every part drawn per episode.
fn current() -> CurrentConfig {
    serde_json::from_str(
        r#"{"kind": "sum", "terms": [
            {"kind": "constant", "speed": [0.5, 1.0]},
            {"kind": "ornstein_uhlenbeck", "sigma": [0.1, 0.1], "tau_c": 1.0},
            {"kind": "sines", "count": 1, "amplitude": [0.05, 0.1], "frequency": [0.2, 0.5]}
        ]}"#,
    )
    .unwrap()
}

#[test]
fn in_a_current_zero_residual_still_reproduces_evaluate() {
    let config = EnvConfig {
        duration: 0.5,
        frame_skip: 50,
        current: current(),
        ..EnvConfig::paper(Control::Residual)
    };
    assert_zero_residual_matches_evaluate(config.clone(), BaselineConfig::default());
    // The current reaches the plant: the same episode in still water differs.
    let still = rollout(
        &EnvConfig {
            current: CurrentConfig::default(),
            ..config.clone()
        },
        1,
        5,
        0,
    );
    assert_ne!(rollout(&config, 1, 5, 0), still);
}

#[test]
fn in_a_current_every_thread_count_and_instruction_set_gives_the_same_bits() {
    let config = EnvConfig {
        current: current(),
        ..varied(Control::Residual)
    };
    let run = |num_threads, instruction_set| {
        rollout(
            &EnvConfig {
                num_threads,
                instruction_set,
                ..config.clone()
            },
            19,
            10,
            7,
        )
    };
    let reference = run(1, InstructionSet::Baseline);
    assert_eq!(reference, run(2, InstructionSet::Baseline));
    for isa in InstructionSet::ALL.into_iter().filter(|i| i.is_supported()) {
        assert_eq!(reference, run(2, isa), "{isa:?}");
    }
}

#[test]
fn a_current_too_fast_or_not_smooth_enough_is_refused() {
    let fast: CurrentConfig =
        serde_json::from_str(r#"{"kind": "constant", "speed": [1, 3]}"#).unwrap();
    let err = VecEnv::new(
        EnvConfig {
            current: fast,
            ..EnvConfig::default()
        },
        1,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(
        err.contains("`current.speed[1]`") && err.contains('3'),
        "{err}"
    );
    let gusts: CurrentConfig =
        serde_json::from_str(r#"{"kind": "ornstein_uhlenbeck", "sigma": [0.1, 0.1]}"#).unwrap();
    let config = EnvConfig {
        current: gusts,
        continuous_disturbance: true,
        disturbance: DisturbanceConfig::Paper {},
        ..EnvConfig::default()
    };
    let err = VecEnv::new(config, 1).err().unwrap().to_string();
    assert!(
        err.contains("continuous_disturbance") && err.contains("smooth current"),
        "{err}"
    );
}

#[test]
fn the_power_term_sums_to_the_energy_metric_over_an_episode() {
    let config = EnvConfig {
        duration: 0.5,
        frame_skip: 20,
        reward: hydroarm_env::RewardConfig {
            w_p: 0.5,
            ..Default::default()
        },
        ..varied(Control::Residual)
    };
    let off = EnvConfig {
        reward: hydroarm_env::RewardConfig::default(),
        ..config.clone()
    };
    let n = 3;
    let (mut env, mut plain) = (
        VecEnv::new(config.clone(), n).unwrap(),
        VecEnv::new(off, n).unwrap(),
    );
    let (mut buf, mut plain_buf) = (Buffers::for_env(&env), Buffers::for_env(&plain));
    env.reset(Some(4), None, None, buf.outputs()).unwrap();
    plain
        .reset(Some(4), None, None, plain_buf.outputs())
        .unwrap();
    let terms = hydroarm_env::REWARD_TERMS;
    let mut energy = vec![0.0; n];
    let step_time = config.dt_ctrl * config.frame_skip as f64;
    for k in 0..env.episode_steps() as usize {
        let actions: Vec<f64> = (0..2 * n)
            .map(|c| ((k + c) as f64 * 0.7).sin() * 0.2)
            .collect();
        env.step(&actions, buf.outputs()).unwrap();
        plain.step(&actions, plain_buf.outputs()).unwrap();
        for i in 0..n {
            let power = buf.reward_terms[terms * i + 3];
            assert!(power > 0.0);
            // The same trajectory (the reward does not act on it), and the
            // reward differs by exactly the weighted power.
            assert_eq!(buf.obs, plain_buf.obs);
            let gap = plain_buf.rewards[i] - buf.rewards[i];
            assert!(
                (gap - 0.5 * power).abs() <= 1e-12 * (1.0 + gap.abs()),
                "{gap} {power}"
            );
            energy[i] += power * step_time;
        }
    }
    for (i, e) in energy.iter().enumerate() {
        assert!(buf.truncated[i]);
        let m = env.episode_metrics(i);
        let want = m.energy[0] + m.energy[1];
        assert!((e - want).abs() <= 1e-9 * want, "env {i}: {e} vs {want}");
    }
}

#[test]
fn the_optional_features_follow_the_previous_action_in_every_block() {
    // 19 environments: a kept block of 16, then three in a narrower block.
    // Every row holds the lanes' head features, the previous action, the
    // true state and the mean error, in that order.
    let n = 19;
    let run = |mean_error: bool| {
        let mut config = EnvConfig {
            duration: 0.5,
            frame_skip: 5,
            ..EnvConfig::default()
        };
        config.observation.privileged = true;
        config.observation.mean_error = mean_error;
        let mut env = VecEnv::new(config, n).unwrap();
        let mut buf = Buffers::for_env(&env);
        env.reset(Some(3), None, None, buf.outputs()).unwrap();
        let a = env.action_dim();
        let mut rows = Vec::new();
        for k in 0..6 {
            let actions: Vec<f64> = (0..n * a)
                .map(|x| ((k * 5 + x) as f64 * 0.41).sin() * 1.5)
                .collect();
            env.step(&actions, buf.outputs()).unwrap();
            let states: Vec<_> = (0..n).map(|i| env.state(i).to_array()).collect();
            rows.push((actions, states, buf.obs.clone()));
        }
        (env.obs_dim(), a, env.config().observation, rows)
    };
    let (d, a, o, rows) = run(true);
    let (d_without, _, _, rows_without) = run(false);
    assert_eq!((d, d_without), (20 + a + 6, 20 + a + 4));
    for ((actions, states, obs), (_, _, without)) in rows.iter().zip(&rows_without) {
        for i in 0..n {
            let row = &obs[d * i..d * (i + 1)];
            for c in 0..a {
                assert_eq!(row[20 + c], actions[a * i + c].clamp(-1.0, 1.0) as f32);
            }
            let s = states[i];
            for j in 0..2 {
                assert_eq!(row[20 + a + j], (s[j] / o.angle_scale) as f32, "env {i}");
                assert_eq!(row[22 + a + j], (s[2 + j] / o.velocity_scale) as f32);
            }
            assert!(row[24 + a..].iter().all(|x| x.is_finite() && *x != 0.0));
            // The mean error is appended last: without it the rest is the same.
            assert_eq!(&row[..d - 2], &without[d_without * i..d_without * (i + 1)]);
        }
    }
}
