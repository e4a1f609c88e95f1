//! Scenario sampling for a block of lanes, one scenario each (docs/model.md
//! §6.1): the parts that are a polynomial of time between events hold each
//! lane's present piece in lane-major arrays and are evaluated for every
//! lane at once; a lane goes back to its own scenario only when its time
//! leaves the piece it holds. [`QuinticSpline::sample`] is the block of one,
//! so a lane gives the same bits as the scalar sample.

use hydroarm_numerics::{Lanes, Mask, Pair};

use crate::quintic::QuinticSpline;
use crate::reference::Reference;
use crate::scenario::Scenario;

/// The least positive `f64`: a piece that starts at it holds every `t > 0`.
pub(crate) const ABOVE_ZERO: f64 = f64::from_bits(1);

/// The piece of a quintic spline that holds an instant: a segment or a rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Piece {
    /// The piece holds `t` for `from ≤ t < until`.
    pub from: f64,
    /// See `from`.
    pub until: f64,
    /// Local time origin: `u = t − origin`.
    pub origin: f64,
    /// Per joint, the power coefficients in `u`; of a rest, its position.
    pub coeffs: [[f64; 6]; 2],
    /// Whether the piece is a rest (zero velocity and acceleration).
    pub rest: bool,
}

impl Piece {
    /// At rest at `position` for `from ≤ t < until`.
    pub(crate) fn rest(position: [f64; 2], from: f64, until: f64) -> Self {
        let mut coeffs = [[0.0; 6]; 2];
        coeffs[0][0] = position[0];
        coeffs[1][0] = position[1];
        Self {
            from,
            until,
            origin: 0.0,
            coeffs,
            rest: true,
        }
    }

    /// Segment `i` of `starts` (the last ends at `end`); the first holds
    /// only `t > 0` (a spline rests at `t ≤ 0`).
    pub(crate) fn segment(starts: &[f64], end: f64, i: usize, coeffs: [[f64; 6]; 2]) -> Self {
        let origin = starts[i];
        Self {
            from: if i == 0 {
                origin.max(ABOVE_ZERO)
            } else {
                origin
            },
            until: starts.get(i + 1).copied().unwrap_or(end),
            origin,
            coeffs,
            rest: false,
        }
    }
}

/// The present pieces of `L` quintic splines, one per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplineLanes<const L: usize> {
    from: Lanes<L>,
    until: Lanes<L>,
    origin: Lanes<L>,
    /// Per joint and power.
    coeffs: [[Lanes<L>; 6]; 2],
    rest: Mask<L>,
}

impl<const L: usize> Default for SplineLanes<L> {
    /// Every lane at rest at zero, holding no instant (the first sample of
    /// each lane looks its piece up).
    fn default() -> Self {
        Self {
            from: Lanes::splat(f64::INFINITY),
            until: Lanes::splat(f64::NEG_INFINITY),
            origin: Lanes::splat(0.0),
            coeffs: [[Lanes::splat(0.0); 6]; 2],
            rest: Mask::splat(true),
        }
    }
}

impl<const L: usize> SplineLanes<L> {
    /// Puts `piece` in lane `l`.
    #[inline]
    pub(crate) fn set(&mut self, l: usize, piece: &Piece) {
        self.from.0[l] = piece.from;
        self.until.0[l] = piece.until;
        self.origin.0[l] = piece.origin;
        for j in 0..2 {
            for k in 0..6 {
                self.coeffs[j][k].0[l] = piece.coeffs[j][k];
            }
        }
        self.rest.0[l] = piece.rest;
    }

    /// The lanes of `on` whose piece does not hold their `t`.
    #[inline(always)]
    pub fn stale(&self, t: Lanes<L>, on: Mask<L>) -> Mask<L> {
        on & !(self.from.le(t) & t.lt(self.until))
    }

    /// `[θd, θ̇d, θ̈d]` of every lane at its `t`, from the pieces held:
    /// Horner's rule in local time, exact derivatives.
    #[inline(always)]
    pub fn eval(&self, t: Lanes<L>) -> [Pair<L>; 3] {
        let u = t - self.origin;
        let [p0, v0, a0] = self.joint(0, u);
        let [p1, v1, a1] = self.joint(1, u);
        [[p0, p1], [v0, v1], [a0, a1]]
    }

    /// Joint `j`'s `[θd, θ̇d, θ̈d]` at local time `u`.
    #[inline(always)]
    fn joint(&self, j: usize, u: Lanes<L>) -> [Lanes<L>; 3] {
        let c = &self.coeffs[j];
        let zero = Lanes::splat(0.0);
        let p = c[0] + u * (c[1] + u * (c[2] + u * (c[3] + u * (c[4] + u * c[5]))));
        let v = c[1] + u * (2.0 * c[2] + u * (3.0 * c[3] + u * (4.0 * c[4] + u * 5.0 * c[5])));
        let a = 2.0 * c[2] + u * (6.0 * c[3] + u * (12.0 * c[4] + u * 20.0 * c[5]));
        [
            self.rest.select(c[0], p),
            self.rest.select(zero, v),
            self.rest.select(zero, a),
        ]
    }
}

/// The references of a block of `L` scenarios: in lanes when every one is a
/// spline (random or point-to-point), else sampled lane by lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceLanes<const L: usize> {
    splines: Option<SplineLanes<L>>,
}

/// The spline of `reference`, if it is one.
fn spline(reference: &Reference) -> Option<&QuinticSpline> {
    match reference {
        Reference::RandomSpline(s) | Reference::PointToPoint(s) => Some(s),
        Reference::Paper | Reference::MultiSine(_) => None,
    }
}

