//! A batch of N environments stepped together.
//!
//! The batch is stored as structure of arrays across environments: one
//! array per part of the per-environment state (closed-loop lanes, true
//! plants, scenarios, random streams, metric accumulators, …) and one flat
//! output buffer per quantity. One kernel ([`crate::tick::tick`]) steps every
//! environment whatever N is, in blocks of [`BLOCK`] environments whose
//! loops run lane by lane in vector registers for an agent step
//! (`frame_skip` ticks); the last block of a batch is padded. The kernel is
//! compiled for AVX-512, AVX2 and baseline x86-64 (or the target's own
//! instructions), and the fastest the CPU supports is chosen at run time.
//! Every lane goes through the same IEEE operations on every path, so a
//! single environment is a batch of one and results do not depend on the
//! batch size, the thread count or the instruction set: environments never
//! share a random stream, and each is stepped by the same code.
//!
//! The batch is split across threads (rayon) by splitting every array at the
//! same block boundaries.

use hydroarm_control::{Baseline, BaselineConfig};
use hydroarm_plant::{Lanes, Mask, Model, Pair, Plant, PlantParams, State};
use hydroarm_scenario::{stream_rng, Scenario, ScenarioConfig, ScenarioRng};
use nalgebra::Vector2;
use rand::RngExt;

use crate::config::{Autoreset, Control, EnvConfig, InstructionSet, Range};
use crate::error::{EnvError, Result};
use crate::metrics::{Metrics, MetricsAccumulator, MetricsLanes};
use crate::tick::{tick, Block, Drive, DriveMode, Lane, LoopSettings, BLOCK};

/// Per-joint observation features, in order; each is two values (joint 1, joint 2).
pub const OBSERVATION_FEATURES: [&str; 11] = [
    "tracking_error",
    "error_rate",
    "sin_theta",
    "cos_theta",
    "velocity_estimate",
    "theta_d",
    "theta_d_dot",
    "theta_d_ddot",
    "disturbance_estimate",
    "baseline_torque",
    "previous_action",
];

/// Features appended when `observation.privileged` is on.
pub const PRIVILEGED_FEATURES: [&str; 2] = ["true_theta", "true_theta_dot"];

/// Why an episode terminated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum Divergence {
    /// It did not.
    #[default]
    None = 0,
    /// A tracking error exceeded `max_error`.
    MaxError = 1,
    /// The state stopped being finite (it was left at its last finite value).
    NonFinite = 2,
}

/// Output buffers of one step, one entry (or `obs_dim` entries) per environment.
#[derive(Debug)]
pub struct Outputs<'a> {
    /// Observations, `num_envs × obs_dim`.
    pub obs: &'a mut [f32],
    /// Rewards.
    pub rewards: &'a mut [f64],
    /// Episode ended by failure.
    pub terminated: &'a mut [bool],
    /// Episode ended by the time limit.
    pub truncated: &'a mut [bool],
    /// Final observations of episodes that ended and were reset in the same step.
    pub final_obs: &'a mut [f32],
    /// Whether `final_obs` holds a final observation for the environment.
    pub has_final: &'a mut [bool],
    /// The step's unweighted reward terms: `Σ_j mean|e_j|` (rad),
    /// `Σ_j mean(τ_j/φ)²`, `Σ_j (a_j − a_prev,j)²`; three per environment.
    pub reward_terms: &'a mut [f64],
    /// [`Divergence`] code of the step.
    pub diverged: &'a mut [u8],
    /// State for rendering: `θ1, θ2, θ̇1, θ̇2, θd1, θd2, τ1, τ2, t`; nine per environment.
    pub render: &'a mut [f64],
}

/// Owned output buffers, for Rust users, tests and benchmarks.
#[derive(Debug, Clone, Default)]
pub struct Buffers {
    /// See [`Outputs::obs`].
    pub obs: Vec<f32>,
    /// See [`Outputs::rewards`].
    pub rewards: Vec<f64>,
    /// See [`Outputs::terminated`].
    pub terminated: Vec<bool>,
    /// See [`Outputs::truncated`].
    pub truncated: Vec<bool>,
    /// See [`Outputs::final_obs`].
    pub final_obs: Vec<f32>,
    /// See [`Outputs::has_final`].
    pub has_final: Vec<bool>,
    /// See [`Outputs::reward_terms`].
    pub reward_terms: Vec<f64>,
    /// See [`Outputs::diverged`].
    pub diverged: Vec<u8>,
    /// See [`Outputs::render`].
    pub render: Vec<f64>,
}

