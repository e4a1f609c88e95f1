//! One paper-scenario run, for profilers (`valgrind --tool=callgrind`, `perf`).
//! `cargo run --release -p hydroarm-env --example profile_tick -- [seconds] [baseline]`

use hydroarm_control::BaselineConfig;
use hydroarm_env::{evaluate, EvaluateConfig};

fn main() {
    let mut args = std::env::args().skip(1);
    let duration: f64 = args.next().map_or(20.0, |s| s.parse().expect("seconds"));
    let name = args.next().unwrap_or_else(|| "fteso-gftsmc".to_owned());
    let config = EvaluateConfig {
        baseline: BaselineConfig::from_name(&name).unwrap(),
        duration,
        ..Default::default()
    };
    let start = std::time::Instant::now();
    let out = evaluate(&config).unwrap();
    let ns = start.elapsed().as_secs_f64() * 1e9 / config.ticks() as f64;
    println!(
        "{name}: {} ticks, {ns:.0} ns/tick, mean|e| {:?}",
        config.ticks(),
        out.traces.metrics(0.0).tracking_mean_abs
    );
}
