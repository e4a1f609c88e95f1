//! Scenario sampling for a block of lanes, one scenario each (docs/model.md
//! §6.1): the parts that are a polynomial of time between events hold each
//! lane's present piece in lane-major arrays and are evaluated for every
//! lane at once; a lane goes back to its own scenario only when its time
//! leaves the piece it holds. [`QuinticSpline::sample`] is the block of one,
//! so a lane gives the same bits as the scalar sample.

use hydroarm_numerics::{Bits, Lanes, Mask, Pair};

use crate::disturbance::{Disturbance, Impulses, NormalDraws, OrnsteinUhlenbeck};
use crate::normal::normal_pair;
use crate::quintic::QuinticSpline;
use crate::reference::Reference;
use crate::scenario::Scenario;
use crate::sines::{rotate, SineOscillator};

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

/// The impulse-train terms of `L` disturbances, one per lane: each lane's
/// present constant load and the onset-free interval around its last time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct HoldLanes<const L: usize> {
    from: Lanes<L>,
    until: Lanes<L>,
    value: Pair<L>,
    quiet_from: Lanes<L>,
    quiet_until: Lanes<L>,
}

impl<const L: usize> Default for HoldLanes<L> {
    /// Every lane holding no instant (its first sample looks it up).
    fn default() -> Self {
        Self {
            from: Lanes::splat(f64::INFINITY),
            until: Lanes::splat(f64::NEG_INFINITY),
            value: [Lanes::splat(0.0); 2],
            quiet_from: Lanes::splat(f64::INFINITY),
            quiet_until: Lanes::splat(f64::NEG_INFINITY),
        }
    }
}

/// Most sinusoids per joint a sine term held in lanes may have; a term
/// with more is sampled lane by lane.
const MAX_SINES: usize = 4;

/// The sine oscillators of `L` disturbance terms, one per lane, all with
/// `count` sinusoids per joint: their offsets, amplitudes, phasors and
/// rotations, so that a tick that is one rotation of every lane's phasors
/// ([`SineOscillator::rotates_to`]) is one rotation of the lanes. A lane
/// whose tick is not (its first, a resync, a change of step) samples its own
/// oscillator and is loaded from it again; every lane's oscillator is kept
/// up to date at each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SineLanes<const L: usize> {
    count: usize,
    offset: Pair<L>,
    /// Per sinusoid and joint.
    amp: [Pair<L>; MAX_SINES],
    /// Per sinusoid and joint, `[sin, cos]` of the phase at `t`.
    phasors: [[[Lanes<L>; 2]; 2]; MAX_SINES],
    /// Per sinusoid and joint, `[sin, cos]` of `ω dt`.
    rotations: [[[Lanes<L>; 2]; 2]; MAX_SINES],
    /// The time of each lane's oscillator when the lane was last loaded
    /// from it or wrote to it: a lane whose oscillator has been sampled
    /// since (the RK4 stage times of a continuous disturbance, a caller
    /// between ticks) is loaded again before it rotates.
    synced_at: Lanes<L>,
}

