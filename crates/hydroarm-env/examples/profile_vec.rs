//! Steps a batch of the default environment, for profilers.
//! `cargo run --release -p hydroarm-env --example profile_vec -- [num_envs] [steps] [residual|direct] [paper|tracking] [CURRENT_JSON]`
//!
//! `CURRENT_JSON` puts the batch in an ocean current, e.g.
//! `'{"kind": "constant", "speed": [0, 1]}'` (docs/model.md §4.3).
//! `HYDROARM_INSTRUCTION_SET=baseline|avx2|avx512` runs that instruction set
//! instead of the fastest one (`auto`); `HYDROARM_FRAME_SKIP=k` holds each
//! action for `k` ticks instead of the configuration's (100 by default);
//! `HYDROARM_THREADS=t` steps the batch on `t` threads instead of one;
//! `HYDROARM_NOISE=chacha8|splitmix` draws every Ornstein–Uhlenbeck term's
//! normals, and the sensor noise's, from that generator instead of the
//! configuration's; `HYDROARM_SENSOR_NOISE=σ` adds sensor noise of standard
//! deviation `σ` rad (none by default).

use hydroarm_env::{Buffers, Control, EnvConfig, VecEnv};
use hydroarm_scenario::{CurrentConfig, NoiseGenerator};

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(256, |s| s.parse().expect("num_envs"));
    let steps: usize = args.next().map_or(100, |s| s.parse().expect("steps"));
    let control = match args.next().as_deref() {
        Some("direct") => Control::Direct,
        _ => Control::Residual,
    };
    let config = match args.next().as_deref() {
        Some("paper") => EnvConfig::paper(control),
        _ => EnvConfig {
            control,
            ..EnvConfig::default()
        },
    };
    let current: CurrentConfig = args.next().map_or_else(Default::default, |s| {
        serde_json::from_str(&s).expect("current")
    });
    let instruction_set = std::env::var("HYDROARM_INSTRUCTION_SET").map_or_else(
        |_| Default::default(),
        |s| serde_json::from_value(serde_json::Value::String(s)).expect("instruction set"),
    );
    // One thread unless asked, as at every earlier commit, so that its
    // ns/tick compare.
    let num_threads = std::env::var("HYDROARM_THREADS").map_or(1, |s| {
        s.parse()
            .expect("HYDROARM_THREADS: threads stepping the batch")
    });
    let frame_skip = std::env::var("HYDROARM_FRAME_SKIP").map_or(config.frame_skip, |s| {
        s.parse()
            .expect("HYDROARM_FRAME_SKIP: ticks per agent step")
    });
    let (mut disturbance, mut current) = (config.disturbance.clone(), current);
    let mut sensor_noise_generator = config.sensor_noise_generator;
    if let Ok(name) = std::env::var("HYDROARM_NOISE") {
        let generator: NoiseGenerator =
            serde_json::from_value(serde_json::Value::String(name)).expect("noise generator");
        disturbance.set_noise_generator(generator);
        current.set_noise_generator(generator);
        sensor_noise_generator = generator;
    }
    let sensor_noise = std::env::var("HYDROARM_SENSOR_NOISE").map_or(config.sensor_noise, |s| {
        s.parse()
            .expect("HYDROARM_SENSOR_NOISE: the sensor noise's standard deviation (rad)")
    });
    let config = EnvConfig {
        disturbance,
        current,
        sensor_noise,
        sensor_noise_generator,
        num_threads,
        frame_skip,
        instruction_set,
        ..config
    };
    let mut env = VecEnv::new(config, n).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(0), None, None, buf.outputs()).unwrap();
    let actions = vec![0.0; 2 * n];
    let start = std::time::Instant::now();
    for _ in 0..steps {
        env.step(&actions, buf.outputs()).unwrap();
    }
    let ticks = (n * steps) as f64 * env.config().frame_skip as f64;
    println!(
        "{control:?} n={n}: {:.0} ns/tick",
        start.elapsed().as_secs_f64() * 1e9 / ticks
    );
}
