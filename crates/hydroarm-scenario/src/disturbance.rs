//! External disturbance torques `d_w(t)` on the joints, N·m (docs/model.md §8).
//!
//! - `none`: `d = 0`.
//! - `paper`: `d = [sin(0.2π t), sin(0.4π t)]` (the paper's simulation).
//! - `sines`: per joint `Σ_k a_k sin(2π f_k t + φ_k)`, drawn uniformly.
//! - `ornstein_uhlenbeck`: band-limited noise `dx = −x/τc dt + σ √(2/τc) dW`,
//!   stationary standard deviation `σ`, autocorrelation `e^{−|Δt|/τc}`,
//!   advanced by the exact transition `x ← e^{−Δt/τc} x + σ √(1 − e^{−2Δt/τc}) ξ`
//!   between the times it is sampled at, starting from the stationary law;
//!   its Gaussian draws `ξ` come from splitmix64 Box–Muller (the default) or
//!   from the ChaCha8 ziggurat (`generator`, [`NoiseGenerator`]).
//! - `impulses`: contact loads at the events of a Poisson process of
//!   `rate`/s, each a step that persists (probability `step_probability`)
//!   or a rectangular pulse of random duration, with random amplitude per
//!   joint; all events are drawn over `[0, duration]` when built.
//! - `bias`: a slowly varying current load, a random constant per joint plus
//!   a slow sinusoidal drift of random amplitude, frequency and phase
//!   (bounded by `max|offset| + max drift_amplitude`).
//! - `sum`: the sum of its terms.
//!
//! [`Disturbance::sample`] is called at non-decreasing times (the control
//! ticks; the value is held between them). [`Disturbance::onsets_in`] counts
//! the impulse events in a time interval, for the recovery metric
//! (docs/model.md §13). It never allocates, and sampling
//! the same time twice gives the same value. The Ornstein–Uhlenbeck noise
//! owns a generator derived from the build generator, so a built disturbance
//! is reproducible on its own; its realisation is a function of the seed and
//! of the sequence of times it is sampled at.

use hydroarm_numerics::Bits;
use nalgebra::Vector2;
use rand::{Rng, RngExt};
use rand_distr::Exp1;
use serde::{Deserialize, Serialize};

use crate::error::{
    check_duration, Fields, Lower, Result, MAX_PIECES, MAX_RATE, MAX_TIME, MAX_TORQUE, MIN_TAU_C,
    PHASE_BOUND, PHASE_DOMAIN, RATE_DOMAIN, TIME_DOMAIN, TORQUE_DOMAIN,
};
use crate::normal::{normal_pair, standard_normal};
use crate::range::UniformRange;
use crate::rng::{child_rng, uniform, ScenarioRng};
use crate::sines::{SineDraw, SineOscillator, SineSum};

const TAU: f64 = std::f64::consts::TAU;
const PI: f64 = std::f64::consts::PI;

/// Which disturbance torque acts on the joints. JSON: `{"kind": "sines", …}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DisturbanceConfig {
    /// No disturbance.
    None {},
    /// The paper's `d = [sin(0.2π t), sin(0.4π t)]` N·m.
    Paper {},
    /// Random sinusoids per joint.
    Sines(SinesConfig),
    /// Band-limited (Ornstein–Uhlenbeck) noise.
    OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig),
    /// Steps and pulses at random (Poisson) times: contact loads.
    Impulses(ImpulsesConfig),
    /// A slowly varying bias (current).
    Bias(BiasConfig),
    /// The sum of several disturbances.
    Sum {
        /// The disturbances to add; an empty sum is zero.
        terms: Vec<DisturbanceConfig>,
    },
}

impl Default for DisturbanceConfig {
    fn default() -> Self {
        Self::Paper {}
    }
}

/// `d_j = Σ_{k<count} a_jk sin(2π f_jk t + φ_jk)`, drawn uniformly and
/// independently per joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SinesConfig {
    /// Number of sinusoids per joint (≥ 1).
    pub count: usize,
    /// Amplitude range (N·m), `lo ≥ 0`.
    pub amplitude: UniformRange,
    /// Frequency range (Hz), `lo ≥ 0`.
    pub frequency: UniformRange,
    /// Phase range (rad).
    pub phase: UniformRange,
}

impl Default for SinesConfig {
    fn default() -> Self {
        Self {
            count: 3,
            amplitude: UniformRange::new(0.2, 1.0),
            frequency: UniformRange::new(0.05, 1.0),
            phase: UniformRange::new(0.0, TAU),
        }
    }
}

/// Ornstein–Uhlenbeck noise per joint: zero mean, stationary standard
/// deviation `sigma`, correlation time `tau_c`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OrnsteinUhlenbeckConfig {
    /// Stationary standard deviation per joint (N·m), `≥ 0`.
    pub sigma: [f64; 2],
    /// Correlation time (s), `> 0`: the autocorrelation is `e^{−|Δt|/tau_c}`.
    pub tau_c: f64,
    /// The generator of the Gaussian draws.
    pub generator: NoiseGenerator,
}

impl Default for OrnsteinUhlenbeckConfig {
    fn default() -> Self {
        Self {
            sigma: [0.5, 0.5],
            tau_c: 0.2,
            generator: NoiseGenerator::default(),
        }
    }
}

/// The generator of an Ornstein–Uhlenbeck noise's Gaussian draws
/// (docs/model.md §8). Both give the same law; a seed gives different
/// draws from each. The noise's generator is seeded from the build
/// generator in the same way for both, so the rest of a scenario (its
/// references, impulses and other terms) is the same with either.
/// JSON: `"chacha8"` or `"splitmix"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseGenerator {
    /// `rand_distr`'s ziggurat on a ChaCha8 stream of the noise's own: the
    /// default before `splitmix` (docs/changelog.md), kept to give those
    /// draws back. A block of environments draws lane after lane.
    Chacha8,
    /// The Box–Muller transform of splitmix64 outputs, from a 64-bit state
    /// of the noise's own: a block of environments draws in vector
    /// registers at once, with the same bits on every instruction set.
    #[default]
    Splitmix,
}

