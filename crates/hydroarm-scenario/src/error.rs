//! Errors of the scenario crate, and the checks that produce them.

use crate::range::UniformRange;

/// What can go wrong when a scenario is validated or built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// A parameter is outside its domain; names the field by its dotted path
    /// (as in the JSON form, e.g. `disturbance.terms[1].sigma[0]`) and the value.
    #[error("invalid scenario parameter `{field}` = {value}: {reason}")]
    InvalidParameter {
        /// Dotted path of the field, as in the JSON form of the config.
        field: String,
        /// The rejected value (for a count, the count as a float; for an
        /// inverted range, its lower bound).
        value: f64,
        /// What the value must satisfy.
        reason: &'static str,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, ScenarioError>;

/// What the lower bound of a range must satisfy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Lower {
    /// Any finite value.
    Any,
    /// `lo >= 0`.
    NonNegative,
    /// `lo > 0`.
    Positive,
}

/// Field checks under a common dotted prefix (`reference`, `disturbance.terms[2]`, …).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fields<'a> {
    prefix: &'a str,
}

impl<'a> Fields<'a> {
    /// Checks of the fields below `prefix` (empty: top level).
    pub(crate) fn new(prefix: &'a str) -> Self {
        Self { prefix }
    }

    /// The dotted path of `name` below the prefix.
    pub(crate) fn path(&self, name: &str) -> String {
        if self.prefix.is_empty() {
            name.to_owned()
        } else {
            format!("{}.{}", self.prefix, name)
        }
    }

    /// The error for `name` = `value`.
    pub(crate) fn error(&self, name: &str, value: f64, reason: &'static str) -> ScenarioError {
        ScenarioError::InvalidParameter {
            field: self.path(name),
            value,
            reason,
        }
    }

    /// `value` must be finite.
    pub(crate) fn finite(&self, name: &str, value: f64) -> Result<()> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(self.error(name, value, "must be finite"))
        }
    }

    /// `value` must be finite and `> 0`.
    pub(crate) fn positive(&self, name: &str, value: f64) -> Result<()> {
        self.finite(name, value)?;
        if value > 0.0 {
            Ok(())
        } else {
            Err(self.error(name, value, "must be positive"))
        }
    }

    /// `value` must be finite and `>= 0`.
    pub(crate) fn non_negative(&self, name: &str, value: f64) -> Result<()> {
        self.finite(name, value)?;
        if value >= 0.0 {
            Ok(())
        } else {
            Err(self.error(name, value, "must be non-negative"))
        }
    }

    /// `value` must be a probability, in `[0, 1]`.
    pub(crate) fn probability(&self, name: &str, value: f64) -> Result<()> {
        if (0.0..=1.0).contains(&value) {
            Ok(())
        } else {
            Err(self.error(name, value, "must lie in [0, 1]"))
        }
    }

    /// A count must be in `[1, 1000]`.
    pub(crate) fn count(&self, name: &str, value: usize) -> Result<()> {
        if (1..=MAX_COUNT).contains(&value) {
            Ok(())
        } else {
            Err(self.error(name, value as f64, "must be in [1, 1000]"))
        }
    }

    /// Both per-joint values must be finite and `>= 0`.
    pub(crate) fn non_negative_pair(&self, name: &str, value: [f64; 2]) -> Result<()> {
        for (j, v) in value.into_iter().enumerate() {
            self.non_negative(&format!("{name}[{j}]"), v)?;
        }
        Ok(())
    }

    /// A range `[lo, hi]`: both ends finite, `lo <= hi`, `lo` as `lower` says.
    pub(crate) fn range(&self, name: &str, range: UniformRange, lower: Lower) -> Result<()> {
        self.finite(&format!("{name}[0]"), range.lo)?;
        self.finite(&format!("{name}[1]"), range.hi)?;
        if range.lo > range.hi {
            return Err(self.error(name, range.lo, "range lower bound exceeds its upper bound"));
        }
        match lower {
            Lower::Any => Ok(()),
            Lower::NonNegative => self.non_negative(&format!("{name}[0]"), range.lo),
            Lower::Positive => self.positive(&format!("{name}[0]"), range.lo),
        }
    }
}

