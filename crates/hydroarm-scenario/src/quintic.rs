//! Piecewise quintic trajectories: the random spline and the point-to-point
//! reference are both a sequence of quintic segments, C² at the knots.
//!
//! Segment `i` starts at `t_i`, lasts `T_i`, and holds, per joint, the power
//! coefficients of `θ(t) = Σ_k c_k u^k` in local time `u = t − t_i`. The
//! quintic Hermite segment that joins `(p0, v0, a0)` to `(p1, v1, a1)` over
//! `T` has, with `Δ = p1 − p0`,
//!
//! ```text
//! c0 = p0,  c1 = v0,  c2 = a0/2,
//! c3 = (20Δ − (8 v1 + 12 v0) T − (3 a0 − a1) T²) / (2 T³)
//! c4 = (−30Δ + (14 v1 + 16 v0) T + (3 a0 − 2 a1) T²) / (2 T⁴)
//! c5 = (12Δ − 6 (v1 + v0) T + (a1 − a0) T²) / (2 T⁵)
//! ```
//!
//! Bounds are certified on the Bernstein form (convex-hull property, refined
//! by de Casteljau subdivision), never on samples, so a segment that passes
//! [`segment_within`] satisfies its bounds at every instant.

use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::Vector2;

use crate::lanes::{Piece, SplineLanes, ABOVE_ZERO};
use crate::sample::RefSample;
use hydroarm_numerics::{Lanes, Pair};

/// Power coefficients (local time) of the quintic Hermite segment from
/// `(p0, v0, a0)` to `(p1, v1, a1)` over `duration > 0`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn hermite(
    p0: f64,
    v0: f64,
    a0: f64,
    p1: f64,
    v1: f64,
    a1: f64,
    duration: f64,
) -> [f64; 6] {
    let t = duration;
    let t2 = t * t;
    let d = p1 - p0;
    [
        p0,
        v0,
        0.5 * a0,
        (20.0 * d - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t2) / (2.0 * t2 * t),
        (-30.0 * d + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t2) / (2.0 * t2 * t2),
        (12.0 * d - 6.0 * (v1 + v0) * t + (a1 - a0) * t2) / (2.0 * t2 * t2 * t),
    ]
}

/// Peak speed of the rest-to-rest quintic `10τ³ − 15τ⁴ + 6τ⁵` per unit
/// distance and unit time: `max ṡ = 15/8` at `τ = ½`.
pub(crate) const REST_PEAK_VELOCITY: f64 = 1.875;
/// Peak acceleration of the rest-to-rest quintic per unit distance and unit
/// time squared: `max |s̈| = 10/√3` at `τ = (3 − √3)/6`.
pub(crate) const REST_PEAK_ACCELERATION: f64 = 5.773_502_691_896_258;

/// Binomial coefficients `C(i, k)` for `i, k ≤ 5`.
const BINOMIAL: [[f64; 6]; 6] = [
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [1.0, 2.0, 1.0, 0.0, 0.0, 0.0],
    [1.0, 3.0, 3.0, 1.0, 0.0, 0.0],
    [1.0, 4.0, 6.0, 4.0, 1.0, 0.0],
    [1.0, 5.0, 10.0, 10.0, 5.0, 1.0],
];

/// Subdivision depth of the hull test: the hull of a sub-interval of width
/// 2⁻¹⁰ is within ~1e-6 of the polynomial's range there.
const HULL_DEPTH: u32 = 10;

/// Whether `|q(τ)| ≤ bound` on `[0, 1]` for the Bernstein polynomial with
/// coefficients `c` (degree `c.len() − 1 ≤ 5`). Conservative: `true` is a
/// proof; `false` may be a near miss.
fn hull_within(c: &[f64], bound: f64, depth: u32) -> bool {
    let n = c.len();
    if c.iter().all(|x| x.abs() <= bound) {
        return true;
    }
    if c[0].abs() > bound || c[n - 1].abs() > bound || depth == 0 {
        return false;
    }
    let mut work = [0.0; 6];
    work[..n].copy_from_slice(c);
    let mut left = [0.0; 6];
    let mut right = [0.0; 6];
    for r in 0..n {
        left[r] = work[0];
        right[n - 1 - r] = work[n - 1 - r];
        for i in 0..n - 1 - r {
            work[i] = 0.5 * (work[i] + work[i + 1]);
        }
    }
    hull_within(&left[..n], bound, depth - 1) && hull_within(&right[..n], bound, depth - 1)
}