/// Floats per environment in [`Outputs::render`].
pub const RENDER_WIDTH: usize = 9;
/// Floats per environment in [`Outputs::reward_terms`].
pub const REWARD_TERMS: usize = 3;

impl Buffers {
    /// Buffers sized for `env`.
    pub fn for_env(env: &VecEnv) -> Self {
        let (n, d) = (env.num_envs(), env.obs_dim());
        Self {
            obs: vec![0.0; n * d],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            final_obs: vec![0.0; n * d],
            has_final: vec![false; n],
            reward_terms: vec![0.0; n * REWARD_TERMS],
            diverged: vec![0; n],
            render: vec![0.0; n * RENDER_WIDTH],
        }
    }

    /// Borrows every buffer.
    pub fn outputs(&mut self) -> Outputs<'_> {
        Outputs {
            obs: &mut self.obs,
            rewards: &mut self.rewards,
            terminated: &mut self.terminated,
            truncated: &mut self.truncated,
            final_obs: &mut self.final_obs,
            has_final: &mut self.has_final,
            reward_terms: &mut self.reward_terms,
            diverged: &mut self.diverged,
            render: &mut self.render,
        }
    }
}

/// What every environment of the batch shares.
#[derive(Debug)]
struct Shared {
    config: EnvConfig,
    scenario: ScenarioConfig,
    baseline: Baseline,
    settings: LoopSettings,
    episode_steps: u64,
    obs_dim: usize,
    phi: f64,
    isa: InstructionSet,
}

/// The episode phase of one environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum Phase {
    /// Never reset.
    #[default]
    New,
    /// In an episode.
    Running,
    /// Its episode ended; it resets on the next step (NEXT_STEP) or waits for `reset` (DISABLED).
    Ended,
}

/// Per-environment state, one array per part.
#[derive(Debug)]
struct Batch {
    lanes: Vec<Lane>,
    plants: Vec<Plant>,
    scenarios: Vec<Scenario>,
    rngs: Vec<ScenarioRng>,
    metrics: Vec<MetricsAccumulator>,
    finished: Vec<Metrics>,
    steps: Vec<u64>,
    prev_action: Vec<[f64; 2]>,
    last_tau: Vec<[f64; 2]>,
    phase: Vec<Phase>,
}

/// Mutable views of the same environments in every part of the batch and
/// every output buffer.
struct Slots<'a> {
    lanes: &'a mut [Lane],
    plants: &'a mut [Plant],
    scenarios: &'a mut [Scenario],
    rngs: &'a mut [ScenarioRng],
    metrics: &'a mut [MetricsAccumulator],
    finished: &'a mut [Metrics],
    steps: &'a mut [u64],
    prev_action: &'a mut [[f64; 2]],
    last_tau: &'a mut [[f64; 2]],
    phase: &'a mut [Phase],
    obs: &'a mut [f32],
    rewards: &'a mut [f64],
    terminated: &'a mut [bool],
    truncated: &'a mut [bool],
    final_obs: &'a mut [f32],
    has_final: &'a mut [bool],
    reward_terms: &'a mut [f64],
    diverged: &'a mut [u8],
    render: &'a mut [f64],
    /// `(action, seed)` per environment: the action of a step, the seed of a reset.
    commands: &'a [Option<[f64; 2]>],
    seeds: &'a [Option<u64>],
    /// Index in the batch of the first environment here.
    offset: usize,
}

impl<'a> Slots<'a> {
    fn len(&self) -> usize {
        self.lanes.len()
    }

