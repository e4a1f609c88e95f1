//! Configuration of the vectorised environment. One serde struct; every field
//! is a keyword argument of `gymnasium.make` on the Python side.

use hydroarm_control::{
    BaselineConfig, ClassicalParams, LimiterParams, ObserverParams, SlidingModeParams, Velocity,
};
use hydroarm_plant::PlantParams;
use hydroarm_scenario::{
    CurrentConfig, DisturbanceConfig, NoiseGenerator, ReferenceConfig, ScenarioConfig,
};
use serde::{Deserialize, Serialize};

use crate::error::{check, check_in, invalid, Result};
use crate::recovery::RecoveryConfig;
use crate::schedule::{ControllerRanges, Schedule, ScheduleConfig};

/// How the agent's action becomes the commanded torque.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Control {
    /// `τw = a · φ`: the agent is the controller.
    #[default]
    Direct,
    /// `τw = baseline τw + a · residual_scale`: the agent corrects the baseline.
    Residual,
    /// The action scales the baseline's scheduled parameters (`schedule`) by
    /// `exp(a · ln R)` for the step: the agent schedules the gains.
    Gains,
    /// Both: the first two components are a residual torque as in
    /// `residual`, the rest scale the scheduled parameters as in `gains`.
    #[serde(rename = "gains+residual")]
    GainsResidual,
}

impl Control {
    /// Whether the action schedules the baseline's parameters.
    pub fn schedules(self) -> bool {
        matches!(self, Control::Gains | Control::GainsResidual)
    }

    /// Whether the action carries a torque (direct or residual).
    pub fn has_torque(self) -> bool {
        self != Control::Gains
    }
}

/// What happens to an environment whose episode ended (Gymnasium's modes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Autoreset {
    /// The step after the last one resets it (its action is ignored) and
    /// returns the first observation with zero reward.
    #[default]
    NextStep,
    /// The last step resets it at once: it returns the first observation of
    /// the next episode and keeps the final observation and info apart.
    SameStep,
    /// It is not reset; stepping it before `reset` is an error.
    Disabled,
}

/// The vector instructions the batched kernel is compiled for. Every choice
/// gives the same bits; they differ in speed only.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InstructionSet {
    /// The fastest this CPU supports.
    #[default]
    Auto,
    /// The build target's baseline (SSE2 on x86-64).
    Baseline,
    /// AVX2 and FMA (x86-64).
    Avx2,
    /// AVX-512 F/DQ/VL (x86-64).
    Avx512,
}

impl InstructionSet {
    /// Every choice, `Auto` first.
    pub const ALL: [InstructionSet; 4] = [
        InstructionSet::Auto,
        InstructionSet::Baseline,
        InstructionSet::Avx2,
        InstructionSet::Avx512,
    ];

    /// Its configuration name.
    pub fn name(self) -> &'static str {
        match self {
            InstructionSet::Auto => "auto",
            InstructionSet::Baseline => "baseline",
            InstructionSet::Avx2 => "avx2",
            InstructionSet::Avx512 => "avx512",
        }
    }

    /// Whether this CPU can run it: the features of each instruction set
    /// are those it is compiled with ([`hydroarm_numerics::instruction_sets!`]).
    pub fn is_supported(self) -> bool {
        let isa = self;
        macro_rules! supported {
            ([] $($name:ident => [$($feature:tt),*];)*) => {
                match isa {
                    InstructionSet::Auto | InstructionSet::Baseline => true,
                    $(InstructionSet::$name => hydroarm_numerics::detected!([$($feature),*]),)*
                }
            };
        }
        hydroarm_numerics::instruction_sets!(supported)
    }

    /// The concrete instruction set to run: `Auto` becomes the fastest
    /// supported one; an unsupported explicit choice is an error.
    pub fn resolve(self) -> Result<Self> {
        match self {
            InstructionSet::Auto => Ok([InstructionSet::Avx512, InstructionSet::Avx2]
                .into_iter()
                .find(|isa| isa.is_supported())
                .unwrap_or(InstructionSet::Baseline)),
            isa if isa.is_supported() => Ok(isa),
            isa => Err(invalid(
                "instruction_set",
                isa.name(),
                "is not supported by this CPU",
            )),
        }
    }
}

/// The most control ticks per agent step.
pub const MAX_FRAME_SKIP: u32 = 1_000_000;
/// The longest episode (s).
pub const MAX_DURATION: f64 = 1e5;
/// The most agent steps per episode.
pub const MAX_EPISODE_STEPS: f64 = 1e9;

