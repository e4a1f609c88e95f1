//! Closed intervals `[lo, hi]` from which parameters are drawn uniformly.

use serde::{Deserialize, Serialize};

/// A closed interval `[lo, hi]`, written `[lo, hi]` in JSON (a Python
/// `(lo, hi)` tuple). Values are drawn uniformly from it; `lo == hi` fixes the
/// value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "[f64; 2]", into = "[f64; 2]")]
pub struct UniformRange {
    /// Lower bound.
    pub lo: f64,
    /// Upper bound, `>= lo`.
    pub hi: f64,
}

impl UniformRange {
    /// The interval `[lo, hi]`.
    pub const fn new(lo: f64, hi: f64) -> Self {
        Self { lo, hi }
    }

    /// The largest magnitude in the interval, `max(|lo|, |hi|)`.
    pub fn max_abs(&self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }
}

impl From<[f64; 2]> for UniformRange {
    fn from([lo, hi]: [f64; 2]) -> Self {
        Self { lo, hi }
    }
}

impl From<UniformRange> for [f64; 2] {
    fn from(r: UniformRange) -> Self {
        [r.lo, r.hi]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_form_is_a_pair() {
        let r = UniformRange::new(-1.5, 2.0);
        assert_eq!(serde_json::to_string(&r).unwrap(), "[-1.5,2.0]");
        let back: UniformRange = serde_json::from_str("[-1.5, 2]").unwrap();
        assert_eq!(back, r);
        assert!(serde_json::from_str::<UniformRange>("[1.0]").is_err());
        assert!(serde_json::from_str::<UniformRange>("[1.0, 2.0, 3.0]").is_err());
        assert_eq!(r.max_abs(), 2.0);
    }
}
