//! The one closed-loop control tick (MODEL.md §5), shared by [`crate::evaluate`]
//! and [`crate::VecEnv`], so that both give the same bits.
//!
//! At tick `k` (time `t_k = k dt_ctrl`):
//! 1. measure `y_k = θ(t_k)` (+ Gaussian sensor noise; drawn as the previous
//!    tick ends, see [`Lane::y`]);
//! 2. observer right-hand side at `(x̂_k, y_k)`; its first component is `x̂̇1`;
//! 3. the baseline's `τw_k`; in residual mode plus the agent's residual, in
//!    direct mode replaced by the agent's torque; then the limiter gives `τ_k`;
//! 4. forward-Euler observer step with `τ_k`;
//! 5. the plant over `[t_k, t_k + dt_ctrl)` by `n_sub` RK4 steps, `τ_k` and
//!    `d_w(t_k)` held.

use hydroarm_control::{Baseline, ObserverState};
use hydroarm_plant::{Plant, State};
use hydroarm_scenario::{Disturbance, RefSample, Scenario, ScenarioRng};
use nalgebra::Vector2;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{check, invalid, Result};
use crate::metrics::Sample;

/// The evolving state of one closed loop.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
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
}

impl Lane {
    /// A lane at tick 0 in `state`, with zero estimates and its first measurement drawn.
    pub fn start(state: State, settings: &LoopSettings, rng: &mut ScenarioRng) -> Self {
        Self {
            state,
            xhat: ObserverState::default(),
            tick: 0,
            y: measure(&state, settings, rng),
        }
    }
}

/// `y = θ` plus Gaussian sensor noise.
#[inline]
pub fn measure(state: &State, settings: &LoopSettings, rng: &mut ScenarioRng) -> Vector2<f64> {
    let mut y = state.theta;
    if settings.sensor_noise > 0.0 {
        for j in 0..2 {
            let n: f64 = StandardNormal.sample(rng);
            y[j] += settings.sensor_noise * n;
        }
    }
    y
}

/// Where the commanded torque `τw` comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// The baseline's law (also residual mode with a zero residual).
    Baseline,
    /// The baseline's law plus a residual torque (N·m).
    Residual(Vector2<f64>),
    /// The given torque (N·m) instead of the law's.
    Direct(Vector2<f64>),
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
    /// Evaluate the disturbance at the RK4 stage times instead of holding
    /// `d_w(t_k)` over the control period (smooth disturbances only).
    pub continuous_disturbance: bool,
}

impl LoopSettings {
    /// Settings for a loop driven by `disturbance`; a continuous disturbance
    /// must be smooth (it has no stage values otherwise).
    pub fn new(
        dt_ctrl: f64,
        n_sub: u32,
        sensor_noise: f64,
        continuous_disturbance: bool,
        disturbance: &Disturbance,
    ) -> Result<Self> {
        check_loop_fields(dt_ctrl, n_sub, sensor_noise)?;
        if continuous_disturbance && !disturbance.is_smooth() {
            return Err(invalid(
                "continuous_disturbance",
                true,
                "needs a smooth disturbance (none, paper, sines, bias or sums of them)",
            ));
        }
        Ok(Self {
            dt_ctrl,
            n_sub,
            sensor_noise,
            continuous_disturbance,
        })
    }
}

/// The checks every closed-loop configuration shares.
pub(crate) fn check_loop_fields(dt_ctrl: f64, n_sub: u32, sensor_noise: f64) -> Result<()> {
    check("dt_ctrl", dt_ctrl, dt_ctrl > 0.0, "must be positive")?;
    if n_sub == 0 {
        return Err(invalid("n_sub", 0, "must be at least 1"));
    }
    check(
        "sensor_noise",
        sensor_noise,
        sensor_noise >= 0.0,
        "must not be negative",
    )
}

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
    /// The baseline law's `τw`.
    pub tau_w_baseline: Vector2<f64>,
    /// The commanded `τw` after the residual or direct action.
    pub tau_w: Vector2<f64>,
    /// The applied torque `τ`.
    pub tau: Vector2<f64>,
}

impl TickRecord {
    /// The metrics sample of this tick.
    #[inline]
    pub fn sample(&self) -> Sample {
        let arr = |v: Vector2<f64>| [v[0], v[1]];
        Sample {
            tracking: arr(self.reference.theta_d - self.state.theta),
            observer_angle: arr(self.xhat.xhat1 - self.state.theta),
            observer_velocity: arr(self.xhat.xhat2 - self.state.theta_dot),
            observer_disturbance: arr(self.xhat.xhat3 - self.x3),
            tau: arr(self.tau),
            theta_dot: arr(self.state.theta_dot),
        }
    }
}