/// A closed range `[lo, hi]` drawn uniformly once per episode.
pub type Range = [f64; 2];

/// Per-episode uniform ranges of the true plant's parameters; `None` keeps
/// the value of `plant`. The baseline's nominal model is not randomised;
/// its parameters may be (`controller`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Randomization {
    /// Drag coefficient range.
    pub cd: Option<Range>,
    /// Added-mass coefficient range.
    pub cm: Option<Range>,
    /// Tip payload range (kg).
    pub payload_mass: Option<Range>,
    /// Link 1 mass range (kg).
    pub m1: Option<Range>,
    /// Link 2 mass range (kg).
    pub m2: Option<Range>,
    /// Water density range (kg/m³).
    pub rho: Option<Range>,
    /// Ranges of the baseline's parameters by key (`law.k1`, `observer.k3`,
    /// `limiter.mu`, …; docs/model.md §12.2), each joint drawn on its own;
    /// they replace the environment's values for the episode.
    pub controller: std::collections::BTreeMap<String, Range>,
}

/// Where an episode starts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitialState {
    /// Whether the ranges are offsets from the reference at `t = 0`
    /// (`θ = θd(0) + δθ`, `θ̇ = θ̇d(0) + δθ̇`) or absolute values.
    pub relative_to_reference: bool,
    /// Angle range (rad), both joints.
    pub theta: Range,
    /// Rate range (rad/s), both joints.
    pub theta_dot: Range,
}

impl Default for InitialState {
    fn default() -> Self {
        Self {
            relative_to_reference: true,
            theta: [-0.05, 0.05],
            theta_dot: [-0.1, 0.1],
        }
    }
}

/// Observation scaling and options.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservationConfig {
    /// Divides the tracking error `θd − y` (rad).
    pub error_scale: f64,
    /// Divides the error rate and the velocity estimate (rad/s).
    pub velocity_scale: f64,
    /// Divides `θd` (rad).
    pub angle_scale: f64,
    /// Divides `θ̈d` (rad/s²).
    pub acceleration_scale: f64,
    /// Divides the disturbance estimate `x̂3` (rad/s²).
    pub disturbance_scale: f64,
    /// Appends the true state `θ, θ̇ / velocity_scale`.
    pub privileged: bool,
    /// Appends the measured tracking error `θd − y` averaged over the agent
    /// step's ticks (`/ error_scale`).
    pub mean_error: bool,
}

impl Default for ObservationConfig {
    fn default() -> Self {
        Self {
            error_scale: 0.01,
            velocity_scale: 2.0,
            angle_scale: 1.0,
            acceleration_scale: 5.0,
            disturbance_scale: 50.0,
            privileged: false,
            mean_error: false,
        }
    }
}

/// Reward weights: per agent step,
/// `r = −Σ_j mean|e_j| / e_scale − w_u Σ_j mean (τ_j/φ)² − w_da Σ_j (a_j − a_prev,j)²
/// − w_p Σ_j mean|τ_j θ̇_j|`, the means over the agent step's control ticks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// Error scale `e_scale` (rad).
    pub e_scale: f64,
    /// Torque weight `w_u`.
    pub w_u: f64,
    /// Action-rate weight `w_da`.
    pub w_da: f64,
    /// Power weight `w_p` (1/W): the mechanical power `Σ_j mean|τ_j θ̇_j|`
    /// over the step, the step's share of the `energy` metric divided by its
    /// duration. Off (0) by default.
    pub w_p: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            e_scale: 1e-3,
            w_u: 0.01,
            w_da: 0.01,
            w_p: 0.0,
        }
    }
}