/// Contact loads at the events of a Poisson process.
///
/// At each event both joints get an amplitude drawn from `amplitude`; with
/// probability `step_probability` the load is a step that persists to the
/// end, otherwise a rectangular pulse lasting a time drawn from
/// `pulse_duration` (a short pulse is an impulse). Loads add up.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImpulsesConfig {
    /// Mean number of events per second, `≥ 0`.
    pub rate: f64,
    /// Range of the signed amplitude per joint (N·m).
    pub amplitude: UniformRange,
    /// Range of the duration of a pulse (s), `lo > 0`.
    pub pulse_duration: UniformRange,
    /// Probability that an event is a persistent step, in `[0, 1]`.
    pub step_probability: f64,
}

impl Default for ImpulsesConfig {
    fn default() -> Self {
        Self {
            rate: 0.2,
            amplitude: UniformRange::new(-5.0, 5.0),
            pulse_duration: UniformRange::new(0.01, 0.1),
            step_probability: 0.25,
        }
    }
}

/// A current-like bias per joint: `o + b sin(2π f t + φ)`, with `o` from
/// `offset`, `b` from `drift_amplitude`, `f` from `drift_frequency` and `φ`
/// uniform in `[0, 2π]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BiasConfig {
    /// Range of the constant offset per joint (N·m).
    pub offset: UniformRange,
    /// Range of the drift amplitude per joint (N·m), `lo ≥ 0`.
    pub drift_amplitude: UniformRange,
    /// Range of the drift frequency (Hz), `lo ≥ 0`; slow (periods of minutes).
    pub drift_frequency: UniformRange,
}

impl Default for BiasConfig {
    fn default() -> Self {
        Self {
            offset: UniformRange::new(-1.0, 1.0),
            drift_amplitude: UniformRange::new(0.0, 0.5),
            drift_frequency: UniformRange::new(0.005, 0.05),
        }
    }
}

impl DisturbanceConfig {
    /// Sets every Ornstein–Uhlenbeck term's generator to `generator`.
    pub fn set_noise_generator(&mut self, generator: NoiseGenerator) {
        match self {
            Self::OrnsteinUhlenbeck(c) => c.generator = generator,
            Self::Sum { terms } => terms
                .iter_mut()
                .for_each(|t| t.set_noise_generator(generator)),
            _ => {}
        }
    }

    /// Checks every field; the error names the first offending field by its
    /// dotted path (`disturbance.sigma[0]`, `disturbance.terms[1].rate`) and
    /// its value.
    pub fn validate(&self) -> Result<()> {
        self.validate_at("disturbance")
    }

    /// [`DisturbanceConfig::validate`] with the paths below `prefix`.
    pub(crate) fn validate_at(&self, prefix: &str) -> Result<()> {
        let f = Fields::new(prefix);
        match self {
            Self::None {} | Self::Paper {} => Ok(()),
            Self::Sines(c) => {
                f.count("count", c.count)?;
                f.range("amplitude", c.amplitude, Lower::NonNegative)?;
                f.range_within("amplitude", c.amplitude, MAX_TORQUE, TORQUE_DOMAIN)?;
                f.range("frequency", c.frequency, Lower::NonNegative)?;
                f.range_within("frequency", c.frequency, MAX_RATE, RATE_DOMAIN)?;
                f.range("phase", c.phase, Lower::Any)?;
                f.range_within("phase", c.phase, PHASE_BOUND, PHASE_DOMAIN)
            }
            Self::OrnsteinUhlenbeck(c) => {
                f.non_negative_pair("sigma", c.sigma)?;
                f.pair_at_most("sigma", c.sigma, MAX_TORQUE, TORQUE_DOMAIN)?;
                f.positive("tau_c", c.tau_c)?;
                f.at_most("tau_c", c.tau_c, MAX_TIME, TIME_DOMAIN)?;
                if c.tau_c < MIN_TAU_C {
                    return Err(f.error("tau_c", c.tau_c, "must be at least 1e-6 s"));
                }
                Ok(())
            }
            Self::Impulses(c) => {
                f.non_negative("rate", c.rate)?;
                f.at_most("rate", c.rate, MAX_RATE, RATE_DOMAIN)?;
                f.range("amplitude", c.amplitude, Lower::Any)?;
                f.range_within("amplitude", c.amplitude, MAX_TORQUE, TORQUE_DOMAIN)?;
                f.range("pulse_duration", c.pulse_duration, Lower::Positive)?;
                f.range_within("pulse_duration", c.pulse_duration, MAX_TIME, TIME_DOMAIN)?;
                f.probability("step_probability", c.step_probability)
            }
            Self::Bias(c) => {
                f.range("offset", c.offset, Lower::Any)?;
                f.range_within("offset", c.offset, MAX_TORQUE, TORQUE_DOMAIN)?;
                f.range("drift_amplitude", c.drift_amplitude, Lower::NonNegative)?;
                f.range_within(
                    "drift_amplitude",
                    c.drift_amplitude,
                    MAX_TORQUE,
                    TORQUE_DOMAIN,
                )?;
                f.range("drift_frequency", c.drift_frequency, Lower::NonNegative)?;
                f.range_within("drift_frequency", c.drift_frequency, MAX_RATE, RATE_DOMAIN)
            }
            Self::Sum { terms } => terms
                .iter()
                .enumerate()
                .try_for_each(|(i, term)| term.validate_at(&f.path(&format!("terms[{i}]")))),
        }
    }

    /// Validates and draws one disturbance over `[0, duration]` s from `rng`.
    /// Random events (impulses) are drawn up to `duration`; none occur later.
    pub fn build(&self, duration: f64, rng: &mut ScenarioRng) -> Result<Disturbance> {
        self.validate()?;
        check_duration(duration)?;
        self.build_unchecked(duration, rng)
    }

