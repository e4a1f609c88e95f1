//! One agent step of a block of environments: `frame_skip` control ticks
//! in vector registers, compiled once per instruction set and dispatched at
//! run time.

use hydroarm_control::{GainLanes, Gains};
use hydroarm_numerics::{Lanes, Mask, Pair};
use hydroarm_plant::Model;
use hydroarm_scenario::{Scenario, ScenarioLanes, ScenarioRng};

use super::batch::Slots;
use super::finish::{finish_step, Divergence, StepTotals};
use super::observation::ObservationLanes;
use super::reset::reset_one;
use super::{Phase, Shared};
use crate::config::{Control, InstructionSet};
use crate::metrics::{MetricsAccumulator, MetricsLanes};
use crate::tick::{tick, Ahead, Block, BlockRecord, Drive, DriveMode, Lane, LoopSettings, BLOCK};

/// Environments at the end of a batch up to which single lanes are stepped
/// instead of a padded block (a block of 8 costs about as much as 3 single lanes).
pub(super) const NARROW_MAX: usize = 2;

/// [`StepTotals`] of a block of `W` lanes.
#[derive(Debug, Clone, Copy)]
struct BlockTotals<const W: usize> {
    abs_e: Pair<W>,
    measured_e: Pair<W>,
    tau_sq: Pair<W>,
    power: Pair<W>,
    last_tau: Pair<W>,
    ticks: [u32; W],
    divergence: [Divergence; W],
}

impl<const W: usize> Default for BlockTotals<W> {
    fn default() -> Self {
        Self {
            abs_e: [Lanes::splat(0.0); 2],
            measured_e: [Lanes::splat(0.0); 2],
            tau_sq: [Lanes::splat(0.0); 2],
            power: [Lanes::splat(0.0); 2],
            last_tau: [Lanes::splat(0.0); 2],
            ticks: [0; W],
            divergence: [Divergence::None; W],
        }
    }
}

impl<const W: usize> BlockTotals<W> {
    fn lane(&self, l: usize) -> StepTotals {
        let v = |p: &Pair<W>| [p[0].0[l], p[1].0[l]];
        StepTotals {
            abs_e: v(&self.abs_e),
            measured_e: v(&self.measured_e),
            tau_sq: v(&self.tau_sq),
            power: v(&self.power),
            ticks: self.ticks[l],
            last_tau: v(&self.last_tau),
            divergence: self.divergence[l],
        }
    }
}

/// What the ticks of a block sample its environments' episodes with, and
/// the state they advance: their scenarios in lanes ([`ScenarioLanes`]: the
/// block's analysis of the scenarios, the spline pieces and impulse holds in
/// use, the sine oscillators), their plants' model, their controller
/// parameters, their closed loops ([`Block`]: plant, observer, measurement,
/// tick) and their episodes' metric sums. The first three are functions of
/// the episodes (the parameters of a gain-scheduling mode are set again at
/// each step from its action), and the scenario lanes leave each agent step
/// equal to the scenarios they sample, so a step from lanes kept since the
/// last gives the bits of one from lanes built afresh (docs/model.md §6.1).
/// Each step also writes its outputs here in place: the observation lanes,
/// and the reference and command its next tick starts from.
///
/// While a block's lanes exist, its closed loops and sums are the
/// episodes', and the environments' own [`Lane`]s and
/// [`MetricsAccumulator`] sums are stale (their recovery state is not: it
/// stays there). They go back to the environments when an episode ends (its
/// own, before it is finished) and when the lanes are dropped ([`drop_kept`],
/// [`step_block`]); reading an environment's state takes them from the
/// lanes ([`kept_lanes`]).
#[derive(Debug)]
pub(super) struct EpisodeLanes<const W: usize> {
    scenario: ScenarioLanes<W>,
    model: Model<W>,
    gains: GainLanes<W>,
    block: Block<W>,
    sums: MetricsLanes<W>,
    /// The next tick's reference and baseline command, computed for the
    /// last step's observation of every lane.
    ahead: Ahead<W>,
    /// Whether `ahead` holds them: not before the first step, not after a
    /// step in which a lane only reset (it has no observation), and never in
    /// a gain-scheduling mode, where each step's action sets the parameters
    /// again.
    ahead_valid: bool,
    /// The last step's observation features.
    observation: ObservationLanes<W>,
}