    /// Splits every array after the first `mid` environments.
    fn split_at(self, mid: usize, obs_dim: usize) -> (Slots<'a>, Slots<'a>) {
        macro_rules! split {
            ($($field:ident * $width:expr),* ; $($shared:ident),*) => {{
                $(let $field = self.$field.split_at_mut(mid * $width);)*
                $(let $shared = self.$shared.split_at(mid);)*
                (
                    Slots { $($field: $field.0,)* $($shared: $shared.0,)* offset: self.offset },
                    Slots { $($field: $field.1,)* $($shared: $shared.1,)* offset: self.offset + mid },
                )
            }};
        }
        split!(lanes * 1, plants * 1, scenarios * 1, rngs * 1, metrics * 1, finished * 1, steps * 1,
            prev_action * 1, last_tau * 1, phase * 1, obs * obs_dim, rewards * 1, terminated * 1,
            truncated * 1, final_obs * obs_dim, has_final * 1, reward_terms * REWARD_TERMS,
            diverged * 1, render * RENDER_WIDTH; commands, seeds)
    }
}

/// N environments of one configuration, stepped together.
#[derive(Debug)]
pub struct VecEnv {
    shared: Shared,
    batch: Batch,
    pool: Option<rayon::ThreadPool>,
    commands: Vec<Option<[f64; 2]>>,
    seeds: Vec<Option<u64>>,
}