/// The whole environment configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// Control period of the observer and baseline (s).
    pub dt_ctrl: f64,
    /// Control ticks per agent step (the action is held for these).
    pub frame_skip: u32,
    /// RK4 steps of the plant per control tick.
    pub n_sub: u32,
    /// Episode length (s); the episode is truncated after it.
    pub duration: f64,
    /// Direct or residual control.
    pub control: Control,
    /// The baseline's name (`list_baselines()`); it runs in both modes.
    pub baseline: String,
    /// Residual torque per unit action (N·m).
    pub residual_scale: f64,
    /// The parameters the `gains` and `gains+residual` modes schedule.
    pub schedule: ScheduleConfig,
    /// The baseline's observer gains (`k1, k2, k3`, the FTESO's `alpha1..3`
    /// and `eta1..3`); the paper's Table 3 by default.
    pub observer_params: ObserverParams,
    /// The baseline's law gains (`k1, k2` per joint, `p, q`, `epsilon`, `psi`,
    /// `varpi`); the paper's by default.
    pub law_params: SlidingModeParams,
    /// The classical laws' gains (`pd`, `pid`, `ctc`: `kp`, `kd`, PID's `ki`
    /// and `integral_limit`, per joint); docs/model.md §10.9 by default.
    pub classical_params: ClassicalParams,
    /// The limiter's ramp and bound `φ` (N·m); `φ` also scales direct actions.
    pub limiter: LimiterParams,
    /// Velocity signal of the baseline's error rate.
    pub velocity: Velocity,
    /// The reference generator.
    pub reference: ReferenceConfig,
    /// The disturbance generator.
    pub disturbance: DisturbanceConfig,
    /// The ocean current (docs/model.md §4.3); still water by default.
    pub current: CurrentConfig,
    /// The generator of every Ornstein–Uhlenbeck term of `disturbance` and
    /// `current` (docs/model.md §8); unset (the default), each term keeps
    /// its own `generator`.
    pub ou_generator: Option<NoiseGenerator>,
    /// Standard deviation of the sensor noise on θ (rad).
    pub sensor_noise: f64,
    /// The generator of the sensor noise's Gaussian draws (docs/model.md §8).
    pub sensor_noise_generator: NoiseGenerator,
    /// Evaluate the disturbance at the RK4 stage times instead of holding it
    /// over each control period; needs a smooth disturbance.
    pub continuous_disturbance: bool,
    /// The true plant (before randomisation).
    pub plant: PlantParams,
    /// The baseline's nominal model; stays fixed under randomisation.
    pub nominal: PlantParams,
    /// Domain randomisation of the true plant.
    pub randomize: Randomization,
    /// Initial-state distribution.
    pub initial_state: InitialState,
    /// Observation options.
    pub observation: ObservationConfig,
    /// Reward weights.
    pub reward: RewardConfig,
    /// An episode terminates when any `|θd − θ|` exceeds this (rad).
    pub max_error: f64,
    /// When an impulse counts as recovered from, for the episode metrics
    /// (docs/model.md §13).
    pub recovery: RecoveryConfig,
    /// Autoreset mode.
    pub autoreset: Autoreset,
    /// Threads stepping the batch: 0 (the default) chooses from the batch's
    /// work, the cores the process may use and `RAYON_NUM_THREADS` /
    /// `OMP_NUM_THREADS` (which Ray sets to a worker's CPU share); 1 steps
    /// serially. Results are the same bits whatever the count.
    pub num_threads: usize,
    /// Vector instructions of the kernel (`auto`, `baseline`, `avx2`,
    /// `avx512`); results are the same bits with each.
    pub instruction_set: InstructionSet,
}

impl Default for EnvConfig {
    fn default() -> Self {
        let scenario = ScenarioConfig::random_tracking();
        Self {
            dt_ctrl: 1e-4,
            frame_skip: 100,
            n_sub: 1,
            duration: 10.0,
            control: Control::Direct,
            baseline: "fteso-gftsmc".to_owned(),
            residual_scale: 5.0,
            schedule: ScheduleConfig::default(),
            observer_params: ObserverParams::default(),
            law_params: SlidingModeParams::default(),
            classical_params: ClassicalParams::default(),
            limiter: LimiterParams::default(),
            velocity: Velocity::default(),
            reference: scenario.reference,
            disturbance: scenario.disturbance,
            current: scenario.current,
            ou_generator: None,
            sensor_noise: 0.0,
            sensor_noise_generator: NoiseGenerator::default(),
            continuous_disturbance: false,
            plant: PlantParams::default(),
            nominal: PlantParams::default(),
            randomize: Randomization::default(),
            initial_state: InitialState::default(),
            observation: ObservationConfig::default(),
            reward: RewardConfig::default(),
            max_error: 1.0,
            recovery: RecoveryConfig::default(),
            autoreset: Autoreset::NextStep,
            num_threads: 0,
            instruction_set: InstructionSet::Auto,
        }
    }
}

impl EnvConfig {
    /// The paper's scenario (θd = sin t, the paper's disturbance, zero initial
    /// state, 20 s) with the given control mode.
    pub fn paper(control: Control) -> Self {
        let scenario = ScenarioConfig::paper();
        Self {
            control,
            duration: 20.0,
            reference: scenario.reference,
            disturbance: scenario.disturbance,
            initial_state: InitialState {
                relative_to_reference: false,
                theta: [0.0, 0.0],
                theta_dot: [0.0, 0.0],
            },
            ..Self::default()
        }
    }

