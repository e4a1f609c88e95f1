//! Reference trajectories `θd(t)` with exact `θ̇d`, `θ̈d` (docs/model.md §8).
//!
//! - `paper`: `θd = [sin t, sin t]`, `θ̇d = [cos t, cos t]`, `θ̈d = −θd` (the
//!   paper's simulation, §5).
//! - `multi_sine`: per joint `θd = o + Σ_k a_k sin(2π f_k t + φ_k)` with
//!   `a, f, φ, o` drawn uniformly. Bounded: the amplitudes of a joint are
//!   scaled down together (never up) until the triangle-inequality bounds
//!   `|o| + Σa ≤ max_angle`, `Σ a ω ≤ max_velocity`, `Σ a ω² ≤ max_acceleration`
//!   hold, so the bounds hold at every instant.
//! - `random_spline`: a C² quintic spline through random way-points, starting
//!   and ending at rest, with `|θd| ≤ max_angle`, `|θ̇d| ≤ max_velocity`,
//!   `|θ̈d| ≤ max_acceleration` guaranteed (see [`RandomSplineConfig`]).
//! - `point_to_point`: dwell, then a rest-to-rest move to a random goal with
//!   the quintic time scaling `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`, repeated; the move
//!   time is stretched so the peaks `15/8 |Δ|/T` and `10/√3 |Δ|/T²` respect
//!   the velocity and acceleration bounds.
//!
//! Sampling is exact (no finite differences) and allocation-free; the spline
//! kinds find their segment from a cursor, falling back to a binary search.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::error::{
    check_duration, Fields, Lower, Result, MAX_ACCELERATION_BOUND, MAX_ANGLE as MAX_ANGLE_BOUND,
    MAX_PIECES, MAX_RATE, MAX_RATE_BOUND, MAX_TIME, PHASE_BOUND, PHASE_DOMAIN, RATE_DOMAIN,
    TIME_DOMAIN,
};
use crate::quintic::{
    hermite, segment_within, QuinticSpline, SplineBuilder, REST_PEAK_ACCELERATION,
    REST_PEAK_VELOCITY,
};
use crate::range::UniformRange;
use crate::rng::{symmetric, uniform, ScenarioRng};
use crate::sample::RefSample;
use crate::sines::{SineDraw, SineSum};

const TAU: f64 = std::f64::consts::TAU;

/// Default bound on `|θd|` (rad).
const MAX_ANGLE: f64 = 1.2;
/// Default bound on `|θ̇d|` (rad/s).
const MAX_VELOCITY: f64 = 2.0;
/// Default bound on `|θ̈d|` (rad/s²).
const MAX_ACCELERATION: f64 = 5.0;

/// Which reference trajectory to follow. JSON: `{"kind": "random_spline", …}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReferenceConfig {
    /// The paper's `θd = [sin t, sin t]` rad.
    Paper {},
    /// A random sum of sinusoids per joint.
    MultiSine(MultiSineConfig),
    /// A smooth random C² quintic spline through random way-points.
    RandomSpline(RandomSplineConfig),
    /// Rest-to-rest moves between random goal poses with dwell times.
    PointToPoint(PointToPointConfig),
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self::Paper {}
    }
}

/// `θd_j = o_j + Σ_{k<count} a_jk sin(2π f_jk t + φ_jk)`, every value drawn
/// uniformly and independently per joint, then bounded (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MultiSineConfig {
    /// Number of sinusoids per joint (≥ 1).
    pub count: usize,
    /// Amplitude range `a` (rad), `lo ≥ 0`.
    pub amplitude: UniformRange,
    /// Frequency range `f` (Hz), `lo ≥ 0`.
    pub frequency: UniformRange,
    /// Phase range `φ` (rad).
    pub phase: UniformRange,
    /// Offset range `o` (rad); must lie strictly inside `±max_angle`.
    pub offset: UniformRange,
    /// Bound on `|θd|` (rad).
    pub max_angle: f64,
    /// Bound on `|θ̇d|` (rad/s).
    pub max_velocity: f64,
    /// Bound on `|θ̈d|` (rad/s²).
    pub max_acceleration: f64,
}

