//! Errors of the environment crate.

/// What can go wrong when a simulation or environment is built or stepped.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    /// A configuration field is outside its domain; names the field and the value.
    #[error("invalid config `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// The field, as a dotted path.
        field: String,
        /// The rejected value, printed.
        value: String,
        /// What the value must satisfy.
        reason: String,
    },
    /// An action value that is NaN or infinite.
    #[error(
        "invalid action: environment {env} component {component} is {value}; actions must be finite"
    )]
    InvalidAction {
        /// The environment's index in the batch.
        env: usize,
        /// The action component (the joint in the direct and residual modes).
        component: usize,
        /// The rejected value.
        value: f64,
    },
    /// An argument or buffer with one entry (or row) per environment has the wrong length.
    #[error("{what} has {got} entries, expected {expected}")]
    WrongLength {
        /// What was passed.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length it must have.
        expected: usize,
    },
    /// A step before the first reset, or of an ended episode with autoreset disabled.
    #[error("{}", match env {
        None => "call reset() before step()".to_owned(),
        Some(i) => format!("environment {i}'s episode has ended and autoreset is disabled: reset it first"),
    })]
    NotReset {
        /// The environment whose episode ended; `None` before the first reset.
        env: Option<usize>,
    },
    /// A state snapshot that cannot be restored here.
    #[error("invalid state: {0}")]
    Snapshot(String),
    /// An environment index past the end of the batch.
    #[error("environment index {index} out of range for {len} environments")]
    IndexOutOfRange {
        /// The index.
        index: usize,
        /// The number of environments.
        len: usize,
    },
    /// The worker threads could not be started.
    #[error("cannot start {threads} worker threads")]
    ThreadPool {
        /// The number asked for.
        threads: usize,
        /// Why the pool could not be built.
        #[source]
        source: std::sync::Arc<rayon::ThreadPoolBuildError>,
    },
    /// The plant parameters are invalid.
    #[error(transparent)]
    Plant(#[from] hydroarm_plant::PlantError),
    /// The baseline configuration is invalid.
    #[error(transparent)]
    Control(#[from] hydroarm_control::ControlError),
    /// The scenario configuration is invalid.
    #[error(transparent)]
    Scenario(#[from] hydroarm_scenario::ScenarioError),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, EnvError>;

pub(crate) fn invalid(field: &str, value: impl std::fmt::Display, reason: &str) -> EnvError {
    EnvError::InvalidConfig {
        field: field.to_owned(),
        value: value.to_string(),
        reason: reason.to_owned(),
    }
}

/// Checks that `value` is finite and satisfies `ok`.
pub(crate) fn check(field: &str, value: f64, ok: bool, reason: &str) -> Result<()> {
    if !value.is_finite() {
        Err(invalid(field, value, "must be finite"))
    } else if !ok {
        Err(invalid(field, value, reason))
    } else {
        Ok(())
    }
}

/// Checks that `value` is finite and within `[lo, hi]`; the message gives the domain.
pub(crate) fn check_in(field: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<()> {
    let unit = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    check(
        field,
        value,
        (lo..=hi).contains(&value),
        &format!("must be in [{}, {}]{unit}", bound(lo), bound(hi)),
    )
}

/// A domain bound as written in the docs: `0.1`, `1e-6`, `1e9`.
fn bound(x: f64) -> String {
    if x != 0.0 && (x.abs() >= 1e4 || x.abs() < 1e-3) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}
