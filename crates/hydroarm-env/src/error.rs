//! Errors of the environment crate.

/// What can go wrong when a simulation or environment is built or stepped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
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
    /// An action that cannot be applied (wrong length, NaN or infinite).
    #[error("invalid action: {0}")]
    InvalidAction(String),
    /// A call that is not valid in the environment's current state.
    #[error("{0}")]
    InvalidState(String),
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