    fn build_unchecked(&self, duration: f64, rng: &mut ScenarioRng) -> Result<Disturbance> {
        Ok(match self {
            Self::None {} => Disturbance::None,
            Self::Paper {} => Disturbance::Paper,
            Self::Sines(c) => Disturbance::Sines(SineOscillator::new(SineSum::draw(
                &SineDraw {
                    count: c.count,
                    amplitude: c.amplitude,
                    frequency: c.frequency,
                    phase: c.phase,
                    offset: None,
                },
                rng,
            ))),
            Self::OrnsteinUhlenbeck(c) => {
                Disturbance::OrnsteinUhlenbeck(OrnsteinUhlenbeck::new(c, child_rng(rng)))
            }
            Self::Impulses(c) => Disturbance::Impulses(Impulses::draw(c, duration, rng)?),
            Self::Bias(c) => Disturbance::Bias(SineOscillator::new(SineSum::draw(
                &SineDraw {
                    count: 1,
                    amplitude: c.drift_amplitude,
                    frequency: c.drift_frequency,
                    phase: UniformRange::new(0.0, TAU),
                    offset: Some(c.offset),
                },
                rng,
            ))),
            Self::Sum { terms } => Disturbance::Sum(
                terms
                    .iter()
                    .map(|term| term.build_unchecked(duration, rng))
                    .collect::<Result<_>>()?,
            ),
        })
    }
}

/// A built disturbance. [`Disturbance::sample`] takes non-decreasing times.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Disturbance {
    /// Zero.
    None,
    /// `[sin(0.2π t), sin(0.4π t)]`.
    Paper,
    /// A sum of sinusoids per joint.
    Sines(SineOscillator),
    /// Ornstein–Uhlenbeck noise.
    OrnsteinUhlenbeck(OrnsteinUhlenbeck),
    /// Pre-drawn steps and pulses.
    Impulses(Impulses),
    /// Offset plus slow sinusoidal drift.
    Bias(SineOscillator),
    /// The sum of the terms.
    Sum(Vec<Disturbance>),
}

impl Disturbance {
    /// The disturbance torque (N·m) at time `t`; `t` must not decrease from
    /// one call to the next (an earlier `t` returns the current value of the
    /// stateful parts).
    #[inline]
    pub fn sample(&mut self, t: f64) -> Vector2<f64> {
        match self {
            Self::None => Vector2::zeros(),
            Self::Paper => paper(t),
            Self::Sines(s) | Self::Bias(s) => s.sample(t),
            Self::OrnsteinUhlenbeck(ou) => ou.sample(t),
            Self::Impulses(i) => i.sample(t),
            Self::Sum(terms) => terms
                .iter_mut()
                .fold(Vector2::zeros(), |acc, term| acc + term.sample(t)),
        }
    }

    /// Number of impulse events (contact loads, steps and pulses alike) with
    /// onset time in `(after, until]`; zero for every other kind. A tick at
    /// `t_k` samples the events up to `t_k`, so the events of
    /// `(t_{k−1}, t_k]` first act at tick `k`. Stateless.
    #[inline]
    pub fn onsets_in(&self, after: f64, until: f64) -> u32 {
        match self {
            Self::Impulses(i) => i.onsets_in(after, until),
            Self::Sum(terms) => terms.iter().map(|term| term.onsets_in(after, until)).sum(),
            _ => 0,
        }
    }

    /// Whether the disturbance has impulse events, whose onsets
    /// [`Disturbance::onsets_in`] counts (it counts none otherwise).
    pub fn has_events(&self) -> bool {
        match self {
            Self::Impulses(_) => true,
            Self::Sum(terms) => terms.iter().any(Self::has_events),
            _ => false,
        }
    }

    /// Whether the disturbance is a smooth function of time alone (no noise,
    /// no jumps), so that evaluating it at the RK4 stage times is meaningful.
    pub fn is_smooth(&self) -> bool {
        match self {
            Self::None | Self::Paper | Self::Sines(_) | Self::Bias(_) => true,
            Self::OrnsteinUhlenbeck(_) | Self::Impulses(_) => false,
            Self::Sum(terms) => terms.iter().all(Self::is_smooth),
        }
    }
}

/// The paper's disturbance at `t`. Out of line: inlined into a sum's loop,
/// its two `sin` calls were hoisted out of the loop and made for every sum,
/// whether it had a paper term or not.
#[inline(never)]
fn paper(t: f64) -> Vector2<f64> {
    Vector2::new((0.2 * PI * t).sin(), (0.4 * PI * t).sin())
}

/// Ornstein–Uhlenbeck noise per joint, advanced exactly between sample times.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct OrnsteinUhlenbeck {
    sigma: Vector2<f64>,
    tau_c: f64,
    /// Current value.
    pub(crate) x: Vector2<f64>,
    /// Time of the current value.
    pub(crate) t: f64,
    /// Step the transition coefficients below were computed for.
    pub(crate) dt: f64,
    /// `e^{−dt/τc}`.
    pub(crate) decay: f64,
    /// `σ √(1 − e^{−2 dt/τc})` per joint.
    pub(crate) diffusion: Vector2<f64>,
    /// The noise's own generator.
    pub(crate) draws: NormalDraws,
}

/// The generator of an [`OrnsteinUhlenbeck`] noise ([`NoiseGenerator`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) enum NormalDraws {
    /// [`NoiseGenerator::Chacha8`] (boxed: ChaCha8 keeps a 256-byte buffer).
    Chacha8(Box<ScenarioRng>),
    /// [`NoiseGenerator::Splitmix`]: the splitmix64 state.
    Splitmix(u64),
}