impl<const W: usize> EpisodeLanes<W> {
    /// Those of environments `range` of `s`.
    fn new(shared: &Shared, s: &Slots<'_>, range: std::ops::Range<usize>) -> Self {
        Self {
            scenario: ScenarioLanes::new(&s.scenarios[range.clone()]),
            model: Model::gather(&s.plants[range.clone()]),
            gains: gain_lanes(shared, &s.active[range.clone()]),
            block: Block::gather(&s.lanes[range.clone()]),
            sums: MetricsLanes::gather(&s.metrics[range]),
            ahead: Ahead::default(),
            ahead_valid: false,
            observation: ObservationLanes::zeros(),
        }
    }

    /// Lane `l`'s closed loop.
    pub(super) fn lane(&self, l: usize) -> Lane {
        self.block.lane(l)
    }

    /// Writes lane `l`'s closed loop and metric sums into its environment's
    /// `lane` and `accumulator` (or copies of them).
    pub(super) fn write_back(
        &self,
        l: usize,
        lane: &mut Lane,
        accumulator: &mut MetricsAccumulator,
    ) {
        *lane = self.lane(l);
        self.sums.scatter_lane(l, accumulator);
    }
}

/// The parameters in use `active` of a block's environments in its first
/// lanes, and the configuration's in the padding lanes.
fn gain_lanes<const W: usize>(shared: &Shared, active: &[Gains]) -> GainLanes<W> {
    let mut gains = GainLanes::<W>::splat(shared.baseline.gains());
    for (l, active) in active.iter().enumerate() {
        gains.set(l, active);
    }
    gains
}

/// The [`EpisodeLanes`] of a full block, kept from one agent step to the
/// next; `None` until the next step builds them, after an environment of
/// the block starts an episode or is restored.
pub(super) type KeptLanes = Option<EpisodeLanes<BLOCK>>;

/// Drops the kept lanes of environment `i`'s block of `kept` (the first
/// entry for the first [`BLOCK`] environments), if it has any, and writes
/// their closed loops and metric sums back into `lanes` and `metrics` (of
/// the same environments as `kept`): its episode is about to change outside
/// the block's step.
pub(super) fn drop_kept(
    kept: &mut [KeptLanes],
    lanes: &mut [Lane],
    metrics: &mut [MetricsAccumulator],
    i: usize,
) {
    let b = i / BLOCK;
    if let Some(kept) = kept.get_mut(b).and_then(Option::take) {
        for l in 0..BLOCK {
            let j = b * BLOCK + l;
            kept.write_back(l, &mut lanes[j], &mut metrics[j]);
        }
    }
}

/// The kept lanes holding environment `i`'s running episode (of the same
/// environments as `kept`), and its lane there, if its block has them.
pub(super) fn kept_lanes(kept: &[KeptLanes], i: usize) -> Option<(&EpisodeLanes<BLOCK>, usize)> {
    kept.get(i / BLOCK)?
        .as_ref()
        .map(|lanes| (lanes, i % BLOCK))
}

/// One agent step of environments `start .. start + n` (`n ≤ W`) of `s`:
/// `frame_skip` control ticks of a block of `W` lanes with each action held.
/// Environments whose episode ended only reset (NEXT_STEP autoreset).
/// `kept`, for a full block, holds its lanes from the step before (if none
/// of its environments has started an episode since) and keeps them for
/// the next.
pub(super) fn step_block<const W: usize>(
    shared: &Shared,
    s: &mut Slots<'_>,
    start: usize,
    n: usize,
    kept: Option<&mut Option<EpisodeLanes<W>>>,
) {
    let Some(step) = BlockStep::<W>::take(shared, s, start, n) else {
        return;
    };
    // A block of `BLOCK` lanes runs lanes kept in memory (a padded one, lanes
    // of this step alone); a narrower one builds its lanes for this step.
    // Each has a function of its own, and so a stack frame of its own: the
    // kept block's, run most, then holds none of the others' lanes.
    match kept {
        Some(kept) => step_kept(shared, s, &step, kept),
        None if W == BLOCK => step_padded(shared, s, &step),
        None => step_narrow(shared, s, &step),
    }
}