/// Whether the segment with power coefficients `c` (local time) over
/// `duration` keeps `|θ| ≤ max_angle`, `|θ̇| ≤ max_velocity` and
/// `|θ̈| ≤ max_acceleration` at every instant of `[0, duration]`.
pub(crate) fn segment_within(
    c: &[f64; 6],
    duration: f64,
    max_angle: f64,
    max_velocity: f64,
    max_acceleration: f64,
) -> bool {
    // Power coefficients in normalised time τ = u / T.
    let mut d = [0.0; 6];
    let mut tk = 1.0;
    for k in 0..6 {
        d[k] = c[k] * tk;
        tk *= duration;
    }
    // Bernstein coefficients: b_i = Σ_{k≤i} C(i,k)/C(5,k) d_k.
    let mut b = [0.0; 6];
    for (i, bi) in b.iter_mut().enumerate() {
        *bi = (0..=i)
            .map(|k| BINOMIAL[i][k] / BINOMIAL[5][k] * d[k])
            .sum();
    }
    // Derivatives in t: degree 4 with 5 (b_{i+1} − b_i) / T, degree 3 with
    // 20 (b_{i+2} − 2 b_{i+1} + b_i) / T².
    let mut vel = [0.0; 5];
    for i in 0..5 {
        vel[i] = 5.0 * (b[i + 1] - b[i]) / duration;
    }
    let mut acc = [0.0; 4];
    for i in 0..4 {
        acc[i] = 20.0 * (b[i + 2] - 2.0 * b[i + 1] + b[i]) / (duration * duration);
    }
    hull_within(&b, max_angle, HULL_DEPTH)
        && hull_within(&vel, max_velocity, HULL_DEPTH)
        && hull_within(&acc, max_acceleration, HULL_DEPTH)
}

/// A piecewise quintic trajectory of both joints, at rest before its first
/// and after its last knot.
///
/// Sampling finds the segment from a cursor (the last segment used, or the
/// next one), falling back to a binary search, and evaluates three Horner
/// polynomials per joint: no allocation, no transcendental function.
#[derive(Debug, Serialize, Deserialize)]
pub struct QuinticSpline {
    /// Start time of each segment, strictly increasing, the first at 0.
    starts: Vec<f64>,
    /// Per segment, per joint: power coefficients in local time.
    coeffs: Vec<[[f64; 6]; 2]>,
    /// End time of the last segment.
    end: f64,
    /// Rest position before the first knot.
    first: Vector2<f64>,
    /// Rest position after the last knot.
    last: Vector2<f64>,
    /// Index of the segment found last (a hint; any value is safe).
    cursor: AtomicUsize,
}

impl Clone for QuinticSpline {
    fn clone(&self) -> Self {
        Self {
            starts: self.starts.clone(),
            coeffs: self.coeffs.clone(),
            end: self.end,
            first: self.first,
            last: self.last,
            cursor: AtomicUsize::new(self.cursor.load(Ordering::Relaxed)),
        }
    }
}

/// Builds a [`QuinticSpline`] segment by segment.
#[derive(Debug)]
pub(crate) struct SplineBuilder {
    starts: Vec<f64>,
    coeffs: Vec<[[f64; 6]; 2]>,
    end: f64,
    first: Vector2<f64>,
}

impl SplineBuilder {
    /// A trajectory starting at rest at `first`, at time 0.
    pub(crate) fn new(first: Vector2<f64>) -> Self {
        Self {
            starts: Vec::new(),
            coeffs: Vec::new(),
            end: 0.0,
            first,
        }
    }

    /// Appends a segment of `duration > 0` with per-joint power coefficients.
    pub(crate) fn push(&mut self, duration: f64, coeffs: [[f64; 6]; 2]) {
        debug_assert!(duration > 0.0);
        self.starts.push(self.end);
        self.coeffs.push(coeffs);
        self.end += duration;
    }

    /// The time at which the next segment starts.
    pub(crate) fn end(&self) -> f64 {
        self.end
    }

    /// The trajectory, at rest at `last` after its last segment.
    pub(crate) fn finish(self, last: Vector2<f64>) -> QuinticSpline {
        QuinticSpline {
            starts: self.starts,
            coeffs: self.coeffs,
            end: self.end,
            first: self.first,
            last,
            cursor: AtomicUsize::new(0),
        }
    }
}

impl QuinticSpline {
    /// Number of segments.
    pub fn segment_count(&self) -> usize {
        self.starts.len()
    }