impl NormalDraws {
    /// The generator `generator` seeded from `rng`, a generator of its own
    /// ([`child_rng`]).
    fn new(generator: NoiseGenerator, mut rng: ScenarioRng) -> Self {
        match generator {
            NoiseGenerator::Chacha8 => Self::Chacha8(Box::new(rng)),
            NoiseGenerator::Splitmix => Self::Splitmix(rng.next_u64()),
        }
    }

    /// The next pair of standard normal draws.
    #[inline(always)]
    fn pair(&mut self) -> [f64; 2] {
        match self {
            Self::Chacha8(rng) => [standard_normal(rng), standard_normal(rng)],
            Self::Splitmix(state) => {
                let (xi, next) = normal_pair(Bits([*state]));
                *state = next.0[0];
                [xi[0].0[0], xi[1].0[0]]
            }
        }
    }
}

impl OrnsteinUhlenbeck {
    /// Starts at time 0 from the stationary law `N(0, σ²)`, drawing from
    /// `rng` (of its own) with `c.generator`.
    pub(crate) fn new(c: &OrnsteinUhlenbeckConfig, rng: ScenarioRng) -> Self {
        let sigma = Vector2::from(c.sigma);
        let mut draws = NormalDraws::new(c.generator, rng);
        Self {
            sigma,
            tau_c: c.tau_c,
            x: sigma.component_mul(&Vector2::from(draws.pair())),
            t: 0.0,
            dt: f64::NAN,
            decay: 0.0,
            diffusion: Vector2::zeros(),
            draws,
        }
    }

    /// The value at `t`, advancing by the exact transition over `t − t_prev`.
    /// Two exponentials are evaluated only when the step changes (by more
    /// than one part in 10⁹), so a fixed control tick costs two Gaussian draws.
    #[inline(always)]
    pub fn sample(&mut self, t: f64) -> Vector2<f64> {
        if t.is_nan() || t <= self.t {
            return self.x;
        }
        let dt = t - self.t;
        let same_step = (dt - self.dt).abs() <= 1e-9 * self.dt;
        if !same_step {
            self.dt = dt;
            self.decay = (-dt / self.tau_c).exp();
            self.diffusion = self.sigma * (-(-2.0 * dt / self.tau_c).exp_m1()).sqrt();
        }
        let xi = self.draws.pair();
        self.x = self.x * self.decay + self.diffusion.component_mul(&Vector2::from(xi));
        self.t = t;
        self.x
    }
}

impl OrnsteinUhlenbeck {
    /// The drift `−x/τc` at the present value: the mean rate of change given it.
    #[inline]
    pub fn drift(&self) -> Vector2<f64> {
        -self.x / self.tau_c
    }
}

/// A constant load of an impulse train: `value` for `from ≤ t < until`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Hold {
    pub from: f64,
    pub until: f64,
    pub value: [f64; 2],
}

/// Pre-drawn contact loads: a piecewise-constant torque.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Impulses {
    /// Times at which the value changes, increasing.
    times: Vec<f64>,
    /// Value from `times[i]` until `times[i + 1]`; zero before `times[0]`.
    values: Vec<Vector2<f64>>,
    /// Number of events drawn.
    events: usize,
    /// Onset time of every event, non-decreasing.
    onsets: Vec<f64>,
    /// Index of the interval found last (a hint).
    cursor: usize,
}

impl Impulses {
    fn draw(c: &ImpulsesConfig, duration: f64, rng: &mut ScenarioRng) -> Result<Self> {
        if c.rate * duration > MAX_PIECES {
            return Err(Fields::new("").error(
                "duration",
                duration,
                "too many impulse events for `disturbance.rate`",
            ));
        }
        // (time, change, +1 pulse start / −1 pulse end / 0 step)
        let mut changes: Vec<(f64, Vector2<f64>, i8)> = Vec::new();
        let mut events = 0;
        let mut onsets = Vec::new();
        if c.rate > 0.0 {
            let mut t = 0.0;
            loop {
                let gap: f64 = rng.sample(Exp1);
                t += gap / c.rate;
                if t > duration {
                    break;
                }
                events += 1;
                onsets.push(t);
                let amp = Vector2::new(uniform(rng, c.amplitude), uniform(rng, c.amplitude));
                let step: f64 = rng.random();
                if step < c.step_probability {
                    changes.push((t, amp, 0));
                } else {
                    let length = uniform(rng, c.pulse_duration);
                    changes.push((t, amp, 1));
                    changes.push((t + length, -amp, -1));
                }
            }
        }
        changes.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut times = Vec::new();
        let mut values = Vec::new();
        let (mut steps, mut pulses) = (Vector2::zeros(), Vector2::zeros());
        let mut active = 0i64;
        for (i, &(t, change, kind)) in changes.iter().enumerate() {
            if kind == 0 {
                steps += change;
            } else {
                pulses += change;
                active += i64::from(kind);
                if active == 0 {
                    // Back to the steps alone, exactly (no round-off residue).
                    pulses = Vector2::zeros();
                }
            }
            if changes.get(i + 1).is_none_or(|next| next.0 > t) {
                times.push(t);
                values.push(steps + pulses);
            }
        }
        Ok(Self {
            times,
            values,
            events,
            onsets,
            cursor: 0,
        })
    }

    /// Number of load events drawn over the build duration.
    pub fn event_count(&self) -> usize {
        self.events
    }

    /// Number of events with onset in `(after, until]`.
    #[inline]
    pub fn onsets_in(&self, after: f64, until: f64) -> u32 {
        match self.onsets.last() {
            // The common case: every event is past (or there is none).
            None => 0,
            Some(&last) if last <= after => 0,
            _ => {
                let first = self.onsets.partition_point(|&s| s <= after);
                self.onsets[first..]
                    .iter()
                    .take_while(|&&s| s <= until)
                    .count() as u32
            }
        }
    }

