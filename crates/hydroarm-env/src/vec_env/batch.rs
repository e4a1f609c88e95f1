//! The per-environment state of a batch, one array per part, and its
//! splitting across threads at block boundaries.

use hydroarm_control::Gains;
use hydroarm_plant::Plant;
use hydroarm_scenario::{stream_rng, Scenario, ScenarioRng};
use serde::{Deserialize, Serialize};

use super::block::KeptLanes;
use super::{Outputs, Phase, Shared};
use crate::metrics::{Metrics, MetricsAccumulator};
use crate::tick::{Lane, BLOCK};

/// What a new batch starts from.
pub(super) struct Init<'a> {
    /// The true plant before randomisation.
    pub(super) plant: Plant,
    /// A scenario of the configuration.
    pub(super) scenario: &'a Scenario,
    /// The configuration's controller parameters.
    pub(super) gains: Gains,
    /// Action components per environment.
    pub(super) action_dim: usize,
}

/// Declares [`Batch`], [`Slots`], their splitting and the [`Parts`] of a
/// snapshot from one list of `name: type = |index, init| initial value`
/// per environment.
macro_rules! per_environment {
    ($($(#[$doc:meta])* $name:ident : $ty:ty = $init:expr;)*) => {
        /// Per-environment state, one array per part.
        #[derive(Debug)]
        pub(super) struct Batch {
            $($(#[$doc])* pub(super) $name: Vec<$ty>,)*
        }

        /// Every part of one environment: what its future depends on.
        #[derive(Debug, Clone, Serialize, Deserialize)]
        pub(super) struct Parts {
            $(pub(super) $name: $ty,)*
        }

        impl Batch {
            /// A copy of environment `i`'s parts.
            pub(super) fn parts(&self, i: usize) -> Parts {
                Parts { $($name: self.$name[i].clone(),)* }
            }

            /// Replaces environment `i`'s parts.
            pub(super) fn set_parts(&mut self, i: usize, parts: Parts) {
                $(self.$name[i] = parts.$name;)*
            }

            /// `num_envs` environments at their initial values.
            pub(super) fn new(num_envs: usize, init: &Init<'_>) -> Self {
                Self { $($name: (0..num_envs).map(|i| ($init)(i, init)).collect(),)* }
            }

            /// Views of every part and every output buffer, for a step or a
            /// reset; `kept` holds the lanes kept for each full block.
            pub(super) fn slots<'a>(
                &'a mut self,
                out: Outputs<'a>,
                actions: &'a [f64],
                action_dim: usize,
                seeds: &'a [Option<u64>],
                kept: &'a mut [KeptLanes],
            ) -> Slots<'a> {
                Slots {
                    $($name: &mut self.$name,)*
                    out,
                    actions,
                    action_dim,
                    seeds,
                    kept,
                    offset: 0,
                }
            }
        }

        /// Mutable views of the same environments in every part of the batch
        /// and every output buffer.
        pub(super) struct Slots<'a> {
            $($(#[$doc])* pub(super) $name: &'a mut [$ty],)*
            /// The output buffers of these environments.
            pub(super) out: Outputs<'a>,
            /// The (clipped) actions of a step, `action_dim` per environment.
            pub(super) actions: &'a [f64],
            /// Action components per environment.
            pub(super) action_dim: usize,
            /// The seed of a reset, per environment.
            pub(super) seeds: &'a [Option<u64>],
            /// The lanes kept for the full blocks of these environments, the
            /// first for the first [`BLOCK`].
            pub(super) kept: &'a mut [KeptLanes],
            /// Index in the batch of the first environment here.
            pub(super) offset: usize,
        }

        impl<'a> Slots<'a> {
            /// Splits every array after the first `mid` environments, a
            /// multiple of [`BLOCK`] (so that each half keeps the lanes of
            /// its own full blocks).
            fn split_at(self, mid: usize, obs_dim: usize) -> (Slots<'a>, Slots<'a>) {
                debug_assert_eq!(mid % BLOCK, 0, "splits fall on block boundaries");
                debug_assert_eq!(self.kept.len(), self.lanes.len() / BLOCK, "one per full block");
                $(let $name = self.$name.split_at_mut(mid);)*
                let out = self.out.split_at(mid, obs_dim);
                let actions = self.actions.split_at(mid * self.action_dim);
                let seeds = self.seeds.split_at(mid);
                let kept = self.kept.split_at_mut(mid / BLOCK);
                (
                    Slots {
                        $($name: $name.0,)*
                        out: out.0,
                        actions: actions.0,
                        action_dim: self.action_dim,
                        seeds: seeds.0,
                        kept: kept.0,
                        offset: self.offset,
                    },
                    Slots {
                        $($name: $name.1,)*
                        out: out.1,
                        actions: actions.1,
                        action_dim: self.action_dim,
                        seeds: seeds.1,
                        kept: kept.1,
                        offset: self.offset + mid,
                    },
                )
            }
        }
    };
}

per_environment! {
    /// Closed-loop state: true plant, observer, tick, pending measurement.
    lanes: Lane = |_i: usize, _: &Init| Lane::default();
    /// The true plant of the episode (randomised at reset).
    plants: Plant = |_i: usize, init: &Init| init.plant;
    /// The episode's reference and disturbance, with their cursors.
    scenarios: Scenario = |_i: usize, init: &Init| init.scenario.clone();
    /// The environment's random stream.
    rngs: ScenarioRng = |i: usize, _: &Init| stream_rng(0, i as u64);
    /// The environment's controller parameters: the configuration's, or
    /// those set for it ([`super::VecEnv::set_controller`]); later episodes
    /// start from them.
    pinned: Gains = |_i: usize, init: &Init| init.gains;
    /// The episode's controller parameters: `pinned` with the randomised
    /// ones drawn.
    gains: Gains = |_i: usize, init: &Init| init.gains;
    /// The parameters in use: the episode's, scaled by the last action's
    /// factors in the gain-scheduling modes.
    active: Gains = |_i: usize, init: &Init| init.gains;
    /// The running episode's metric sums.
    metrics: MetricsAccumulator = |_i: usize, _: &Init| MetricsAccumulator::default();
    /// The last finished episode's metrics.
    finished: Metrics = |_i: usize, _: &Init| Metrics::default();
    /// Agent steps in the episode.
    steps: u64 = |_i: usize, _: &Init| 0;
    /// The previous agent action (clipped), `action_dim` components.
    prev_action: Vec<f64> = |_i: usize, init: &Init| vec![0.0; init.action_dim];
    /// The measured tracking error `θd − y` averaged over the last agent
    /// step's ticks (at the start of an episode, its first sample).
    step_error: [f64; 2] = |_i: usize, _: &Init| [0.0; 2];
    /// The torque applied at the last tick.
    last_tau: [f64; 2] = |_i: usize, _: &Init| [0.0; 2];
    /// Where the environment is in its episode.
    phase: Phase = |_i: usize, _: &Init| Phase::New;
}

impl Slots<'_> {
    /// Number of environments.
    pub(super) fn len(&self) -> usize {
        self.lanes.len()
    }
}

/// Runs `f` on halves of `slots` in parallel until they are at most `grain`
/// environments; every split falls on a block boundary.
pub(super) fn run_split(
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
