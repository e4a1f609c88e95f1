//! Closed-loop simulation of a baseline on a scenario, with traces and the
//! metrics of docs/model.md §13: the paper's experiment.
//!
//! It runs the kernel of [`crate::tick`], the same one every environment of
//! [`crate::VecEnv`] runs, so a residual environment with zero actions
//! reproduces it bit for bit.

use hydroarm_control::{Baseline, BaselineConfig, GainLanes};
use hydroarm_numerics::Mask;
use hydroarm_plant::{Model, Plant, PlantParams, State};
use hydroarm_scenario::{
    stream_rng, NoiseGenerator, Scenario, ScenarioConfig, ScenarioLanes, ScenarioRng,
};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::error::{check, invalid, Result};
use crate::metrics::{Metrics, MetricsAccumulator};
use crate::recovery::RecoveryConfig;
use crate::tick::{
    check_loop_fields, final_record, tick, Block, BlockRecord, Drive, Lane, LoopSettings,
    TickRecord,
};

/// One closed-loop run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvaluateConfig {
    /// The controller (its nominal model included).
    pub baseline: BaselineConfig,
    /// Reference and disturbance.
    pub scenario: ScenarioConfig,
    /// The generator of every Ornstein–Uhlenbeck term of the scenario
    /// (docs/model.md §8); unset (the default), each term keeps its own.
    pub ou_generator: Option<NoiseGenerator>,
    /// The true plant.
    pub plant: PlantParams,
    /// Control period (s).
    pub dt_ctrl: f64,
    /// RK4 steps per control period.
    pub n_sub: u32,
    /// Length of the run (s).
    pub duration: f64,
    /// Seed of the scenario's and the sensor noise's random stream.
    pub seed: u64,
    /// Standard deviation of the sensor noise on θ (rad).
    pub sensor_noise: f64,
    /// The generator of the sensor noise's Gaussian draws (docs/model.md §8).
    pub sensor_noise_generator: NoiseGenerator,
    /// Initial state `[θ1, θ2, θ̇1, θ̇2]`.
    pub initial_state: [f64; 4],
    /// Evaluate the disturbance at the RK4 stage times (smooth disturbances
    /// only) instead of holding it over each control period.
    pub continuous_disturbance: bool,
    /// When an impulse counts as recovered from (docs/model.md §13).
    pub recovery: RecoveryConfig,
    /// Per-joint values of the baseline's parameters by key (`law.k1`,
    /// `observer.k3`, …; docs/model.md §12.1) over those of `baseline`, as an
    /// environment takes them per lane.
    pub controller: std::collections::BTreeMap<String, [f64; 2]>,
}

impl Default for EvaluateConfig {
    fn default() -> Self {
        Self {
            baseline: BaselineConfig::default(),
            scenario: ScenarioConfig::paper(),
            ou_generator: None,
            plant: PlantParams::default(),
            dt_ctrl: 1e-4,
            n_sub: 1,
            duration: 20.0,
            seed: 0,
            sensor_noise: 0.0,
            sensor_noise_generator: NoiseGenerator::default(),
            initial_state: [0.0; 4],
            continuous_disturbance: false,
            recovery: RecoveryConfig::default(),
            controller: Default::default(),
        }
    }
}

impl EvaluateConfig {
    /// Number of control periods; the run has `ticks() + 1` samples, `t = T` included.
    pub fn ticks(&self) -> u64 {
        (self.duration / self.dt_ctrl).round() as u64
    }

    /// The scenario, its Ornstein–Uhlenbeck terms drawing from
    /// `ou_generator` where that is set.
    pub fn scenario(&self) -> ScenarioConfig {
        match self.ou_generator {
            Some(generator) => self.scenario.clone().with_noise_generator(generator),
            None => self.scenario.clone(),
        }
    }

    /// Checks the run's own fields (the parts are checked when built).
    pub fn validate(&self) -> Result<()> {
        check_loop_fields(self.dt_ctrl, self.n_sub, self.sensor_noise)?;
        check(
            "duration",
            self.duration,
            self.duration > 0.0,
            "must be positive",
        )?;
        if self.ticks() > 100_000_000 {
            return Err(invalid(
                "duration",
                self.duration,
                "needs more than 1e8 control ticks",
            ));
        }
        for (i, v) in self.initial_state.iter().enumerate() {
            check(&format!("initial_state[{i}]"), *v, true, "")?;
        }
        self.recovery.validate()
    }
}