impl<const L: usize> SineLanes<L> {
    /// The lanes of `oscillators`, lane `l` the `l`-th (at most `L`); none
    /// unless every one has the same count of sinusoids, at most [`MAX_SINES`].
    fn new<'a>(
        oscillators: impl Iterator<Item = Option<&'a SineOscillator>> + Clone,
    ) -> Option<Self> {
        let count = oscillators.clone().next()??.sum.terms.len();
        let all = oscillators
            .clone()
            .all(|o| o.is_some_and(|o| o.sum.terms.len() == count));
        if !all || count > MAX_SINES {
            return None;
        }
        let zero = [Lanes::splat(0.0); 2];
        let mut lanes = Self {
            count,
            offset: zero,
            amp: [zero; MAX_SINES],
            phasors: [[zero; 2]; MAX_SINES],
            rotations: [[zero; 2]; MAX_SINES],
            synced_at: Lanes::splat(f64::NAN),
        };
        for (l, o) in oscillators.enumerate().take(L) {
            lanes.load(l, o.expect("checked above"));
        }
        Some(lanes)
    }

    /// Lane `l` from `o`.
    #[inline(always)]
    fn load(&mut self, l: usize, o: &SineOscillator) {
        self.synced_at.0[l] = o.t;
        for j in 0..2 {
            self.offset[j].0[l] = o.sum.offset[j];
        }
        for (k, term) in o.sum.terms.iter().enumerate() {
            for j in 0..2 {
                self.amp[k][j].0[l] = term.amp[j];
                for i in 0..2 {
                    self.phasors[k][j][i].0[l] = o.phasors[k][j][i];
                    self.rotations[k][j][i].0[l] = o.rotations[k][j][i];
                }
            }
        }
    }

    /// One rotation of every lane's phasors, in place: the values.
    #[inline(always)]
    fn rotate(&mut self) -> Pair<L> {
        let mut x = self.offset;
        for k in 0..self.count {
            for j in 0..2 {
                x[j] = rotate(
                    &mut self.phasors[k][j],
                    self.rotations[k][j],
                    self.amp[k][j],
                    x[j],
                );
            }
        }
        x
    }
}

/// The Ornstein–Uhlenbeck terms of `L` disturbances, one per lane, each
/// drawing from splitmix64 ([`NoiseGenerator::Splitmix`]): their values,
/// times, transition coefficients and generator states, so that a tick at
/// each lane's step since its last sample is one transition of the lanes,
/// with the pairs of every lane drawn at once ([`normal_pair`]). A lane
/// whose tick is not (its first, a change of step) samples its own noise
/// and is loaded from it again, and so is a lane whose noise has been
/// sampled since it was loaded (the RK4 stage times of a continuous
/// disturbance); every lane's noise is kept up to date at each tick.
///
/// [`NoiseGenerator::Splitmix`]: crate::NoiseGenerator::Splitmix
#[derive(Debug, Clone, Copy, PartialEq)]
struct NoiseLanes<const L: usize> {
    x: Pair<L>,
    t: Lanes<L>,
    dt: Lanes<L>,
    decay: Lanes<L>,
    diffusion: Pair<L>,
    state: Bits<L>,
    /// Lane ticks advanced by the lanes' transition (not a lane's own sample).
    #[cfg(test)]
    advanced: usize,
}