impl VecEnv {
    /// Builds `num_envs` environments; invalid configuration is rejected here.
    /// Call [`VecEnv::reset`] before the first step.
    pub fn new(config: EnvConfig, num_envs: usize) -> Result<Self> {
        if num_envs == 0 {
            return Err(crate::error::invalid("num_envs", 0, "must be at least 1"));
        }
        config.validate()?;
        let baseline = Baseline::new(config.baseline_config()?)?;
        let obs_dim = 2
            * (OBSERVATION_FEATURES.len()
                + if config.observation.privileged {
                    PRIVILEGED_FEATURES.len()
                } else {
                    0
                });
        let scenario = config.scenario();
        let plant = Plant::new(config.plant)?;
        let mut rng = stream_rng(0, 0);
        let placeholder = Scenario::new(&scenario, config.duration, &mut rng)?;
        let settings = LoopSettings::new(
            config.dt_ctrl,
            config.n_sub,
            config.sensor_noise,
            config.continuous_disturbance,
            &placeholder.disturbance,
        )?;
        let pool = match config.num_threads {
            0 | 1 => None,
            n => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .map_err(|e| {
                        EnvError::InvalidState(format!("cannot start {n} threads: {e}"))
                    })?,
            ),
        };
        let shared = Shared {
            settings,
            episode_steps: config.episode_steps(),
            phi: config.limiter.phi_max,
            obs_dim,
            isa: config.instruction_set.resolve()?,
            scenario,
            baseline,
            config,
        };
        let n = num_envs;
        Ok(Self {
            batch: Batch {
                lanes: vec![Lane::default(); n],
                plants: vec![plant; n],
                scenarios: vec![placeholder; n],
                rngs: (0..n as u64).map(|i| stream_rng(0, i)).collect(),
                metrics: vec![MetricsAccumulator::default(); n],
                finished: vec![Metrics::default(); n],
                steps: vec![0; n],
                prev_action: vec![[0.0; 2]; n],
                last_tau: vec![[0.0; 2]; n],
                phase: vec![Phase::New; n],
            },
            shared,
            pool,
            commands: vec![None; n],
            seeds: vec![None; n],
        })
    }

    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.batch.lanes.len()
    }

    /// Length of one observation.
    pub fn obs_dim(&self) -> usize {
        self.shared.obs_dim
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.shared.config
    }

    /// The instruction set the kernel runs on (`Auto` resolved).
    pub fn instruction_set(&self) -> InstructionSet {
        self.shared.isa
    }

    /// The baseline's configuration.
    pub fn baseline_config(&self) -> &BaselineConfig {
        self.shared.baseline.config()
    }

    /// Agent steps per episode.
    pub fn episode_steps(&self) -> u64 {
        self.shared.episode_steps
    }

    /// The metrics of environment `i`'s last finished episode.
    pub fn episode_metrics(&self, i: usize) -> Metrics {
        self.batch.finished[i]
    }

    /// The true plant parameters of environment `i`'s current episode.
    pub fn plant_params(&self, i: usize) -> PlantParams {
        *self.batch.plants[i].params()
    }

    /// The current true state of environment `i`.
    pub fn state(&self, i: usize) -> State {
        self.batch.lanes[i].state
    }

    /// Resets the environments selected by `mask` (all if `None`). With
    /// `seed`, environment `i` gets the stream of seed `seed + i` (Gymnasium's
    /// convention, so environment `i` of a batch matches a single environment
    /// reset with `seed + i`); `seeds` gives each environment its own seed.
    /// Without either, each continues its own stream.
    pub fn reset(
        &mut self,
        seed: Option<u64>,
        seeds: Option<&[u64]>,
        mask: Option<&[bool]>,
        out: Outputs<'_>,
    ) -> Result<()> {
        let n = self.num_envs();
        if let Some(s) = seeds {
            if s.len() != n {
                return Err(EnvError::InvalidState(format!(
                    "seeds has {} entries for {n} environments",
                    s.len()
                )));
            }
        }
        if let Some(m) = mask {
            if m.len() != n {
                return Err(EnvError::InvalidState(format!(
                    "mask has {} entries for {n} environments",
                    m.len()
                )));
            }
        }
        for i in 0..n {
            let selected = mask.is_none_or(|m| m[i]);
            self.commands[i] = None;
            self.seeds[i] = match (selected, seeds, seed) {
                (false, _, _) => None,
                (true, Some(s), _) => Some(s[i]),
                (true, None, Some(s)) => Some(s.wrapping_add(i as u64)),
                (true, None, None) => None,
            };
            if selected && self.seeds[i].is_none() && self.batch.phase[i] == Phase::New {
                // First reset without a seed: a fixed default stream per environment.
                self.seeds[i] = Some(i as u64);
            }
        }
        let selected: Vec<bool> = (0..n).map(|i| mask.is_none_or(|m| m[i])).collect();
        self.run(out, |shared, slots| {
            for i in 0..slots.len() {
                if selected[slots.offset + i] {
                    reset_one(shared, slots, i);
                }
            }
        })
    }

    /// Steps every environment with `actions` (`num_envs × 2`, row-major).
    /// Actions are clipped to `[−1, 1]`. A non-finite action or a wrong
    /// length is an error that leaves every environment untouched.
    pub fn step(&mut self, actions: &[f64], out: Outputs<'_>) -> Result<()> {
        let n = self.num_envs();
        if actions.len() != 2 * n {
            return Err(EnvError::InvalidAction(format!(
                "expected {} values ({n} environments × 2 joints), got {}",
                2 * n,
                actions.len()
            )));
        }
        if let Some(k) = actions.iter().position(|a| !a.is_finite()) {
            return Err(EnvError::InvalidAction(format!(
                "action of environment {} joint {} is {}; actions must be finite",
                k / 2,
                k % 2,
                actions[k]
            )));
        }
        for i in 0..n {
            match self.batch.phase[i] {
                Phase::New => return Err(EnvError::InvalidState("call reset() before step()".to_owned())),
                Phase::Ended if self.shared.config.autoreset == Autoreset::Disabled => {
                    return Err(EnvError::InvalidState(format!(
                        "environment {i}'s episode has ended and autoreset is disabled: reset it first"
                    )))
                }
                _ => {}
            }
            self.commands[i] = Some([
                actions[2 * i].clamp(-1.0, 1.0),
                actions[2 * i + 1].clamp(-1.0, 1.0),
            ]);
            self.seeds[i] = None;
        }
        self.run(out, |shared, slots| {
            for start in (0..slots.len()).step_by(BLOCK) {
                let n = BLOCK.min(slots.len() - start);
                if n > NARROW_MAX {
                    step_block::<BLOCK>(shared, slots, start, n);
                } else {
                    // A nearly empty block costs more than its lanes one at a time.
                    for i in start..start + n {
                        step_block::<1>(shared, slots, i, 1);
                    }
                }
            }
        })
    }

    /// Runs `f` on every environment, split across the pool's threads.
    fn run(&mut self, out: Outputs<'_>, f: impl Fn(&Shared, &mut Slots<'_>) + Sync) -> Result<()> {
        let n = self.num_envs();
        let d = self.shared.obs_dim;
        let expect = |name: &str, len: usize, want: usize| {
            if len == want {
                Ok(())
            } else {
                Err(EnvError::InvalidState(format!(
                    "output buffer `{name}` has {len} entries, expected {want}"
                )))
            }
        };
        expect("obs", out.obs.len(), n * d)?;
        expect("final_obs", out.final_obs.len(), n * d)?;
        expect("rewards", out.rewards.len(), n)?;
        expect("terminated", out.terminated.len(), n)?;
        expect("truncated", out.truncated.len(), n)?;
        expect("has_final", out.has_final.len(), n)?;
        expect("diverged", out.diverged.len(), n)?;
        expect("reward_terms", out.reward_terms.len(), n * REWARD_TERMS)?;
        expect("render", out.render.len(), n * RENDER_WIDTH)?;
        let b = &mut self.batch;
        let slots = Slots {
            lanes: &mut b.lanes,
            plants: &mut b.plants,
            scenarios: &mut b.scenarios,
            rngs: &mut b.rngs,
            metrics: &mut b.metrics,
            finished: &mut b.finished,
            steps: &mut b.steps,
            prev_action: &mut b.prev_action,
            last_tau: &mut b.last_tau,
            phase: &mut b.phase,
            obs: out.obs,
            rewards: out.rewards,
            terminated: out.terminated,
            truncated: out.truncated,
            final_obs: out.final_obs,
            has_final: out.has_final,
            reward_terms: out.reward_terms,
            diverged: out.diverged,
            render: out.render,
            commands: &self.commands,
            seeds: &self.seeds,
            offset: 0,
        };
        let shared = &self.shared;
        let grain = |threads: usize| n.div_ceil(BLOCK).div_ceil(4 * threads).max(1) * BLOCK;
        match &self.pool {
            Some(pool) => {
                let grain = grain(pool.current_num_threads());
                pool.install(|| run_split(shared, slots, grain, &f))
            }
            // 0: rayon's global pool.
            None if shared.config.num_threads == 0 => {
                run_split(shared, slots, grain(rayon::current_num_threads()), &f)
            }
            None => {
                let mut slots = slots;
                f(shared, &mut slots)
            }
        }
        Ok(())
    }
}