    /// Knot times: the start of every segment and the end of the last.
    pub fn knots(&self) -> impl Iterator<Item = f64> + '_ {
        self.starts.iter().copied().chain(std::iter::once(self.end))
    }

    /// End time of the last segment; the trajectory rests after it.
    pub fn end_time(&self) -> f64 {
        self.end
    }

    /// Index of the segment that holds `t`, for `starts[0] < t < end`.
    #[inline]
    fn locate(&self, t: f64) -> usize {
        let n = self.starts.len();
        let hint = self.cursor.load(Ordering::Relaxed);
        let fits =
            |i: usize| i < n && self.starts[i] <= t && (i + 1 == n || t < self.starts[i + 1]);
        if fits(hint) {
            return hint;
        }
        let i = if fits(hint + 1) {
            hint + 1
        } else {
            self.starts.partition_point(|&s| s <= t).saturating_sub(1)
        };
        self.cursor.store(i, Ordering::Relaxed);
        i
    }

    /// The piece that holds `t`: the rest at the first way-point for
    /// `t ≤ 0` (and NaN), the segment that holds `t`, or the rest at the last
    /// way-point from the end on. [`QuinticSpline::sample`] evaluates it.
    #[inline]
    pub(crate) fn piece(&self, t: f64) -> Piece {
        let (first, last) = ([self.first[0], self.first[1]], [self.last[0], self.last[1]]);
        if self.starts.is_empty() {
            return Piece::rest(first, f64::NEG_INFINITY, f64::INFINITY);
        }
        if t.is_nan() || t <= 0.0 {
            return Piece::rest(first, f64::NEG_INFINITY, ABOVE_ZERO);
        }
        if t >= self.end {
            return Piece::rest(last, self.end, f64::INFINITY);
        }
        let i = self.locate(t);
        Piece::segment(&self.starts, self.end, i, self.coeffs[i])
    }
}