impl<const L: usize> NoiseLanes<L> {
    /// The lanes of `noises`, lane `l` the `l`-th (at most `L`); none unless
    /// every one draws from splitmix64.
    fn new<'a>(noises: impl Iterator<Item = &'a OrnsteinUhlenbeck> + Clone) -> Option<Self> {
        if !noises
            .clone()
            .all(|n| matches!(n.draws, NormalDraws::Splitmix(_)))
        {
            return None;
        }
        let zero = Lanes::splat(0.0);
        let mut lanes = Self {
            x: [zero; 2],
            t: zero,
            dt: zero,
            decay: zero,
            diffusion: [zero; 2],
            state: Bits::splat(0),
            #[cfg(test)]
            advanced: 0,
        };
        for (l, n) in noises.enumerate().take(L) {
            lanes.load(l, n);
        }
        Some(lanes)
    }

    /// Lane `l` from `n`.
    #[inline(always)]
    fn load(&mut self, l: usize, n: &OrnsteinUhlenbeck) {
        for j in 0..2 {
            self.x[j].0[l] = n.x[j];
            self.diffusion[j].0[l] = n.diffusion[j];
        }
        self.t.0[l] = n.t;
        self.dt.0[l] = n.dt;
        self.decay.0[l] = n.decay;
        if let NormalDraws::Splitmix(state) = n.draws {
            self.state.0[l] = state;
        }
    }

    /// Whether lane `l` holds `n` as it is.
    #[inline(always)]
    fn holds(&self, l: usize, n: &OrnsteinUhlenbeck) -> bool {
        n.t == self.t.0[l] && matches!(n.draws, NormalDraws::Splitmix(s) if s == self.state.0[l])
    }

    /// The values at `t` of the lanes of `on`, each lane's noise advanced to
    /// them (the bits of [`OrnsteinUhlenbeck::sample`]); lane `l`'s is term
    /// `i` of `scenarios[l]`'s disturbance.
    #[inline(always)]
    fn sample(
        &mut self,
        scenarios: &mut [Scenario],
        i: usize,
        t: Lanes<L>,
        on: Mask<L>,
    ) -> Pair<L> {
        // The transition of `OrnsteinUhlenbeck::sample` at an unchanged step,
        // for every lane; the lanes it does not hold for take their own below.
        let dt = t - self.t;
        let same_step = t.gt(self.t) & (dt - self.dt).abs().le(self.dt * 1e-9);
        let (xi, next) = normal_pair(self.state);
        let x = [
            self.x[0] * self.decay + self.diffusion[0] * xi[0],
            self.x[1] * self.decay + self.diffusion[1] * xi[1],
        ];
        let mut out = x;
        for (l, scenario) in scenarios.iter_mut().enumerate().take(L) {
            if !on.0[l] {
                continue;
            }
            let Some(n) = noise_mut(&mut terms_mut(&mut scenario.disturbance)[i]) else {
                continue;
            };
            if same_step.0[l] && self.holds(l, n) {
                n.x = nalgebra::Vector2::new(x[0].0[l], x[1].0[l]);
                n.t = t.0[l];
                n.draws = NormalDraws::Splitmix(next.0[l]);
                for j in 0..2 {
                    self.x[j].0[l] = x[j].0[l];
                }
                self.t.0[l] = t.0[l];
                self.state.0[l] = next.0[l];
                #[cfg(test)]
                {
                    self.advanced += 1;
                }
            } else {
                let v = n.sample(t.0[l]);
                out[0].0[l] = v[0];
                out[1].0[l] = v[1];
                self.load(l, n);
            }
        }
        out
    }
}

/// The terms of `disturbance` if it is a sum, else none.
fn terms(disturbance: &Disturbance) -> &[Disturbance] {
    match disturbance {
        Disturbance::Sum(terms) => terms,
        _ => &[],
    }
}

/// As [`terms`], mutably.
fn terms_mut(disturbance: &mut Disturbance) -> &mut [Disturbance] {
    match disturbance {
        Disturbance::Sum(terms) => terms,
        _ => &mut [],
    }
}

/// The sine oscillator of `term`, if it is one (sines or a bias).
fn oscillator(term: &Disturbance) -> Option<&SineOscillator> {
    match term {
        Disturbance::Sines(o) | Disturbance::Bias(o) => Some(o),
        _ => None,
    }
}

/// As [`oscillator`], mutably.
fn oscillator_mut(term: &mut Disturbance) -> Option<&mut SineOscillator> {
    match term {
        Disturbance::Sines(o) | Disturbance::Bias(o) => Some(o),
        _ => None,
    }
}

/// The Ornstein–Uhlenbeck noise of `term`, if it is one.
fn noise(term: &Disturbance) -> Option<&OrnsteinUhlenbeck> {
    match term {
        Disturbance::OrnsteinUhlenbeck(n) => Some(n),
        _ => None,
    }
}

/// As [`noise`], mutably.
fn noise_mut(term: &mut Disturbance) -> Option<&mut OrnsteinUhlenbeck> {
    match term {
        Disturbance::OrnsteinUhlenbeck(n) => Some(n),
        _ => None,
    }
}

/// The impulse train of `term`, if it is one.
fn impulses(term: &Disturbance) -> Option<&Impulses> {
    match term {
        Disturbance::Impulses(i) => Some(i),
        _ => None,
    }
}