/// The environments of a block's agent step and the actions it applies.
struct BlockStep<const W: usize> {
    /// The first environment's index in the slots.
    start: usize,
    /// The block's environments, `start .. start + n`.
    n: usize,
    /// The lanes still in their episode.
    alive: Mask<W>,
    drive: Drive<W>,
}

impl<const W: usize> BlockStep<W> {
    /// The actions of environments `start .. start + n` of `s` as the ticks
    /// apply them, and the lanes still in their episode; the environments
    /// whose episode ended reset instead. `None` if none is in its episode.
    #[inline(always)]
    fn take(shared: &Shared, s: &mut Slots<'_>, start: usize, n: usize) -> Option<Self> {
        let config = &shared.config;
        let scale = match config.control {
            Control::Direct => shared.phi,
            Control::Residual | Control::GainsResidual | Control::Gains => config.residual_scale,
        };
        let (has_torque, dim) = (config.control.has_torque(), shared.action_dim);
        let knobs = 2 * usize::from(has_torque);
        let scheduled = !shared.schedule.is_empty();
        let mut alive = Mask::<W>::splat(false);
        let mut torque = [Lanes::<W>::splat(0.0); 2];
        for l in 0..n {
            let i = start + l;
            s.out.has_final[i] = false;
            if s.phase[i] == Phase::Ended {
                // Its lanes were dropped when its episode ended (or it was
                // restored), before this step builds them again.
                reset_one(shared, s, i);
                continue;
            }
            let a = &s.actions[dim * i..dim * (i + 1)];
            if has_torque {
                for j in 0..2 {
                    torque[j].0[l] = a[j] * scale;
                }
            }
            if scheduled {
                s.active[i] = shared.schedule.apply(&s.gains[i], &a[knobs..]);
            }
            alive.0[l] = true;
        }
        let mode = match config.control {
            Control::Direct => DriveMode::Direct,
            Control::Residual | Control::GainsResidual => DriveMode::Residual,
            Control::Gains => DriveMode::Baseline,
        };
        alive.any().then_some(Self {
            start,
            n,
            alive,
            drive: Drive { mode, torque },
        })
    }

    fn range(&self) -> std::ops::Range<usize> {
        self.start..self.start + self.n
    }

    /// The lanes that stepped, in `0..n`.
    fn stepped(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.n).filter(|&l| self.alive.0[l])
    }
}

/// [`step_block`] of a full block with lanes kept across steps in `kept`
/// (built first if it has none).
fn step_kept<const W: usize>(
    shared: &Shared,
    s: &mut Slots<'_>,
    step: &BlockStep<W>,
    kept: &mut Option<EpisodeLanes<W>>,
) {
    if kept.is_none() {
        build_kept(shared, s, step.range(), kept);
    }
    let lanes = kept.as_mut().expect("built above");
    let ended = step_lanes(shared, s, step, lanes);
    // An episode that ended has reset (SAME_STEP) or resets before its
    // environment steps again, so the lanes are dropped; the other
    // episodes' state goes back now.
    if ended.any() {
        let lanes = kept.take().expect("stepped above");
        write_back_running(&lanes, s, step, ended);
    }
}

/// Builds the kept lanes of environments `range` of `s` into `kept`, in a
/// frame of its own: the lanes are built on the stack before they move.
#[inline(never)]
fn build_kept<const W: usize>(
    shared: &Shared,
    s: &Slots<'_>,
    range: std::ops::Range<usize>,
    kept: &mut Option<EpisodeLanes<W>>,
) {
    *kept = Some(EpisodeLanes::new(shared, s, range));
}

/// [`step_block`] of a padded block: lanes of this step alone, whose
/// episodes' state goes back when it ends.
#[inline(never)]
fn step_padded<const W: usize>(shared: &Shared, s: &mut Slots<'_>, step: &BlockStep<W>) {
    let mut lanes = EpisodeLanes::new(shared, s, step.range());
    let ended = step_lanes(shared, s, step, &mut lanes);
    write_back_running(&lanes, s, step, ended);
}