    /// Agent steps per episode.
    pub fn episode_steps(&self) -> u64 {
        ((self.duration / (self.dt_ctrl * self.frame_skip as f64)).round() as u64).max(1)
    }

    /// The baseline configuration this environment runs.
    pub fn baseline_config(&self) -> Result<BaselineConfig> {
        let mut b = BaselineConfig::from_name(&self.baseline).map_err(|e| match e {
            hydroarm_control::ControlError::UnknownName { name, expected, .. } => {
                crate::error::invalid(
                    "baseline",
                    format!("{name:?}"),
                    &format!("must be one of: {expected}"),
                )
            }
            other => other.into(),
        })?;
        b.observer_params = self.observer_params;
        b.law_params = self.law_params;
        b.classical_params = self.classical_params;
        b.limiter = self.limiter;
        b.velocity = self.velocity;
        b.nominal = self.nominal;
        Ok(b)
    }

    /// The scenario configuration, its Ornstein–Uhlenbeck terms drawing
    /// from `ou_generator` where that is set.
    pub fn scenario(&self) -> ScenarioConfig {
        let scenario = ScenarioConfig {
            reference: self.reference.clone(),
            disturbance: self.disturbance.clone(),
            current: self.current.clone(),
        };
        match self.ou_generator {
            Some(generator) => scenario.with_noise_generator(generator),
            None => scenario,
        }
    }

    /// Checks every field against its domain; the error names the field (as a
    /// dotted path), the value and the domain. The domains (units as in the
    /// field docs): `dt_ctrl` in [1e-6, 0.1] s, `frame_skip` in [1, 1e6],
    /// `n_sub` in [1, 1000], `duration` in (0, 1e5] s with at most 1e9 agent
    /// steps, `residual_scale` in [0, 1e3] N·m, `sensor_noise` in [0, 0.1] rad,
    /// `max_error` in (0, 100] rad, the observation scales in [1e-9, 1e9],
    /// `reward.e_scale` in [1e-9, 1e3] rad, `reward.w_u`, `reward.w_da` and `reward.w_p` in
    /// [0, 1e6], `initial_state.theta` within ±2π rad and
    /// `initial_state.theta_dot` within ±100 rad/s, `recovery.tolerance` in
    /// (0, 100] rad, `recovery.hold` in [0, 1e5] s; the plant, nominal model,
    /// baseline parameters and scenario generators by their own validation.
    pub fn validate(&self) -> Result<()> {
        crate::tick::check_loop_fields(self.dt_ctrl, self.n_sub, self.sensor_noise)?;
        if !(1..=MAX_FRAME_SKIP).contains(&self.frame_skip) {
            return Err(invalid(
                "frame_skip",
                self.frame_skip,
                &format!("must be in [1, {MAX_FRAME_SKIP}]"),
            ));
        }
        check(
            "duration",
            self.duration,
            self.duration > 0.0 && self.duration <= MAX_DURATION,
            "must be in (0, 1e5] s",
        )?;
        let steps = self.duration / (self.dt_ctrl * self.frame_skip as f64);
        check(
            "duration",
            self.duration,
            steps <= MAX_EPISODE_STEPS,
            "must be at most 1e9 agent steps (duration / (dt_ctrl · frame_skip))",
        )?;
        check_in("residual_scale", self.residual_scale, 0.0, 1e3, "N·m")?;
        check(
            "max_error",
            self.max_error,
            self.max_error > 0.0 && self.max_error <= 100.0,
            "must be in (0, 100] rad",
        )?;
        self.recovery.validate()?;
        let o = &self.observation;
        for (field, v) in [
            ("observation.error_scale", o.error_scale),
            ("observation.velocity_scale", o.velocity_scale),
            ("observation.angle_scale", o.angle_scale),
            ("observation.acceleration_scale", o.acceleration_scale),
            ("observation.disturbance_scale", o.disturbance_scale),
        ] {
            check_in(field, v, 1e-9, 1e9, "")?;
        }
        let r = &self.reward;
        check_in("reward.e_scale", r.e_scale, 1e-9, 1e3, "rad")?;
        check_in("reward.w_u", r.w_u, 0.0, 1e6, "")?;
        check_in("reward.w_da", r.w_da, 0.0, 1e6, "")?;
        check_in("reward.w_p", r.w_p, 0.0, 1e6, "")?;
        let tau = std::f64::consts::TAU;
        for (field, r, bound) in [
            ("initial_state.theta", self.initial_state.theta, tau),
            (
                "initial_state.theta_dot",
                self.initial_state.theta_dot,
                100.0,
            ),
        ] {
            for (k, v) in r.into_iter().enumerate() {
                check_in(&format!("{field}[{k}]"), v, -bound, bound, "")?;
            }
        }
        let range = |field: &str, r: Range| -> Result<()> {
            check(&format!("{field}[0]"), r[0], true, "")?;
            check(
                &format!("{field}[1]"),
                r[1],
                r[0] <= r[1],
                "must not be below the range's lower end",
            )
        };
        range("initial_state.theta", self.initial_state.theta)?;
        range("initial_state.theta_dot", self.initial_state.theta_dot)?;
        let z = &self.randomize;
        for (field, r) in [
            ("randomize.cd", z.cd),
            ("randomize.cm", z.cm),
            ("randomize.payload_mass", z.payload_mass),
            ("randomize.m1", z.m1),
            ("randomize.m2", z.m2),
            ("randomize.rho", z.rho),
        ] {
            if let Some(r) = r {
                range(field, r)?;
            }
        }
        // Every corner of the randomised plant must be a valid plant.
        for corner in 0..64u32 {
            let pick = |r: Option<Range>, bit: u32, base: f64| {
                r.map_or(base, |r| r[((corner >> bit) & 1) as usize])
            };
            let p = &self.plant;
            let params = PlantParams {
                cd: pick(z.cd, 0, p.cd),
                cm: pick(z.cm, 1, p.cm),
                payload_mass: pick(z.payload_mass, 2, p.payload_mass),
                m1: pick(z.m1, 3, p.m1),
                m2: pick(z.m2, 4, p.m2),
                rho: pick(z.rho, 5, p.rho),
                ..*p
            };
            params.validate().map_err(|e| prefix("plant", e.into()))?;
        }
        self.nominal
            .validate()
            .map_err(|e| prefix("nominal", e.into()))?;
        self.observer_params
            .validate()
            .map_err(|e| prefix("observer_params", e.into()))?;
        self.law_params
            .validate()
            .map_err(|e| prefix("law_params", e.into()))?;
        self.classical_params
            .validate()
            .map_err(|e| prefix("classical_params", e.into()))?;
        hydroarm_control::Limiter::new(self.limiter, true)
            .map_err(|e| prefix("limiter", e.into()))?;
        let baseline = hydroarm_control::Baseline::new(self.baseline_config()?)?;
        self.controller_plan(&baseline)?;
        self.scenario().validate()?;
        Ok(())
    }

