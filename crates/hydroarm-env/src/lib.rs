//! Closed-loop simulation and the vectorised RL environment of the two-link
//! underwater manipulator.
//!
//! - [`tick`]: the one control tick of docs/model.md §11 (measure, observe,
//!   command, limit, observer step, plant RK4), shared by everything below.
//! - [`evaluate()`]: a baseline on a scenario, with traces and the metrics of
//!   docs/model.md §13 (the paper's experiment); [`recovery`]: the
//!   disturbance recovery time among them.
//! - [`VecEnv`]: N environments stepped together, direct or residual control
//!   over a baseline or the baseline's gains scheduled ([`schedule`]), each
//!   environment with its own controller parameters, with observations,
//!   rewards, termination, autoreset and episode metrics.
#![warn(missing_docs)]

mod config;
mod error;
mod evaluate;
mod metrics;
pub mod recovery;
pub mod schedule;
pub mod tick;
mod vec_env;

pub use config::{
    Autoreset, Control, EnvConfig, InitialState, InstructionSet, ObservationConfig, Randomization,
    Range, RewardConfig,
};
pub use error::{EnvError, Result};
pub use evaluate::{evaluate, EvaluateConfig, Evaluation, Traces, TRACE_NAMES};
pub use metrics::{Metrics, MetricsAccumulator, MetricsLanes, Sample, SampleLanes};
pub use recovery::{RecoveryConfig, RecoveryRule, RECOVERY_CAPACITY};
pub use schedule::{ControllerRanges, Knob, NamedValues, Schedule, ScheduleConfig};
pub use vec_env::{
    Buffers, Divergence, EnvSnapshot, Outputs, VecEnv, MEAN_ERROR_FEATURE, OBSERVATION_FEATURES,
    PRIVILEGED_FEATURES, RENDER_WIDTH, REWARD_TERMS, THREAD_CAP_VARIABLES,
};