impl Default for MultiSineConfig {
    fn default() -> Self {
        Self {
            count: 3,
            amplitude: UniformRange::new(0.2, 0.6),
            frequency: UniformRange::new(0.05, 0.4),
            phase: UniformRange::new(0.0, TAU),
            offset: UniformRange::new(-0.3, 0.3),
            max_angle: MAX_ANGLE,
            max_velocity: MAX_VELOCITY,
            max_acceleration: MAX_ACCELERATION,
        }
    }
}

/// A C² quintic spline through random way-points, with guaranteed bounds.
///
/// Construction: knot times are `t_0 = 0`, `t_{i+1} = t_i + T_i` with `T_i`
/// drawn from `segment_duration`, until the knots cover the build duration.
/// Way-points are drawn uniformly in `±max_angle` and clamped to within
/// `0.95 min(V T/(15/8), A T²/(10/√3))` of the previous one, the largest
/// step a rest-to-rest quintic can make in `T` within the bounds. The knot
/// velocities and accelerations are the three-point estimates
/// `v_i = (T_i s_{i−1} + T_{i−1} s_i)/(T_{i−1} + T_i)` (zero where the slopes
/// `s` change sign) and `a_i = 2 (s_i − s_{i−1})/(T_{i−1} + T_i)`, clipped to
/// the bounds; the first and last knot are at rest. Every segment is then
/// certified on its Bernstein form; where a certificate fails, the knot
/// velocities and accelerations of that segment are halved (and, after 8
/// halvings, zeroed) until all pass. A segment with both knots at rest is
/// within the bounds by construction of the way-point clamp, so this ends
/// and `|θd| ≤ max_angle`, `|θ̇d| ≤ max_velocity`, `|θ̈d| ≤ max_acceleration`
/// hold at every instant. After the last knot the reference rests.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomSplineConfig {
    /// Bound on `|θd|` (rad); way-points are drawn in `±max_angle`.
    pub max_angle: f64,
    /// Bound on `|θ̇d|` (rad/s).
    pub max_velocity: f64,
    /// Bound on `|θ̈d|` (rad/s²).
    pub max_acceleration: f64,
    /// Range of the time between way-points (s), `lo > 0`.
    pub segment_duration: UniformRange,
    /// Start at `θd(0) = 0` instead of a random way-point (always at rest).
    pub start_at_zero: bool,
}

impl Default for RandomSplineConfig {
    fn default() -> Self {
        Self {
            max_angle: MAX_ANGLE,
            max_velocity: MAX_VELOCITY,
            max_acceleration: MAX_ACCELERATION,
            segment_duration: UniformRange::new(0.8, 2.0),
            start_at_zero: false,
        }
    }
}

/// Dwell, move, dwell, move, …: each move goes rest-to-rest to a goal drawn
/// uniformly in `±max_angle` per joint, both joints on one quintic time
/// scaling `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` over `T`, with `T` drawn from
/// `move_duration` and stretched to `max(T, (15/8)|Δ|/V, √((10/√3)|Δ|/A))`
/// (`|Δ|` the larger joint step), so the bounds hold exactly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PointToPointConfig {
    /// Bound on `|θd|` (rad); goals are drawn in `±max_angle`.
    pub max_angle: f64,
    /// Bound on `|θ̇d|` (rad/s).
    pub max_velocity: f64,
    /// Bound on `|θ̈d|` (rad/s²).
    pub max_acceleration: f64,
    /// Range of the nominal move duration (s), `lo > 0`.
    pub move_duration: UniformRange,
    /// Range of the dwell time before each move (s), `lo ≥ 0`.
    pub dwell: UniformRange,
    /// Start at `θd(0) = 0` instead of a random pose.
    pub start_at_zero: bool,
}

impl Default for PointToPointConfig {
    fn default() -> Self {
        Self {
            max_angle: MAX_ANGLE,
            max_velocity: MAX_VELOCITY,
            max_acceleration: MAX_ACCELERATION,
            move_duration: UniformRange::new(1.0, 2.5),
            dwell: UniformRange::new(0.5, 1.5),
            start_at_zero: false,
        }
    }
}