/// The disturbances of a block of `L` scenarios. When every lane's is a sum
/// of as many terms, the terms are added in lanes, in the sum's order (the
/// bits of [`Disturbance::sample`]). A term that is an impulse train in
/// every lane holds each lane's present load and onset-free interval, so a
/// lane looks its train up only when its time leaves them; a term that is a
/// sine oscillator in every lane (sines or a bias) is rotated in lanes. A
/// term that is Ornstein–Uhlenbeck noise in every lane is advanced lane by
/// lane, each from its own generator, by a direct call (it has no events to
/// count). The other terms, and every lane of other blocks, sample their own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbanceLanes<const L: usize> {
    /// Number of terms of every lane's sum; 0 when the lanes differ.
    terms: usize,
    /// The first term that is an impulse train in every lane, with its lanes.
    impulses: Option<(usize, HoldLanes<L>)>,
    /// The first term that is a sine oscillator in every lane, with its lanes.
    sines: Option<(usize, SineLanes<L>)>,
    /// The first term that is Ornstein–Uhlenbeck noise in every lane, with
    /// its lanes if every lane's draws from splitmix64.
    noise: Option<(usize, Option<NoiseLanes<L>>)>,
    /// Whether a lane's disturbance has impulse events: without, no lane has
    /// onsets to count.
    events: bool,
}

impl<const L: usize> DisturbanceLanes<L> {
    /// For the disturbances of `scenarios`, lane `l` that of `scenarios[l]`
    /// (at most `L`).
    pub fn new(scenarios: &[Scenario]) -> Self {
        let lanes = &scenarios[..scenarios.len().min(L)];
        let Some(first) = lanes.first().map(|s| terms(&s.disturbance)) else {
            return Self {
                terms: 0,
                impulses: None,
                sines: None,
                noise: None,
                events: false,
            };
        };
        let same = lanes.iter().all(|s| {
            matches!(s.disturbance, Disturbance::Sum(_))
                && terms(&s.disturbance).len() == first.len()
        });
        let n = if same { first.len() } else { 0 };
        let impulses = (0..n)
            .find(|&k| {
                lanes
                    .iter()
                    .all(|s| impulses(&terms(&s.disturbance)[k]).is_some())
            })
            .map(|k| (k, HoldLanes::default()));
        let sines = (0..n).find_map(|k| {
            SineLanes::new(
                lanes
                    .iter()
                    .map(move |s| oscillator(&terms(&s.disturbance)[k])),
            )
            .map(|o| (k, o))
        });
        let noise_term = (0..n)
            .find(|&k| {
                lanes
                    .iter()
                    .all(|s| matches!(terms(&s.disturbance)[k], Disturbance::OrnsteinUhlenbeck(_)))
            })
            .map(|k| {
                let noises = lanes
                    .iter()
                    .filter_map(move |s| noise(&terms(&s.disturbance)[k]));
                (k, NoiseLanes::new(noises))
            });
        Self {
            terms: n,
            impulses,
            sines,
            noise: noise_term,
            events: lanes.iter().any(|s| s.disturbance.has_events()),
        }
    }