/// Steps 1–4 of the tick: measure, observe, command, limit; returns the
/// record, with `x3` not yet filled in, and the observer update done.
#[inline]
fn control(
    settings: &LoopSettings,
    baseline: &Baseline,
    scenario: &mut Scenario,
    drive: &Drive,
    lane: &mut Lane,
) -> TickRecord {
    let t = lane.tick as f64 * settings.dt_ctrl;
    let y = lane.y;
    let reference = scenario.sample_reference(t);
    let d = scenario.sample_disturbance(t);
    let command = baseline.command(
        &lane.xhat,
        &y,
        &reference.theta_d,
        &reference.theta_d_dot,
        &reference.theta_d_ddot,
    );
    let tau_w = match drive {
        Drive::Baseline => command.tau_w,
        Drive::Residual(r) => command.tau_w + r,
        Drive::Direct(tau) => *tau,
    };
    let tau = baseline.limit(&tau_w, t);
    let xhat = lane.xhat;
    lane.xhat = baseline.observe(&xhat, &command, &tau, settings.dt_ctrl);
    TickRecord {
        t,
        state: lane.state,
        y,
        reference,
        xhat,
        x3: Vector2::zeros(),
        d,
        tau_w_baseline: command.tau_w,
        tau_w,
        tau,
    }
}

/// One full control tick; advances `lane` by `dt_ctrl`.
///
/// If the plant state stops being finite, the lane keeps its last finite
/// state and the record says so through [`TickOutcome::NonFinite`].
#[inline]
pub fn tick(
    settings: &LoopSettings,
    baseline: &Baseline,
    plant: &Plant,
    scenario: &mut Scenario,
    rng: &mut ScenarioRng,
    drive: &Drive,
    lane: &mut Lane,
) -> (TickRecord, TickOutcome) {
    let mut record = control(settings, baseline, scenario, drive, lane);
    let h = settings.dt_ctrl / settings.n_sub as f64;
    let (mut next, x3) = step_plant(settings, plant, scenario, &lane.state, &record, 0, h);
    for j in 1..settings.n_sub {
        next = step_plant(settings, plant, scenario, &next, &record, j, h).0;
    }
    record.x3 = x3;
    lane.tick += 1;
    let finite = next.is_finite()
        && lane
            .xhat
            .xhat1
            .iter()
            .chain(&lane.xhat.xhat2)
            .chain(&lane.xhat.xhat3)
            .all(|v| v.is_finite());
    let outcome = if finite {
        lane.state = next;
        TickOutcome::Ok
    } else {
        lane.xhat = record.xhat;
        TickOutcome::NonFinite
    };
    lane.y = measure(&lane.state, settings, rng);
    (record, outcome)
}

/// RK4 substep `j` of a tick, of length `h`, with `τ_k` held and the
/// disturbance held at `d_w(t_k)` or, if continuous, sampled at the stage
/// times; returns the new state and the lumped disturbance at its start.
#[inline]
fn step_plant(
    settings: &LoopSettings,
    plant: &Plant,
    scenario: &mut Scenario,
    state: &State,
    record: &TickRecord,
    j: u32,
    h: f64,
) -> (State, Vector2<f64>) {
    if settings.continuous_disturbance {
        let t0 = record.t + j as f64 * h;
        let start = if j == 0 {
            record.d
        } else {
            scenario.sample_disturbance(t0)
        };
        let mid = scenario.sample_disturbance(t0 + 0.5 * h);
        let end = scenario.sample_disturbance(t0 + h);
        plant.rk4_step_continuous(state, &record.tau, &[start, mid, end], h)
    } else {
        plant.rk4_step_lumped(state, &record.tau, &record.d, h)
    }
}

/// Whether a tick left the loop finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TickOutcome {
    /// The state advanced.
    Ok,
    /// The plant or observer state would have become non-finite; the lane
    /// kept its previous (finite) state.
    NonFinite,
}

/// The record of a tick at which the loop only measures and commands (the
/// last sample `t = T` of a run), with `x3` computed.
pub fn final_record(
    settings: &LoopSettings,
    baseline: &Baseline,
    plant: &Plant,
    scenario: &mut Scenario,
    drive: &Drive,
    lane: &Lane,
) -> TickRecord {
    let mut scratch = *lane;
    let mut record = control(settings, baseline, scenario, drive, &mut scratch);
    record.x3 = plant.lumped_disturbance(&record.state, &record.d);
    record
}
