//! Accounts for the batched kernel's cost per env-tick at the defaults
//! (random spline reference; sines + Ornstein–Uhlenbeck + impulses;
//! FTESO-GFTSMC; metrics and reward), on each instruction set this CPU has.
//! It prints what it measured, then the account of docs/model.md §6.3,
//! whose rows sum to the measured tick.
//!
//! `cargo run --release -p hydroarm-env --example kernel_parts -- [rounds]`
//!
//! Three kinds of rows, each the best of `rounds` (default 3), in ns per lane:
//! - each part alone, in a loop over one block of [`BLOCK`] lanes (the
//!   vector environment's); the controller and the RK4 step in one loop
//!   also on 4, 8 and 32 lanes and on a block of 16 stepped 4 lanes at a
//!   time (docs/model.md §6.3, "Narrower blocks");
//! - the tick ([`tick`]) of such a block, with the scenario's parts
//!   added one at a time: each row is what its part adds in context;
//! - the vector environment's step at `N = 1024`, one thread, at
//!   `frame_skip` 100 (the defaults, as `profile_vec`) and 1. Its cost per
//!   tick is `a + b / frame_skip`: `a` is the block loop's cost per tick,
//!   `b` the per-step work (reset check, gather, scatter, observation,
//!   reward) per env-step.

use hydroarm_control::{Baseline, GainLanes, ObserverLanes};
use hydroarm_env::tick::{tick, Block, BlockRecord, Drive, Lane, LoopSettings, BLOCK};
use hydroarm_env::{
    Buffers, Control, EnvConfig, InstructionSet, MetricsAccumulator, MetricsLanes, RecoveryConfig,
    SampleLanes, VecEnv,
};
use hydroarm_numerics::{Lanes, Mask, Pair};
use hydroarm_plant::{Model, Plant, PlantParams, State, StateLanes};
use hydroarm_scenario::{
    stream_rng, DisturbanceConfig, NoiseGenerator, ReferenceConfig, Scenario, ScenarioConfig,
    ScenarioLanes, ScenarioRng,
};
use std::hint::black_box;
use std::time::Instant;

const L: usize = BLOCK;
/// Iterations of each loop over one block.
const ITERATIONS: usize = 100_000;
const DT: f64 = 1e-4;

/// What one timing loop needs.
struct Parts<'a> {
    model: &'a Model<L>,
    baseline: &'a Baseline,
    settings: &'a LoopSettings,
    scenarios: Vec<Scenario>,
    rngs: Vec<ScenarioRng>,
}