/// Runs `f` on halves of `slots` in parallel until they are at most `grain`
/// environments; every split falls on a block boundary.
fn run_split(
    shared: &Shared,
    mut slots: Slots<'_>,
    grain: usize,
    f: &(impl Fn(&Shared, &mut Slots<'_>) + Sync),
) {
    let n = slots.len();
    if n <= grain {
        return f(shared, &mut slots);
    }
    let mid = (n / 2).div_ceil(BLOCK) * BLOCK;
    let (left, right) = slots.split_at(mid, shared.obs_dim);
    rayon::join(
        || run_split(shared, left, grain, f),
        || run_split(shared, right, grain, f),
    );
}

/// Draws from `[lo, hi]`, without touching the stream when the range is a point.
fn draw(rng: &mut ScenarioRng, r: Range) -> f64 {
    if r[0] == r[1] {
        r[0]
    } else {
        rng.random_range(r[0]..=r[1])
    }
}

/// Starts a new episode of environment `i` and writes its first observation.
fn reset_one(shared: &Shared, s: &mut Slots<'_>, i: usize) {
    let config = &shared.config;
    let rng = &mut s.rngs[i];
    if let Some(seed) = s.seeds[i] {
        *rng = stream_rng(seed, 0);
    }
    s.scenarios[i] = Scenario::new(&shared.scenario, config.duration, rng)
        .expect("scenario validated at construction");
    let z = &config.randomize;
    let mut params = config.plant;
    for (field, range) in [
        (&mut params.cd, z.cd),
        (&mut params.cm, z.cm),
        (&mut params.payload_mass, z.payload_mass),
        (&mut params.m1, z.m1),
        (&mut params.m2, z.m2),
        (&mut params.rho, z.rho),
    ] {
        if let Some(r) = range {
            *field = draw(rng, r);
        }
    }
    s.plants[i] = Plant::new(params).expect("randomisation corners validated at construction");
    let init = &config.initial_state;
    let (mut theta, mut theta_dot) = (Vector2::zeros(), Vector2::zeros());
    if init.relative_to_reference {
        let r = s.scenarios[i].sample_reference(0.0);
        theta = r.theta_d;
        theta_dot = r.theta_d_dot;
    }
    for j in 0..2 {
        theta[j] += draw(rng, init.theta);
        theta_dot[j] += draw(rng, init.theta_dot);
    }
    s.lanes[i] = Lane::start(State { theta, theta_dot }, &shared.settings, rng);
    s.metrics[i] = MetricsAccumulator::default();
    s.steps[i] = 0;
    s.prev_action[i] = [0.0; 2];
    s.last_tau[i] = [0.0; 2];
    s.phase[i] = Phase::Running;
    s.rewards[i] = 0.0;
    s.terminated[i] = false;
    s.truncated[i] = false;
    s.has_final[i] = false;
    s.diverged[i] = Divergence::None as u8;
    s.reward_terms[REWARD_TERMS * i..REWARD_TERMS * (i + 1)].fill(0.0);
    write_observation(shared, s, i, false);
}

/// What one agent step of an environment added up over its ticks.
#[derive(Debug, Clone, Copy, Default)]
struct StepTotals {
    abs_e: [f64; 2],
    tau_sq: [f64; 2],
    ticks: u32,
    last_tau: [f64; 2],
    divergence: Divergence,
}

/// Environments at the end of a batch up to which single lanes are stepped
/// instead of a padded block (a block of 8 costs about as much as 3 single lanes).
const NARROW_MAX: usize = 2;

/// [`StepTotals`] of a block of `W` lanes.
#[derive(Debug, Clone, Copy)]
struct BlockTotals<const W: usize> {
    abs_e: Pair<W>,
    tau_sq: Pair<W>,
    last_tau: Pair<W>,
    ticks: [u32; W],
    divergence: [Divergence; W],
}

impl<const W: usize> Default for BlockTotals<W> {
    fn default() -> Self {
        Self {
            abs_e: [Lanes::splat(0.0); 2],
            tau_sq: [Lanes::splat(0.0); 2],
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
            tau_sq: v(&self.tau_sq),
            ticks: self.ticks[l],
            last_tau: v(&self.last_tau),
            divergence: self.divergence[l],
        }
    }
}

/// One agent step of environments `start .. start + n` (`n ≤ W`) of `s`:
/// `frame_skip` control ticks of a block of `W` lanes with each action held.
/// Environments whose episode ended only reset (NEXT_STEP autoreset).
fn step_block<const W: usize>(shared: &Shared, s: &mut Slots<'_>, start: usize, n: usize) {
    let config = &shared.config;
    let scale = match config.control {
        Control::Direct => shared.phi,
        Control::Residual => config.residual_scale,
    };
    let mut alive = Mask::<W>::splat(false);
    let mut torque = [Lanes::<W>::splat(0.0); 2];
    for l in 0..n {
        let i = start + l;
        s.has_final[i] = false;
        if s.phase[i] == Phase::Ended {
            reset_one(shared, s, i);
            continue;
        }
        let a = s.commands[i].expect("every environment has an action");
        for j in 0..2 {
            torque[j].0[l] = a[j] * scale;
        }
        alive.0[l] = true;
    }
    if !alive.any() {
        return;
    }
    let drive = Drive {
        mode: match config.control {
            Control::Direct => DriveMode::Direct,
            Control::Residual => DriveMode::Residual,
        },
        torque,
    };
    let range = start..start + n;
    let mut block = Block::<W>::gather(&s.lanes[range.clone()]);
    let model = Model::<W>::gather(&s.plants[range.clone()]);
    let mut run = BlockRun {
        scenarios: &mut s.scenarios[range.clone()],
        rngs: &mut s.rngs[range.clone()],
        metrics: &mut s.metrics[range],
        alive,
        block: &mut block,
        totals: BlockTotals::default(),
    };
    Frames {
        shared,
        model: &model,
        drive: &drive,
    }
    .run(&mut run);
    let totals = run.totals;
    for l in 0..n {
        if alive.0[l] {
            s.lanes[start + l] = block.lane(l);
            finish_step(shared, s, start + l, &totals.lane(l));
        }
    }
}

/// What the ticks of a block's agent step read and write.
struct BlockRun<'a, const W: usize> {
    scenarios: &'a mut [Scenario],
    rngs: &'a mut [ScenarioRng],
    metrics: &'a mut [MetricsAccumulator],
    /// Lanes still in their episode.
    alive: Mask<W>,
    block: &'a mut Block<W>,
    totals: BlockTotals<W>,
}

/// The ticks of one agent step of a block: the hot loop, compiled once per
/// instruction set.
struct Frames<'a, const W: usize> {
    shared: &'a Shared,
    model: &'a Model<W>,
    drive: &'a Drive<W>,
}