/// Writes the episodes' state of the lanes of `step` that stepped and did
/// not end back to their environments in `s`.
fn write_back_running<const W: usize>(
    lanes: &EpisodeLanes<W>,
    s: &mut Slots<'_>,
    step: &BlockStep<W>,
    ended: Mask<W>,
) {
    for l in step.stepped().filter(|&l| !ended.0[l]) {
        let i = step.start + l;
        lanes.write_back(l, &mut s.lanes[i], &mut s.metrics[i]);
    }
}

/// The ticks and the finish of a block of `BLOCK` lanes in `lanes`, which
/// hold its episodes' state (an episode that ends takes its own back as it
/// finishes); returns the lanes whose episode ended.
#[inline(always)]
fn step_lanes<const W: usize>(
    shared: &Shared,
    s: &mut Slots<'_>,
    step: &BlockStep<W>,
    lanes: &mut EpisodeLanes<W>,
) -> Mask<W> {
    let scheduled = !shared.schedule.is_empty();
    let EpisodeLanes {
        scenario,
        model,
        gains,
        block,
        sums,
        ahead,
        ahead_valid,
        observation,
    } = lanes;
    if scheduled {
        for l in step.stepped() {
            gains.set(l, &s.active[step.start + l]);
        }
    }
    let parts = TickLanes {
        scenario,
        model,
        gains,
        block,
        sums: Some(sums),
        ahead,
        use_ahead: *ahead_valid,
        observation,
    };
    let totals = run_ticks(shared, s, step, parts);
    *ahead_valid = !scheduled && step.alive.all();
    finish_block(shared, s, step, &totals, &lanes.observation, Some(lanes))
}

/// [`step_block`] of a narrower block, whose lanes are built for this step.
fn step_narrow<const W: usize>(shared: &Shared, s: &mut Slots<'_>, step: &BlockStep<W>) {
    let range = step.range();
    let mut scenario = ScenarioLanes::new(&s.scenarios[range.clone()]);
    let model = Model::gather(&s.plants[range.clone()]);
    let gains = gain_lanes(shared, &s.active[range.clone()]);
    let mut block = Block::gather(&s.lanes[range]);
    let (mut ahead, mut observation) = (Ahead::default(), ObservationLanes::zeros());
    let parts = TickLanes {
        scenario: &mut scenario,
        model: &model,
        gains: &gains,
        block: &mut block,
        sums: None,
        ahead: &mut ahead,
        use_ahead: false,
        observation: &mut observation,
    };
    let totals = run_ticks(shared, s, step, parts);
    for l in step.stepped() {
        s.lanes[step.start + l] = block.lane(l);
    }
    finish_block(shared, s, step, &totals, &observation, None);
}

/// The lanes a block's ticks run in, wherever they are kept (see
/// [`BlockRun`] for each).
struct TickLanes<'a, const W: usize> {
    scenario: &'a mut ScenarioLanes<W>,
    model: &'a Model<W>,
    gains: &'a GainLanes<W>,
    block: &'a mut Block<W>,
    sums: Option<&'a mut MetricsLanes<W>>,
    ahead: &'a mut Ahead<W>,
    use_ahead: bool,
    observation: &'a mut ObservationLanes<W>,
}

/// Runs the ticks of `step` in `lanes`, with the environments' scenarios,
/// random streams and metrics in `s`; returns what the step added up.
#[inline(always)]
fn run_ticks<const W: usize>(
    shared: &Shared,
    s: &mut Slots<'_>,
    step: &BlockStep<W>,
    lanes: TickLanes<'_, W>,
) -> BlockTotals<W> {
    let range = step.range();
    let mut totals = BlockTotals::default();
    let mut run = BlockRun {
        scenarios: &mut s.scenarios[range.clone()],
        sums: lanes.sums,
        ahead: lanes.ahead,
        use_ahead: lanes.use_ahead,
        observation: lanes.observation,
        rngs: &mut s.rngs[range.clone()],
        metrics: &mut s.metrics[range],
        alive: step.alive,
        block: lanes.block,
        totals: &mut totals,
    };
    Frames {
        shared,
        gains: lanes.gains,
        model: lanes.model,
        drive: &step.drive,
    }
    .run(&mut run, lanes.scenario);
    totals
}

