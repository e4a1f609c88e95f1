//! Prints the paper-scenario metrics of the five configurations.
//! `cargo run --release -p hydroarm-env --example paper_table`

use hydroarm_control::{BaselineConfig, PAPER_BASELINES};
use hydroarm_env::{evaluate, EvaluateConfig};

fn main() {
    for name in PAPER_BASELINES {
        let config = EvaluateConfig {
            baseline: BaselineConfig::from_name(name).unwrap(),
            ..Default::default()
        };
        let start = std::time::Instant::now();
        let out = evaluate(&config).unwrap();
        let elapsed = start.elapsed();
        let (all, late) = (out.traces.metrics(0.0), out.traces.metrics(2.0));
        println!(
            "{name:24} mean|e| {:.3e} {:.3e}  rms(t>=2) {:.3e} {:.3e}  peak {:.2} {:.2}  vel-rms(t>=2) {:.3e} {:.3e}  {:.1} ms",
            all.tracking_mean_abs[0],
            all.tracking_mean_abs[1],
            late.tracking_rms[0],
            late.tracking_rms[1],
            all.peak_torque[0],
            all.peak_torque[1],
            late.observer_velocity_rms[0],
            late.observer_velocity_rms[1],
            elapsed.as_secs_f64() * 1e3
        );
    }
}