impl QuinticSpline {
    /// `θd`, `θ̇d`, `θ̈d` at `t`: the block of one of [`SplineLanes`].
    #[inline]
    pub fn sample(&self, t: f64) -> RefSample {
        let mut one = SplineLanes::<1>::default();
        one.set(0, &self.piece(t));
        let [p, v, a] = one.eval(Lanes([t]));
        let joints = |x: Pair<1>| Vector2::new(x[0].0[0], x[1].0[0]);
        RefSample {
            theta_d: joints(p),
            theta_d_dot: joints(v),
            theta_d_ddot: joints(a),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval(c: &[f64; 6], u: f64) -> [f64; 3] {
        let p = (0..6).map(|k| c[k] * u.powi(k as i32)).sum();
        let v = (1..6).map(|k| k as f64 * c[k] * u.powi(k as i32 - 1)).sum();
        let a = (2..6)
            .map(|k| (k * (k - 1)) as f64 * c[k] * u.powi(k as i32 - 2))
            .sum();
        [p, v, a]
    }

    #[test]
    fn hermite_matches_end_conditions() {
        let (p0, v0, a0, p1, v1, a1, t) = (0.3, -0.7, 2.0, -0.4, 1.1, -3.0, 1.7);
        let c = hermite(p0, v0, a0, p1, v1, a1, t);
        let [p, v, a] = eval(&c, 0.0);
        assert_eq!([p, v, a], [p0, v0, a0]);
        let [p, v, a] = eval(&c, t);
        assert!((p - p1).abs() < 1e-12);
        assert!((v - v1).abs() < 1e-12);
        assert!((a - a1).abs() < 1e-12);
    }

    #[test]
    fn rest_to_rest_peaks() {
        let c = hermite(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0);
        let mut vmax: f64 = 0.0;
        let mut amax: f64 = 0.0;
        for i in 0..=100_000 {
            let [_, v, a] = eval(&c, i as f64 * 1e-5);
            vmax = vmax.max(v.abs());
            amax = amax.max(a.abs());
        }
        assert!((vmax - REST_PEAK_VELOCITY).abs() < 1e-9);
        assert!((amax - REST_PEAK_ACCELERATION).abs() < 1e-8);
        assert!(segment_within(&c, 1.0, 1.0, 1.875 * 1.0001, 5.7736));
        assert!(!segment_within(&c, 1.0, 1.0, 1.875 * 0.999, 5.7736));
        assert!(!segment_within(&c, 1.0, 1.0, 1.9, 5.77));
        assert!(!segment_within(&c, 1.0, 0.99, 1.9, 5.8));
    }

    #[test]
    fn hull_test_is_tight_and_sound() {
        // A segment with overshoot: the certificate agrees with dense sampling.
        let c = hermite(0.0, 2.0, 0.0, 0.2, 2.0, 0.0, 1.0);
        let (mut pmax, mut vmax, mut amax) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..=200_000 {
            let [p, v, a] = eval(&c, i as f64 * 5e-6);
            pmax = pmax.max(p.abs());
            vmax = vmax.max(v.abs());
            amax = amax.max(a.abs());
        }
        assert!(segment_within(
            &c,
            1.0,
            pmax * 1.001,
            vmax * 1.001,
            amax * 1.001
        ));
        assert!(!segment_within(
            &c,
            1.0,
            pmax * 0.999,
            vmax * 1.001,
            amax * 1.001
        ));
        assert!(!segment_within(
            &c,
            1.0,
            pmax * 1.001,
            vmax * 0.999,
            amax * 1.001
        ));
        assert!(!segment_within(
            &c,
            1.0,
            pmax * 1.001,
            vmax * 1.001,
            amax * 0.999
        ));
    }

    #[test]
    fn sample_finds_segments_in_any_order() {
        let mut b = SplineBuilder::new(Vector2::new(0.0, 1.0));
        let knots = [0.0, 0.5, -0.5, 0.25, 0.0];
        for w in knots.windows(2) {
            let c = hermite(w[0], 0.0, 0.0, w[1], 0.0, 0.0, 0.7);
            b.push(0.7, [c, c]);
        }
        let s = b.finish(Vector2::new(0.0, 0.0));
        assert_eq!(s.segment_count(), 4);
        assert!((s.end_time() - 2.8).abs() < 1e-12);
        for &t in &[2.5, 0.1, 1.5, 1.4, 2.79, 0.69, 0.71, 0.7] {
            let i = ((t / 0.7) as usize).min(3);
            let want = eval(
                &hermite(knots[i], 0.0, 0.0, knots[i + 1], 0.0, 0.0, 0.7),
                t - s.starts[i],
            );
            let got = s.sample(t);
            assert!((got.theta_d[0] - want[0]).abs() < 1e-12, "t = {t}");
            assert!((got.theta_d_dot[1] - want[1]).abs() < 1e-12, "t = {t}");
        }
        assert_eq!(s.sample(-1.0).theta_d, Vector2::new(0.0, 1.0));
        assert_eq!(s.sample(10.0).theta_d, Vector2::new(0.0, 0.0));
        assert_eq!(s.sample(10.0).theta_d_dot, Vector2::zeros());
        assert_eq!(s.knots().count(), 5);
    }

    /// The sample as the spline gave it before it was evaluated by pieces:
    /// Horner's rule on the segment that holds `t`.
    fn direct(s: &QuinticSpline, t: f64) -> [[f64; 2]; 3] {
        let rest = |p: Vector2<f64>| [[p[0], p[1]], [0.0; 2], [0.0; 2]];
        if t.is_nan() || t <= 0.0 || s.starts.is_empty() {
            return rest(s.first);
        }
        if t >= s.end {
            return rest(s.last);
        }
        let i = s.starts.partition_point(|&x| x <= t) - 1;
        let u = t - s.starts[i];
        let mut out = [[0.0; 2]; 3];
        for (j, c) in s.coeffs[i].iter().enumerate() {
            out[0][j] = c[0] + u * (c[1] + u * (c[2] + u * (c[3] + u * (c[4] + u * c[5]))));
            out[1][j] =
                c[1] + u * (2.0 * c[2] + u * (3.0 * c[3] + u * (4.0 * c[4] + u * 5.0 * c[5])));
            out[2][j] = 2.0 * c[2] + u * (6.0 * c[3] + u * (12.0 * c[4] + u * 20.0 * c[5]));
        }
        out
    }

    #[test]
    fn sample_by_pieces_gives_the_bits_of_horner_on_the_segment() {
        let mut b = SplineBuilder::new(Vector2::new(-0.3, 1.0));
        let knots = [-0.3, 0.5, -0.5, 0.25, 0.9];
        for (k, w) in knots.windows(2).enumerate() {
            let c = hermite(w[0], 0.2, -1.0, w[1], -0.4, 0.5, 0.7 + 0.1 * k as f64);
            b.push(
                0.7 + 0.1 * k as f64,
                [c, hermite(w[1], 0.0, 0.0, w[0], 0.0, 0.0, 0.7)],
            );
        }
        let s = b.finish(Vector2::new(0.9, -0.3));
        let mut times: Vec<f64> = (-20..400).map(|k| f64::from(k) * 0.0107).collect();
        times.extend(s.knots());
        times.extend(s.knots().map(|k| k - 1e-12));
        times.extend([f64::NAN, 0.0, -0.0, f64::INFINITY, 1e300]);
        for t in times {
            let got = s.sample(t);
            let want = direct(&s, t);
            let bits = |v: Vector2<f64>| [v[0].to_bits(), v[1].to_bits()];
            let want_bits = want.map(|x| [x[0].to_bits(), x[1].to_bits()]);
            assert_eq!(
                [
                    bits(got.theta_d),
                    bits(got.theta_d_dot),
                    bits(got.theta_d_ddot)
                ],
                want_bits,
                "t = {t}"
            );
        }
    }
}
