//! The recovery time of the FTESO-GFTSMC baseline (a zero residual) on the
//! random tracking scenario for a grid of tolerances and holds, with the
//! steady-state error it is compared with (docs/model.md §13).
//! `cargo run --release -p hydroarm-env --example recovery_table -- [episodes]`

use hydroarm_env::{evaluate, Buffers, Control, EnvConfig, EvaluateConfig, RecoveryConfig, VecEnv};

fn main() {
    let episodes: usize = std::env::args()
        .nth(1)
        .map_or(64, |s| s.parse().expect("episodes"));
    let paper = evaluate(&EvaluateConfig::default()).unwrap();
    let late = paper.traces.metrics(2.0);
    println!(
        "paper scenario, t >= 2 s: RMS e = {:.2e} / {:.2e} rad, max |e| = {:.2e} / {:.2e} rad",
        late.tracking_rms[0], late.tracking_rms[1], late.tracking_max[0], late.tracking_max[1]
    );
    println!("tracking scenario, {episodes} episodes of the zero residual:");
    println!("tolerance (rad)  hold (s)  impulses  mean (s) j1/j2    max (s) j1/j2      unrecovered j1/j2  mean|e| j1/j2 (rad)");
    for tolerance in [5e-4, 1e-3, 2e-3, 5e-3] {
        for hold in [0.25, 0.5, 1.0] {
            let config = EnvConfig {
                control: Control::Residual,
                recovery: RecoveryConfig { tolerance, hold },
                ..EnvConfig::default()
            };
            let steps = config.episode_steps();
            let mut env = VecEnv::new(config, episodes).unwrap();
            let mut buf = Buffers::for_env(&env);
            env.reset(Some(10_000), None, None, buf.outputs()).unwrap();
            let actions = vec![0.0; 2 * episodes];
            for _ in 0..steps {
                env.step(&actions, buf.outputs()).unwrap();
            }
            let (mut impulses, mut mean, mut max, mut unrec, mut err) =
                (0.0, [0.0; 2], [0.0f64; 2], [0.0; 2], [0.0; 2]);
            let mut with = 0.0;
            for i in 0..episodes {
                let m = env.episode_metrics(i);
                impulses += m.recovery_impulses[0];
                for j in 0..2 {
                    err[j] += m.tracking_mean_abs[j] / episodes as f64;
                    unrec[j] += m.recovery_unrecovered[j];
                    if m.recovery_impulses[0] > 0.0 {
                        mean[j] += m.recovery_mean[j];
                        max[j] = max[j].max(m.recovery_max[j]);
                    }
                }
                with += f64::from(u8::from(m.recovery_impulses[0] > 0.0));
            }
            println!(
                "{tolerance:<15.1e}  {hold:<8}  {impulses:<8}  {:.3} / {:.3}      {:.3} / {:.3}      {} / {}              {:.2e} / {:.2e}",
                mean[0] / with, mean[1] / with, max[0], max[1], unrec[0], unrec[1], err[0], err[1]
            );
        }
    }
}
