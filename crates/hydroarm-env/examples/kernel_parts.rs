//! Times the parts of the batched kernel on one block, per instruction set.
//! `cargo run --release -p hydroarm-env --example kernel_parts`

use hydroarm_control::{Baseline, ObserverLanes};
use hydroarm_env::tick::{tick, Block, Drive, LoopSettings};
use hydroarm_plant::Mask;
use hydroarm_plant::{Lanes, Model, Plant, PlantParams, State, StateLanes};
use hydroarm_scenario::{stream_rng, Scenario, ScenarioConfig, ScenarioRng};
use std::hint::black_box;
use std::time::Instant;

const L: usize = 8;

#[inline(always)]
fn plant_steps(model: &Model<L>, s: &mut StateLanes<L>, n: usize) {
    let tau = [Lanes::splat(1.0), Lanes::splat(0.5)];
    for _ in 0..n {
        let (next, _) = model.rk4(s, [tau; 3], &tau, 1e-4);
        *s = black_box(next);
    }
}

#[inline(always)]
fn controls(b: &Baseline, x: &mut ObserverLanes<L>, n: usize) {
    let y = [Lanes::from_fn(|l| 0.1 * l as f64), Lanes::splat(0.2)];
    let r = [
        [Lanes::splat(0.3); 2],
        [Lanes::splat(0.1); 2],
        [Lanes::splat(-0.2); 2],
    ];
    for k in 0..n {
        let c = b.command_lanes(x, &y, &r);
        let tau = b
            .limiter()
            .apply_lanes(&c.tau_w, Lanes::splat(k as f64 * 1e-4));
        *x = black_box(b.observe_lanes(x, &c, &tau, 1e-4));
    }
}

#[inline(always)]
fn ticks(
    b: &Baseline,
    model: &Model<L>,
    settings: &LoopSettings,
    scenarios: &mut [Scenario],
    rngs: &mut [ScenarioRng],
    n: usize,
) {
    let mut block = Block::<L>::default();
    let drive = Drive::baseline();
    for _ in 0..n {
        black_box(tick(
            settings,
            b,
            model,
            scenarios,
            rngs,
            &drive,
            Mask::splat(true),
            &mut block,
        ));
    }
}

#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
fn ticks_avx512(
    b: &Baseline,
    model: &Model<L>,
    settings: &LoopSettings,
    scenarios: &mut [Scenario],
    rngs: &mut [ScenarioRng],
    n: usize,
) {
    ticks(b, model, settings, scenarios, rngs, n)
}

#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
fn plant_avx512(model: &Model<L>, s: &mut StateLanes<L>, n: usize) {
    plant_steps(model, s, n)
}
#[target_feature(enable = "avx2,fma")]
fn plant_avx2(model: &Model<L>, s: &mut StateLanes<L>, n: usize) {
    plant_steps(model, s, n)
}
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
fn control_avx512(b: &Baseline, x: &mut ObserverLanes<L>, n: usize) {
    controls(b, x, n)
}
#[target_feature(enable = "avx2,fma")]
fn control_avx2(b: &Baseline, x: &mut ObserverLanes<L>, n: usize) {
    controls(b, x, n)
}

fn main() {
    let plant = Plant::new(PlantParams::default()).unwrap();
    let model = Model::<L>::gather(&[plant]);
    let start = StateLanes::<L>::from_fn(|l| State::from_array([0.1 * l as f64, 0.2, 0.5, -0.3]));
    let baseline = Baseline::from_name("fteso-gftsmc").unwrap();
    let n = 200_000;
    let time = |name: &str, f: &dyn Fn()| {
        let t = Instant::now();
        f();
        println!(
            "{name:>16}: {:6.1} ns per lane",
            t.elapsed().as_secs_f64() * 1e9 / (n * L) as f64
        );
    };
    time("rk4 baseline", &|| {
        plant_steps(&model, &mut start.clone(), n)
    });
    time("rk4 avx2", &|| unsafe {
        plant_avx2(&model, &mut start.clone(), n)
    });
    time("rk4 avx512", &|| unsafe {
        plant_avx512(&model, &mut start.clone(), n)
    });
    let x0 = ObserverLanes::<L>::default();
    time("control baseline", &|| {
        controls(&baseline, &mut x0.clone(), n)
    });
    time("control avx2", &|| unsafe {
        control_avx2(&baseline, &mut x0.clone(), n)
    });
    time("control avx512", &|| unsafe {
        control_avx512(&baseline, &mut x0.clone(), n)
    });
    for (name, config) in [
        ("paper", ScenarioConfig::paper()),
        ("random", ScenarioConfig::random_tracking()),
    ] {
        let mut rng = stream_rng(0, 0);
        let scenarios: Vec<Scenario> = (0..L)
            .map(|_| Scenario::new(&config, 100.0, &mut rng).unwrap())
            .collect();
        let settings = LoopSettings::new(1e-4, 1, 0.0, false, &scenarios[0].disturbance).unwrap();
        let rngs: Vec<ScenarioRng> = (0..L as u64).map(|i| stream_rng(1, i)).collect();
        let label = format!("tick {name} avx512");
        time(&label, &|| unsafe {
            ticks_avx512(
                &baseline,
                &model,
                &settings,
                &mut scenarios.clone(),
                &mut rngs.clone(),
                n,
            )
        });
        let label = format!("scenario {name}");
        time(&label, &|| {
            let mut sc = scenarios.clone();
            for k in 0..n {
                for s in sc.iter_mut() {
                    black_box(s.sample_reference(k as f64 * 1e-4));
                    black_box(s.sample_disturbance(k as f64 * 1e-4));
                }
            }
        });
    }
}