fn check_bounds(
    f: &Fields<'_>,
    max_angle: f64,
    max_velocity: f64,
    max_acceleration: f64,
) -> Result<()> {
    f.positive("max_angle", max_angle)?;
    f.at_most(
        "max_angle",
        max_angle,
        MAX_ANGLE_BOUND,
        "must be in (0, 2π] rad",
    )?;
    f.positive("max_velocity", max_velocity)?;
    f.at_most(
        "max_velocity",
        max_velocity,
        MAX_RATE_BOUND,
        "must be in (0, 100] rad/s",
    )?;
    f.positive("max_acceleration", max_acceleration)?;
    f.at_most(
        "max_acceleration",
        max_acceleration,
        MAX_ACCELERATION_BOUND,
        "must be in (0, 1e4] rad/s²",
    )
}

impl MultiSineConfig {
    fn validate_at(&self, f: &Fields<'_>) -> Result<()> {
        f.count("count", self.count)?;
        f.range("amplitude", self.amplitude, Lower::NonNegative)?;
        f.range_within(
            "amplitude",
            self.amplitude,
            MAX_ANGLE_BOUND,
            "must be within ±2π rad",
        )?;
        f.range("frequency", self.frequency, Lower::NonNegative)?;
        f.range_within("frequency", self.frequency, MAX_RATE, RATE_DOMAIN)?;
        f.range("phase", self.phase, Lower::Any)?;
        f.range_within("phase", self.phase, PHASE_BOUND, PHASE_DOMAIN)?;
        f.range("offset", self.offset, Lower::Any)?;
        check_bounds(f, self.max_angle, self.max_velocity, self.max_acceleration)?;
        if self.offset.max_abs() >= self.max_angle {
            return Err(f.error(
                "offset",
                self.offset.max_abs(),
                "offset range must lie strictly inside ±max_angle",
            ));
        }
        Ok(())
    }

    fn build(&self, rng: &mut ScenarioRng) -> SineSum {
        let mut sum = SineSum::draw(
            &SineDraw {
                count: self.count,
                amplitude: self.amplitude,
                frequency: self.frequency,
                phase: self.phase,
                offset: Some(self.offset),
            },
            rng,
        );
        for j in 0..2 {
            let (x, v, a) = sum.bounds(j);
            let mut factor: f64 = 1.0;
            let room = self.max_angle - sum.offset(j).abs();
            if x > room {
                factor = factor.min(room / x);
            }
            if v > self.max_velocity {
                factor = factor.min(self.max_velocity / v);
            }
            if a > self.max_acceleration {
                factor = factor.min(self.max_acceleration / a);
            }
            if factor < 1.0 {
                // A hair below the exact ratio, so that rounding cannot lift a
                // peak past its bound.
                sum.scale_joint(j, factor * (1.0 - 1e-12));
            }
        }
        sum
    }
}

impl RandomSplineConfig {
    fn validate_at(&self, f: &Fields<'_>) -> Result<()> {
        check_bounds(f, self.max_angle, self.max_velocity, self.max_acceleration)?;
        f.range("segment_duration", self.segment_duration, Lower::Positive)?;
        f.range_within(
            "segment_duration",
            self.segment_duration,
            MAX_TIME,
            TIME_DOMAIN,
        )
    }