impl<const L: usize> ReferenceLanes<L> {
    /// For the references of `scenarios`, lane `l` the reference of
    /// `scenarios[l]` (at most `L`).
    pub fn new(scenarios: &[Scenario]) -> Self {
        let all_splines = scenarios
            .iter()
            .take(L)
            .all(|s| spline(&s.reference).is_some());
        Self {
            splines: all_splines.then(SplineLanes::default),
        }
    }

    /// Writes `[θd, θ̇d, θ̈d]` at each lane's `t` into `out` for the lanes of
    /// `on`; the other lanes are written or left as they are.
    #[inline(always)]
    pub fn sample(
        &mut self,
        scenarios: &[Scenario],
        t: Lanes<L>,
        on: Mask<L>,
        out: &mut [Pair<L>; 3],
    ) {
        let Some(lanes) = &mut self.splines else {
            for (l, scenario) in scenarios.iter().enumerate().take(L) {
                if on.0[l] {
                    let r = scenario.reference.sample(t.0[l]);
                    for j in 0..2 {
                        out[0][j].0[l] = r.theta_d[j];
                        out[1][j].0[l] = r.theta_d_dot[j];
                        out[2][j].0[l] = r.theta_d_ddot[j];
                    }
                }
            }
            return;
        };
        let stale = lanes.stale(t, on);
        if stale.any() {
            for (l, scenario) in scenarios.iter().enumerate().take(L) {
                if stale.0[l] {
                    if let Some(s) = spline(&scenario.reference) {
                        lanes.set(l, &s.piece(t.0[l]));
                    }
                }
            }
        }
        *out = lanes.eval(t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::{PointToPointConfig, RandomSplineConfig, ReferenceConfig};
    use crate::rng::stream_rng;
    use crate::sample::RefSample;
    use crate::scenario::ScenarioConfig;

    fn scenarios(reference: ReferenceConfig, n: usize) -> Vec<Scenario> {
        let config = ScenarioConfig {
            reference,
            ..ScenarioConfig::random_tracking()
        };
        (0..n)
            .map(|i| Scenario::new(&config, 12.0, &mut stream_rng(7, i as u64)).unwrap())
            .collect()
    }

    /// Lane `l` of `out` as a [`RefSample`].
    fn lane(out: &[Pair<4>; 3], l: usize) -> RefSample {
        let v = |p: &Pair<4>| nalgebra::Vector2::new(p[0].0[l], p[1].0[l]);
        RefSample {
            theta_d: v(&out[0]),
            theta_d_dot: v(&out[1]),
            theta_d_ddot: v(&out[2]),
        }
    }

    #[test]
    fn every_lane_gives_the_bits_of_its_own_scalar_sample() {
        for reference in [
            ReferenceConfig::RandomSpline(RandomSplineConfig::default()),
            ReferenceConfig::PointToPoint(PointToPointConfig::default()),
            ReferenceConfig::Paper {},
        ] {
            let s = scenarios(reference, 3);
            let mut lanes = ReferenceLanes::<4>::new(&s);
            assert_eq!(lanes.splines.is_some(), spline(&s[0].reference).is_some());
            let mut out = [[Lanes::splat(0.0); 2]; 3];
            // Ticks of 10 ms past every knot and the end (12 s), the lanes
            // at different times, with lane 1 skipping some ticks.
            for k in 0..1500u32 {
                let t = Lanes::from_fn(|l| f64::from(k) * 0.01 + 0.37 * l as f64);
                let on = Mask([true, k % 3 != 0, true, false]);
                lanes.sample(&s, t, on, &mut out);
                for l in 0..3 {
                    if on.0[l] {
                        assert_eq!(lane(&out, l), s[l].sample_reference(t.0[l]), "{k} {l}");
                    }
                }
            }
        }
    }

    #[test]
    fn pieces_tile_time_and_agree_with_the_segments_at_the_knots() {
        let s = scenarios(
            ReferenceConfig::RandomSpline(RandomSplineConfig::default()),
            1,
        );
        let Reference::RandomSpline(spline) = &s[0].reference else {
            panic!("a random spline");
        };
        let knots: Vec<f64> = spline.knots().collect();
        assert!(knots.len() > 3 && knots[0] == 0.0);
        // At rest before and at 0 and from the end on.
        for t in [-1.0, 0.0] {
            assert!(spline.piece(t).rest && spline.piece(t).until == ABOVE_ZERO);
        }
        let end = spline.piece(knots[knots.len() - 1]);
        assert!(end.rest && end.until == f64::INFINITY);
        // The first segment holds every t > 0 up to the second knot.
        let first = spline.piece(ABOVE_ZERO);
        assert!(!first.rest && first.from == ABOVE_ZERO && first.until == knots[1]);
        // Each later knot starts the piece that holds it, which the previous one ends.
        for w in knots.windows(2).skip(1) {
            let p = spline.piece(w[0]);
            assert!(p.from <= w[0] && w[0] < p.until && p.until == w[1], "{w:?}");
            let before = spline.piece(w[1] - 1e-9);
            assert_eq!(before.until, w[1]);
            assert!(!before.rest);
        }
        // The rest positions are the spline's first and last way-points, with
        // zero rates.
        let r = spline.sample(1e9);
        assert_eq!(r.theta_d_dot, nalgebra::Vector2::zeros());
        assert_eq!(r.theta_d, spline.sample(knots[knots.len() - 1]).theta_d);
        // Continuity at a knot: both segments give the same θd to round-off.
        let k = knots[2];
        let left = spline.piece(k - 1e-9);
        let right = spline.piece(k);
        let eval = |p: &Piece, t: f64| {
            let mut one = SplineLanes::<1>::default();
            one.set(0, p);
            one.eval(Lanes([t]))[0][0].0[0]
        };
        assert!((eval(&left, k) - eval(&right, k)).abs() < 1e-9);
    }
}