    /// The interval of constant load that holds `t`, with its load (the
    /// value of [`Impulses::sample`] at every instant of it). Of a NaN `t`,
    /// a zero load that holds no instant.
    pub(crate) fn hold(&self, t: f64) -> Hold {
        let zero = |from, until| Hold {
            from,
            until,
            value: [0.0; 2],
        };
        if t.is_nan() {
            return zero(f64::INFINITY, f64::NEG_INFINITY);
        }
        match self.times.first() {
            None => zero(f64::NEG_INFINITY, f64::INFINITY),
            Some(&first) if t < first => zero(f64::NEG_INFINITY, first),
            Some(_) => {
                let i = self.times.partition_point(|&s| s <= t) - 1;
                Hold {
                    from: self.times[i],
                    until: self.times.get(i + 1).copied().unwrap_or(f64::INFINITY),
                    value: self.values[i].into(),
                }
            }
        }
    }

    /// The onset-free interval around `t`: `(last onset ≤ t, first onset >
    /// t)`, infinite where there is none. For `from ≤ after` and `until <
    /// until_of_it`, [`Impulses::onsets_in`]`(after, until)` is zero.
    pub(crate) fn quiet(&self, t: f64) -> (f64, f64) {
        let next = self.onsets.partition_point(|&s| s <= t);
        let from = next
            .checked_sub(1)
            .map_or(f64::NEG_INFINITY, |i| self.onsets[i]);
        let until = self.onsets.get(next).copied().unwrap_or(f64::INFINITY);
        (from, until)
    }

