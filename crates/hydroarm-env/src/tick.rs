//! The one closed-loop control tick (docs/model.md §11), shared by [`crate::evaluate`]
//! and [`crate::VecEnv`], so that both give the same bits.
//!
//! The tick steps a [`Block`] of `L` loops at once, one lane each, in the
//! lane arithmetic of [`hydroarm_numerics::lanes`]: [`crate::evaluate`] runs a
//! block of one, the vector environment blocks of [`BLOCK`] lanes compiled for
//! the best vector instructions the CPU has. A lane's result depends only on
//! its own inputs, through the same IEEE operations on every path, so results
//! are bit-identical whatever the batch size, thread count or instruction set.
//!
//! At tick `k` (time `t_k = k dt_ctrl`):
//! 1. measure `y_k = θ(t_k)` (+ Gaussian sensor noise; drawn as the previous
//!    tick ends, see [`Lane::y`]);
//! 2. observer right-hand side at `(x̂_k, y_k)`; its first component is `x̂̇1`;
//! 3. the baseline's `τw_k`; in residual mode plus the agent's residual, in
//!    direct mode replaced by the agent's torque; then the limiter gives `τ_k`;
//! 4. forward-Euler observer step with `τ_k`;
//! 5. the plant over `[t_k, t_k + dt_ctrl)` by `n_sub` RK4 steps, `τ_k`,
//!    `d_w(t_k)` and the current `u_c(t_k)` held (or the disturbance and the
//!    current sampled at the stage times when declared continuous).

use hydroarm_control::{Baseline, CommandLanes, GainLanes, ObserverLanes, ObserverState};
use hydroarm_numerics::{Bits, Lanes, Mask, Pair};
use hydroarm_plant::{Current, Flow, Model, State, StateLanes};
use hydroarm_scenario::{
    normal_pair, standard_normal, CurrentSignal, NoiseGenerator, RefSample, Scenario,
    ScenarioLanes, ScenarioRng,
};
use nalgebra::Vector2;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{check_in, invalid, Result};
use crate::metrics::SampleLanes;

/// The evolving state of one closed loop.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Lane {
    /// True plant state.
    pub state: State,
    /// Observer estimates.
    pub xhat: ObserverState,
    /// Control ticks since the episode started.
    pub tick: u64,
    /// The measurement `y` for this tick, drawn when the previous tick ended
    /// (or at the start), so an observation between ticks sees what the
    /// controller will see.
    pub y: Vector2<f64>,
    /// The splitmix64 state of the sensor noise's draws
    /// ([`LoopSettings::sensor_noise_generator`] `splitmix`; zero otherwise).
    pub noise: u64,
}

impl Lane {
    /// A lane at tick 0 in `state`, with zero estimates and its first
    /// measurement drawn. With sensor noise from `splitmix`, the noise's
    /// state is seeded first, by one word of `rng`.
    pub fn start(state: State, settings: &LoopSettings, rng: &mut ScenarioRng) -> Self {
        let mut block = Block::<1>::gather(&[Self {
            state,
            ..Self::default()
        }]);
        if settings.sensor_noise > 0.0
            && settings.sensor_noise_generator == NoiseGenerator::Splitmix
        {
            block.noise = Bits([rng.next_u64()]);
        }
        block.measure(settings, std::slice::from_mut(rng), Mask::splat(true));
        block.lane(0)
    }
}

/// Where the commanded torque `τw` comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveMode {
    /// The baseline's law (also residual mode with a zero residual).
    Baseline,
    /// The baseline's law plus a residual torque (N·m).
    Residual,
    /// The given torque (N·m) instead of the law's.
    Direct,
}

/// The drive of each lane of a block: a mode the block shares and each
/// lane's residual or direct torque (N·m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive<const L: usize> {
    /// How `τw` is formed.
    pub mode: DriveMode,
    /// The residual (residual mode) or the torque (direct mode) of each lane.
    pub torque: Pair<L>,
}

impl<const L: usize> Drive<L> {
    /// The baseline alone.
    pub fn baseline() -> Self {
        Self {
            mode: DriveMode::Baseline,
            torque: [Lanes::splat(0.0); 2],
        }
    }
}