    /// Writes each lane's disturbance at its `t` into `d`, and the number of
    /// its impulse onsets in `(after, t]` into `onsets`, for the lanes of
    /// `on`; the other lanes keep what they held.
    #[inline(always)]
    pub fn sample(
        &mut self,
        scenarios: &mut [Scenario],
        t: Lanes<L>,
        after: Lanes<L>,
        on: Mask<L>,
        d: &mut Pair<L>,
        onsets: &mut [u32; L],
    ) {
        if self.terms == 0 {
            for (l, scenario) in scenarios.iter_mut().enumerate().take(L) {
                if on.0[l] {
                    let v = scenario.sample_disturbance(t.0[l]);
                    d[0].0[l] = v[0];
                    d[1].0[l] = v[1];
                    onsets[l] = if self.events {
                        scenario.impulse_onsets(after.0[l], t.0[l])
                    } else {
                        0
                    };
                }
            }
            return;
        }
        let mut counts = [0u32; L];
        if let Some((k, lanes)) = &mut self.impulses {
            let stale = on & !(lanes.from.le(t) & t.lt(lanes.until));
            let loud = on & !(lanes.quiet_from.le(after) & t.lt(lanes.quiet_until));
            if (stale | loud).any() {
                for (l, scenario) in scenarios.iter().enumerate().take(L) {
                    let Some(train) = impulses(&terms(&scenario.disturbance)[*k]) else {
                        continue;
                    };
                    if stale.0[l] {
                        let hold = train.hold(t.0[l]);
                        lanes.from.0[l] = hold.from;
                        lanes.until.0[l] = hold.until;
                        lanes.value[0].0[l] = hold.value[0];
                        lanes.value[1].0[l] = hold.value[1];
                    }
                    if loud.0[l] {
                        counts[l] = train.onsets_in(after.0[l], t.0[l]);
                        (lanes.quiet_from.0[l], lanes.quiet_until.0[l]) = train.quiet(t.0[l]);
                    }
                }
            }
        }
        let mut sum = [Lanes::splat(0.0); 2];
        for i in 0..self.terms {
            if let Some((_, lanes)) = self.impulses.as_ref().filter(|(k, _)| *k == i) {
                sum = [sum[0] + lanes.value[0], sum[1] + lanes.value[1]];
                continue;
            }
            if let Some((_, lanes)) = self.sines.as_mut().filter(|(k, _)| *k == i) {
                let x = rotate_or_sample(lanes, i, scenarios, t, on);
                sum = [sum[0] + x[0], sum[1] + x[1]];
                continue;
            }
            if let Some((_, Some(lanes))) = self.noise.as_mut().filter(|(k, _)| *k == i) {
                let x = lanes.sample(scenarios, i, t, on);
                sum = [sum[0] + x[0], sum[1] + x[1]];
                continue;
            }
            if self.noise.is_some_and(|(k, _)| k == i) {
                for (l, scenario) in scenarios.iter_mut().enumerate().take(L) {
                    if let Some(noise) = noise_mut(&mut terms_mut(&mut scenario.disturbance)[i]) {
                        if on.0[l] {
                            let v = noise.sample(t.0[l]);
                            sum[0].0[l] += v[0];
                            sum[1].0[l] += v[1];
                        }
                    }
                }
                continue;
            }
            for (l, scenario) in scenarios.iter_mut().enumerate().take(L) {
                if on.0[l] {
                    let term = &mut terms_mut(&mut scenario.disturbance)[i];
                    let v = term.sample(t.0[l]);
                    sum[0].0[l] += v[0];
                    sum[1].0[l] += v[1];
                    if self.events {
                        counts[l] += term.onsets_in(after.0[l], t.0[l]);
                    }
                }
            }
        }
        d[0] = on.select(sum[0], d[0]);
        d[1] = on.select(sum[1], d[1]);
        for (l, count) in counts.into_iter().enumerate() {
            if on.0[l] {
                onsets[l] = count;
            }
        }
    }
}

/// The values of the sine term `i` of the lanes of `on` at their `t`: one
/// rotation of the lanes, kept (and written to its oscillator, as its own
/// sample would) where a lane's oscillator takes one; a lane whose
/// oscillator does not samples it, and every other lane is loaded again
/// from its oscillator.
#[inline(always)]
fn rotate_or_sample<const L: usize>(
    lanes: &mut SineLanes<L>,
    i: usize,
    scenarios: &mut [Scenario],
    t: Lanes<L>,
    on: Mask<L>,
) -> Pair<L> {
    let mut x = lanes.rotate();
    for (l, scenario) in scenarios.iter_mut().enumerate().take(L) {
        let Some(o) = oscillator_mut(&mut terms_mut(&mut scenario.disturbance)[i]) else {
            continue;
        };
        if on.0[l] && o.t == lanes.synced_at.0[l] && o.rotates_to(t.0[l]) {
            for (k, phasor) in o.phasors.iter_mut().enumerate() {
                for (j, p) in phasor.iter_mut().enumerate() {
                    *p = [lanes.phasors[k][j][0].0[l], lanes.phasors[k][j][1].0[l]];
                }
            }
            o.since_sync += 1;
            o.t = t.0[l];
            o.value = nalgebra::Vector2::new(x[0].0[l], x[1].0[l]);
            lanes.synced_at.0[l] = o.t;
            continue;
        }
        if on.0[l] {
            let v = o.sample(t.0[l]);
            x[0].0[l] = v[0];
            x[1].0[l] = v[1];
        }
        lanes.load(l, o);
    }
    x
}

