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
//! A full block keeps its scenario lanes and its plants' model from one
//! agent step to the next (`block::EpisodeLanes`), until one of its
//! environments ends its episode, is reset or is restored.
//!
//! The batch is split across threads (rayon) by splitting every array at the
//! same block boundaries.
//!
//! - [`buffers`]: the output buffers, declared once;
//! - [`batch`]: the per-environment state, declared once, and its splitting;
//! - [`reset`]: a new episode, its randomisation and first observation;
//! - [`block`]: the block loop of an agent step and its instruction-set dispatch;
//! - [`finish`]: reward, termination and autoreset after the ticks;
//! - [`observation`]: the observation and the render state.

mod batch;
mod block;
mod buffers;
mod finish;
mod observation;
mod reset;
mod threads;

use std::sync::Arc;

use hydroarm_control::{Baseline, BaselineConfig, Gains};
use hydroarm_plant::{Plant, PlantParams, State};
use hydroarm_scenario::{stream_rng, Scenario, ScenarioConfig};
use serde::{Deserialize, Serialize};

pub use buffers::{Buffers, Outputs, RENDER_WIDTH, REWARD_TERMS};
pub use finish::Divergence;
pub use observation::{MEAN_ERROR_FEATURE, OBSERVATION_FEATURES, PRIVILEGED_FEATURES};
pub use threads::THREAD_CAP_VARIABLES;

use crate::config::{Autoreset, EnvConfig, InstructionSet};
use crate::error::{EnvError, Result};
use crate::metrics::Metrics;
use crate::recovery::RecoveryRule;
use crate::schedule::{ControllerRanges, NamedValues, Schedule};
use crate::tick::{LoopSettings, BLOCK, HALF_BLOCK};
use batch::{run_split, Batch, Init, Parts, Slots};
use block::{drop_kept, kept_lanes, step_block, KeptLanes, NARROW_MAX};
use reset::{fresh_outputs, reset_one};

/// What every environment of the batch shares.
#[derive(Debug)]
pub(super) struct Shared {
    pub(super) config: EnvConfig,
    pub(super) scenario: ScenarioConfig,
    pub(super) baseline: Baseline,
    /// The parameters the action schedules (empty unless a gains mode).
    pub(super) schedule: Schedule,
    /// The controller parameters drawn per episode.
    pub(super) ranges: ControllerRanges,
    /// Action components per environment.
    pub(super) action_dim: usize,
    pub(super) settings: LoopSettings,
    /// The recovery rule of the episode metrics at `dt_ctrl`.
    pub(super) recovery: RecoveryRule,
    pub(super) episode_steps: u64,
    pub(super) obs_dim: usize,
    pub(super) phi: f64,
    pub(super) isa: InstructionSet,
    /// The configuration a snapshot records, computed once ([`result_config`]).
    pub(super) snapshot_config: String,
}

/// The episode phase of one environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub(super) enum Phase {
    /// Never reset.
    #[default]
    New,
    /// In an episode.
    Running,
    /// Its episode ended; it resets on the next step (NEXT_STEP) or waits for `reset` (DISABLED).
    Ended,
}

/// The complete state of one environment, from [`VecEnv::snapshot`]:
/// plant, observer, pending measurement, scenario with its cursors and
/// random streams, controller parameters, step counters, metric sums and
/// episode phase.
/// [`VecEnv::restore`] continues from it bit for bit.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EnvSnapshot {
    magic: [u8; 4],
    format: u32,
    /// The configuration it belongs to, as JSON, without the fields that do
    /// not change results (threads, instruction set, autoreset mode).
    config: String,
    parts: Parts,
}

/// The first bytes of a serialised [`EnvSnapshot`].
const SNAPSHOT_MAGIC: [u8; 4] = *b"HYAS";
/// The layout version of [`EnvSnapshot`]; restoring another is an error.
const SNAPSHOT_FORMAT: u32 = 5;

impl EnvSnapshot {
    /// The snapshot as bytes (postcard), for pickling and files.
    pub fn to_bytes(&self) -> Vec<u8> {
        postcard::to_stdvec(self).expect("snapshots serialise")
    }

    /// A snapshot from [`EnvSnapshot::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let snapshot: Self = postcard::from_bytes(bytes)
            .map_err(|e| EnvError::Snapshot(format!("not a hydroarm environment state ({e})")))?;
        if snapshot.magic != SNAPSHOT_MAGIC {
            return Err(EnvError::Snapshot(
                "not a hydroarm environment state (wrong header)".to_owned(),
            ));
        }
        if snapshot.format != SNAPSHOT_FORMAT {
            return Err(EnvError::Snapshot(format!(
                "state format {} is not this version's {SNAPSHOT_FORMAT}",
                snapshot.format
            )));
        }
        Ok(snapshot)
    }
}