/// Lanes of a block in the vector environment: 16 `f64`, four AVX2 registers
/// (two AVX-512, eight SSE2 ones). Wider blocks give each dependency
/// chain of the tick (divisions, square roots, polynomials) more independent
/// lanes to overlap.
pub const BLOCK: usize = 16;

/// Lanes of the block that steps a batch's remainder of at most
/// `HALF_BLOCK` environments.
pub const HALF_BLOCK: usize = BLOCK / 2;

/// The evolving state of `L` closed loops, one lane each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Block<const L: usize> {
    /// True plant states.
    pub state: StateLanes<L>,
    /// Observer estimates.
    pub xhat: ObserverLanes<L>,
    /// Measurements for this tick.
    pub y: Pair<L>,
    /// Control ticks since each episode started.
    pub tick: [u64; L],
    /// The sensor noise's splitmix64 states ([`Lane::noise`]).
    pub noise: Bits<L>,
}

impl<const L: usize> Default for Block<L> {
    fn default() -> Self {
        Self {
            state: StateLanes::default(),
            xhat: ObserverLanes::default(),
            y: [Lanes::splat(0.0); 2],
            tick: [0; L],
            noise: Bits([0; L]),
        }
    }
}

impl<const L: usize> Block<L> {
    /// Packs `lanes` into the first lanes of a block (the rest stay at rest).
    pub fn gather(lanes: &[Lane]) -> Self {
        let mut b = Self::default();
        for (l, lane) in lanes.iter().enumerate() {
            b.state.set(l, &lane.state);
            b.xhat.set(l, &lane.xhat);
            b.y[0].0[l] = lane.y[0];
            b.y[1].0[l] = lane.y[1];
            b.tick[l] = lane.tick;
            b.noise.0[l] = lane.noise;
        }
        b
    }

    /// Lane `l`.
    pub fn lane(&self, l: usize) -> Lane {
        Lane {
            state: self.state.get(l),
            xhat: self.xhat.get(l),
            tick: self.tick[l],
            y: Vector2::new(self.y[0].0[l], self.y[1].0[l]),
            noise: self.noise.0[l],
        }
    }
}

/// Fixed settings of a closed loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSettings {
    /// Control period `dt_ctrl` (s).
    pub dt_ctrl: f64,
    /// RK4 steps per control period.
    pub n_sub: u32,
    /// Standard deviation of the sensor noise on θ (rad); 0 for none.
    pub sensor_noise: f64,
    /// The generator of the sensor noise's Gaussian draws (docs/model.md
    /// §8): `chacha8` draws them from each loop's own stream, `splitmix`
    /// from a splitmix64 state of the loop's own, every lane of a block at once.
    pub sensor_noise_generator: NoiseGenerator,
    /// Evaluate the disturbance (and the current) at the RK4 stage times
    /// instead of holding `d_w(t_k)` over the control period (smooth
    /// disturbances only).
    pub continuous_disturbance: bool,
    /// Whether the water moves: the scenario has a current, which the plant
    /// then feels (docs/model.md §4.3). Still water runs the paper's kernel.
    pub current: bool,
}

impl LoopSettings {
    /// Settings for a loop driven by `scenario`; a continuous disturbance
    /// and current must be smooth (they have no stage values otherwise).
    pub fn new(
        dt_ctrl: f64,
        n_sub: u32,
        sensor_noise: f64,
        sensor_noise_generator: NoiseGenerator,
        continuous_disturbance: bool,
        scenario: &Scenario,
    ) -> Result<Self> {
        check_loop_fields(dt_ctrl, n_sub, sensor_noise)?;
        if continuous_disturbance && !scenario.disturbance.is_smooth() {
            return Err(invalid(
                "continuous_disturbance",
                true,
                "needs a smooth disturbance (none, paper, sines, bias or sums of them)",
            ));
        }
        if continuous_disturbance && !scenario.current.is_smooth() {
            return Err(invalid(
                "continuous_disturbance",
                true,
                "needs a smooth current (none, constant, sines or sums of them)",
            ));
        }
        Ok(Self {
            dt_ctrl,
            n_sub,
            sensor_noise,
            sensor_noise_generator,
            continuous_disturbance,
            current: !matches!(scenario.current, CurrentSignal::Still),
        })
    }