    /// The schedule of the control mode (empty unless it schedules) and the
    /// controller's randomisation ranges, checked together: every value a
    /// schedule can reach from the config's gains or a randomised corner
    /// must lie in its parameter's domain.
    pub fn controller_plan(
        &self,
        baseline: &hydroarm_control::Baseline,
    ) -> Result<(Schedule, ControllerRanges)> {
        let ranges = ControllerRanges::new(&self.randomize.controller, baseline)?;
        let schedule = if self.control.schedules() {
            Schedule::new(&self.schedule, baseline)?
        } else {
            Schedule::none()
        };
        let (lo, hi) = ranges.corners(baseline.gains());
        schedule.check_corners(&lo, &hi, "the configured or randomised")?;
        Ok((schedule, ranges))
    }

    /// Action components per environment: 2 (a torque) in the `direct` and
    /// `residual` modes; 2 per scheduled parameter in `gains`, plus 2 in
    /// `gains+residual`.
    pub fn action_dim(&self, schedule: &Schedule) -> usize {
        2 * (usize::from(self.control.has_torque()) + schedule.knobs().len())
    }
}

/// Puts `section.` before the field of a plant- or control-parameter error.
fn prefix(section: &str, e: crate::EnvError) -> crate::EnvError {
    match e {
        crate::EnvError::Plant(hydroarm_plant::PlantError::InvalidParameter {
            field,
            value,
            reason,
        }) => invalid(&format!("{section}.{field}"), value, reason),
        crate::EnvError::Control(hydroarm_control::ControlError::InvalidParameter {
            field,
            value,
            reason,
        }) => invalid(&format!("{section}.{field}"), value, reason),
        other => other,
    }
}