/// Named per-tick traces of one run; vector quantities are stored row-major,
/// two values (joint 1, joint 2) per tick.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Traces {
    /// Control period of the run (s).
    pub dt_ctrl: f64,
    /// `t_k` (s).
    pub t: Vec<f64>,
    /// The vector traces of [`TRACE_NAMES`], one after the other, each with
    /// room for the same number of samples ([`Traces::room`]), of which the
    /// first `len` are recorded ([`Traces::get`], [`Traces::columns`]); the
    /// room is `len` once the run is finished, so equal traces compare equal.
    values: Vec<f64>,
    /// The sample index of every impulse event's first tick (repeated if
    /// several start at one tick), increasing.
    pub onsets: Vec<usize>,
    /// The recovery rule of [`Traces::metrics`].
    pub recovery: RecoveryConfig,
}

/// Names of the vector traces, in [`Traces::columns`] order.
pub const TRACE_NAMES: [&str; 13] = [
    "theta",
    "theta_dot",
    "theta_d",
    "theta_d_dot",
    "theta_d_ddot",
    "xhat1",
    "xhat2",
    "xhat3",
    "x3",
    "d",
    "tau_w",
    "tau",
    "current",
];

/// `len` zeros, in memory that the kernel may back with transparent huge
/// pages (on Linux, where `madvise` asks for them) when it holds at most
/// [`HUGE_PAGE_TRACES`] bytes. A 20 s paper run records 42 MB of them:
/// faulted in 4 KiB at a time, they cost about a fifth of the run
/// (docs/model.md §6.3).
fn zeroed_in_huge_pages(len: usize) -> Vec<f64> {
    // `vec![0.0; n]` asks the allocator for zeroed memory: a large block is
    // mapped afresh and not yet touched, so the advice comes before any fault.
    let v = vec![0.0; len];
    #[cfg(target_os = "linux")]
    if std::mem::size_of_val(v.as_slice()) <= HUGE_PAGE_TRACES {
        advise_huge_pages(&v);
    }
    v
}

/// The largest traces (bytes) asked to live in huge pages: about 32 s at
/// the default 10 kHz (208 bytes per tick). Beyond, the kernel's clearing
/// of fresh huge pages outweighed the faults they save on the test machine
/// (docs/model.md §6.3).
#[cfg(target_os = "linux")]
const HUGE_PAGE_TRACES: usize = 64 << 20;

/// A transparent huge page on x86-64 and most 64-bit Linux targets (bytes).
#[cfg(any(target_os = "linux", test))]
const HUGE_PAGE: usize = 2 << 20;

/// The whole huge pages inside the `bytes` from address `start`, as
/// `(first, end)` addresses, if there are at least two.
#[cfg(any(target_os = "linux", test))]
fn huge_page_range(start: usize, bytes: usize) -> Option<(usize, usize)> {
    let first = start.next_multiple_of(HUGE_PAGE);
    let end = (start + bytes) / HUGE_PAGE * HUGE_PAGE;
    (end >= first + 2 * HUGE_PAGE).then_some((first, end))
}

/// Asks for huge pages over the whole huge pages inside `v`
/// ([`huge_page_range`]); a kernel without them (or with them off) refuses,
/// which changes nothing.
#[cfg(target_os = "linux")]
fn advise_huge_pages(v: &[f64]) {
    let bytes = std::mem::size_of_val(v);
    if let Some((first, end)) = huge_page_range(v.as_ptr() as usize, bytes) {
        // SAFETY: `[first, end)` lies inside `v`'s allocation, and the advice
        // changes how the kernel backs those pages, never what they hold.
        unsafe { libc::madvise(first as *mut libc::c_void, end - first, libc::MADV_HUGEPAGE) };
    }
}

impl Traces {
    /// Room for `n` samples; [`Traces::finish`] trims the traces to the samples pushed.
    fn with_len(n: usize, dt_ctrl: f64, recovery: RecoveryConfig) -> Self {
        Self {
            dt_ctrl,
            t: Vec::with_capacity(n),
            values: zeroed_in_huge_pages(TRACE_NAMES.len() * 2 * n),
            onsets: Vec::new(),
            recovery,
        }
    }