    /// These settings as a copy whose flags are literals, if they are the
    /// paper's loop: still water, the disturbance held over each tick, no
    /// sensor noise. A run of inlined ticks given the copy compiles without
    /// the branches and copies for a current, stage samples and noise; it
    /// performs the same operations otherwise, so it gives the same bits.
    #[inline(always)]
    pub fn held_still(&self) -> Option<Self> {
        let still = !self.current && !self.continuous_disturbance && self.sensor_noise == 0.0;
        still.then_some(Self {
            dt_ctrl: self.dt_ctrl,
            n_sub: self.n_sub,
            sensor_noise: 0.0,
            sensor_noise_generator: self.sensor_noise_generator,
            continuous_disturbance: false,
            current: false,
        })
    }
}

/// The checks every closed-loop configuration shares.
pub(crate) fn check_loop_fields(dt_ctrl: f64, n_sub: u32, sensor_noise: f64) -> Result<()> {
    check_in("dt_ctrl", dt_ctrl, DT_CTRL.0, DT_CTRL.1, "s")?;
    if !(1..=MAX_N_SUB).contains(&n_sub) {
        return Err(invalid(
            "n_sub",
            n_sub,
            &format!("must be in [1, {MAX_N_SUB}]"),
        ));
    }
    check_in("sensor_noise", sensor_noise, 0.0, MAX_SENSOR_NOISE, "rad")
}

/// The domain of `dt_ctrl` (s): 1 µs to 0.1 s.
pub const DT_CTRL: (f64, f64) = (1e-6, 0.1);
/// The most RK4 steps per control tick.
pub const MAX_N_SUB: u32 = 1000;
/// The largest sensor-noise standard deviation (rad).
pub const MAX_SENSOR_NOISE: f64 = 0.1;

/// Everything observed at one tick, before the plant moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    /// `t_k` (s).
    pub t: f64,
    /// True state at `t_k`.
    pub state: State,
    /// Measured angles `y_k`.
    pub y: Vector2<f64>,
    /// Reference at `t_k`.
    pub reference: RefSample,
    /// Observer estimates before their update.
    pub xhat: ObserverState,
    /// True lumped disturbance `x3` at `t_k`.
    pub x3: Vector2<f64>,
    /// External disturbance `d_w(t_k)`.
    pub d: Vector2<f64>,
    /// The current `u_c(t_k)` and its rate (zero in still water).
    pub current: Current,
    /// The baseline law's `τw`.
    pub tau_w_baseline: Vector2<f64>,
    /// The commanded `τw` after the residual or direct action.
    pub tau_w: Vector2<f64>,
    /// The applied torque `τ`.
    pub tau: Vector2<f64>,
    /// Impulse events of the disturbance that first act at this tick.
    pub onsets: u32,
}

/// A block's reference `[θd, θ̇d, θ̈d]` and its baseline's command at its
/// next tick, computed ahead of that tick (for an observation) from the
/// block's state, scenario lanes and controller parameters as the tick
/// finds them; the tick given them uses them instead of sampling and
/// commanding again (the same bits). They are valid only while none of
/// those changes.
#[derive(Debug, Clone, Copy, Default)]
pub struct Ahead<const L: usize> {
    /// `[θd, θ̇d, θ̈d]` at the tick's time.
    pub reference: [Pair<L>; 3],
    /// [`Baseline::command_lanes`] at the tick.
    pub command: CommandLanes<L>,
}

/// What a block's tick saw, lane by lane (see [`TickRecord`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockRecord<const L: usize> {
    /// `t_k` (s).
    pub t: Lanes<L>,
    /// True states at `t_k`.
    pub state: StateLanes<L>,
    /// Measured angles.
    pub y: Pair<L>,
    /// `[θd, θ̇d, θ̈d]` at `t_k`.
    pub reference: [Pair<L>; 3],
    /// Observer estimates before their update.
    pub xhat: ObserverLanes<L>,
    /// True lumped disturbance `x3`.
    pub x3: Pair<L>,
    /// External disturbance `d_w(t_k)`.
    pub d: Pair<L>,
    /// The current `u_c(t_k)` and its rate (zero in still water).
    pub flow: Flow<L>,
    /// The baseline law's `τw`.
    pub tau_w_baseline: Pair<L>,
    /// The commanded `τw`.
    pub tau_w: Pair<L>,
    /// The applied torque `τ`.
    pub tau: Pair<L>,
    /// Lanes whose plant and observer stayed finite.
    pub finite: Mask<L>,
    /// Impulse events of the disturbance that first act at this tick
    /// (onset in `(t_{k−1}, t_k]`; docs/model.md §13).
    pub onsets: [u32; L],
}

