//! Hashes every output of a few vector-environment runs, for checking that a
//! change to the kernel keeps the bits: build it at two commits and compare
//! the lines.
//! `cargo run --release -p hydroarm-env --example output_hash`
//!
//! Each run steps a batch of the default environment (residual control,
//! random tracking) with actions that vary by environment and step, and
//! hashes (FNV-1a of their `Debug` text, which prints every `f64` exactly)
//! the output buffers after every step and the metrics of every episode as
//! it ends. The runs cover a full block with a remainder, a half block and
//! single lanes, and 100, 7 and 1 ticks per step, with episodes ending and
//! resetting.

use hydroarm_env::{Buffers, EnvConfig, VecEnv};

/// FNV-1a of `text`, continued from `hash`.
fn fnv1a(hash: &mut u64, text: &str) {
    for byte in text.bytes() {
        *hash ^= u64::from(byte);
        *hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
}

fn main() {
    // (ticks per step, episode seconds, steps, environments)
    let runs = [
        (100, 20.0, 2100, 37),
        (7, 1.5, 2500, 21),
        (1, 0.3, 4000, 18),
    ];
    for (frame_skip, duration, steps, n) in runs {
        let config = EnvConfig {
            frame_skip,
            duration,
            num_threads: 1,
            ..EnvConfig::default()
        };
        let mut env = VecEnv::new(config, n).expect("a valid configuration");
        let mut buffers = Buffers::for_env(&env);
        env.reset(Some(3), None, None, buffers.outputs())
            .expect("reset");
        let mut hash = 0xcbf2_9ce4_8422_2325;
        for k in 0..steps {
            let actions: Vec<f64> = (0..env.action_dim() * n)
                .map(|i| ((k * 7 + i * 13) as f64 * 0.37).sin())
                .collect();
            env.step(&actions, buffers.outputs()).expect("step");
            fnv1a(&mut hash, &format!("{buffers:?}"));
            for i in 0..n {
                if env.awaiting_reset(i) {
                    fnv1a(&mut hash, &format!("{:?}", env.episode_metrics(i)));
                }
            }
        }
        println!("frame_skip={frame_skip} n={n}: {hash:016x}");
    }
}