/// Copies of [`Frames::run_generic`] compiled for more instructions than the
/// build target's baseline; callers check the CPU first.
macro_rules! compiled_for {
    ($($name:ident = $features:literal),* $(,)?) => {$(
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        fn $name(&self, run: &mut BlockRun<'_, W>) {
            self.run_generic(run)
        }
    )*};
}

impl<const W: usize> Frames<'_, W> {
    /// Runs the ticks with the fastest instruction set allowed.
    fn run(&self, run: &mut BlockRun<'_, W>) {
        if W == 1 {
            // A single lane is scalar code: wider registers do not help it.
            return self.run_generic(run);
        }
        match self.shared.isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `InstructionSet::resolve` checked that the CPU has these features.
            InstructionSet::Avx512 => unsafe { self.run_avx512(run) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            InstructionSet::Avx2 => unsafe { self.run_avx2(run) },
            _ => self.run_generic(run),
        }
    }

    compiled_for!(
        run_avx512 = "avx512f,avx512dq,avx512vl,avx2,fma",
        run_avx2 = "avx2,fma",
    );

    #[inline(always)]
    fn run_generic(&self, run: &mut BlockRun<'_, W>) {
        let BlockRun {
            scenarios,
            rngs,
            metrics,
            alive,
            block,
            totals,
        } = run;
        let mut alive = *alive;
        let shared = self.shared;
        let (dt, phi) = (shared.settings.dt_ctrl, shared.phi);
        let max_error = Lanes::splat(shared.config.max_error);
        let mut acc = MetricsLanes::<W>::gather(metrics);
        for _ in 0..shared.config.frame_skip {
            if !alive.any() {
                break;
            }
            let record = tick(
                &shared.settings,
                &shared.baseline,
                self.model,
                scenarios,
                rngs,
                self.drive,
                alive,
                block,
            );
            let sample = record.samples();
            acc.add(&sample, dt, alive);
            for j in 0..2 {
                let t = totals.abs_e[j] + sample.tracking[j].abs();
                totals.abs_e[j] = alive.select(t, totals.abs_e[j]);
                let u = sample.tau[j] / phi;
                totals.tau_sq[j] = alive.select(totals.tau_sq[j] + u * u, totals.tau_sq[j]);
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
        acc.scatter(metrics);
    }
}

/// Rewards, flags, observation and episode end of environment `i` after
/// the ticks of its agent step.
fn finish_step(shared: &Shared, s: &mut Slots<'_>, i: usize, totals: &StepTotals) {
    let config = &shared.config;
    let a = s.commands[i].expect("every environment has an action");
    let StepTotals {
        abs_e,
        tau_sq,
        ticks,
        last_tau,
        divergence,
    } = *totals;
    s.last_tau[i] = last_tau;
    s.steps[i] += 1;
    let n = ticks as f64;
    let tracking = (abs_e[0] + abs_e[1]) / n;
    let torque = (tau_sq[0] + tau_sq[1]) / n;
    let prev = s.prev_action[i];
    let action_rate = (a[0] - prev[0]).powi(2) + (a[1] - prev[1]).powi(2);
    let w = &config.reward;
    s.rewards[i] = -tracking / w.e_scale - w.w_u * torque - w.w_da * action_rate;
    s.reward_terms[REWARD_TERMS * i..REWARD_TERMS * (i + 1)].copy_from_slice(&[
        tracking,
        torque,
        action_rate,
    ]);
    s.prev_action[i] = a;
    // The second line behind the config's domains: an observation or a reward
    // that would not be finite ends the episode as a divergence, and the
    // outputs carry zeros in its place.
    let obs_finite = write_observation(shared, s, i, false);
    let reward_finite = s.rewards[i].is_finite();
    if !reward_finite {
        s.rewards[i] = 0.0;
        s.reward_terms[REWARD_TERMS * i..REWARD_TERMS * (i + 1)].fill(0.0);
    }
    let divergence = if divergence == Divergence::None && !(obs_finite && reward_finite) {
        Divergence::NonFinite
    } else {
        divergence
    };
    let terminated = divergence != Divergence::None;
    let truncated = !terminated && s.steps[i] >= shared.episode_steps;
    s.terminated[i] = terminated;
    s.truncated[i] = truncated;
    s.diverged[i] = divergence as u8;
    if terminated || truncated {
        s.finished[i] = s.metrics[i].finish();
        s.phase[i] = Phase::Ended;
        if config.autoreset == Autoreset::SameStep {
            write_observation(shared, s, i, true);
            let (reward, diverged) = (s.rewards[i], s.diverged[i]);
            let saved: [f64; REWARD_TERMS] = s.reward_terms
                [REWARD_TERMS * i..REWARD_TERMS * (i + 1)]
                .try_into()
                .expect("width");
            reset_one(shared, s, i);
            // The step's outcome stays visible beside the new episode's first observation.
            s.rewards[i] = reward;
            s.terminated[i] = terminated;
            s.truncated[i] = truncated;
            s.diverged[i] = diverged;
            s.reward_terms[REWARD_TERMS * i..REWARD_TERMS * (i + 1)].copy_from_slice(&saved);
            s.has_final[i] = true;
        }
    }
}

/// Clamps into `f32`'s finite range (observations stay finite whatever the state).
fn to_f32(x: f64) -> f32 {
    x.clamp(-1e30, 1e30) as f32
}

/// Writes environment `i`'s observation (into `final_obs` if `final_slot`) and
/// its render state; returns whether every feature was finite (a non-finite
/// one is written as 0).
fn write_observation(shared: &Shared, s: &mut Slots<'_>, i: usize, final_slot: bool) -> bool {
    let o = &shared.config.observation;
    let lane = &s.lanes[i];
    let t = lane.tick as f64 * shared.settings.dt_ctrl;
    let r = s.scenarios[i].sample_reference(t);
    let y = lane.y;
    let command =
        shared
            .baseline
            .command(&lane.xhat, &y, &r.theta_d, &r.theta_d_dot, &r.theta_d_ddot);
    let a = s.prev_action[i];
    let d = shared.obs_dim;
    let buf = if final_slot {
        &mut s.final_obs[d * i..d * (i + 1)]
    } else {
        &mut s.obs[d * i..d * (i + 1)]
    };
    let mut features: [[f64; 2]; 13] = [[0.0; 2]; 13];
    for j in 0..2 {
        features[0][j] = (r.theta_d[j] - y[j]) / o.error_scale;
        features[1][j] = (r.theta_d_dot[j] - lane.xhat.xhat2[j]) / o.velocity_scale;
        features[2][j] = y[j].sin();
        features[3][j] = y[j].cos();
        features[4][j] = lane.xhat.xhat2[j] / o.velocity_scale;
        features[5][j] = r.theta_d[j] / o.angle_scale;
        features[6][j] = r.theta_d_dot[j] / o.velocity_scale;
        features[7][j] = r.theta_d_ddot[j] / o.acceleration_scale;
        features[8][j] = lane.xhat.xhat3[j] / o.disturbance_scale;
        features[9][j] = command.tau_w[j] / shared.phi;
        features[10][j] = a[j];
        features[11][j] = lane.state.theta[j] / o.angle_scale;
        features[12][j] = lane.state.theta_dot[j] / o.velocity_scale;
    }
    let mut finite = true;
    for (k, v) in buf.iter_mut().enumerate() {
        let x = features[k / 2][k % 2];
        finite &= x.is_finite();
        *v = if x.is_finite() { to_f32(x) } else { 0.0 };
    }
    let tau = s.last_tau[i];
    let st = &lane.state;
    s.render[RENDER_WIDTH * i..RENDER_WIDTH * (i + 1)].copy_from_slice(&[
        st.theta[0],
        st.theta[1],
        st.theta_dot[0],
        st.theta_dot[1],
        r.theta_d[0],
        r.theta_d[1],
        tau[0],
        tau[1],
        t,
    ]);
    finite
}