impl<const L: usize> Default for BlockRecord<L> {
    /// Zeros everywhere, every lane finite.
    fn default() -> Self {
        let zero = [Lanes::splat(0.0); 2];
        Self {
            t: Lanes::splat(0.0),
            state: StateLanes::default(),
            y: zero,
            reference: [zero; 3],
            xhat: ObserverLanes::default(),
            x3: zero,
            d: zero,
            flow: Flow::default(),
            tau_w_baseline: zero,
            tau_w: zero,
            tau: zero,
            finite: Mask::splat(true),
            onsets: [0; L],
        }
    }
}

/// Writes a current's sample into lane `l`.
#[inline(always)]
fn set_flow<const L: usize>(
    flow: &mut Flow<L>,
    l: usize,
    sample: hydroarm_scenario::CurrentSample,
) {
    for j in 0..2 {
        flow.velocity[j].0[l] = sample.velocity[j];
        flow.acceleration[j].0[l] = sample.acceleration[j];
    }
}

fn vector<const L: usize>(p: &Pair<L>, l: usize) -> Vector2<f64> {
    Vector2::new(p[0].0[l], p[1].0[l])
}

impl<const L: usize> BlockRecord<L> {
    /// Lane `l`'s record.
    pub fn lane(&self, l: usize) -> TickRecord {
        let v = |p: &Pair<L>| vector(p, l);
        TickRecord {
            t: self.t.0[l],
            state: self.state.get(l),
            y: v(&self.y),
            reference: RefSample {
                theta_d: v(&self.reference[0]),
                theta_d_dot: v(&self.reference[1]),
                theta_d_ddot: v(&self.reference[2]),
            },
            xhat: self.xhat.get(l),
            x3: v(&self.x3),
            d: v(&self.d),
            current: Current {
                velocity: v(&self.flow.velocity).into(),
                acceleration: v(&self.flow.acceleration).into(),
            },
            tau_w_baseline: v(&self.tau_w_baseline),
            tau_w: v(&self.tau_w),
            tau: v(&self.tau),
            onsets: self.onsets[l],
        }
    }

    /// The metrics samples of every lane.
    #[inline(always)]
    pub fn samples(&self) -> SampleLanes<L> {
        let s = &self.state;
        let diff = |a: &Pair<L>, b: &Pair<L>| [a[0] - b[0], a[1] - b[1]];
        SampleLanes {
            tracking: diff(&self.reference[0], &s.theta),
            observer_angle: diff(&self.xhat.xhat1, &s.theta),
            observer_velocity: diff(&self.xhat.xhat2, &s.theta_dot),
            observer_disturbance: diff(&self.xhat.xhat3, &self.x3),
            tau: self.tau,
            theta_dot: s.theta_dot,
            onsets: self.onsets,
        }
    }
}