/// The scenario sampling of a block of `L` scenarios across the ticks of a
/// run: references and disturbances in lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScenarioLanes<const L: usize> {
    /// The references.
    pub reference: ReferenceLanes<L>,
    /// The disturbances.
    pub disturbance: DisturbanceLanes<L>,
}

impl<const L: usize> ScenarioLanes<L> {
    /// For `scenarios`, lane `l` that of `scenarios[l]` (at most `L`).
    pub fn new(scenarios: &[Scenario]) -> Self {
        Self {
            reference: ReferenceLanes::new(scenarios),
            disturbance: DisturbanceLanes::new(scenarios),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disturbance::{
        BiasConfig, DisturbanceConfig, ImpulsesConfig, NoiseGenerator, OrnsteinUhlenbeckConfig,
        SinesConfig,
    };
    use crate::range::UniformRange;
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

    /// Impulse trains dense enough that ticks of 10 ms meet onsets, pulses
    /// that overlap and pulses that end at the same instant as others start.
    fn dense_impulses() -> DisturbanceConfig {
        DisturbanceConfig::Impulses(ImpulsesConfig {
            rate: 8.0,
            amplitude: UniformRange::new(-3.0, 3.0),
            pulse_duration: UniformRange::new(0.005, 0.3),
            step_probability: 0.3,
        })
    }

    /// Scenarios of `disturbance` (lane `i` from stream `i`).
    fn disturbed(disturbance: &DisturbanceConfig, n: usize) -> Vec<Scenario> {
        let config = ScenarioConfig {
            disturbance: disturbance.clone(),
            ..ScenarioConfig::random_tracking()
        };
        (0..n)
            .map(|i| Scenario::new(&config, 12.0, &mut stream_rng(11, i as u64)).unwrap())
            .collect()
    }

    #[test]
    fn every_lane_gives_the_bits_and_onsets_of_its_own_scalar_disturbance() {
        // The noise terms draw from chacha8 (lane after lane) unless
        // `splitmix` sets them.
        let ScenarioConfig {
            disturbance: tracking,
            ..
        } = ScenarioConfig::random_tracking().with_noise_generator(NoiseGenerator::Chacha8);
        let sum = |terms: Vec<DisturbanceConfig>| DisturbanceConfig::Sum { terms };
        let ou = DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig {
            generator: NoiseGenerator::Chacha8,
            ..OrnsteinUhlenbeckConfig::default()
        });
        // (disturbance, whether the terms go in lanes, the impulse term's index)
        let sines = |count| {
            DisturbanceConfig::Sines(SinesConfig {
                count,
                ..SinesConfig::default()
            })
        };
        let bias = DisturbanceConfig::Bias(BiasConfig::default());
        let splitmix = |d: &DisturbanceConfig| {
            let mut d = d.clone();
            d.set_noise_generator(NoiseGenerator::Splitmix);
            d
        };
        // (disturbance, whether the terms go in lanes, the impulse term's
        // index, the sine term's index, the noise term's index and whether
        // the noise goes in lanes)
        let cases = [
            (splitmix(&tracking), true, Some(2), Some(0), Some((1, true))),
            (
                splitmix(&sum(vec![
                    DisturbanceConfig::Paper {},
                    ou.clone(),
                    ou.clone(),
                ])),
                true,
                None,
                None,
                Some((1, true)),
            ),
            (
                sum(vec![ou.clone(), splitmix(&ou), dense_impulses()]),
                true,
                Some(2),
                None,
                Some((0, false)),
            ),
            (tracking.clone(), true, Some(2), Some(0), Some((1, false))),
            (
                sum(vec![dense_impulses(), ou.clone(), tracking]),
                true,
                Some(0),
                None,
                Some((1, false)),
            ),
            (
                sum(vec![ou.clone(), dense_impulses(), dense_impulses()]),
                true,
                Some(1),
                None,
                Some((0, false)),
            ),
            (
                sum(vec![DisturbanceConfig::Paper {}, ou.clone(), ou.clone()]),
                true,
                None,
                None,
                Some((1, false)),
            ),
            (
                sum(vec![bias.clone(), sines(4), bias]),
                true,
                None,
                Some(0),
                None,
            ),
            (sum(vec![sines(5), sines(1)]), true, None, Some(1), None),
            (sum(vec![]), false, None, None, None),
            (dense_impulses(), false, None, None, None),
            (sines(2), false, None, None, None),
            (ou.clone(), false, None, None, None),
            (DisturbanceConfig::Paper {}, false, None, None, None),
        ];
        for (disturbance, in_lanes, impulse_term, sine_term, noise_term) in cases {
            let mut lanes_of = disturbed(&disturbance, 3);
            let mut alone = lanes_of.clone();
            let mut lanes = DisturbanceLanes::<4>::new(&lanes_of);
            assert_eq!(lanes.terms > 0, in_lanes, "{disturbance:?}");
            assert_eq!(lanes.impulses.map(|(k, _)| k), impulse_term);
            assert_eq!(lanes.sines.map(|(k, _)| k), sine_term);
            assert_eq!(lanes.noise.map(|(k, n)| (k, n.is_some())), noise_term);
            // Only disturbances with impulse trains count onsets.
            assert_eq!(lanes.events, has_impulses(&disturbance), "{disturbance:?}");
            let mut d = [Lanes::splat(7.0); 2];
            let mut onsets = [99; 4];
            let mut events = 0;
            // Ticks of 10 ms past the end (12 s), lanes at different times,
            // lane 1 skipping ticks (so its interval spans two ticks).
            let mut after = Lanes::splat(f64::NEG_INFINITY);
            for k in 0..1500u32 {
                let t = Lanes::from_fn(|l| f64::from(k) * 0.01 + 0.37 * l as f64);
                let on = Mask([true, k % 3 != 0, true, false]);
                lanes.sample(&mut lanes_of, t, after, on, &mut d, &mut onsets);
                for l in 0..3 {
                    if on.0[l] {
                        let want = alone[l].sample_disturbance(t.0[l]);
                        let got = [d[0].0[l], d[1].0[l]];
                        assert_eq!(
                            got.map(f64::to_bits),
                            [want[0].to_bits(), want[1].to_bits()]
                        );
                        let n = alone[l].impulse_onsets(after.0[l], t.0[l]);
                        assert_eq!(onsets[l], n, "{k} {l}");
                        events += n;
                        after.0[l] = t.0[l];
                    }
                }
                // Lane 2's own disturbance sampled half a step later by
                // someone else (as RK4 stages do), every seventh tick: its
                // next tick is then one rotation of the oscillator's new
                // step, which the lanes' copy does not hold.
                if k % 7 == 3 {
                    let mid = t.0[2] + 0.005;
                    assert_eq!(
                        lanes_of[2].sample_disturbance(mid),
                        alone[2].sample_disturbance(mid)
                    );
                }
                // A lane not on keeps what it held.
                assert_eq!((d[0].0[3], d[1].0[3], onsets[3]), (7.0, 7.0, 99));
            }
            // Splitmix noise in lanes advances a lane's tick by the lanes'
            // transition (the bits above cannot tell it from a lane's own
            // sample) when the lane holds its noise at an unchanged step:
            // lane 0 at all of its 1500 ticks but the first two, lane 2 also
            // not at the two after each of the 214 samples at `mid`, lane 1
            // (whose step alternates) never.
            if let Some((_, Some(noise))) = lanes.noise {
                let mids = (0..1500).filter(|k| k % 7 == 3).count();
                assert_eq!(noise.advanced, 1498 + (1498 - 2 * mids), "{disturbance:?}");
            }
            // The dense trains meet many onsets; the default train a few.
            let dense = disturbance == dense_impulses()
                || matches!(&disturbance, DisturbanceConfig::Sum { terms }
                    if terms.contains(&dense_impulses()));
            assert_eq!(events > 100, dense, "{events} {disturbance:?}");
            // Each lane's own disturbance (oscillators, noise) ended where
            // its scalar samples left its copy; only the impulse trains'
            // search hints (`cursor`) may differ.
            let state = |s: &Scenario| {
                let debug = format!("{:?}", s.disturbance);
                debug
                    .split("cursor: ")
                    .map(|part| part.trim_start_matches(|c: char| c.is_ascii_digit()))
                    .collect::<String>()
            };
            for (s, a) in lanes_of.iter().zip(&alone) {
                assert_eq!(state(s), state(a));
            }
        }
    }

    fn has_impulses(config: &DisturbanceConfig) -> bool {
        match config {
            DisturbanceConfig::Impulses(_) => true,
            DisturbanceConfig::Sum { terms } => terms.iter().any(has_impulses),
            _ => false,
        }
    }

    #[test]
    fn lanes_whose_sums_differ_sample_their_own() {
        let ou = DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig::default());
        let mut s = disturbed(
            &DisturbanceConfig::Sum {
                terms: vec![ou.clone(), dense_impulses()],
            },
            2,
        );
        s.extend(disturbed(
            &DisturbanceConfig::Sum {
                terms: vec![dense_impulses(), ou],
            },
            1,
        ));
        let lanes = DisturbanceLanes::<4>::new(&s);
        // Same length: in lanes, but no term is an impulse train, or noise,
        // in every lane.
        assert_eq!(
            (lanes.terms, lanes.impulses.map(|(k, _)| k), lanes.noise),
            (2, None, None)
        );
        s.extend(disturbed(&DisturbanceConfig::Paper {}, 1));
        assert_eq!(DisturbanceLanes::<4>::new(&s).terms, 0);
        // Lanes past L do not count.
        assert_eq!(DisturbanceLanes::<3>::new(&s).terms, 2);
    }