    /// The load at `t`.
    #[inline]
    pub fn sample(&mut self, t: f64) -> Vector2<f64> {
        let n = self.times.len();
        if n == 0 || t.is_nan() || t < self.times[0] {
            return Vector2::zeros();
        }
        let mut i = self.cursor.min(n - 1);
        if self.times[i] > t {
            i = self.times.partition_point(|&s| s <= t) - 1;
        } else {
            // Non-decreasing times: step forward a little, else search ahead.
            let mut steps = 0;
            while i + 1 < n && self.times[i + 1] <= t {
                i += 1;
                steps += 1;
                if steps == 4 {
                    i += self.times[i + 1..].partition_point(|&s| s <= t);
                    break;
                }
            }
        }
        self.cursor = i;
        self.values[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn magnitudes_outside_their_domain_are_refused_with_the_domain() {
        for (json, field, domain) in [
            (
                r#"{"kind": "ornstein_uhlenbeck", "sigma": [0.5, 1e300]}"#,
                "d.sigma[1]",
                "1e4 N·m",
            ),
            (
                r#"{"kind": "ornstein_uhlenbeck", "tau_c": 1e-300}"#,
                "d.tau_c",
                "1e-6 s",
            ),
            (r#"{"kind": "impulses", "rate": 1e9}"#, "d.rate", "1e4"),
            (
                r#"{"kind": "sines", "amplitude": [0.0, 1e300]}"#,
                "d.amplitude[1]",
                "1e4 N·m",
            ),
        ] {
            let config: DisturbanceConfig = serde_json::from_str(json).unwrap();
            let err = config.validate_at("d").unwrap_err().to_string();
            assert!(
                err.contains(&format!("`{field}`")) && err.contains(domain),
                "{err}"
            );
        }
    }
    use crate::rng::stream_rng;

    fn kinds() -> Vec<DisturbanceConfig> {
        vec![
            DisturbanceConfig::None {},
            DisturbanceConfig::Paper {},
            DisturbanceConfig::Sines(SinesConfig::default()),
            DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig::default()),
            DisturbanceConfig::Impulses(ImpulsesConfig {
                rate: 2.0,
                ..Default::default()
            }),
            DisturbanceConfig::Bias(BiasConfig::default()),
            DisturbanceConfig::Sum {
                terms: vec![
                    DisturbanceConfig::Sines(SinesConfig::default()),
                    DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig::default()),
                    DisturbanceConfig::Impulses(ImpulsesConfig::default()),
                ],
            },
        ]
    }

    fn run(cfg: &DisturbanceConfig, seed: u64, n: usize, dt: f64) -> Vec<Vector2<f64>> {
        let mut d = cfg.build(n as f64 * dt, &mut stream_rng(seed, 0)).unwrap();
        (0..n).map(|i| d.sample(i as f64 * dt)).collect()
    }

    #[test]
    fn paper_is_the_formula() {
        let mut d = DisturbanceConfig::Paper {}
            .build(10.0, &mut stream_rng(0, 0))
            .unwrap();
        for &t in &[0.0, 0.1, 1.0, 2.5, 7.77, 100.0] {
            let want = Vector2::new((0.2 * PI * t).sin(), (0.4 * PI * t).sin());
            assert_eq!(d.sample(t), want);
            assert!((want[0] - (0.2 * std::f64::consts::PI * t).sin()).abs() < 1e-15);
        }
        assert_eq!(d.sample(2.5)[0], (0.5 * PI).sin());
        let mut none = DisturbanceConfig::None {}
            .build(1.0, &mut stream_rng(0, 0))
            .unwrap();
        assert_eq!(none.sample(0.3), Vector2::zeros());
    }

    #[test]
    fn seeds_reproduce_and_differ() {
        for cfg in &kinds()[2..] {
            assert_eq!(run(cfg, 3, 4000, 0.01), run(cfg, 3, 4000, 0.01), "{cfg:?}");
            assert_ne!(run(cfg, 3, 4000, 0.01), run(cfg, 4, 4000, 0.01), "{cfg:?}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 16, ..Default::default() })]

        #[test]
        fn every_seed_reproduces_and_seeds_differ(seed in proptest::prelude::any::<u64>()) {
            for cfg in &kinds()[2..] {
                let a = run(cfg, seed, 500, 0.02);
                proptest::prop_assert_eq!(&a, &run(cfg, seed, 500, 0.02));
                proptest::prop_assert_ne!(&a, &run(cfg, seed.wrapping_add(1), 500, 0.02));
            }
        }
    }

    #[test]
    fn same_time_twice_same_value() {
        for cfg in kinds() {
            let mut d = cfg.build(50.0, &mut stream_rng(8, 1)).unwrap();
            for i in 0..3000 {
                let t = i as f64 * 0.013;
                let a = d.sample(t);
                assert_eq!(a, d.sample(t), "{cfg:?} at {t}");
            }
        }
    }

    const GENERATORS: [NoiseGenerator; 2] = [NoiseGenerator::Chacha8, NoiseGenerator::Splitmix];

    #[test]
    fn ou_statistics() {
        let (sigma, tau_c, dt) = ([0.8, 2.0], 0.05, 0.005);
        for generator in GENERATORS {
            let cfg = DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig {
                sigma,
                tau_c,
                generator,
            });
            let n = 400_000; // 40 000 correlation times
            let xs = run(&cfg, 17, n, dt);
            let lag = (tau_c / dt).round() as usize;
            for j in 0..2 {
                let mean = xs.iter().map(|x| x[j]).sum::<f64>() / n as f64;
                let var = xs.iter().map(|x| (x[j] - mean).powi(2)).sum::<f64>() / n as f64;
                let std = var.sqrt();
                assert!(
                    (std / sigma[j] - 1.0).abs() < 0.03,
                    "{generator:?} {j}: std {std}"
                );
                assert!(
                    mean.abs() < 0.05 * sigma[j],
                    "{generator:?} {j}: mean {mean}"
                );
                let cov = (0..n - lag)
                    .map(|i| (xs[i][j] - mean) * (xs[i + lag][j] - mean))
                    .sum::<f64>()
                    / (n - lag) as f64;
                let rho = cov / var;
                let want = (-1.0f64).exp();
                assert!((rho - want).abs() < 0.02, "{generator:?} {j}: rho {rho}");
            }
            // Independent of the sampling grid in law: a coarser grid, same std.
            let coarse = run(&cfg, 18, 100_000, 0.02);
            let std = (coarse.iter().map(|x| x[1] * x[1]).sum::<f64>() / 1e5).sqrt();
            assert!(
                (std / sigma[1] - 1.0).abs() < 0.04,
                "{generator:?}: coarse std {std}"
            );
        }
    }

    #[test]
    fn ou_starts_stationary() {
        // The value at t = 0 across seeds has std sigma.
        for generator in GENERATORS {
            let cfg = DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig {
                sigma: [1.5, 0.0],
                tau_c: 1.0,
                generator,
            });
            let x0: Vec<Vector2<f64>> = (0..4000)
                .map(|s| cfg.build(1.0, &mut stream_rng(s, 0)).unwrap().sample(0.0))
                .collect();
            let std = (x0.iter().map(|x| x[0] * x[0]).sum::<f64>() / 4000.0).sqrt();
            assert!((std / 1.5 - 1.0).abs() < 0.05, "{generator:?}: {std}");
            assert!(x0.iter().all(|x| x[1] == 0.0));
        }
    }

    #[test]
    fn the_generators_differ_only_in_the_noise() {
        // The same seed: other draws of the noise, the same impulses after it.
        let build = |generator| {
            let cfg = DisturbanceConfig::Sum {
                terms: vec![
                    DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig {
                        generator,
                        ..Default::default()
                    }),
                    DisturbanceConfig::Impulses(ImpulsesConfig {
                        rate: 2.0,
                        ..Default::default()
                    }),
                ],
            };
            cfg.build(10.0, &mut stream_rng(5, 1)).unwrap()
        };
        let (mut chacha, mut splitmix) = (
            build(NoiseGenerator::Chacha8),
            build(NoiseGenerator::Splitmix),
        );
        let terms = |d: &mut Disturbance| match d {
            Disturbance::Sum(terms) => (0..200)
                .map(|k| {
                    let t = 0.05 * k as f64;
                    (terms[0].sample(t), terms[1].sample(t))
                })
                .collect::<Vec<_>>(),
            _ => unreachable!("a sum"),
        };
        let (a, b) = (terms(&mut chacha), terms(&mut splitmix));
        assert!(
            a.iter().zip(&b).all(|(a, b)| a.0 != b.0),
            "the noise differs"
        );
        assert!(
            a.iter().zip(&b).all(|(a, b)| a.1 == b.1),
            "the impulses do not"
        );
        assert!(
            a.iter().any(|a| a.1 != Vector2::zeros()),
            "impulses were drawn"
        );
    }