/// Steps 1–3 of the tick for the lanes in `alive`, written into `record`:
/// sample the scenario, observer right-hand side, law, drive and limiter.
/// The scenario fields of the other lanes keep what they held (their
/// commands are computed and never applied).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn control<const L: usize>(
    settings: &LoopSettings,
    baseline: &Baseline,
    gains: &GainLanes<L>,
    scenarios: &mut [Scenario],
    lanes: &mut ScenarioLanes<L>,
    drive: &Drive<L>,
    alive: Mask<L>,
    block: &Block<L>,
    record: &mut BlockRecord<L>,
    ahead: Option<&Ahead<L>>,
) -> CommandLanes<L> {
    let t = Lanes::from_fn(|l| block.tick[l] as f64 * settings.dt_ctrl);
    let after = Lanes::from_fn(|l| previous_tick_time(block.tick[l], settings));
    lanes.disturbance.sample(
        scenarios,
        t,
        after,
        alive,
        &mut record.d,
        &mut record.onsets,
    );
    if settings.current {
        for (l, scenario) in scenarios.iter_mut().enumerate().take(L) {
            if alive.0[l] {
                set_flow(&mut record.flow, l, scenario.sample_current(t.0[l]));
            }
        }
    }
    // The reference and the disturbance are sampled from parts of the
    // scenarios apart from each other, so their order does not matter.
    let command = match ahead {
        Some(ahead) => {
            record.reference = ahead.reference;
            ahead.command
        }
        None => {
            lanes
                .reference
                .sample(scenarios, t, alive, &mut record.reference);
            baseline.command_lanes(gains, &block.xhat, &block.y, &record.reference)
        }
    };
    let tau_w = match drive.mode {
        DriveMode::Baseline => command.tau_w,
        DriveMode::Residual => [
            command.tau_w[0] + drive.torque[0],
            command.tau_w[1] + drive.torque[1],
        ],
        DriveMode::Direct => drive.torque,
    };
    record.tau = baseline.limit_lanes(gains, &tau_w, t);
    record.t = t;
    record.state = block.state;
    record.y = block.y;
    record.xhat = block.xhat;
    record.tau_w_baseline = command.tau_w;
    record.tau_w = tau_w;
    command
}

/// `t_{k−1}` for tick `k`, `−∞` for tick 0: the events of `(t_{k−1}, t_k]`
/// first act at tick `k`.
#[inline(always)]
fn previous_tick_time(tick: u64, settings: &LoopSettings) -> f64 {
    match tick {
        0 => f64::NEG_INFINITY,
        k => (k - 1) as f64 * settings.dt_ctrl,
    }
}

/// One full control tick of the lanes in `alive`; advances each of them by
/// `dt_ctrl`. `scenarios[l]`, `rngs[l]` and lane `l` of `gains` (the
/// controller's parameters) belong to lane `l`; lanes past their end must
/// not be alive. Lanes not alive are left as they are. `lanes` holds the
/// references and disturbances of `scenarios` in lanes across the ticks of
/// a run (`ScenarioLanes::new(scenarios)` before the first). `ahead`, if
/// given, holds the tick's reference and baseline command, computed before
/// it from the same state, lanes and `gains`.
///
/// What the tick saw is written into `record`, which the ticks of a run
/// share (so that it is neither zeroed nor copied each tick); its lanes not
/// alive keep what they held.
///
/// If a lane's plant or observer state stops being finite, the lane keeps
/// its last finite state and its record says so through
/// [`BlockRecord::finite`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn tick<const L: usize>(
    settings: &LoopSettings,
    baseline: &Baseline,
    gains: &GainLanes<L>,
    model: &Model<L>,
    scenarios: &mut [Scenario],
    lanes: &mut ScenarioLanes<L>,
    rngs: &mut [ScenarioRng],
    drive: &Drive<L>,
    alive: Mask<L>,
    block: &mut Block<L>,
    record: &mut BlockRecord<L>,
    ahead: Option<&Ahead<L>>,
) {
    let command = control(
        settings, baseline, gains, scenarios, lanes, drive, alive, block, record, ahead,
    );
    let tau = record.tau;
    let xhat = baseline.observe_lanes(gains, &block.xhat, &command, &tau, settings.dt_ctrl);
    let h = settings.dt_ctrl / settings.n_sub as f64;
    let mut next = block.state;
    for j in 0..settings.n_sub {
        // `d_w` (and the current) at the stage times t, t + h/2, t + h: the
        // tick's values held, or sampled there when declared continuous.
        let mut stages = [record.d; 3];
        let mut flows = [record.flow; 3];
        if settings.continuous_disturbance {
            for (l, scenario) in scenarios.iter_mut().enumerate().take(L) {
                if !alive.0[l] {
                    continue;
                }
                let t0 = record.t.0[l] + j as f64 * h;
                let times = [t0, t0 + 0.5 * h, t0 + h];
                for (k, (stage, flow)) in stages.iter_mut().zip(&mut flows).enumerate() {
                    if k == 0 && j == 0 {
                        continue;
                    }
                    let v = scenario.sample_disturbance(times[k]);
                    stage[0].0[l] = v[0];
                    stage[1].0[l] = v[1];
                    if settings.current {
                        set_flow(flow, l, scenario.sample_current(times[k]));
                    }
                }
            }
        }
        let inputs = stages.map(|d| [tau[0] + d[0], tau[1] + d[1]]);
        let (stepped, x3) = if settings.current {
            model.rk4_in(&next, inputs, &stages[0], flows, h)
        } else {
            model.rk4(&next, inputs, &stages[0], h)
        };
        next = stepped;
        if j == 0 {
            record.x3 = x3;
        }
    }
    // One finiteness test of state and estimates together (Lanes::nan_probe).
    let finite = (next.nan_probe() + xhat.nan_probe()).is_finite();
    let commit = finite & alive;
    block.state = StateLanes::select(commit, &next, &block.state);
    block.xhat = ObserverLanes::select(commit, &xhat, &block.xhat);
    record.finite = finite;
    for l in 0..L {
        block.tick[l] += u64::from(alive.0[l]);
    }
    block.measure(settings, rngs, alive);
}