    fn build(&self, duration: f64, rng: &mut ScenarioRng) -> Result<QuinticSpline> {
        if duration / self.segment_duration.lo > MAX_PIECES {
            return Err(Fields::new("").error(
                "duration",
                duration,
                "too many spline segments for `reference.segment_duration`",
            ));
        }
        let (m, vmax, amax) = (self.max_angle, self.max_velocity, self.max_acceleration);
        let max_step = |t: f64| {
            0.95 * (vmax * t / REST_PEAK_VELOCITY).min(amax * t * t / REST_PEAK_ACCELERATION)
        };
        // Segment durations and way-points.
        let mut durations = Vec::new();
        let mut p: Vec<[f64; 2]> = Vec::new();
        p.push(if self.start_at_zero {
            [0.0; 2]
        } else {
            [symmetric(rng, m), symmetric(rng, m)]
        });
        let mut t = 0.0;
        loop {
            let seg = uniform(rng, self.segment_duration);
            let prev = p[p.len() - 1];
            let step = max_step(seg);
            let mut next = [0.0; 2];
            for j in 0..2 {
                next[j] = symmetric(rng, m).clamp(prev[j] - step, prev[j] + step);
            }
            durations.push(seg);
            p.push(next);
            t += seg;
            if t >= duration {
                break;
            }
        }
        let n = durations.len();
        // Knot velocities and accelerations: three-point estimates, at rest at both ends.
        let mut v = vec![[0.0; 2]; n + 1];
        let mut a = vec![[0.0; 2]; n + 1];
        for i in 1..n {
            let (t0, t1) = (durations[i - 1], durations[i]);
            for j in 0..2 {
                let s0 = (p[i][j] - p[i - 1][j]) / t0;
                let s1 = (p[i + 1][j] - p[i][j]) / t1;
                v[i][j] = if s0 * s1 > 0.0 {
                    ((t1 * s0 + t0 * s1) / (t0 + t1)).clamp(-vmax, vmax)
                } else {
                    0.0
                };
                a[i][j] = (2.0 * (s1 - s0) / (t0 + t1)).clamp(-amax, amax);
            }
        }
        // Certify every segment; shrink the knot derivatives where one fails.
        let mut halvings = vec![[0u8; 2]; n + 1];
        let coeffs = |i: usize, j: usize, v: &[[f64; 2]], a: &[[f64; 2]]| {
            hermite(
                p[i][j],
                v[i][j],
                a[i][j],
                p[i + 1][j],
                v[i + 1][j],
                a[i + 1][j],
                durations[i],
            )
        };
        loop {
            let mut changed = false;
            for (i, &seg) in durations.iter().enumerate() {
                for j in 0..2 {
                    let at_rest = |k: usize| v[k][j] == 0.0 && a[k][j] == 0.0;
                    if at_rest(i) && at_rest(i + 1) {
                        continue;
                    }
                    let c = coeffs(i, j, &v, &a);
                    if segment_within(&c, seg, m, vmax, amax) {
                        continue;
                    }
                    for k in [i, i + 1] {
                        if halvings[k][j] >= 8 {
                            v[k][j] = 0.0;
                            a[k][j] = 0.0;
                        } else {
                            v[k][j] *= 0.5;
                            a[k][j] *= 0.5;
                            halvings[k][j] += 1;
                        }
                    }
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        let mut builder = SplineBuilder::new(Vector2::from(p[0]));
        for (i, &seg) in durations.iter().enumerate() {
            builder.push(seg, [coeffs(i, 0, &v, &a), coeffs(i, 1, &v, &a)]);
        }
        Ok(builder.finish(Vector2::from(p[n])))
    }
}

impl PointToPointConfig {
    fn validate_at(&self, f: &Fields<'_>) -> Result<()> {
        check_bounds(f, self.max_angle, self.max_velocity, self.max_acceleration)?;
        f.range("move_duration", self.move_duration, Lower::Positive)?;
        f.range_within("move_duration", self.move_duration, MAX_TIME, TIME_DOMAIN)?;
        f.range("dwell", self.dwell, Lower::NonNegative)?;
        f.range_within("dwell", self.dwell, MAX_TIME, TIME_DOMAIN)
    }

    fn build(&self, duration: f64, rng: &mut ScenarioRng) -> Result<QuinticSpline> {
        if duration / self.move_duration.lo > MAX_PIECES {
            return Err(Fields::new("").error(
                "duration",
                duration,
                "too many moves for `reference.move_duration`",
            ));
        }
        let m = self.max_angle;
        let mut q = if self.start_at_zero {
            [0.0; 2]
        } else {
            [symmetric(rng, m), symmetric(rng, m)]
        };
        let mut builder = SplineBuilder::new(Vector2::from(q));
        let hold = |q: [f64; 2]| {
            [
                [q[0], 0.0, 0.0, 0.0, 0.0, 0.0],
                [q[1], 0.0, 0.0, 0.0, 0.0, 0.0],
            ]
        };
        loop {
            let dwell = uniform(rng, self.dwell);
            if dwell > 0.0 {
                builder.push(dwell, hold(q));
            }
            if builder.end() >= duration {
                break;
            }
            let goal = [symmetric(rng, m), symmetric(rng, m)];
            let step = (goal[0] - q[0]).abs().max((goal[1] - q[1]).abs());
            let nominal = uniform(rng, self.move_duration);
            let t = nominal
                .max(REST_PEAK_VELOCITY * step / self.max_velocity)
                .max((REST_PEAK_ACCELERATION * step / self.max_acceleration).sqrt());
            builder.push(
                t,
                [
                    hermite(q[0], 0.0, 0.0, goal[0], 0.0, 0.0, t),
                    hermite(q[1], 0.0, 0.0, goal[1], 0.0, 0.0, t),
                ],
            );
            q = goal;
        }
        Ok(builder.finish(Vector2::from(q)))
    }
}

impl ReferenceConfig {
    /// Checks every field; the error names the first offending field by its
    /// dotted path (`reference.max_velocity`) and its value.
    pub fn validate(&self) -> Result<()> {
        self.validate_at("reference")
    }

    /// [`ReferenceConfig::validate`] with the paths below `prefix`.
    pub(crate) fn validate_at(&self, prefix: &str) -> Result<()> {
        let f = Fields::new(prefix);
        match self {
            Self::Paper {} => Ok(()),
            Self::MultiSine(c) => c.validate_at(&f),
            Self::RandomSpline(c) => c.validate_at(&f),
            Self::PointToPoint(c) => c.validate_at(&f),
        }
    }

    /// Validates and draws one trajectory covering `[0, duration]` s from `rng`.
    /// Random splines and point-to-point moves rest after their last knot.
    pub fn build(&self, duration: f64, rng: &mut ScenarioRng) -> Result<Reference> {
        self.validate()?;
        check_duration(duration)?;
        Ok(match self {
            Self::Paper {} => Reference::Paper,
            Self::MultiSine(c) => Reference::MultiSine(c.build(rng)),
            Self::RandomSpline(c) => Reference::RandomSpline(c.build(duration, rng)?),
            Self::PointToPoint(c) => Reference::PointToPoint(c.build(duration, rng)?),
        })
    }
}

/// A built reference trajectory; [`Reference::sample`] is exact and
/// allocation-free.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Reference {
    /// `θd = [sin t, sin t]`.
    Paper,
    /// A bounded sum of sinusoids per joint.
    MultiSine(SineSum),
    /// A C² quintic spline through random way-points.
    RandomSpline(QuinticSpline),
    /// Rest-to-rest quintic moves with dwell times.
    PointToPoint(QuinticSpline),
}

impl Reference {
    /// `θd`, `θ̇d`, `θ̈d` at time `t` (s).
    #[inline]
    pub fn sample(&self, t: f64) -> RefSample {
        match self {
            Self::Paper => {
                let (s, c) = t.sin_cos();
                RefSample {
                    theta_d: Vector2::new(s, s),
                    theta_d_dot: Vector2::new(c, c),
                    theta_d_ddot: Vector2::new(-s, -s),
                }
            }
            Self::MultiSine(sum) => {
                let [theta_d, theta_d_dot, theta_d_ddot] = sum.value_and_derivatives(t);
                RefSample {
                    theta_d,
                    theta_d_dot,
                    theta_d_ddot,
                }
            }
            Self::RandomSpline(spline) | Self::PointToPoint(spline) => spline.sample(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_outside_their_domain_are_refused_with_the_domain() {
        for (json, field, domain) in [
            (
                r#"{"kind": "random_spline", "max_angle": 1e300}"#,
                "reference.max_angle",
                "2π",
            ),
            (
                r#"{"kind": "multi_sine", "max_velocity": 1e3}"#,
                "reference.max_velocity",
                "100",
            ),
            (
                r#"{"kind": "random_spline", "segment_duration": [1.0, 1e9]}"#,
                "reference.segment_duration[1]",
                "1e4 s",
            ),
            (
                r#"{"kind": "multi_sine", "phase": [0.0, 1e9]}"#,
                "reference.phase[1]",
                "1e3",
            ),
        ] {
            let config: ReferenceConfig = serde_json::from_str(json).unwrap();
            let err = config.validate_at("reference").unwrap_err().to_string();
            assert!(
                err.contains(&format!("`{field}`")) && err.contains(domain),
                "{err}"
            );
        }
    }
    use crate::rng::stream_rng;
    use proptest::prelude::*;

    const DURATION: f64 = 20.0;

    fn kinds() -> Vec<ReferenceConfig> {
        vec![
            ReferenceConfig::Paper {},
            ReferenceConfig::MultiSine(MultiSineConfig::default()),
            ReferenceConfig::RandomSpline(RandomSplineConfig::default()),
            ReferenceConfig::PointToPoint(PointToPointConfig::default()),
        ]
    }

    fn build(cfg: &ReferenceConfig, seed: u64) -> Reference {
        cfg.build(DURATION, &mut stream_rng(seed, 0)).unwrap()
    }

    /// Times at which to probe: a fine grid plus every knot and its neighbours.
    fn probe_times(r: &Reference) -> Vec<f64> {
        let mut ts: Vec<f64> = (0..=2000).map(|i| i as f64 * 0.0107).collect();
        if let Reference::RandomSpline(s) | Reference::PointToPoint(s) = r {
            for k in s.knots() {
                ts.extend([k - 1e-3, k, k + 1e-3]);
            }
        }
        ts
    }

    #[test]
    fn derivatives_match_central_differences() {
        let h = 1e-6;
        for cfg in kinds() {
            for seed in 0..4 {
                let r = build(&cfg, seed);
                for t in probe_times(&r) {
                    let (m, p) = (r.sample(t - h), r.sample(t + h));
                    let s = r.sample(t);
                    let fd_v = (p.theta_d - m.theta_d) / (2.0 * h);
                    let fd_a = (p.theta_d_dot - m.theta_d_dot) / (2.0 * h);
                    // Truncation ~h² (smooth) or ~h·(jerk jump) at a knot; round-off ~1e-10.
                    assert!(
                        (fd_v - s.theta_d_dot).amax() < 1e-5,
                        "{cfg:?} seed {seed} t {t}: θ̇d {:?} vs {:?}",
                        s.theta_d_dot,
                        fd_v
                    );
                    assert!(
                        (fd_a - s.theta_d_ddot).amax() < 2e-4,
                        "{cfg:?} seed {seed} t {t}: θ̈d {:?} vs {:?}",
                        s.theta_d_ddot,
                        fd_a
                    );
                }
            }
        }
    }

    #[test]
    fn splines_are_c2_at_knots() {
        for cfg in &kinds()[2..] {
            let r = build(cfg, 11);
            let (Reference::RandomSpline(s) | Reference::PointToPoint(s)) = &r else {
                unreachable!()
            };
            for k in s.knots() {
                let (a, b) = (r.sample(k - 1e-9), r.sample(k + 1e-9));
                assert!((a.theta_d - b.theta_d).amax() < 1e-8);
                assert!((a.theta_d_dot - b.theta_d_dot).amax() < 1e-7);
                assert!((a.theta_d_ddot - b.theta_d_ddot).amax() < 1e-6, "knot {k}");
            }
        }
    }

    #[test]
    fn paper_is_the_formula() {
        let r = build(&ReferenceConfig::Paper {}, 0);
        for &t in &[0.0, 0.5, 1.0, 3.3, 100.0] {
            let s = r.sample(t);
            assert_eq!(s.theta_d, Vector2::new(t.sin(), t.sin()));
            assert_eq!(s.theta_d_dot, Vector2::new(t.cos(), t.cos()));
            assert_eq!(s.theta_d_ddot, Vector2::new(-t.sin(), -t.sin()));
        }
    }

    #[test]
    fn seeds_reproduce_and_differ() {
        for cfg in &kinds()[1..] {
            let seq = |seed| {
                let r = build(cfg, seed);
                (0..200)
                    .map(|i| r.sample(i as f64 * 0.1).theta_d)
                    .collect::<Vec<_>>()
            };
            assert_eq!(seq(5), seq(5), "{cfg:?}");
            assert_ne!(seq(5), seq(6), "{cfg:?}");
        }
    }

    #[test]
    fn splines_cover_the_duration_and_start_at_rest() {
        for cfg in &kinds()[2..] {
            for seed in 0..5 {
                let r = build(cfg, seed);
                let (Reference::RandomSpline(s) | Reference::PointToPoint(s)) = &r else {
                    unreachable!()
                };
                assert!(s.end_time() >= DURATION);
                let s0 = r.sample(0.0);
                assert_eq!(s0.theta_d_dot, Vector2::zeros());
                assert_eq!(s0.theta_d_ddot, Vector2::zeros());
            }
        }
        let zero = ReferenceConfig::RandomSpline(RandomSplineConfig {
            start_at_zero: true,
            ..Default::default()
        });
        assert_eq!(build(&zero, 1).sample(0.0).theta_d, Vector2::zeros());
        let zero = ReferenceConfig::PointToPoint(PointToPointConfig {
            start_at_zero: true,
            ..Default::default()
        });
        assert_eq!(build(&zero, 1).sample(0.3).theta_d, Vector2::zeros());
        // A zero duration still gives a valid trajectory.
        for cfg in kinds() {
            let r = cfg.build(0.0, &mut stream_rng(0, 0)).unwrap();
            assert!(r.sample(0.0).theta_d.iter().all(|x| x.is_finite()));
        }
    }

    #[test]
    fn point_to_point_dwells_and_moves() {
        let r = build(&kinds()[3], 2);
        let Reference::PointToPoint(s) = &r else {
            unreachable!()
        };
        // Alternating holds (zero velocity throughout) and moves.
        let mut resting: usize = 0;
        let mut moving = 0;
        let knots: Vec<f64> = s.knots().collect();
        for w in knots.windows(2) {
            let mid = r.sample(0.5 * (w[0] + w[1]));
            if mid.theta_d_dot == Vector2::zeros() {
                resting += 1;
            } else {
                moving += 1;
            }
        }
        assert!(resting >= 3 && moving >= 3 && resting.abs_diff(moving) <= 1);
    }

    fn assert_bounded(r: &Reference, m: f64, v: f64, a: f64, offset: f64) {
        let tol = 1e-9;
        let mut t = offset;
        while t <= DURATION + 1.0 {
            let s = r.sample(t);
            assert!(s.theta_d.amax() <= m + tol, "t {t}: θd {:?}", s.theta_d);
            assert!(
                s.theta_d_dot.amax() <= v + tol,
                "t {t}: θ̇d {:?}",
                s.theta_d_dot
            );
            assert!(
                s.theta_d_ddot.amax() <= a + tol,
                "t {t}: θ̈d {:?}",
                s.theta_d_ddot
            );
            t += 0.003;
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

        #[test]
        fn bounds_hold_for_every_seed(seed in any::<u64>(), offset in 0.0..0.003f64) {
            for cfg in &kinds()[1..] {
                let r = build(cfg, seed);
                assert_bounded(&r, MAX_ANGLE, MAX_VELOCITY, MAX_ACCELERATION, offset);
            }
        }

        #[test]
        fn bounds_hold_for_other_limits(
            seed in any::<u64>(),
            m in 0.2..2.0f64,
            v in 0.3..4.0f64,
            a in 0.5..20.0f64,
            lo in 0.1..1.5f64,
        ) {
            let spline = ReferenceConfig::RandomSpline(RandomSplineConfig {
                max_angle: m, max_velocity: v, max_acceleration: a,
                segment_duration: UniformRange::new(lo, 2.0 * lo),
                start_at_zero: false,
            });
            let p2p = ReferenceConfig::PointToPoint(PointToPointConfig {
                max_angle: m, max_velocity: v, max_acceleration: a,
                move_duration: UniformRange::new(lo, 2.0 * lo),
                dwell: UniformRange::new(0.0, lo),
                start_at_zero: false,
            });
            let sine = ReferenceConfig::MultiSine(MultiSineConfig {
                max_angle: m, max_velocity: v, max_acceleration: a,
                offset: UniformRange::new(-0.5 * m, 0.5 * m),
                frequency: UniformRange::new(0.0, 2.0),
                amplitude: UniformRange::new(0.0, 2.0),
                ..Default::default()
            });
            for cfg in [spline, p2p, sine] {
                assert_bounded(&build(&cfg, seed), m, v, a, 0.0);
            }
        }
    }

    #[test]
    fn spline_uses_its_range() {
        // The bounds are not met by making the trajectory trivial: the spline
        // uses a good part of its angle and velocity range.
        let r = build(&kinds()[2], 3);
        let (mut m, mut v) = (0.0f64, 0.0f64);
        for i in 0..20_000 {
            let s = r.sample(i as f64 * 1e-3);
            m = m.max(s.theta_d.amax());
            v = v.max(s.theta_d_dot.amax());
        }
        assert!(m > 0.5 * MAX_ANGLE && v > 0.25 * MAX_VELOCITY, "{m} {v}");
    }

    #[test]
    fn invalid_configs_name_the_field() {
        let cases: Vec<(ReferenceConfig, &str)> = vec![
            (
                ReferenceConfig::RandomSpline(RandomSplineConfig {
                    max_velocity: -1.0,
                    ..Default::default()
                }),
                "invalid scenario parameter `reference.max_velocity` = -1: must be positive",
            ),
            (
                ReferenceConfig::RandomSpline(RandomSplineConfig {
                    segment_duration: UniformRange::new(0.0, 1.0),
                    ..Default::default()
                }),
                "`reference.segment_duration[0]` = 0",
            ),
            (
                ReferenceConfig::MultiSine(MultiSineConfig {
                    count: 0,
                    ..Default::default()
                }),
                "`reference.count` = 0",
            ),
            (
                ReferenceConfig::MultiSine(MultiSineConfig {
                    frequency: UniformRange::new(1.0, 0.5),
                    ..Default::default()
                }),
                "`reference.frequency` = 1",
            ),
            (
                ReferenceConfig::MultiSine(MultiSineConfig {
                    offset: UniformRange::new(-2.0, 0.0),
                    ..Default::default()
                }),
                "`reference.offset` = 2",
            ),
            (
                ReferenceConfig::MultiSine(MultiSineConfig {
                    max_angle: f64::NAN,
                    ..Default::default()
                }),
                "`reference.max_angle` = NaN: must be finite",
            ),
            (
                ReferenceConfig::PointToPoint(PointToPointConfig {
                    dwell: UniformRange::new(-1.0, 1.0),
                    ..Default::default()
                }),
                "`reference.dwell[0]` = -1",
            ),
            (
                ReferenceConfig::PointToPoint(PointToPointConfig {
                    max_acceleration: 0.0,
                    ..Default::default()
                }),
                "`reference.max_acceleration` = 0",
            ),
        ];
        for (cfg, msg) in cases {
            let err = cfg
                .build(1.0, &mut stream_rng(0, 0))
                .unwrap_err()
                .to_string();
            assert!(err.contains(msg), "{err} does not contain {msg}");
        }
        let err = ReferenceConfig::Paper {}
            .build(f64::INFINITY, &mut stream_rng(0, 0))
            .unwrap_err()
            .to_string();
        assert!(err.contains("`duration` = inf"), "{err}");
        let err = ReferenceConfig::RandomSpline(RandomSplineConfig {
            segment_duration: UniformRange::new(1e-9, 1.0),
            ..Default::default()
        })
        .build(1e6, &mut stream_rng(0, 0))
        .unwrap_err()
        .to_string();
        assert!(err.contains("`duration`"), "{err}");
    }

    #[test]
    fn json_forms() {
        for cfg in kinds() {
            let json = serde_json::to_string(&cfg).unwrap();
            let back: ReferenceConfig = serde_json::from_str(&json).unwrap();
            assert_eq!(back, cfg, "{json}");
        }
        let r: ReferenceConfig =
            serde_json::from_str(r#"{"kind": "random_spline", "max_velocity": 1.5}"#).unwrap();
        assert_eq!(
            r,
            ReferenceConfig::RandomSpline(RandomSplineConfig {
                max_velocity: 1.5,
                ..Default::default()
            })
        );
        assert_eq!(
            serde_json::to_string(&ReferenceConfig::Paper {}).unwrap(),
            r#"{"kind":"paper"}"#
        );
        for bad in [
            r#"{"kind": "paper", "amplitude": 1}"#,
            r#"{"kind": "multi_sine", "cuont": 3}"#,
            r#"{"kind": "random_spline", "max_vel": 1}"#,
            r#"{"kind": "point_to_point", "dwell": [1]}"#,
            r#"{"kind": "spline"}"#,
            r#"{"max_angle": 1}"#,
        ] {
            assert!(
                serde_json::from_str::<ReferenceConfig>(bad).is_err(),
                "{bad}"
            );
        }
    }
}