    #[test]
    fn generators_parse_and_default_to_splitmix() {
        let parse = |text: &str| serde_json::from_str::<DisturbanceConfig>(text);
        let ou = |generator| {
            DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig {
                generator,
                ..Default::default()
            })
        };
        let kind = r#""kind": "ornstein_uhlenbeck""#;
        assert_eq!(
            parse(&format!("{{{kind}}}")).unwrap(),
            ou(NoiseGenerator::Splitmix)
        );
        let chacha8 = format!(r#"{{{kind}, "generator": "chacha8"}}"#);
        assert_eq!(parse(&chacha8).unwrap(), ou(NoiseGenerator::Chacha8));
        let wrong = parse(&format!(r#"{{{kind}, "generator": "mt19937"}}"#)).unwrap_err();
        assert!(wrong.to_string().contains("mt19937"), "{wrong}");
    }

    #[test]
    fn poisson_event_count() {
        let (rate, duration, seeds) = (2.0, 50.0, 200);
        let cfg = ImpulsesConfig {
            rate,
            ..Default::default()
        };
        let mut total = 0;
        for seed in 0..seeds {
            let imp = Impulses::draw(&cfg, duration, &mut stream_rng(seed, 0)).unwrap();
            total += imp.event_count();
        }
        let mean = total as f64 / seeds as f64;
        // Expected 100 per seed, standard error of the mean 0.71.
        assert!((mean - rate * duration).abs() < 3.0, "mean {mean}");
        let none = Impulses::draw(
            &ImpulsesConfig {
                rate: 0.0,
                ..Default::default()
            },
            duration,
            &mut stream_rng(0, 0),
        )
        .unwrap();
        assert_eq!(none.event_count(), 0);
    }

    #[test]
    fn impulses_are_steps_and_pulses() {
        // Only pulses: the load returns exactly to zero after each one, and
        // is nonzero only for a short time.
        let pulses = ImpulsesConfig {
            rate: 1.0,
            amplitude: UniformRange::new(1.0, 2.0),
            pulse_duration: UniformRange::new(0.05, 0.1),
            step_probability: 0.0,
        };
        let mut d = Impulses::draw(&pulses, 100.0, &mut stream_rng(1, 0)).unwrap();
        let xs: Vec<Vector2<f64>> = (0..100_000).map(|i| d.sample(i as f64 * 1e-3)).collect();
        let on = xs.iter().filter(|x| x[0] != 0.0).count() as f64 * 1e-3;
        let expected = d.event_count() as f64 * 0.075;
        assert!(d.event_count() > 50);
        assert!(
            (on - expected).abs() < 0.25 * expected,
            "on {on} vs {expected}"
        );
        assert!(xs.iter().all(|x| x[0] == 0.0 || x[0] >= 1.0));
        assert_eq!(*xs.last().unwrap(), Vector2::zeros());
        // Only steps: the load is a staircase that never returns.
        let steps = ImpulsesConfig {
            step_probability: 1.0,
            amplitude: UniformRange::new(1.0, 1.0),
            ..pulses
        };
        let mut d = Impulses::draw(&steps, 100.0, &mut stream_rng(1, 0)).unwrap();
        let mut last = 0.0;
        for i in 0..10_000 {
            let x = d.sample(i as f64 * 0.01)[1];
            assert!(x >= last && x == x.round());
            last = x;
        }
        assert_eq!(last, d.event_count() as f64);
        // After the build duration, the value is held.
        assert_eq!(d.sample(1e6)[1], last);
    }

    #[test]
    fn onsets_tile_the_ticks_and_first_act_at_their_tick() {
        let cfg = ImpulsesConfig {
            rate: 3.0,
            step_probability: 0.5,
            ..Default::default()
        };
        let mut d =
            Disturbance::Impulses(Impulses::draw(&cfg, 20.0, &mut stream_rng(7, 0)).unwrap());
        let Disturbance::Impulses(i) = &d else {
            unreachable!()
        };
        let (events, onsets) = (i.event_count(), i.onsets.clone());
        assert!(events > 20 && onsets.len() == events);
        let dt = 1e-3;
        let mut total = 0;
        let mut last = Vector2::zeros();
        for k in 0..=20_000u64 {
            let t = k as f64 * dt;
            let after = if k == 0 {
                f64::NEG_INFINITY
            } else {
                (k - 1) as f64 * dt
            };
            let n = d.onsets_in(after, t);
            let want = onsets.iter().filter(|&&s| s > after && s <= t).count() as u32;
            assert_eq!(n, want, "tick {k}");
            let now = d.sample(t);
            // A new event changes the load at its tick (the amplitudes are
            // continuous, so an exact cancellation has probability zero).
            if n > 0 {
                assert_ne!(now, last, "tick {k}");
            }
            last = now;
            total += n as usize;
        }
        assert_eq!(total, events);
        // Sums count every term's events; other kinds have none.
        let sum = DisturbanceConfig::Sum {
            terms: vec![
                DisturbanceConfig::Impulses(cfg),
                DisturbanceConfig::Paper {},
                DisturbanceConfig::Impulses(cfg),
            ],
        }
        .build(20.0, &mut stream_rng(7, 0))
        .unwrap();
        let Disturbance::Sum(terms) = &sum else {
            unreachable!()
        };
        let each: u32 = terms.iter().map(|t| t.onsets_in(-1.0, 20.0)).sum();
        assert!(each > 40);
        assert_eq!(sum.onsets_in(-1.0, 20.0), each);
        for cfg in kinds().iter().filter(|c| {
            !matches!(
                c,
                DisturbanceConfig::Impulses(_) | DisturbanceConfig::Sum { .. }
            )
        }) {
            let d = cfg.build(20.0, &mut stream_rng(0, 0)).unwrap();
            assert_eq!(d.onsets_in(f64::NEG_INFINITY, 20.0), 0);
        }
    }

    #[test]
    fn impulses_sample_at_jumps_and_out_of_order() {
        let cfg = ImpulsesConfig {
            rate: 5.0,
            ..Default::default()
        };
        let a = Impulses::draw(&cfg, 20.0, &mut stream_rng(2, 0)).unwrap();
        let mut b = a.clone();
        let reference = |t: f64| {
            let i = a.times.partition_point(|&s| s <= t);
            if i == 0 {
                Vector2::zeros()
            } else {
                a.values[i - 1]
            }
        };
        let mut ts: Vec<f64> = a.times.clone();
        ts.extend((0..500).map(|i| i as f64 * 0.04));
        ts.sort_by(f64::total_cmp);
        for &t in &ts {
            assert_eq!(b.sample(t), reference(t), "t {t}");
        }
        // Out-of-order times (outside the contract) still give the right value.
        for &t in ts.iter().rev().step_by(7) {
            assert_eq!(b.sample(t), reference(t), "t {t}");
        }
    }

    #[test]
    fn bias_is_bounded_and_slow() {
        let cfg = DisturbanceConfig::Bias(BiasConfig::default());
        for seed in 0..20 {
            let xs = run(&cfg, seed, 2000, 0.1);
            for w in xs.windows(2) {
                assert!(w[0].amax() <= 1.5 + 1e-12);
                // |ḋ| ≤ 2π · 0.05 · 0.5 ≈ 0.157 N·m/s.
                assert!((w[1] - w[0]).amax() <= 0.0158);
            }
        }
    }

    #[test]
    fn sum_adds_its_terms() {
        let terms = vec![
            DisturbanceConfig::Paper {},
            DisturbanceConfig::Bias(BiasConfig::default()),
        ];
        let sum = DisturbanceConfig::Sum {
            terms: terms.clone(),
        };
        let mut rng = stream_rng(4, 0);
        let mut d = sum.build(10.0, &mut rng).unwrap();
        let mut rng = stream_rng(4, 0);
        let mut parts: Vec<Disturbance> = terms
            .iter()
            .map(|t| t.build(10.0, &mut rng).unwrap())
            .collect();
        for i in 0..100 {
            let t = i as f64 * 0.1;
            let want = parts[0].sample(t) + parts[1].sample(t);
            assert_eq!(d.sample(t), want);
        }
        let mut empty = DisturbanceConfig::Sum { terms: vec![] }
            .build(1.0, &mut stream_rng(0, 0))
            .unwrap();
        assert_eq!(empty.sample(0.5), Vector2::zeros());
    }

    #[test]
    fn smoothness() {
        let smooth = [true, true, true, false, false, true, false];
        for (cfg, want) in kinds().iter().zip(smooth) {
            assert_eq!(
                cfg.build(1.0, &mut stream_rng(0, 0)).unwrap().is_smooth(),
                want
            );
        }
    }

    #[test]
    fn invalid_configs_name_the_field() {
        let cases: Vec<(DisturbanceConfig, &str)> = vec![
            (
                DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig {
                    sigma: [1.0, -1.0],
                    ..Default::default()
                }),
                "`disturbance.sigma[1]` = -1: must be non-negative",
            ),
            (
                DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig {
                    tau_c: 0.0,
                    ..Default::default()
                }),
                "`disturbance.tau_c` = 0: must be positive",
            ),
            (
                DisturbanceConfig::Impulses(ImpulsesConfig {
                    rate: -0.5,
                    ..Default::default()
                }),
                "`disturbance.rate` = -0.5",
            ),
            (
                DisturbanceConfig::Impulses(ImpulsesConfig {
                    step_probability: 1.5,
                    ..Default::default()
                }),
                "`disturbance.step_probability` = 1.5: must lie in [0, 1]",
            ),
            (
                DisturbanceConfig::Impulses(ImpulsesConfig {
                    pulse_duration: UniformRange::new(0.2, 0.1),
                    ..Default::default()
                }),
                "`disturbance.pulse_duration` = 0.2: range lower bound exceeds its upper bound",
            ),
            (
                DisturbanceConfig::Sines(SinesConfig {
                    count: 0,
                    ..Default::default()
                }),
                "`disturbance.count` = 0",
            ),
            (
                DisturbanceConfig::Sines(SinesConfig {
                    amplitude: UniformRange::new(-1.0, 1.0),
                    ..Default::default()
                }),
                "`disturbance.amplitude[0]` = -1",
            ),
            (
                DisturbanceConfig::Bias(BiasConfig {
                    drift_frequency: UniformRange::new(0.0, f64::INFINITY),
                    ..Default::default()
                }),
                "`disturbance.drift_frequency[1]` = inf",
            ),
            (
                DisturbanceConfig::Sum {
                    terms: vec![
                        DisturbanceConfig::Paper {},
                        DisturbanceConfig::Sum {
                            terms: vec![DisturbanceConfig::OrnsteinUhlenbeck(
                                OrnsteinUhlenbeckConfig {
                                    tau_c: f64::NAN,
                                    ..Default::default()
                                },
                            )],
                        },
                    ],
                },
                "`disturbance.terms[1].terms[0].tau_c` = NaN",
            ),
        ];
        for (cfg, msg) in cases {
            let err = cfg
                .build(1.0, &mut stream_rng(0, 0))
                .unwrap_err()
                .to_string();
            assert!(err.contains(msg), "{err} does not contain {msg}");
        }
        assert!(DisturbanceConfig::Paper {}
            .build(-1.0, &mut stream_rng(0, 0))
            .is_err());
        // The event guard: a rate inside its domain over a long horizon.
        let err = DisturbanceConfig::Impulses(ImpulsesConfig {
            rate: 1e4,
            ..Default::default()
        })
        .build(1e3, &mut stream_rng(0, 0))
        .unwrap_err()
        .to_string();
        assert!(err.contains("too many impulse events"), "{err}");
    }