impl Fields<'_> {
    /// `value` must be finite and at most `hi`; `reason` states the domain.
    pub(crate) fn at_most(
        &self,
        name: &str,
        value: f64,
        hi: f64,
        reason: &'static str,
    ) -> Result<()> {
        self.finite(name, value)?;
        if value <= hi {
            Ok(())
        } else {
            Err(self.error(name, value, reason))
        }
    }

    /// Both ends of a range must be within `±bound`; `reason` states the domain.
    pub(crate) fn range_within(
        &self,
        name: &str,
        range: UniformRange,
        bound: f64,
        reason: &'static str,
    ) -> Result<()> {
        for (k, v) in [range.lo, range.hi].into_iter().enumerate() {
            if v.abs() > bound {
                return Err(self.error(&format!("{name}[{k}]"), v, reason));
            }
        }
        Ok(())
    }

    /// Both per-joint values must be at most `hi`; `reason` states the domain.
    pub(crate) fn pair_at_most(
        &self,
        name: &str,
        value: [f64; 2],
        hi: f64,
        reason: &'static str,
    ) -> Result<()> {
        for (j, v) in value.into_iter().enumerate() {
            self.at_most(&format!("{name}[{j}]"), v, hi, reason)?;
        }
        Ok(())
    }
}

/// The largest disturbance magnitude any generator may produce or be given (N·m).
pub(crate) const MAX_TORQUE: f64 = 1e4;
/// The longest time scale of a generator (s).
pub(crate) const MAX_TIME: f64 = 1e4;
/// The highest frequency or event rate of a generator (Hz, 1/s).
pub(crate) const MAX_RATE: f64 = 1e4;
/// The most terms of a sine sum.
pub(crate) const MAX_COUNT: usize = 1000;
/// The largest phase magnitude (rad).
pub(crate) const PHASE_BOUND: f64 = 1e3;
/// The shortest Ornstein–Uhlenbeck correlation time (s).
pub(crate) const MIN_TAU_C: f64 = 1e-6;
/// The largest reference angle bound (rad).
pub(crate) const MAX_ANGLE: f64 = std::f64::consts::TAU;
/// The largest reference rate bound (rad/s).
pub(crate) const MAX_RATE_BOUND: f64 = 100.0;
/// The largest reference acceleration bound (rad/s²).
pub(crate) const MAX_ACCELERATION_BOUND: f64 = 1e4;

pub(crate) const TORQUE_DOMAIN: &str = "must be within ±1e4 N·m";
pub(crate) const TIME_DOMAIN: &str = "must be at most 1e4 s";
pub(crate) const RATE_DOMAIN: &str = "must be at most 1e4 (Hz or 1/s)";
pub(crate) const PHASE_DOMAIN: &str = "must be within ±1e3 rad";

/// Largest number of pre-drawn segments or events one build may create: a
/// guard against a duration or a rate that would exhaust memory.
pub(crate) const MAX_PIECES: f64 = 1.0e6;

/// The horizon passed to a `build` must be finite and non-negative.
pub(crate) fn check_duration(duration: f64) -> Result<()> {
    Fields::new("").non_negative("duration", duration)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_names_field_and_value() {
        let e = Fields::new("reference")
            .positive("max_velocity", -1.0)
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid scenario parameter `reference.max_velocity` = -1: must be positive"
        );
    }

    #[test]
    fn range_checks() {
        let f = Fields::new("disturbance");
        let inverted = f
            .range("amplitude", UniformRange::new(2.0, 1.0), Lower::Any)
            .unwrap_err();
        assert!(inverted.to_string().contains("`disturbance.amplitude` = 2"));
        let negative = f
            .range(
                "frequency",
                UniformRange::new(-1.0, 1.0),
                Lower::NonNegative,
            )
            .unwrap_err();
        assert!(negative
            .to_string()
            .contains("`disturbance.frequency[0]` = -1"));
        let nan = f
            .range("phase", UniformRange::new(0.0, f64::NAN), Lower::Any)
            .unwrap_err();
        assert!(nan.to_string().contains("`disturbance.phase[1]` = NaN"));
        assert!(f
            .range("x", UniformRange::new(1.0, 1.0), Lower::Positive)
            .is_ok());
        assert!(f
            .range("x", UniformRange::new(0.0, 1.0), Lower::Positive)
            .is_err());
    }

    #[test]
    fn scalar_checks() {
        let f = Fields::new("");
        assert!(f.positive("a", 0.0).is_err());
        assert!(f.positive("a", f64::INFINITY).is_err());
        assert!(f.non_negative("a", 0.0).is_ok());
        assert!(f.non_negative("a", -1e-300).is_err());
        assert!(f.probability("p", 1.0).is_ok());
        assert!(f.probability("p", f64::NAN).is_err());
        assert!(f.count("n", 0).is_err());
        assert_eq!(f.path("duration"), "duration");
        assert!(check_duration(-1.0).is_err());
        assert!(check_duration(0.0).is_ok());
    }
}
