//! Shared trigonometry of one arm configuration.
//!
//! Every term of the model needs only `cos θ1, sin θ1, cos θ2, sin θ2` and the
//! angle-sum values `cos(θ1 + θ2), sin(θ1 + θ2)`. An RK4 step evaluates the
//! model at four nearby configurations; [`Trig::advanced`] reaches the later
//! stages from the first by the angle-sum identities and a short Taylor
//! polynomial of the (small) stage increment, so a step costs two `sin_cos`
//! calls instead of eight.

/// Sines and cosines of one configuration `θ = [θ1, θ2]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trig {
    /// `cos θ1`
    pub c1: f64,
    /// `sin θ1`
    pub s1: f64,
    /// `cos θ2`
    pub c2: f64,
    /// `sin θ2`
    pub s2: f64,
    /// `cos(θ1 + θ2)`
    pub c12: f64,
    /// `sin(θ1 + θ2)`
    pub s12: f64,
}

/// Increments below this use the Taylor polynomial; its truncation error there
/// is below 1e-17 relative.
const SMALL_ANGLE: f64 = 0.125;

/// Below this, the short polynomials suffice (truncation error below 1e-20 relative).
const TINY_ANGLE: f64 = 2e-3;

/// `(cos δ, sin δ)`, by a Taylor polynomial for small `|δ|`, by libm otherwise.
/// A control tick's stage increments `dt θ̇` are mostly below [`TINY_ANGLE`].
#[inline]
fn cos_sin_increment(delta: f64) -> (f64, f64) {
    // Taylor coefficients as constants: multiplications, no divisions.
    const S3: f64 = -1.0 / 6.0;
    const S5: f64 = 1.0 / 120.0;
    const S7: f64 = -1.0 / 5040.0;
    const S9: f64 = 1.0 / 362_880.0;
    const S11: f64 = -1.0 / 39_916_800.0;
    const C2: f64 = -1.0 / 2.0;
    const C4: f64 = 1.0 / 24.0;
    const C6: f64 = -1.0 / 720.0;
    const C8: f64 = 1.0 / 40_320.0;
    const C10: f64 = -1.0 / 3_628_800.0;
    let x2 = delta * delta;
    if delta.abs() <= TINY_ANGLE {
        let sin = delta * (1.0 + x2 * (S3 + x2 * S5));
        let cos = 1.0 + x2 * (C2 + x2 * (C4 + x2 * C6));
        (cos, sin)
    } else if delta.abs() <= SMALL_ANGLE {
        let sin = delta * (1.0 + x2 * (S3 + x2 * (S5 + x2 * (S7 + x2 * (S9 + x2 * S11)))));
        let cos = 1.0 + x2 * (C2 + x2 * (C4 + x2 * (C6 + x2 * (C8 + x2 * C10))));
        (cos, sin)
    } else {
        let (s, c) = delta.sin_cos();
        (c, s)
    }
}

impl Trig {
    /// Trigonometry of `[θ1, θ2]`.
    #[inline]
    pub fn new(theta1: f64, theta2: f64) -> Self {
        let (s1, c1) = theta1.sin_cos();
        let (s2, c2) = theta2.sin_cos();
        Self::from_parts(c1, s1, c2, s2)
    }

    #[inline]
    fn from_parts(c1: f64, s1: f64, c2: f64, s2: f64) -> Self {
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
    #[inline]
    pub fn advanced(&self, delta1: f64, delta2: f64) -> Self {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advanced_matches_direct_evaluation() {
        let base = Trig::new(0.7, -2.1);
        for &(d1, d2) in &[
            (1e-4, -3e-4),
            (0.1, -0.12),
            (0.4, 1.3),
            (-0.125, 0.125),
            (0.0, 0.0),
        ] {
            let a = base.advanced(d1, d2);
            let b = Trig::new(0.7 + d1, -2.1 + d2);
            for (x, y) in [
                (a.c1, b.c1),
                (a.s1, b.s1),
                (a.c2, b.c2),
                (a.s2, b.s2),
                (a.c12, b.c12),
                (a.s12, b.s12),
            ] {
                assert!((x - y).abs() < 1e-15, "{d1} {d2}: {x} vs {y}");
            }
        }
    }

    #[test]
    fn angle_sum_values_are_consistent() {
        let t = Trig::new(1.1, 0.4);
        assert!((t.c12 - 1.5f64.cos()).abs() < 1e-15);
        assert!((t.s12 - 1.5f64.sin()).abs() < 1e-15);
    }
}