    #[test]
    fn json_forms() {
        for cfg in kinds() {
            let json = serde_json::to_string(&cfg).unwrap();
            let back: DisturbanceConfig = serde_json::from_str(&json).unwrap();
            assert_eq!(back, cfg, "{json}");
        }
        let d: DisturbanceConfig =
            serde_json::from_str(r#"{"kind": "ornstein_uhlenbeck", "tau_c": 2}"#).unwrap();
        assert_eq!(
            d,
            DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig {
                tau_c: 2.0,
                ..Default::default()
            })
        );
        for bad in [
            r#"{"kind": "none", "sigma": 1}"#,
            r#"{"kind": "paper", "x": 1}"#,
            r#"{"kind": "sines", "amp": [0, 1]}"#,
            r#"{"kind": "ornstein_uhlenbeck", "sigma": 1}"#,
            r#"{"kind": "impulses", "rates": 1}"#,
            r#"{"kind": "bias", "drift": 1}"#,
            r#"{"kind": "sum", "terms": [{"kind": "paper"}], "scale": 2}"#,
            r#"{"kind": "sum"}"#,
            r#"{"kind": "sum", "terms": [{"kind": "sine"}]}"#,
            r#"{"kind": "white"}"#,
        ] {
            assert!(
                serde_json::from_str::<DisturbanceConfig>(bad).is_err(),
                "{bad}"
            );
        }
    }
}