/// A part, run on the given instruction set for `n` iterations.
type Part = fn(InstructionSet, &mut Parts<'_>, usize);

/// The plant parts' starting states: each lane's arm at its own angle, moving.
fn moving_arms<const W: usize>() -> StateLanes<W> {
    StateLanes::from_fn(|l| State::from_array([0.1 * l as f64, 0.2, 0.5, -0.3]))
}

#[inline(always)]
fn plant_steps(p: &mut Parts<'_>, n: usize) {
    let mut s = moving_arms::<L>();
    let tau = [Lanes::splat(1.0), Lanes::splat(0.5)];
    for _ in 0..n {
        s = black_box(p.model.rk4(&s, [tau; 3], &tau, DT).0);
    }
}

#[inline(always)]
fn controls(p: &mut Parts<'_>, n: usize) {
    let b = p.baseline;
    let mut x = ObserverLanes::<L>::default();
    let g = GainLanes::splat(b.gains());
    for k in 0..n {
        x = black_box(control_phase(b, &g, &x, k).0);
    }
}

/// Every lane of the block at the same `t`: the tick's own sampling
/// ([`ScenarioLanes`]).
#[inline(always)]
fn references(p: &mut Parts<'_>, n: usize) {
    let mut lanes = ScenarioLanes::<L>::new(&p.scenarios);
    let mut out = [[Lanes::splat(0.0); 2]; 3];
    for k in 0..n {
        let t = Lanes::splat(k as f64 * DT);
        lanes
            .reference
            .sample(&p.scenarios, t, Mask::splat(true), &mut out);
        black_box(&out);
    }
}

/// As [`references`], the disturbance and its impulse onsets.
#[inline(always)]
fn disturbances(p: &mut Parts<'_>, n: usize) {
    let mut lanes = ScenarioLanes::<L>::new(&p.scenarios);
    let mut d = [Lanes::splat(0.0); 2];
    let mut onsets = [0; L];
    for k in 0..n {
        let (after, t) = ((k as f64 - 1.0) * DT, k as f64 * DT);
        lanes.disturbance.sample(
            &mut p.scenarios,
            Lanes::splat(t),
            Lanes::splat(after),
            Mask::splat(true),
            &mut d,
            &mut onsets,
        );
        black_box((&d, &onsets));
    }
}

#[inline(always)]
fn metrics(p: &mut Parts<'_>, n: usize) {
    let rule = RecoveryConfig::default().rule(DT);
    let mut acc = MetricsLanes::<L>::default();
    let mut accumulators = [MetricsAccumulator::default(); L];
    let mut pending = MetricsLanes::<L>::pending(&accumulators);
    let v = |x: f64| [Lanes::from_fn(|l| x + 1e-3 * l as f64), Lanes::splat(-x)];
    let sample = SampleLanes {
        tracking: v(1e-3),
        observer_angle: v(1e-4),
        observer_velocity: v(1e-2),
        observer_disturbance: v(0.3),
        tau: v(4.0),
        theta_dot: v(0.5),
        onsets: [0; L],
    };
    let _ = p;
    for _ in 0..n {
        acc.add(
            black_box(&sample),
            DT,
            &rule,
            Mask::splat(true),
            &mut pending,
            &mut accumulators,
        );
    }
    black_box((acc, accumulators));
}

/// What a step of the vector environment does around its ticks for one
/// block: gather its plants, states and metric sums, and scatter them back.
#[inline(always)]
fn gathers(p: &mut Parts<'_>, n: usize) {
    let plants = [Plant::new(PlantParams::default()).unwrap(); L];
    let mut lanes = [Lane::default(); L];
    let mut sums = [MetricsAccumulator::default(); L];
    let _ = p;
    for _ in 0..n {
        let model = black_box(Model::<L>::gather(black_box(&plants)));
        let block = black_box(Block::<L>::gather(black_box(&lanes)));
        let acc = black_box(MetricsLanes::<L>::gather(black_box(&sums)));
        for (l, lane) in lanes.iter_mut().enumerate() {
            *lane = block.lane(l);
        }
        acc.scatter(&mut sums);
        black_box((&model, &lanes, &sums));
    }
}

#[inline(always)]
fn ticks(p: &mut Parts<'_>, n: usize) {
    let mut block = Block::<L>::default();
    let drive = Drive::baseline();
    let gains = GainLanes::splat(p.baseline.gains());
    let mut record = BlockRecord::default();
    let mut lanes = ScenarioLanes::new(&p.scenarios);
    for _ in 0..n {
        tick(
            p.settings,
            p.baseline,
            &gains,
            p.model,
            &mut p.scenarios,
            &mut lanes,
            &mut p.rngs,
            &drive,
            Mask::splat(true),
            &mut block,
            &mut record,
            None,
        );
        black_box(&record);
    }
}

/// One tick of the controller at fixed measurements and reference: the
/// observer's new estimates and the applied torque.
#[inline(always)]
fn control_phase<const W: usize>(
    b: &Baseline,
    g: &GainLanes<W>,
    x: &ObserverLanes<W>,
    k: usize,
) -> (ObserverLanes<W>, [Lanes<W>; 2]) {
    let y = [Lanes::from_fn(|l| 0.1 * l as f64), Lanes::splat(0.2)];
    let r = [
        [Lanes::splat(0.3); 2],
        [Lanes::splat(0.1); 2],
        [Lanes::splat(-0.2); 2],
    ];
    let c = b.command_lanes(g, x, &y, &r);
    let tau = b.limit_lanes(g, &c.tau_w, Lanes::splat(k as f64 * DT));
    (b.observe_lanes(g, x, &c, &tau, DT), tau)
}

/// [`controls`] and [`plant_steps`] in one loop, the plant driven by the
/// controller's torque: whether the two parts cost more together.
#[inline(always)]
fn both(p: &mut Parts<'_>, n: usize) {
    let b = p.baseline;
    let g = GainLanes::splat(b.gains());
    let mut x = ObserverLanes::<L>::default();
    let mut s = moving_arms::<L>();
    for k in 0..n {
        let (nx, tau) = control_phase(b, &g, &x, k);
        x = black_box(nx);
        s = black_box(p.model.rk4(&s, [tau; 3], &tau, DT).0);
    }
}

/// [`both`] on `W` lanes, for `n · L / W` iterations so that the row is per
/// lane as the others are: what the block's width does to the two parts.
#[inline(always)]
fn both_on<const W: usize>(p: &mut Parts<'_>, n: usize) {
    let b = p.baseline;
    let g = GainLanes::<W>::splat(b.gains());
    let model = Model::<W>::gather(&[Plant::new(PlantParams::default()).unwrap(); W]);
    let mut x = ObserverLanes::<W>::default();
    let mut s = moving_arms::<W>();
    for k in 0..n * L / W {
        let (nx, tau) = control_phase(b, &g, &x, k);
        x = black_box(nx);
        s = black_box(model.rk4(&s, [tau; 3], &tau, DT).0);
    }
}

#[inline(always)]
fn both_on_4(p: &mut Parts<'_>, n: usize) {
    both_on::<4>(p, n);
}

#[inline(always)]
fn both_on_8(p: &mut Parts<'_>, n: usize) {
    both_on::<8>(p, n);
}

#[inline(always)]
fn both_on_32(p: &mut Parts<'_>, n: usize) {
    both_on::<32>(p, n);
}

/// Lanes `Q·q ..` of `pair`.
#[inline(always)]
fn quarter(pair: &Pair<L>, q: usize) -> Pair<Q> {
    pair.map(|v| Lanes(std::array::from_fn(|l| v.0[Q * q + l])))
}

/// Writes `part` into lanes `Q·q ..` of `pair`.
#[inline(always)]
fn put_quarter(pair: &mut Pair<L>, part: &Pair<Q>, q: usize) {
    for (v, p) in pair.iter_mut().zip(part) {
        v.0[Q * q..Q * (q + 1)].copy_from_slice(&p.0);
    }
}

/// Lanes of the quarters of [`both_by_quarters`].
const Q: usize = 4;

/// [`both`] on a block of `L` lanes stepped `Q` lanes at a time: each
/// quarter's state and estimates copied into `Q`-lane values, stepped, and
/// copied back, tick after tick.
#[inline(always)]
fn both_by_quarters(p: &mut Parts<'_>, n: usize) {
    let b = p.baseline;
    let g = GainLanes::<Q>::splat(b.gains());
    let model = Model::<Q>::gather(&[Plant::new(PlantParams::default()).unwrap(); Q]);
    let mut x = ObserverLanes::<L>::default();
    let mut s = moving_arms::<L>();
    for k in 0..n {
        for q in 0..L / Q {
            let xq = ObserverLanes {
                xhat1: quarter(&x.xhat1, q),
                xhat2: quarter(&x.xhat2, q),
                xhat3: quarter(&x.xhat3, q),
                integral: quarter(&x.integral, q),
            };
            let sq = StateLanes {
                theta: quarter(&s.theta, q),
                theta_dot: quarter(&s.theta_dot, q),
            };
            let (nx, tau) = control_phase(b, &g, &xq, k);
            let ns = model.rk4(&sq, [tau; 3], &tau, DT).0;
            put_quarter(&mut x.xhat1, &nx.xhat1, q);
            put_quarter(&mut x.xhat2, &nx.xhat2, q);
            put_quarter(&mut x.xhat3, &nx.xhat3, q);
            put_quarter(&mut x.integral, &nx.integral, q);
            put_quarter(&mut s.theta, &ns.theta, q);
            put_quarter(&mut s.theta_dot, &ns.theta_dot, q);
        }
        black_box((&mut x, &mut s));
    }
}

/// `$part` compiled for the build target's baseline and for each instruction
/// set of [`hydroarm_numerics::instruction_sets!`], dispatched by an [`InstructionSet`].
macro_rules! per_instruction_set {
    ($part:ident) => {
        hydroarm_numerics::instruction_sets!(dispatch_part, $part)
    };
}

/// The dispatching function of [`per_instruction_set!`].
macro_rules! dispatch_part {
    ([$part:ident] $($name:ident => [$($feature:tt),*];)*) => {{
        fn run(isa: InstructionSet, p: &mut Parts<'_>, n: usize) {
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
        run as Part
    }};
}

/// The scenario of the defaults with its reference replaced by the paper's
/// when `spline` is false and only the first `terms` of its disturbance.
fn scenario_config(spline: bool, terms: usize) -> ScenarioConfig {
    let defaults = ScenarioConfig::random_tracking();
    let DisturbanceConfig::Sum { terms: all } = defaults.disturbance else {
        unreachable!("the defaults' disturbance is a sum");
    };
    ScenarioConfig {
        reference: if spline {
            defaults.reference
        } else {
            ReferenceConfig::Paper {}
        },
        disturbance: DisturbanceConfig::Sum {
            terms: all[..terms].to_vec(),
        },
        current: defaults.current,
    }
}

/// Nanoseconds per lane of `part` on `isa` in the scenario `config`, best of `rounds`.
fn time_part(part: Part, isa: InstructionSet, config: &ScenarioConfig, rounds: usize) -> f64 {
    let plant = Plant::new(PlantParams::default()).unwrap();
    let model = Model::<L>::gather(&[plant; L]);
    let baseline = Baseline::from_name("fteso-gftsmc").unwrap();
    let mut rng = stream_rng(0, 0);
    let scenarios: Vec<Scenario> = (0..L)
        .map(|_| Scenario::new(config, 100.0, &mut rng).unwrap())
        .collect();
    let settings =
        LoopSettings::new(DT, 1, 0.0, NoiseGenerator::default(), false, &scenarios[0]).unwrap();
    let rngs: Vec<ScenarioRng> = (0..L as u64).map(|i| stream_rng(1, i)).collect();
    (0..rounds)
        .map(|_| {
            let mut p = Parts {
                model: &model,
                baseline: &baseline,
                settings: &settings,
                scenarios: scenarios.clone(),
                rngs: rngs.clone(),
            };
            let t = Instant::now();
            part(isa, &mut p, ITERATIONS);
            t.elapsed().as_secs_f64() * 1e9 / (ITERATIONS * L) as f64
        })
        .fold(f64::INFINITY, f64::min)
}

/// Nanoseconds per env-tick of the vector environment at the defaults
/// (residual control, zero actions, one thread, `N = 1024`), best of `rounds`.
fn time_env(isa: InstructionSet, frame_skip: u32, rounds: usize) -> f64 {
    const N: usize = 1024;
    let config = EnvConfig {
        control: Control::Residual,
        frame_skip,
        num_threads: 1,
        instruction_set: isa,
        ..EnvConfig::default()
    };
    let mut env = VecEnv::new(config, N).unwrap();
    let mut buf = Buffers::for_env(&env);
    env.reset(Some(0), None, None, buf.outputs()).unwrap();
    let actions = vec![0.0; 2 * N];
    // 2,000 ticks per environment and round (2·10⁶ in all), whatever `frame_skip`.
    let steps = (2_000 / frame_skip as usize).max(1);
    (0..rounds)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..steps {
                env.step(&actions, buf.outputs()).unwrap();
            }
            t.elapsed().as_secs_f64() * 1e9 / (N * steps * frame_skip as usize) as f64
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .map_or(3, |s| s.parse().expect("rounds"));
    let isas: Vec<InstructionSet> = InstructionSet::ALL[1..]
        .iter()
        .copied()
        .filter(|isa| isa.is_supported())
        .collect();
    let defaults = scenario_config(true, 3);
    let alone: [(&str, Part, ScenarioConfig); 8] = [
        (
            "RK4 plant step",
            per_instruction_set!(plant_steps),
            defaults.clone(),
        ),
        (
            "observer + law + limiter + observer step",
            per_instruction_set!(controls),
            defaults.clone(),
        ),
        (
            "spline reference",
            per_instruction_set!(references),
            defaults.clone(),
        ),
        (
            "sines",
            per_instruction_set!(disturbances),
            scenario_config(true, 1),
        ),
        (
            "sines + OU",
            per_instruction_set!(disturbances),
            scenario_config(true, 2),
        ),
        (
            "sines + OU + impulses, with onsets",
            per_instruction_set!(disturbances),
            defaults.clone(),
        ),
        (
            "metrics accumulation",
            per_instruction_set!(metrics),
            defaults.clone(),
        ),
        (
            "gather + scatter of plant, state and metrics (per step)",
            per_instruction_set!(gathers),
            defaults.clone(),
        ),
    ];
    let in_tick: [(&str, ScenarioConfig); 5] = [
        ("paper reference, no disturbance", scenario_config(false, 0)),
        ("+ spline reference", scenario_config(true, 0)),
        ("+ sines", scenario_config(true, 1)),
        ("+ OU", scenario_config(true, 2)),
        ("+ impulses (the defaults)", defaults.clone()),
    ];
    // Per instruction set: the measured rows (name, ns), then the account made from them.
    let column = |isa: InstructionSet| -> (Vec<(String, f64)>, [f64; ACCOUNT.len()]) {
        let mut rows: Vec<(String, f64)> = alone
            .iter()
            .map(|(name, part, config)| {
                let ns = time_part(*part, isa, config, rounds);
                (format!("alone: {name}"), ns)
            })
            .collect();
        let fused = time_part(per_instruction_set!(both), isa, &defaults, rounds);
        rows.push((
            "alone: observer + law + limiter, then RK4, in one loop".into(),
            fused,
        ));
        let widths: [(&str, Part); 4] = [
            ("on 4 lanes", per_instruction_set!(both_on_4)),
            ("on 8 lanes", per_instruction_set!(both_on_8)),
            ("on 32 lanes", per_instruction_set!(both_on_32)),
            (
                "by quarters of the block",
                per_instruction_set!(both_by_quarters),
            ),
        ];
        rows.extend(widths.iter().map(|(name, part)| {
            let ns = time_part(*part, isa, &defaults, rounds);
            (format!("alone: the same loop {name}"), ns)
        }));
        let tick: Vec<f64> = in_tick
            .iter()
            .map(|(_, config)| time_part(per_instruction_set!(ticks), isa, config, rounds))
            .collect();
        rows.extend(
            in_tick
                .iter()
                .zip(&tick)
                .map(|((name, _), &ns)| (format!("tick: {name}"), ns)),
        );
        let (t100, t1) = (time_env(isa, 100, rounds), time_env(isa, 1, rounds));
        // t(fs) = a + b / fs.
        let b = (t1 - t100) / (1.0 - 0.01);
        let a = t100 - b / 100.0;
        rows.extend([
            ("vec env: block loop per tick (a)".into(), a),
            ("vec env: per-step work per env-step (b)".into(), b),
            ("vec env: all in at frame_skip 100 (a + b/100)".into(), t100),
        ]);
        let account = [
            fused,
            tick[0] - fused,
            tick[1] - tick[0],
            tick[2] - tick[1],
            tick[3] - tick[2],
            tick[4] - tick[3],
            a - tick[4],
            b / 100.0,
            t100,
        ];
        (rows, account)
    };
    let columns: Vec<_> = isas.iter().map(|&isa| column(isa)).collect();
    let header: Vec<&str> = isas.iter().map(|isa| isa.name()).collect();
    let measured: Vec<(&str, Vec<f64>)> = (0..columns[0].0.len())
        .map(|k| {
            let name = columns[0].0[k].0.as_str();
            (name, columns.iter().map(|c| c.0[k].1).collect())
        })
        .collect();
    print_table("ns per lane, measured", &header, &measured);
    println!();
    let account: Vec<(&str, Vec<f64>)> = ACCOUNT
        .iter()
        .enumerate()
        .map(|(k, &name)| (name, columns.iter().map(|c| c.1[k]).collect()))
        .collect();
    print_table("ns per env-tick, by part", &header, &account);
}

/// The rows of the account of a tick at the defaults, which sum to the last:
/// the controller and plant in one loop, then the differences of the tick
/// rows, the block loop's `a` over the tick, and `b / 100`.
const ACCOUNT: [&str; 9] = [
    "observer + law + limiter + observer step, then the RK4 step",
    "the rest of the tick at the paper scenario",
    "a spline reference instead of the paper's",
    "sines",
    "Ornstein–Uhlenbeck noise",
    "impulses and their onsets",
    "metrics, step totals and divergence checks in the block loop",
    "per-step work, 1/100 of an env-step's",
    "all in, at the defaults",
];

/// Prints a markdown table of named rows, one value per instruction set.
fn print_table(title: &str, header: &[&str], rows: &[(&str, Vec<f64>)]) {
    println!("| {title} | {} |", header.join(" | "));
    println!("|---|{}", "---:|".repeat(header.len()));
    for (name, values) in rows {
        let cells: Vec<String> = values.iter().map(|v| format!("{v:.1}")).collect();
        println!("| {name} | {} |", cells.join(" | "));
    }
}