impl<const L: usize> Block<L> {
    /// The next measurement of the lanes in `alive`: `y = θ`, plus the
    /// sensor noise drawn from each lane's own stream `rngs[l]` (`chacha8`)
    /// or from its splitmix64 state, every lane at once (`splitmix`).
    #[inline(always)]
    fn measure(&mut self, settings: &LoopSettings, rngs: &mut [ScenarioRng], alive: Mask<L>) {
        if settings.sensor_noise == 0.0 {
            self.y = [0, 1].map(|j| alive.select(self.state.theta[j], self.y[j]));
            return;
        }
        let noise = match settings.sensor_noise_generator {
            NoiseGenerator::Chacha8 => {
                let mut noise = [Lanes::splat(0.0); 2];
                for (l, rng) in rngs.iter_mut().enumerate().take(L) {
                    if alive.0[l] {
                        for n in &mut noise {
                            n.0[l] = standard_normal(rng);
                        }
                    }
                }
                noise
            }
            NoiseGenerator::Splitmix => {
                let (noise, next) = normal_pair(self.noise);
                for l in 0..L {
                    if alive.0[l] {
                        self.noise.0[l] = next.0[l];
                    }
                }
                noise
            }
        };
        self.y = [0, 1].map(|j| {
            let y = self.state.theta[j] + noise[j] * settings.sensor_noise;
            alive.select(y, self.y[j])
        });
    }
}