/// `config` as JSON without the fields that do not change results.
fn result_config(config: &EnvConfig) -> String {
    let mut config = config.clone();
    config.num_threads = 1;
    config.instruction_set = InstructionSet::Auto;
    config.autoreset = Autoreset::NextStep;
    serde_json::to_string(&config).expect("configs serialise")
}

/// N environments of one configuration, stepped together.
#[derive(Debug)]
pub struct VecEnv {
    shared: Shared,
    batch: Batch,
    pool: Option<rayon::ThreadPool>,
    /// The last step's clipped actions, `action_dim` per environment.
    actions: Vec<f64>,
    seeds: Vec<Option<u64>>,
    /// The lanes of each full block of [`BLOCK`] environments, kept across
    /// agent steps.
    kept: Vec<KeptLanes>,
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
        let (schedule, ranges) = config.controller_plan(&baseline)?;
        let action_dim = config.action_dim(&schedule);
        let obs_dim = observation::obs_dim(&config.observation, action_dim);
        let scenario = config.scenario();
        let plant = Plant::new(config.plant)?;
        let mut rng = stream_rng(0, 0);
        let placeholder = Scenario::new(&scenario, config.duration, &mut rng)?;
        let settings = LoopSettings::new(
            config.dt_ctrl,
            config.n_sub,
            config.sensor_noise,
            config.sensor_noise_generator,
            config.continuous_disturbance,
            &placeholder,
        )?;
        let threads = match config.num_threads {
            0 => threads::automatic(num_envs, config.frame_skip as usize),
            n => n,
        };
        let pool = match threads {
            1 => None,
            n => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .map_err(|source| EnvError::ThreadPool {
                        threads: n,
                        source: Arc::new(source),
                    })?,
            ),
        };
        let shared = Shared {
            settings,
            recovery: config.recovery.rule(config.dt_ctrl),
            episode_steps: config.episode_steps(),
            phi: config.limiter.phi_max,
            obs_dim,
            isa: config.instruction_set.resolve()?,
            snapshot_config: result_config(&config),
            scenario,
            schedule,
            ranges,
            action_dim,
            baseline,
            config,
        };
        let n = num_envs;
        let init = Init {
            plant,
            scenario: &placeholder,
            gains: *baseline.gains(),
            action_dim,
        };
        Ok(Self {
            batch: Batch::new(n, &init),
            shared,
            pool,
            actions: vec![0.0; n * action_dim],
            seeds: vec![None; n],
            kept: (0..n / BLOCK).map(|_| None).collect(),
        })
    }

    /// Action components per environment ([`EnvConfig::action_dim`]).
    pub fn action_dim(&self) -> usize {
        self.shared.action_dim
    }

    /// The parameters the action schedules, in action order (empty unless
    /// the control mode schedules gains).
    pub fn schedule(&self) -> &Schedule {
        &self.shared.schedule
    }

    /// The controller parameters environment `i` runs with now: its
    /// episode's, scaled by the last action's factors in the gain-scheduling
    /// modes.
    pub fn controller(&self, i: usize) -> Gains {
        self.batch.active[i]
    }

    /// Environment `i`'s controller parameters for its episode (before any
    /// scheduling): its own values with the randomised ones drawn.
    pub fn episode_controller(&self, i: usize) -> Gains {
        self.batch.gains[i]
    }

    /// Sets environment `i`'s controller parameters; they take effect at its
    /// next reset and hold for later episodes (randomised parameters are
    /// still drawn over them). Values outside a parameter's domain, or that
    /// the schedule's range would take outside it, are an error that
    /// changes nothing.
    pub fn set_controller(&mut self, i: usize, gains: &Gains) -> Result<()> {
        self.check_index(i)?;
        self.check_controller(gains)?;
        self.batch.pinned[i] = *gains;
        Ok(())
    }

    /// The controller parameters environment `i` starts its episodes from.
    pub fn pinned_controller(&self, i: usize) -> Gains {
        self.batch.pinned[i]
    }

    /// The baseline every environment runs (its structure; the values of
    /// its parameters are each environment's).
    pub fn baseline(&self) -> &Baseline {
        &self.shared.baseline
    }

    /// `gains`' values of the parameters the baseline uses, by key
    /// (`law.k1`, …), in [`Param`](hydroarm_control::Param) order.
    pub fn named_values(&self, gains: &Gains) -> NamedValues {
        hydroarm_control::Param::ALL
            .into_iter()
            .filter(|&p| self.shared.baseline.uses(p))
            .map(|p| (p.key(), gains.get(p)))
            .collect()
    }

    /// Sets the named parameters of environment `i` (`law.k1` → joint 1,
    /// joint 2) over its current values, as [`VecEnv::set_controller`]
    /// does. A key that is not a parameter the baseline uses, or a value
    /// outside its domain, is an error naming `controller.<key>` that
    /// changes nothing.
    pub fn set_controller_values(&mut self, i: usize, values: &[(String, [f64; 2])]) -> Result<()> {
        self.set_controllers(&[(i, values.to_vec())])
    }

    /// [`VecEnv::set_controller_values`] for several environments at once:
    /// every entry is checked before any is set, so an error changes nothing.
    pub fn set_controllers(&mut self, entries: &[(usize, NamedValues)]) -> Result<()> {
        let mut resolved = Vec::with_capacity(entries.len());
        for (i, values) in entries {
            resolved.push((*i, self.resolve_controller(*i, values)?));
        }
        for (i, gains) in resolved {
            self.batch.pinned[i] = gains;
        }
        Ok(())
    }

    /// Environment `i`'s current values with `values` set, checked as
    /// [`VecEnv::set_controller`] checks them.
    fn resolve_controller(&self, i: usize, values: &[(String, [f64; 2])]) -> Result<Gains> {
        self.check_index(i)?;
        let gains = crate::schedule::with_values(
            &self.batch.pinned[i],
            &self.shared.baseline,
            values,
            "controller",
        )?;
        self.check_controller(&gains)?;
        Ok(gains)
    }

    /// Checks `gains` as [`VecEnv::set_controller`] does.
    fn check_controller(&self, gains: &Gains) -> Result<()> {
        gains.validate()?;
        let (lo, hi) = self.shared.ranges.corners(gains);
        self.shared
            .schedule
            .check_corners(&lo, &hi, "the environment's")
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

    /// The threads stepping the batch (`num_threads`, or the automatic choice when it is 0).
    pub fn num_threads(&self) -> usize {
        self.pool
            .as_ref()
            .map_or(1, rayon::ThreadPool::current_num_threads)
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

    /// Whether environment `i`'s episode has ended and it waits to be reset:
    /// by the next [`VecEnv::step`] (`Autoreset::NextStep`, which then only
    /// resets it) or by [`VecEnv::reset`] (`Autoreset::Disabled`).
    pub fn awaiting_reset(&self, i: usize) -> bool {
        self.batch.phase[i] == Phase::Ended
    }

    /// The metrics of environment `i`'s last finished episode.
    pub fn episode_metrics(&self, i: usize) -> Metrics {
        self.batch.finished[i]
    }

    /// The true plant parameters of environment `i`'s current episode.
    pub fn plant_params(&self, i: usize) -> PlantParams {
        *self.batch.plants[i].params()
    }

    /// The complete state of environment `i`.
    pub fn snapshot(&self, i: usize) -> Result<EnvSnapshot> {
        self.check_index(i)?;
        let mut parts = self.batch.parts(i);
        if let Some((lanes, l)) = kept_lanes(&self.kept, i) {
            lanes.write_back(l, &mut parts.lanes, &mut parts.metrics);
        }
        Ok(EnvSnapshot {
            magic: SNAPSHOT_MAGIC,
            format: SNAPSHOT_FORMAT,
            config: self.shared.snapshot_config.clone(),
            parts,
        })
    }

    /// Puts environment `i` in the state of `snapshot` and rewrites its
    /// outputs: its observation of that state, zero reward and flags. The
    /// snapshot must come from an environment of the same configuration
    /// (the thread count, instruction set and autoreset mode may differ).
    pub fn restore(&mut self, i: usize, snapshot: &EnvSnapshot, out: Outputs<'_>) -> Result<()> {
        self.check_index(i)?;
        out.check(self.num_envs(), self.shared.obs_dim)?;
        if snapshot.config != self.shared.snapshot_config {
            return Err(EnvError::Snapshot(
                "the state belongs to an environment of another configuration".to_owned(),
            ));
        }
        drop_kept(
            &mut self.kept,
            &mut self.batch.lanes,
            &mut self.batch.metrics,
            i,
        );
        self.batch.set_parts(i, snapshot.parts.clone());
        let a = self.shared.action_dim;
        let kept = &mut self.kept;
        let mut slots = self.batch.slots(out, &self.actions, a, &self.seeds, kept);
        fresh_outputs(&self.shared, &mut slots, i);
        Ok(())
    }

    /// `IndexOutOfRange` unless `i` is an environment of the batch.
    pub fn check_index(&self, i: usize) -> Result<()> {
        let n = self.num_envs();
        if i < n {
            Ok(())
        } else {
            Err(EnvError::IndexOutOfRange { index: i, len: n })
        }
    }

    /// The current true state of environment `i`.
    pub fn state(&self, i: usize) -> State {
        match kept_lanes(&self.kept, i) {
            Some((lanes, l)) => lanes.lane(l).state,
            None => self.batch.lanes[i].state,
        }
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
        for (what, len) in [
            ("seeds", seeds.map(<[u64]>::len)),
            ("mask", mask.map(<[bool]>::len)),
        ] {
            if let Some(got) = len.filter(|&got| got != n) {
                return Err(EnvError::WrongLength {
                    what,
                    got,
                    expected: n,
                });
            }
        }
        for i in 0..n {
            let selected = mask.is_none_or(|m| m[i]);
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
                    drop_kept(slots.kept, slots.lanes, slots.metrics, i);
                    reset_one(shared, slots, i);
                }
            }
        })
    }

    /// Steps every environment with `actions` (`num_envs × action_dim`,
    /// row-major). Actions are clipped to `[−1, 1]`. A non-finite action or
    /// a wrong length is an error that leaves every environment untouched.
    pub fn step(&mut self, actions: &[f64], out: Outputs<'_>) -> Result<()> {
        let n = self.num_envs();
        let a = self.shared.action_dim;
        if actions.len() != a * n {
            return Err(EnvError::WrongLength {
                what: "actions (action_dim per environment)",
                got: actions.len(),
                expected: a * n,
            });
        }
        if let Some(k) = actions.iter().position(|a| !a.is_finite()) {
            return Err(EnvError::InvalidAction {
                env: k / a,
                component: k % a,
                value: actions[k],
            });
        }
        for i in 0..n {
            match self.batch.phase[i] {
                Phase::New => return Err(EnvError::NotReset { env: None }),
                Phase::Ended if self.shared.config.autoreset == Autoreset::Disabled => {
                    return Err(EnvError::NotReset { env: Some(i) })
                }
                _ => {}
            }
            self.seeds[i] = None;
        }
        for (dst, src) in self.actions.iter_mut().zip(actions) {
            *dst = src.clamp(-1.0, 1.0);
        }
        self.run(out, |shared, slots| {
            let kept = std::mem::take(&mut slots.kept);
            for (b, start) in (0..slots.len()).step_by(BLOCK).enumerate() {
                let n = BLOCK.min(slots.len() - start);
                // A remainder runs in the narrowest block that holds it: a
                // nearly empty block costs more than its lanes in a narrower
                // one, or one at a time.
                if n == BLOCK {
                    step_block::<BLOCK>(shared, slots, start, n, kept.get_mut(b));
                } else if n > HALF_BLOCK {
                    step_block::<BLOCK>(shared, slots, start, n, None);
                } else if n > NARROW_MAX {
                    step_block::<HALF_BLOCK>(shared, slots, start, n, None);
                } else {
                    for i in start..start + n {
                        step_block::<1>(shared, slots, i, 1, None);
                    }
                }
            }
        })
    }

    /// Runs `f` on every environment, split across the pool's threads.
    fn run(&mut self, out: Outputs<'_>, f: impl Fn(&Shared, &mut Slots<'_>) + Sync) -> Result<()> {
        let n = self.num_envs();
        out.check(n, self.shared.obs_dim)?;
        let a = self.shared.action_dim;
        let kept = &mut self.kept;
        let slots = self.batch.slots(out, &self.actions, a, &self.seeds, kept);
        let shared = &self.shared;
        let grain = |threads: usize| n.div_ceil(BLOCK).div_ceil(4 * threads).max(1) * BLOCK;
        match &self.pool {
            Some(pool) => {
                let grain = grain(pool.current_num_threads());
                pool.install(|| run_split(shared, slots, grain, &f))
            }
            None => {
                let mut slots = slots;
                f(shared, &mut slots)
            }
        }
        Ok(())
    }
}
