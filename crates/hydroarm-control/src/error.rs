//! Errors of the control crate.

/// What can go wrong when an observer, a law, a limiter or a baseline is built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// A parameter is outside its domain; names the field and the value.
    #[error("invalid control parameter `{field}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's field name.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// What the value must satisfy.
        reason: &'static str,
    },
    /// A per-lane controller value is outside its parameter's domain; names
    /// the parameter, the joint and the value.
    #[error("invalid controller parameter `{field}` = {value}: {reason}")]
    InvalidGain {
        /// The parameter and joint, e.g. `law.k1[1]`.
        field: String,
        /// The rejected value.
        value: f64,
        /// What the value must satisfy.
        reason: String,
    },
    /// A baseline, observer or law name that does not exist.
    #[error("unknown {what} `{name}`; expected one of: {expected}")]
    UnknownName {
        /// What was being named (`baseline`, `observer`, `law`, `velocity`).
        what: &'static str,
        /// The name given.
        name: String,
        /// The accepted names, comma-separated.
        expected: String,
    },
    /// The nominal plant model is invalid.
    #[error("invalid nominal model: {0}")]
    Nominal(#[from] hydroarm_plant::PlantError),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, ControlError>;

pub(crate) fn check(field: &'static str, value: f64, ok: bool, reason: &'static str) -> Result<()> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(ControlError::InvalidParameter {
            field,
            value,
            reason: if value.is_finite() {
                reason
            } else {
                "must be finite"
            },
        })
    }
}