    fn finish(mut self) -> Self {
        self.compact();
        self
    }

    /// Samples each trace has room for in `values`.
    fn room(&self) -> usize {
        self.values.len() / (2 * TRACE_NAMES.len())
    }

    /// Moves each trace down to room for exactly its samples.
    fn compact(&mut self) {
        let (n, room) = (self.t.len(), self.room());
        if room == n {
            return;
        }
        for c in 1..TRACE_NAMES.len() {
            let from = 2 * c * room;
            self.values.copy_within(from..from + 2 * n, 2 * c * n);
        }
        self.values.truncate(TRACE_NAMES.len() * 2 * n);
    }

    /// Keeps the first `n` samples (all of them if there are fewer) and the
    /// impulse events among them.
    pub fn truncate(&mut self, n: usize) {
        self.t.truncate(n);
        self.onsets.retain(|&k| k < self.t.len());
        self.compact();
    }

    fn push(&mut self, r: &TickRecord) {
        for _ in 0..r.onsets {
            // Rare (a few events per run): not worth reserving for.
            self.onsets.push(self.t.len());
        }
        let k = 2 * self.t.len();
        self.t.push(r.t);
        let values = [
            r.state.theta,
            r.state.theta_dot,
            r.reference.theta_d,
            r.reference.theta_d_dot,
            r.reference.theta_d_ddot,
            r.xhat.xhat1,
            r.xhat.xhat2,
            r.xhat.xhat3,
            r.x3,
            r.d,
            r.tau_w,
            r.tau,
            Vector2::from(r.current.velocity),
        ];
        // The traces are sized once (`with_len`); this writes in place.
        let room = self.room();
        for (trace, v) in self.values.chunks_exact_mut(2 * room).zip(values) {
            trace[k] = v[0];
            trace[k + 1] = v[1];
        }
    }

    /// The trace called `name`.
    pub fn get(&self, name: &str) -> Option<&[f64]> {
        let c = TRACE_NAMES.iter().position(|&n| n == name)?;
        Some(self.trace(c))
    }

    /// The samples of trace `c` of [`TRACE_NAMES`].
    fn trace(&self, c: usize) -> &[f64] {
        let from = 2 * c * self.room();
        &self.values[from..from + 2 * self.len()]
    }