    #[test]
    fn holds_and_quiet_intervals_tile_time() {
        let s = disturbed(&dense_impulses(), 1);
        let Disturbance::Impulses(train) = &s[0].disturbance else {
            panic!("an impulse train");
        };
        let mut scalar = train.clone();
        let onsets: Vec<f64> = (0..1300)
            .map(|k| k as f64 * 0.01)
            .filter(|&t| train.onsets_in(t - 0.01, t) > 0)
            .collect();
        assert!(onsets.len() > 50);
        for k in 0..130_000 {
            let t = -1.0 + k as f64 * 1e-4;
            let hold = train.hold(t);
            assert!(hold.from <= t && t < hold.until, "{t} {hold:?}");
            assert_eq!(hold.value, <[f64; 2]>::from(scalar.sample(t)));
            // Every instant of the hold has its value.
            let mut probe = train.clone();
            for u in [hold.from, 0.5 * (hold.from.max(t - 1.0) + t)] {
                if u.is_finite() {
                    assert_eq!(<[f64; 2]>::from(probe.sample(u)), hold.value, "{u}");
                }
            }
            let (from, until) = train.quiet(t);
            assert!(from <= t && t < until);
            assert_eq!(train.onsets_in(from, until - 1e-12), 0);
            if until.is_finite() {
                assert!(train.onsets_in(from, until) > 0);
            }
        }
        let nan = train.hold(f64::NAN);
        assert!(nan.from > nan.until && nan.value == [0.0; 2]);
        let none = disturbed(
            &DisturbanceConfig::Impulses(ImpulsesConfig {
                rate: 0.0,
                ..ImpulsesConfig::default()
            }),
            1,
        );
        let Disturbance::Impulses(empty) = &none[0].disturbance else {
            panic!("an impulse train");
        };
        assert_eq!(empty.hold(3.0).from, f64::NEG_INFINITY);
        assert_eq!(empty.quiet(3.0), (f64::NEG_INFINITY, f64::INFINITY));
    }
}
