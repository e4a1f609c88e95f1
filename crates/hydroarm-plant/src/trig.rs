//! Shared trigonometry of one arm configuration.
//!
//! Every term of the model needs only `cos θ1, sin θ1, cos θ2, sin θ2` and the
//! angle-sum values `cos(θ1 + θ2), sin(θ1 + θ2)`. An RK4 step evaluates the
//! model at four nearby configurations; [`Trig::advanced`] reaches the later
//! stages from the first by the angle-sum identities and a short Taylor
//! polynomial of the (small) stage increment, so a step costs two `sin_cos`
//! evaluations instead of eight.

use hydroarm_numerics::fast::{self, COS_TAYLOR, SIN_TAYLOR};
use hydroarm_numerics::Lanes;

/// Sines and cosines of `L` configurations `θ = [θ1, θ2]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trig<const L: usize> {
    /// `cos θ1`
    pub c1: Lanes<L>,
    /// `sin θ1`
    pub s1: Lanes<L>,
    /// `cos θ2`
    pub c2: Lanes<L>,
    /// `sin θ2`
    pub s2: Lanes<L>,
    /// `cos(θ1 + θ2)`
    pub c12: Lanes<L>,
    /// `sin(θ1 + θ2)`
    pub s12: Lanes<L>,
}

/// Increments up to this use the Taylor polynomial to `δ^11`; its truncation
/// error there is below 1e-17 relative. Larger ones take a full `sin_cos`.
const SMALL_ANGLE: f64 = 0.125;

/// Increments up to this (the usual case: `|θ̇| dt` at `dt = 1e-4` s) need only
/// the polynomial to `δ^6`, whose truncation error is below 1e-18 relative.
const TINY_ANGLE: f64 = 2e-3;

/// `(cos δ, sin δ)` of a stage increment. Each lane takes the polynomial its
/// own `|δ|` calls for; the longer forms are computed only when a lane needs them.
#[inline(always)]
fn cos_sin_increment<const L: usize>(delta: Lanes<L>) -> (Lanes<L>, Lanes<L>) {
    let x2 = delta * delta;
    let sin_tiny = delta * (1.0 + x2 * (SIN_TAYLOR[1] + x2 * SIN_TAYLOR[2]));
    let cos_tiny = 1.0 + x2 * (COS_TAYLOR[1] + x2 * (COS_TAYLOR[2] + x2 * COS_TAYLOR[3]));
    let magnitude = delta.abs();
    let tiny = magnitude.le(Lanes::splat(TINY_ANGLE));
    if tiny.all() {
        return (cos_tiny, sin_tiny);
    }
    let mut sin = tiny.select(sin_tiny, delta * fast::horner(x2, &SIN_TAYLOR));
    let mut cos = tiny.select(cos_tiny, fast::horner(x2, &COS_TAYLOR));
    let small = magnitude.le(Lanes::splat(SMALL_ANGLE));
    if !small.all() {
        let (s, c) = fast::sin_cos(delta);
        sin = small.select(sin, s);
        cos = small.select(cos, c);
    }
    (cos, sin)
}

impl<const L: usize> Trig<L> {
    /// Trigonometry of `[θ1, θ2]`.
    #[inline(always)]
    pub fn new(theta1: Lanes<L>, theta2: Lanes<L>) -> Self {
        let (s1, c1) = fast::sin_cos(theta1);
        let (s2, c2) = fast::sin_cos(theta2);
        Self::from_parts(c1, s1, c2, s2)
    }

    #[inline(always)]
    fn from_parts(c1: Lanes<L>, s1: Lanes<L>, c2: Lanes<L>, s2: Lanes<L>) -> Self {
        Self {
            c1,
            s1,
            c2,
            s2,
            c12: c1 * c2 - s1 * s2,
            s12: s1 * c2 + c1 * s2,
        }
    }

    /// Trigonometry of `[θ1 + δ1, θ2 + δ2]`, by the angle-sum identities.
    #[inline(always)]
    pub fn advanced(&self, delta1: Lanes<L>, delta2: Lanes<L>) -> Self {
        let (cd1, sd1) = cos_sin_increment(delta1);
        let (cd2, sd2) = cos_sin_increment(delta2);
        Self::from_parts(
            self.c1 * cd1 - self.s1 * sd1,
            self.s1 * cd1 + self.c1 * sd1,
            self.c2 * cd2 - self.s2 * sd2,
            self.s2 * cd2 + self.c2 * sd2,
        )
    }
}

impl Trig<1> {
    /// Trigonometry of one configuration.
    pub fn of(theta1: f64, theta2: f64) -> Self {
        Self::new(Lanes([theta1]), Lanes([theta2]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(t: &Trig<1>) -> [f64; 6] {
        [t.c1, t.s1, t.c2, t.s2, t.c12, t.s12].map(|v| v.0[0])
    }

    #[test]
    fn advanced_matches_direct_evaluation() {
        let base = Trig::of(0.7, -2.1);
        for &(d1, d2) in &[
            (1e-4, -3e-4),
            (0.1, -0.12),
            (0.4, 1.3),
            (-0.125, 0.125),
            (0.0, 0.0),
        ] {
            let a = values(&base.advanced(Lanes([d1]), Lanes([d2])));
            let b = [
                (0.7 + d1).cos(),
                (0.7 + d1).sin(),
                (-2.1 + d2).cos(),
                (-2.1 + d2).sin(),
                (0.7 + d1 - 2.1 + d2).cos(),
                (0.7 + d1 - 2.1 + d2).sin(),
            ];
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() < 1e-15, "{d1} {d2}: {x} vs {y}");
            }
        }
    }

    #[test]
    fn each_lane_takes_its_own_increment_form() {
        // A lane's value does not depend on what its neighbours need.
        let deltas = [1e-4, 0.05, 0.9, -1e-3];
        let base = Trig::new(Lanes([0.7; 4]), Lanes([-2.1; 4]));
        let batch = base.advanced(Lanes(deltas), Lanes(deltas.map(|d| -d)));
        for (l, &d) in deltas.iter().enumerate() {
            let one = Trig::of(0.7, -2.1).advanced(Lanes([d]), Lanes([-d]));
            assert_eq!(batch.c12.0[l].to_bits(), one.c12.0[0].to_bits(), "{d}");
            assert_eq!(batch.s1.0[l].to_bits(), one.s1.0[0].to_bits(), "{d}");
        }
    }

    #[test]
    fn angle_sum_values_are_consistent() {
        let t = values(&Trig::of(1.1, 0.4));
        assert!((t[4] - 1.5f64.cos()).abs() < 1e-15);
        assert!((t[5] - 1.5f64.sin()).abs() < 1e-15);
    }
}