/// The record of a tick at which the loop only measures and commands (the
/// last sample `t = T` of a run), with `x3` computed.
pub fn final_record(
    settings: &LoopSettings,
    baseline: &Baseline,
    gains: &GainLanes<1>,
    model: &Model<1>,
    scenario: &mut Scenario,
    drive: &Drive<1>,
    block: &Block<1>,
) -> TickRecord {
    let mut record = BlockRecord::default();
    let scenarios = std::slice::from_mut(scenario);
    control(
        settings,
        baseline,
        gains,
        scenarios,
        &mut ScenarioLanes::new(scenarios),
        drive,
        Mask::splat(true),
        block,
        &mut record,
        None,
    );
    let x3 = if settings.current {
        model.lumped_disturbance_in(&record.state, &record.d, &record.flow)
    } else {
        model.lumped_disturbance(&record.state, &record.d)
    };
    BlockRecord { x3, ..record }.lane(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hydroarm_scenario::{stream_rng, ConstantCurrentConfig, CurrentConfig, ScenarioConfig};

    fn settings(noise: f64, continuous: bool, current: CurrentConfig) -> LoopSettings {
        let config = ScenarioConfig {
            current,
            ..ScenarioConfig::paper()
        };
        let scenario = Scenario::new(&config, 1.0, &mut stream_rng(0, 0)).unwrap();
        LoopSettings::new(
            1e-3,
            10,
            noise,
            NoiseGenerator::Chacha8,
            continuous,
            &scenario,
        )
        .unwrap()
    }

    /// A block of 16 lanes in distinct states, with splitmix64 sensor-noise
    /// states seeded from their own streams.
    fn noisy_block(settings: &LoopSettings) -> Block<16> {
        let lanes: Vec<Lane> = (0..16)
            .map(|l| {
                let state = State {
                    theta: Vector2::new(0.1 * l as f64, -0.05 * l as f64),
                    theta_dot: Vector2::zeros(),
                };
                Lane::start(state, settings, &mut stream_rng(l as u64, 0))
            })
            .collect();
        Block::gather(&lanes)
    }

    #[test]
    fn splitmix_sensor_noise_is_each_lanes_own_and_standard_normal() {
        let sigma = 1e-3;
        let settings = LoopSettings {
            sensor_noise_generator: NoiseGenerator::Splitmix,
            ..settings(sigma, false, CurrentConfig::default())
        };
        let mut block = noisy_block(&settings);
        assert!((0..16).all(|l| block.noise.0[l] != 0), "seeded");
        // Lanes 3 and 9 sit out: their state and measurement stay.
        let alive = Mask(std::array::from_fn(|l| l != 3 && l != 9));
        let mut alone: Vec<Block<1>> = (0..16).map(|l| Block::gather(&[block.lane(l)])).collect();
        let (held, held_y) = (block.noise.0[3], [block.y[0].0[3], block.y[1].0[3]]);
        let mut z = Vec::new();
        for _ in 0..4000 {
            block.measure(&settings, &mut [], alive);
            for (l, one) in alone.iter_mut().enumerate() {
                if alive.0[l] {
                    one.measure(&settings, &mut [], Mask::splat(true));
                    let lane = block.lane(l);
                    assert_eq!(lane, one.lane(0), "lane {l} as alone");
                    z.extend((0..2).map(|j| (lane.y[j] - lane.state.theta[j]) / sigma));
                }
            }
        }
        assert_eq!(block.noise.0[3], held);
        assert_eq!([block.y[0].0[3], block.y[1].0[3]], held_y);
        // 4000 ticks × 14 lanes × 2 joints: the mean within 4 standard
        // errors of 0, the variance of 1, and a lane's draws for one joint
        // at successive ticks (28 apart in `z`) uncorrelated, which they
        // would not be if a lane's state did not advance.
        let n = z.len() as f64;
        let mean = z.iter().sum::<f64>() / n;
        let var = z.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let stride = 2 * 14;
        let lag =
            z.iter().zip(&z[stride..]).map(|(a, b)| a * b).sum::<f64>() / (z.len() - stride) as f64;
        let bound = 4.0 / n.sqrt();
        assert!(mean.abs() < bound, "mean {mean}");
        assert!((var - 1.0).abs() < 4.0 * (2.0 / n).sqrt(), "variance {var}");
        assert!(lag.abs() < bound, "lag correlation {lag}");
    }

    #[test]
    fn the_sensor_noise_generator_is_the_settings() {
        let chacha = settings(1e-3, false, CurrentConfig::default());
        let splitmix = LoopSettings {
            sensor_noise_generator: NoiseGenerator::Splitmix,
            ..chacha
        };
        let (a, b) = (noisy_block(&chacha), noisy_block(&splitmix));
        // chacha8 leaves the splitmix states at zero and draws other noise.
        assert_eq!(a.noise, Bits([0; 16]));
        assert_eq!(a.state, b.state);
        assert_ne!(a.y, b.y);
        // Without sensor noise neither draws: y = θ.
        let quiet = LoopSettings {
            sensor_noise: 0.0,
            ..splitmix
        };
        let c = noisy_block(&quiet);
        assert_eq!((c.y, c.noise), (c.state.theta, Bits([0; 16])));
    }

    #[test]
    fn only_the_paper_loop_is_held_still_and_its_copy_is_equal() {
        let paper = settings(0.0, false, CurrentConfig::default());
        assert_eq!(paper.held_still(), Some(paper));
        let moving = CurrentConfig::Constant(ConstantCurrentConfig::default());
        for other in [
            settings(1e-4, false, CurrentConfig::default()),
            settings(0.0, true, CurrentConfig::default()),
            settings(0.0, false, moving),
        ] {
            assert_ne!(other, paper);
            assert_eq!(other.held_still(), None, "{other:?}");
        }
    }
}
