//! Times the parts of the batched kernel on one block of 8 lanes, on each
//! instruction set this CPU has: the plant's RK4 step, the controller
//! (observer, law, limiter, observer step), a whole tick with its scenario
//! sampling, and the scenario sampling alone.
//! `cargo run --release -p hydroarm-env --example kernel_parts`

use hydroarm_control::{Baseline, GainLanes, ObserverLanes};
use hydroarm_env::tick::{tick, Block, Drive, LoopSettings};
use hydroarm_env::InstructionSet;
use hydroarm_numerics::{Lanes, Mask};
use hydroarm_plant::{Model, Plant, PlantParams, State, StateLanes};
use hydroarm_scenario::{stream_rng, Scenario, ScenarioConfig, ScenarioRng};
use std::hint::black_box;
use std::time::Instant;

const L: usize = 8;

/// A part, run on the given instruction set.
type Part<'p> = &'p dyn Fn(InstructionSet, &mut Parts<'_>, usize);

/// What one timing loop needs.
struct Parts<'a> {
    model: &'a Model<L>,
    baseline: &'a Baseline,
    settings: &'a LoopSettings,
    scenarios: Vec<Scenario>,
    rngs: Vec<ScenarioRng>,
}

#[inline(always)]
fn plant_steps(p: &mut Parts<'_>, n: usize) {
    let mut s = StateLanes::<L>::from_fn(|l| State::from_array([0.1 * l as f64, 0.2, 0.5, -0.3]));
    let tau = [Lanes::splat(1.0), Lanes::splat(0.5)];
    for _ in 0..n {
        s = black_box(p.model.rk4(&s, [tau; 3], &tau, 1e-4).0);
    }
}

#[inline(always)]
fn controls(p: &mut Parts<'_>, n: usize) {
    let b = p.baseline;
    let mut x = ObserverLanes::<L>::default();
    let y = [Lanes::from_fn(|l| 0.1 * l as f64), Lanes::splat(0.2)];
    let r = [
        [Lanes::splat(0.3); 2],
        [Lanes::splat(0.1); 2],
        [Lanes::splat(-0.2); 2],
    ];
    let g = GainLanes::splat(b.gains());
    for k in 0..n {
        let c = b.command_lanes(&g, &x, &y, &r);
        let tau = b.limit_lanes(&g, &c.tau_w, Lanes::splat(k as f64 * 1e-4));
        x = black_box(b.observe_lanes(&g, &x, &c, &tau, 1e-4));
    }
}

#[inline(always)]
fn ticks(p: &mut Parts<'_>, n: usize) {
    let mut block = Block::<L>::default();
    let drive = Drive::baseline();
    let gains = GainLanes::splat(p.baseline.gains());
    for _ in 0..n {
        black_box(tick(
            p.settings,
            p.baseline,
            &gains,
            p.model,
            &mut p.scenarios,
            &mut p.rngs,
            &drive,
            Mask::splat(true),
            &mut block,
        ));
    }
}

/// `$part` compiled for the build target's baseline and for each instruction
/// set of [`hydroarm_numerics::instruction_sets!`], dispatched by an [`InstructionSet`].
macro_rules! per_instruction_set {
    ($part:ident) => {
        hydroarm_numerics::instruction_sets!(dispatch_part, $part)
    };
}

/// The dispatching closure of [`per_instruction_set!`].
macro_rules! dispatch_part {
    ([$part:ident] $($name:ident => [$($feature:tt),*];)*) => {
        move |isa: InstructionSet, p: &mut Parts<'_>, n: usize| {
            match isa {
                $(InstructionSet::$name => {
                    hydroarm_numerics::with_features!([$($feature),*]
                        fn compiled(p: &mut Parts<'_>, n: usize) {
                            $part(p, n)
                        }
                    );
                    // SAFETY: only called for instruction sets the CPU supports.
                    #[cfg(target_arch = "x86_64")]
                    return unsafe { compiled(p, n) };
                })*
                _ => {}
            }
            $part(p, n)
        }
    };
}

fn main() {
    let plant = Plant::new(PlantParams::default()).unwrap();
    let model = Model::<L>::gather(&[plant]);
    let baseline = Baseline::from_name("fteso-gftsmc").unwrap();
    let n = 200_000;
    let isas: Vec<InstructionSet> = InstructionSet::ALL[1..]
        .iter()
        .copied()
        .filter(|isa| isa.is_supported())
        .collect();
    for (scenario, config) in [
        ("paper", ScenarioConfig::paper()),
        ("random", ScenarioConfig::random_tracking()),
    ] {
        let mut rng = stream_rng(0, 0);
        let scenarios: Vec<Scenario> = (0..L)
            .map(|_| Scenario::new(&config, 100.0, &mut rng).unwrap())
            .collect();
        let settings = LoopSettings::new(1e-4, 1, 0.0, false, &scenarios[0]).unwrap();
        let rngs: Vec<ScenarioRng> = (0..L as u64).map(|i| stream_rng(1, i)).collect();
        let fresh = || Parts {
            model: &model,
            baseline: &baseline,
            settings: &settings,
            scenarios: scenarios.clone(),
            rngs: rngs.clone(),
        };
        let report = |name: &str, t: Instant| {
            let ns = t.elapsed().as_secs_f64() * 1e9 / (n * L) as f64;
            println!("{name:>28}: {ns:6.1} ns per lane");
        };
        let parts: [(&str, Part<'_>); 3] = [
            ("rk4", &per_instruction_set!(plant_steps)),
            ("control", &per_instruction_set!(controls)),
            ("tick", &per_instruction_set!(ticks)),
        ];
        for (part, run) in parts {
            if part != "tick" && scenario != "paper" {
                continue; // the plant and controller parts do not sample the scenario
            }
            for &isa in &isas {
                let t = Instant::now();
                run(isa, &mut fresh(), n);
                report(&format!("{part} {scenario} {}", isa.name()), t);
            }
        }
        let mut p = fresh();
        let t = Instant::now();
        for k in 0..n {
            for s in p.scenarios.iter_mut() {
                black_box(s.sample_reference(k as f64 * 1e-4));
                black_box(s.sample_disturbance(k as f64 * 1e-4));
            }
        }
        report(&format!("scenario {scenario}"), t);
    }
}