    /// Every vector trace with its name, in [`TRACE_NAMES`] order.
    pub fn columns(&self) -> impl Iterator<Item = (&'static str, &[f64])> + '_ {
        TRACE_NAMES
            .iter()
            .enumerate()
            .map(|(c, &name)| (name, self.trace(c)))
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The metrics over the samples with `t ≥ t0` (up to rounding of `t0` to
    /// a tick); the recovery time covers the impulses with onset among them.
    pub fn metrics(&self, t0: f64) -> Metrics {
        let first = ((t0 / self.dt_ctrl).ceil().max(0.0) as usize).min(self.len());
        let col = |name| self.get(name).expect("every trace is recorded");
        let (theta, theta_dot, theta_d) = (col("theta"), col("theta_dot"), col("theta_d"));
        let (xhat1, xhat2, xhat3, x3, tau) = (
            col("xhat1"),
            col("xhat2"),
            col("xhat3"),
            col("x3"),
            col("tau"),
        );
        let rule = self.recovery.rule(self.dt_ctrl);
        let mut onsets = self.onsets.iter().skip_while(|&&i| i < first).peekable();
        let mut acc = MetricsAccumulator::default();
        for k in first..self.len() {
            let mut count = 0;
            while onsets.next_if_eq(&&k).is_some() {
                count += 1;
            }
            let pair = |v: &[f64]| [v[2 * k], v[2 * k + 1]];
            let diff = |a: &[f64], b: &[f64]| [a[2 * k] - b[2 * k], a[2 * k + 1] - b[2 * k + 1]];
            acc.add(
                &crate::metrics::Sample {
                    tracking: diff(theta_d, theta),
                    observer_angle: diff(xhat1, theta),
                    observer_velocity: diff(xhat2, theta_dot),
                    observer_disturbance: diff(xhat3, x3),
                    tau: pair(tau),
                    theta_dot: pair(theta_dot),
                    onsets: count,
                },
                self.dt_ctrl,
                &rule,
            );
        }
        acc.finish()
    }
}

/// The outcome of [`evaluate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// Every tick's record.
    pub traces: Traces,
    /// Whether the run stopped early because its state stopped being finite.
    pub diverged: bool,
}

/// Runs one closed loop of a baseline for `config.duration` and records every tick.
pub fn evaluate(config: &EvaluateConfig) -> Result<Evaluation> {
    config.validate()?;
    let baseline = Baseline::new(config.baseline)?;
    let plant = Plant::new(config.plant)?;
    let mut rng = stream_rng(config.seed, 0);
    let mut scenario = Scenario::new(&config.scenario(), config.duration, &mut rng)?;
    let settings = LoopSettings::new(
        config.dt_ctrl,
        config.n_sub,
        config.sensor_noise,
        config.sensor_noise_generator,
        config.continuous_disturbance,
        &scenario,
    )?;
    let ticks = config.ticks();
    let mut traces = Traces::with_len(ticks as usize + 1, config.dt_ctrl, config.recovery);
    let model = *plant.model();
    let lane = Lane::start(State::from_array(config.initial_state), &settings, &mut rng);
    let mut block = Block::<1>::gather(&[lane]);
    let drive = Drive::baseline();
    let values: Vec<(String, [f64; 2])> = config.controller.clone().into_iter().collect();
    let gains = crate::schedule::with_values(baseline.gains(), &baseline, &values, "controller")?;
    let gains = GainLanes::splat(&gains);
    let mut run = Run {
        baseline: &baseline,
        gains: &gains,
        model: &model,
        drive: &drive,
        scenario: &mut scenario,
        rng: &mut rng,
        block: &mut block,
        traces: &mut traces,
    };
    // The paper's loop compiled with its flags known (the same bits).
    let finite = match settings.held_still() {
        Some(still) => run.ticks(&still, ticks),
        None => run.ticks(&settings, ticks),
    };
    if !finite {
        return Ok(Evaluation {
            traces: traces.finish(),
            diverged: true,
        });
    }
    traces.push(&final_record(
        &settings,
        &baseline,
        &gains,
        &model,
        &mut scenario,
        &drive,
        &block,
    ));
    Ok(Evaluation {
        traces: traces.finish(),
        diverged: false,
    })
}

/// What the ticks of [`evaluate`] read and write.
struct Run<'a> {
    baseline: &'a Baseline,
    gains: &'a GainLanes<1>,
    model: &'a Model<1>,
    drive: &'a Drive<1>,
    scenario: &'a mut Scenario,
    rng: &'a mut ScenarioRng,
    block: &'a mut Block<1>,
    traces: &'a mut Traces,
}

impl Run<'_> {
    /// `ticks` ticks, each pushed to the traces; false as soon as one is not
    /// finite (that tick is pushed too).
    #[inline(always)]
    fn ticks(&mut self, settings: &LoopSettings, ticks: u64) -> bool {
        let mut record = BlockRecord::default();
        let mut lanes = ScenarioLanes::new(std::slice::from_ref(&*self.scenario));
        for _ in 0..ticks {
            tick(
                settings,
                self.baseline,
                self.gains,
                self.model,
                std::slice::from_mut(&mut *self.scenario),
                &mut lanes,
                std::slice::from_mut(&mut *self.rng),
                self.drive,
                Mask::splat(true),
                self.block,
                &mut record,
                None,
            );
            self.traces.push(&record.lane(0));
            if !record.finite.0[0] {
                return false;
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hydroarm_control::ObserverParams;
    use hydroarm_scenario::{DisturbanceConfig, ImpulsesConfig};

    #[test]
    fn ou_generator_sets_the_scenarios_noise_and_the_environments() {
        let tracking = ScenarioConfig::random_tracking();
        let unset = EvaluateConfig {
            scenario: tracking.clone(),
            ..Default::default()
        };
        assert_eq!(unset.scenario(), tracking);
        let chacha8 = EvaluateConfig {
            ou_generator: Some(NoiseGenerator::Chacha8),
            ..unset.clone()
        };
        let want = tracking
            .clone()
            .with_noise_generator(NoiseGenerator::Chacha8);
        assert_eq!(chacha8.scenario(), want);
        assert_ne!(chacha8.scenario(), unset.scenario());
        // The environment's configuration applies it the same way.
        let env = crate::EnvConfig {
            ou_generator: Some(NoiseGenerator::Chacha8),
            ..Default::default()
        };
        assert_eq!(env.scenario(), want);
        assert_eq!(crate::EnvConfig::default().scenario(), tracking);
    }

    #[test]
    fn a_diverging_run_stops_with_a_flag_and_trimmed_finite_traces() {
        // Observer gains at the top of their domain make the unlimited
        // baseline blow up: the state overflows within the first ticks.
        let config = EvaluateConfig {
            baseline: BaselineConfig {
                limited: false,
                observer_params: ObserverParams {
                    k1: 1e6,
                    k2: 1e10,
                    k3: 1e14,
                    ..Default::default()
                },
                ..Default::default()
            },
            duration: 5.0,
            ..Default::default()
        };
        let out = evaluate(&config).unwrap();
        assert!(out.diverged);
        let n = out.traces.len();
        assert!(n < 50_001, "stopped early: {n} samples");
        for (name, column) in out.traces.columns() {
            assert_eq!(column.len(), 2 * n, "{name}");
        }
        let theta = out.traces.get("theta").unwrap();
        assert!(theta.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn truncated_traces_keep_each_trace_s_first_samples_and_their_onsets() {
        let config = EvaluateConfig {
            scenario: ScenarioConfig {
                disturbance: DisturbanceConfig::Sum {
                    terms: vec![
                        DisturbanceConfig::Paper {},
                        DisturbanceConfig::Impulses(ImpulsesConfig {
                            rate: 200.0,
                            ..Default::default()
                        }),
                    ],
                },
                ..ScenarioConfig::paper()
            },
            duration: 0.05,
            seed: 3,
            ..Default::default()
        };
        let full = evaluate(&config).unwrap().traces;
        assert_eq!(full.len(), 501);
        let cut = 200;
        assert!(full.onsets.iter().any(|&k| k < cut) && full.onsets.iter().any(|&k| k >= cut));
        let mut short = full.clone();
        short.truncate(cut);
        assert_eq!(short.len(), cut);
        assert_eq!(short.t, full.t[..cut]);
        let kept: Vec<usize> = full.onsets.iter().copied().filter(|&k| k < cut).collect();
        assert_eq!(short.onsets, kept);
        let names: Vec<&str> = short.columns().map(|(name, _)| name).collect();
        assert_eq!(names, TRACE_NAMES);
        for (name, column) in short.columns() {
            let whole = full.get(name).unwrap();
            assert_eq!(column, &whole[..2 * cut], "{name}");
            assert_eq!(short.get(name), Some(column));
        }
        // Each trace holds its own quantity, not a neighbour's.
        assert_ne!(short.get("theta"), short.get("theta_dot"));
        assert_eq!(short.get("unknown"), None);
        // Cut to the same samples, two traces compare equal; more samples than
        // there are change nothing.
        let mut again = full.clone();
        again.truncate(cut + 100);
        again.truncate(cut);
        assert_eq!(again, short);
        let mut same = full.clone();
        same.truncate(10 * full.len());
        assert_eq!(same, full);
    }

    #[test]
    fn huge_page_ranges_are_whole_pages_inside_the_block() {
        const H: usize = HUGE_PAGE;
        // Aligned at both ends: all of it.
        assert_eq!(huge_page_range(4 * H, 3 * H), Some((4 * H, 7 * H)));
        // A block starting 16 bytes into a page loses that page and the
        // partial one at its end.
        let start = 4 * H + 16;
        assert_eq!(huge_page_range(start, 5 * H), Some((5 * H, 9 * H)));
        for (start, bytes) in [(start, 5 * H), (H + 4096, 40 * H + 123)] {
            let (first, end) = huge_page_range(start, bytes).unwrap();
            assert!(first >= start && end <= start + bytes);
            assert_eq!((first % H, end % H), (0, 0));
            assert!(first - start < H && start + bytes - end < H);
        }
        // Fewer than two whole pages inside: none.
        assert_eq!(huge_page_range(4 * H + 16, 3 * H - 32), None);
        assert_eq!(huge_page_range(4 * H + 16, 3 * H), Some((5 * H, 7 * H)));
        assert_eq!(huge_page_range(0, 2 * H - 1), None);
        assert_eq!(huge_page_range(0, 2 * H), Some((0, 2 * H)));
    }
}