/// Finishes the step of each environment of `step` that stepped with its
/// `totals` and `observation` lane, `resident` holding their episodes'
/// state if the block's lanes do; returns the lanes whose episode ended.
fn finish_block<const W: usize>(
    shared: &Shared,
    s: &mut Slots<'_>,
    step: &BlockStep<W>,
    totals: &BlockTotals<W>,
    observation: &ObservationLanes<W>,
    resident: Option<&EpisodeLanes<W>>,
) -> Mask<W> {
    let mut ended = Mask::<W>::splat(false);
    for l in step.stepped() {
        let i = step.start + l;
        finish_step(shared, s, i, &totals.lane(l), observation, l, resident);
        ended.0[l] = s.out.terminated[i] || s.out.truncated[i];
    }
    ended
}

/// What the ticks of a block's agent step read and write.
struct BlockRun<'a, const W: usize> {
    scenarios: &'a mut [Scenario],
    /// The metric sums of a block of [`BLOCK`] lanes, which the ticks add
    /// to in place; a narrower block gathers its own from `metrics` and
    /// scatters them back.
    sums: Option<&'a mut MetricsLanes<W>>,
    /// The first tick's reference and command ([`Ahead`]), if `use_ahead`;
    /// the step writes its observation's there, for the next step's first.
    ahead: &'a mut Ahead<W>,
    use_ahead: bool,
    /// Where the step writes its observation features.
    observation: &'a mut ObservationLanes<W>,
    rngs: &'a mut [ScenarioRng],
    metrics: &'a mut [MetricsAccumulator],
    /// Lanes still in their episode.
    alive: Mask<W>,
    block: &'a mut Block<W>,
    totals: &'a mut BlockTotals<W>,
}

/// The copies of [`Frames::run_generic`] compiled for each instruction set of
/// [`hydroarm_numerics::instruction_sets!`], one module each. The compiler
/// puts a module's code in a codegen unit of its own, so that the copies, the
/// largest functions of the workspace, are optimised in parallel where the
/// profile allows more than one unit (the `checked` profile of `make test`).
/// The baseline copy stays in this module's unit.
#[cfg(target_arch = "x86_64")]
#[allow(non_snake_case)]
mod compiled {
    use super::{BlockRun, Frames, ScenarioLanes};

    macro_rules! modules {
        ([] $($name:ident => [$($feature:tt),*];)*) => {$(
            pub(super) mod $name {
                use super::{BlockRun, Frames, ScenarioLanes};

                hydroarm_numerics::with_features!([$($feature),*]
                    pub(in super::super) fn run<const L: usize>(
                        f: &Frames<'_, L>,
                        run: &mut BlockRun<'_, L>,
                        lanes: &mut ScenarioLanes<L>,
                    ) {
                        f.run_generic(&f.shared.settings, run, lanes)
                    }
                );
            }
        )*};
    }
    hydroarm_numerics::instruction_sets!(modules);
}

/// The ticks of one agent step of a block: the hot loop, compiled once per
/// instruction set.
struct Frames<'a, const W: usize> {
    shared: &'a Shared,
    gains: &'a GainLanes<W>,
    model: &'a Model<W>,
    drive: &'a Drive<W>,
}

impl<const W: usize> Frames<'_, W> {
    /// Runs the ticks with the fastest instruction set allowed: a copy of
    /// [`Frames::run_generic`] compiled for each instruction set of
    /// [`hydroarm_numerics::instruction_sets!`], or the baseline one; writes
    /// the observation features of the lanes that stepped, at their new
    /// state, into `run`'s.
    ///
    /// The scenarios' lanes are an argument of their own, not a field of
    /// `run`: the compiler then knows that no other reference reaches them
    /// (as it would of a local copy) and keeps them in registers where it can.
    fn run(&self, run: &mut BlockRun<'_, W>, lanes: &mut ScenarioLanes<W>) {
        let settings = &self.shared.settings;
        if W == 1 {
            // A single lane is scalar code: wider registers do not help it.
            // The paper's loop is compiled with its flags known (the same bits).
            return match settings.held_still() {
                Some(still) => self.run_generic(&still, run, lanes),
                None => self.run_generic(settings, run, lanes),
            };
        }
        let frames = self;
        macro_rules! dispatch {
            ([] $($name:ident => [$($feature:tt),*];)*) => {
                match frames.shared.isa {
                    $(InstructionSet::$name => {
                        // SAFETY: `InstructionSet::resolve` checked that the CPU
                        // has these features.
                        #[cfg(target_arch = "x86_64")]
                        return unsafe { compiled::$name::run(frames, run, lanes) };
                    })*
                    _ => {}
                }
            };
        }
        hydroarm_numerics::instruction_sets!(dispatch);
        self.run_generic(settings, run, lanes)
    }

    /// The ticks with `settings`, the shared settings or a copy of them
    /// ([`LoopSettings::held_still`]).
    #[inline(always)]
    fn run_generic(
        &self,
        settings: &LoopSettings,
        run: &mut BlockRun<'_, W>,
        lanes: &mut ScenarioLanes<W>,
    ) {
        let BlockRun {
            scenarios,
            sums,
            ahead,
            use_ahead,
            observation,
            rngs,
            metrics,
            alive,
            block,
            totals,
        } = run;
        let stepped = *alive;
        let mut alive = stepped;
        let shared = self.shared;
        let (dt, phi) = (settings.dt_ctrl, shared.phi);
        let max_error = Lanes::splat(shared.config.max_error);
        let mut gathered;
        // `W` is known where this is compiled: one of the two is left.
        let acc: &mut MetricsLanes<W> = if W == BLOCK {
            sums.as_mut()
                .expect("a block of BLOCK lanes has its sums in lanes")
        } else {
            gathered = MetricsLanes::gather(metrics);
            &mut gathered
        };
        let mut pending = MetricsLanes::<W>::pending(metrics);
        let mut record = BlockRecord::default();
        for k in 0..shared.config.frame_skip {
            if !alive.any() {
                break;
            }
            tick(
                settings,
                &shared.baseline,
                self.gains,
                self.model,
                scenarios,
                lanes,
                rngs,
                self.drive,
                alive,
                block,
                &mut record,
                (k == 0 && *use_ahead).then_some(&**ahead),
            );
            let sample = record.samples();
            acc.add(&sample, dt, &shared.recovery, alive, &mut pending, metrics);
            for j in 0..2 {
                let t = totals.abs_e[j] + sample.tracking[j].abs();
                totals.abs_e[j] = alive.select(t, totals.abs_e[j]);
                let m = totals.measured_e[j] + (record.reference[0][j] - record.y[j]);
                totals.measured_e[j] = alive.select(m, totals.measured_e[j]);
                let u = sample.tau[j] / phi;
                totals.tau_sq[j] = alive.select(totals.tau_sq[j] + u * u, totals.tau_sq[j]);
                let p = totals.power[j] + (sample.tau[j] * sample.theta_dot[j]).abs();
                totals.power[j] = alive.select(p, totals.power[j]);
                totals.last_tau[j] = alive.select(sample.tau[j], totals.last_tau[j]);
            }
            let non_finite = alive & !record.finite;
            let too_far =
                sample.tracking[0].abs().gt(max_error) | sample.tracking[1].abs().gt(max_error);
            let too_far = alive & record.finite & too_far;
            for l in 0..W {
                totals.ticks[l] += u32::from(alive.0[l]);
                if non_finite.0[l] {
                    totals.divergence[l] = Divergence::NonFinite;
                } else if too_far.0[l] {
                    totals.divergence[l] = Divergence::MaxError;
                }
            }
            alive = alive & !(non_finite | too_far);
        }
        if W != BLOCK {
            acc.scatter(metrics);
        }
        observation.write(
            ahead,
            shared,
            self.gains,
            block,
            scenarios,
            &mut lanes.reference,
            stepped,
        );
    }
}
