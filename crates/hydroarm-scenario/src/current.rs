//! The ocean current `u_c(t)` (m/s) in the arm's plane, x horizontal and
//! y up (docs/model.md §4.3 and §8).
//!
//! - `none`: still water (the paper).
//! - `constant`: a steady current of random speed and direction, drawn per
//!   episode.
//! - `sines`: per component `Σ_k a_k sin(2π f_k t + φ_k)`, drawn uniformly
//!   (tides, waves, vortex shedding upstream).
//! - `ornstein_uhlenbeck`: gusts, band-limited noise per component of
//!   stationary standard deviation `σ` and correlation time `τc`.
//! - `sum`: the sum of its terms.
//!
//! The generators are the disturbances' (same draws, same exact
//! Ornstein–Uhlenbeck transition), in m/s instead of N·m. Each sample is the
//! velocity and its rate `u̇_c`: exact for the constant and the sines; for
//! the gusts the drift `−u/τc`, the mean rate given the present value (the
//! process has no derivative; the rest of its increment is zero-mean noise).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::disturbance::{NoiseGenerator, OrnsteinUhlenbeck, OrnsteinUhlenbeckConfig, SinesConfig};
use crate::error::{
    Fields, Lower, Result, MAX_RATE, MIN_TAU_C, PHASE_BOUND, PHASE_DOMAIN, RATE_DOMAIN,
};
use crate::range::UniformRange;
use crate::rng::{child_rng, uniform, ScenarioRng};
use crate::sines::{SineDraw, SineSum};

/// The fastest current a config may produce (m/s): strong tidal flow. Every
/// term's bound (the constant's speed, the sines' summed amplitudes, three
/// standard deviations of the gusts) and their sum must stay within it.
pub const MAX_CURRENT: f64 = 2.0;

/// How many standard deviations of the gusts count towards the speed bound.
const GUST_BOUND_SIGMAS: f64 = 3.0;

/// Which current flows. JSON: `{"kind": "constant", "speed": [0.2, 1.0], …}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CurrentConfig {
    /// Still water.
    None {},
    /// A steady current, drawn per episode.
    Constant(ConstantCurrentConfig),
    /// Random sinusoids per component (m/s).
    Sines(SinesConfig),
    /// Ornstein–Uhlenbeck gusts per component (m/s).
    OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig),
    /// The sum of several currents.
    Sum {
        /// The currents to add; an empty sum is still water.
        terms: Vec<CurrentConfig>,
    },
}

impl Default for CurrentConfig {
    fn default() -> Self {
        Self::None {}
    }
}

/// A steady current of speed drawn from `speed` (m/s) and direction from
/// `direction` (rad, from +x towards +y: 0 is a horizontal current in +x,
/// π/2 an upwelling).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConstantCurrentConfig {
    /// Speed range (m/s), `0 ≤ lo ≤ hi ≤ 2`.
    pub speed: UniformRange,
    /// Direction range (rad).
    pub direction: UniformRange,
}

impl Default for ConstantCurrentConfig {
    fn default() -> Self {
        Self {
            speed: UniformRange::new(0.0, 1.0),
            direction: UniformRange::new(-std::f64::consts::PI, std::f64::consts::PI),
        }
    }
}

impl CurrentConfig {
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

    /// Whether this is still water (nothing is drawn or sampled).
    pub fn is_none(&self) -> bool {
        match self {
            Self::None {} => true,
            Self::Sum { terms } => terms.iter().all(Self::is_none),
            _ => false,
        }
    }

    /// Checks every field; errors name it below `prefix` (`current.speed[1]`).
    pub(crate) fn validate_at(&self, prefix: &str) -> Result<()> {
        let bound = self.speed_bound_at(prefix)?;
        if bound > MAX_CURRENT {
            return Err(Fields::new("").error(
                prefix,
                bound,
                "speed bound (constant speed + Σ sine amplitudes + 3σ of the gusts) must be at most 2 m/s",
            ));
        }
        Ok(())
    }

    /// Validates the terms and returns the bound on `|u_c|` per component.
    fn speed_bound_at(&self, prefix: &str) -> Result<f64> {
        let f = Fields::new(prefix);
        let within = |name: &str, value: f64| {
            if value > MAX_CURRENT {
                Err(f.error(name, value, "must be at most 2 m/s"))
            } else {
                Ok(value)
            }
        };
        match self {
            Self::None {} => Ok(0.0),
            Self::Constant(c) => {
                f.range("speed", c.speed, Lower::NonNegative)?;
                within("speed[1]", c.speed.hi)?;
                f.range("direction", c.direction, Lower::Any)?;
                f.range_within("direction", c.direction, PHASE_BOUND, PHASE_DOMAIN)?;
                Ok(c.speed.hi)
            }
            Self::Sines(c) => {
                f.count("count", c.count)?;
                f.range("amplitude", c.amplitude, Lower::NonNegative)?;
                within("amplitude[1]", c.amplitude.hi)?;
                f.range("frequency", c.frequency, Lower::NonNegative)?;
                f.range_within("frequency", c.frequency, MAX_RATE, RATE_DOMAIN)?;
                f.range("phase", c.phase, Lower::Any)?;
                f.range_within("phase", c.phase, PHASE_BOUND, PHASE_DOMAIN)?;
                Ok(c.count as f64 * c.amplitude.hi)
            }
            Self::OrnsteinUhlenbeck(c) => {
                f.non_negative_pair("sigma", c.sigma)?;
                for (j, s) in c.sigma.into_iter().enumerate() {
                    within(&format!("sigma[{j}]"), GUST_BOUND_SIGMAS * s).map_err(|_| {
                        f.error(&format!("sigma[{j}]"), s, "3σ must be at most 2 m/s")
                    })?;
                }
                f.positive("tau_c", c.tau_c)?;
                if c.tau_c < MIN_TAU_C {
                    return Err(f.error("tau_c", c.tau_c, "must be at least 1e-6 s"));
                }
                Ok(GUST_BOUND_SIGMAS * c.sigma[0].max(c.sigma[1]))
            }
            Self::Sum { terms } => terms.iter().enumerate().try_fold(0.0, |acc, (i, term)| {
                Ok(acc + term.speed_bound_at(&f.path(&format!("terms[{i}]")))?)
            }),
        }
    }

    /// Draws one current from `rng` (validate first).
    pub(crate) fn build(&self, rng: &mut ScenarioRng) -> CurrentSignal {
        match self {
            Self::None {} => CurrentSignal::Still,
            Self::Constant(c) => {
                let speed = uniform(rng, c.speed);
                let direction = uniform(rng, c.direction);
                let (s, co) = direction.sin_cos();
                CurrentSignal::Constant(Vector2::new(speed * co, speed * s))
            }
            Self::Sines(c) => CurrentSignal::Sines(SineSum::draw(
                &SineDraw {
                    count: c.count,
                    amplitude: c.amplitude,
                    frequency: c.frequency,
                    phase: c.phase,
                    offset: None,
                },
                rng,
            )),
            Self::OrnsteinUhlenbeck(c) => {
                CurrentSignal::Gusts(OrnsteinUhlenbeck::new(c, child_rng(rng)))
            }
            Self::Sum { terms } => {
                CurrentSignal::Sum(terms.iter().map(|term| term.build(rng)).collect())
            }
        }
    }
}

/// A current's velocity `u_c` and rate `u̇_c` at one time (m/s, m/s²).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CurrentSample {
    /// `u_c = [u_x, u_y]`.
    pub velocity: Vector2<f64>,
    /// `u̇_c`.
    pub acceleration: Vector2<f64>,
}

/// A drawn current. [`CurrentSignal::sample`] takes non-decreasing times.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[non_exhaustive]
pub enum CurrentSignal {
    /// Still water.
    Still,
    /// A steady velocity.
    Constant(Vector2<f64>),
    /// Sinusoids per component.
    Sines(SineSum),
    /// Ornstein–Uhlenbeck gusts.
    Gusts(OrnsteinUhlenbeck),
    /// The sum of the terms.
    Sum(Vec<CurrentSignal>),
}

impl CurrentSignal {
    /// The velocity and its rate at `t` (non-decreasing from call to call).
    #[inline]
    pub fn sample(&mut self, t: f64) -> CurrentSample {
        match self {
            Self::Still => CurrentSample::default(),
            Self::Constant(u) => CurrentSample {
                velocity: *u,
                acceleration: Vector2::zeros(),
            },
            Self::Sines(s) => {
                let [velocity, acceleration, _] = s.value_and_derivatives(t);
                CurrentSample {
                    velocity,
                    acceleration,
                }
            }
            Self::Gusts(ou) => {
                let velocity = ou.sample(t);
                CurrentSample {
                    velocity,
                    acceleration: ou.drift(),
                }
            }
            Self::Sum(terms) => terms
                .iter_mut()
                .fold(CurrentSample::default(), |acc, term| {
                    let s = term.sample(t);
                    CurrentSample {
                        velocity: acc.velocity + s.velocity,
                        acceleration: acc.acceleration + s.acceleration,
                    }
                }),
        }
    }

    /// Whether the current is a smooth function of time alone (no gusts),
    /// so that evaluating it at the RK4 stage times is meaningful.
    pub fn is_smooth(&self) -> bool {
        match self {
            Self::Still | Self::Constant(_) | Self::Sines(_) => true,
            Self::Gusts(_) => false,
            Self::Sum(terms) => terms.iter().all(Self::is_smooth),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream_rng;
    use crate::scenario::{Scenario, ScenarioConfig};

    fn parse(json: &str) -> CurrentConfig {
        serde_json::from_str(json).unwrap()
    }

    fn error(json: &str) -> String {
        parse(json).validate_at("current").unwrap_err().to_string()
    }

    #[test]
    fn speeds_beyond_two_metres_per_second_are_refused() {
        for (json, field, value) in [
            (
                r#"{"kind": "constant", "speed": [0, 2.5]}"#,
                "current.speed[1]",
                "2.5",
            ),
            (
                r#"{"kind": "constant", "speed": [-0.1, 1]}"#,
                "current.speed[0]",
                "-0.1",
            ),
            (
                r#"{"kind": "sines", "count": 1, "amplitude": [0, 3]}"#,
                "current.amplitude[1]",
                "3",
            ),
            (
                r#"{"kind": "ornstein_uhlenbeck", "sigma": [0.1, 0.7]}"#,
                "current.sigma[1]",
                "0.7",
            ),
            (
                r#"{"kind": "sum", "terms": [{"kind": "constant", "speed": [1, 1.5]},
                    {"kind": "sines", "count": 2, "amplitude": [0.1, 0.4]}]}"#,
                "current",
                "2.3",
            ),
            (r#"{"kind": "constant", "speed": [0, NaN]}"#, "", ""),
        ] {
            if field.is_empty() {
                assert!(serde_json::from_str::<CurrentConfig>(json).is_err());
                continue;
            }
            let msg = error(json);
            assert!(
                msg.contains(&format!("`{field}`")) && msg.contains(value),
                "{msg}"
            );
        }
        assert!(parse(r#"{"kind": "constant", "speed": [2, 2]}"#)
            .validate_at("current")
            .is_ok());
        assert!(
            serde_json::from_str::<CurrentConfig>(r#"{"kind": "constant", "knots": 3}"#).is_err()
        );
    }

    #[test]
    fn a_constant_current_has_the_drawn_speed_and_direction() {
        let config = parse(r#"{"kind": "constant", "speed": [0.5, 1.5], "direction": [0.2, 0.4]}"#);
        let mut seen = Vec::new();
        for seed in 0..50 {
            let mut c = config.build(&mut stream_rng(seed, 0));
            let s = c.sample(3.0);
            let speed = s.velocity.norm();
            let direction = s.velocity.y.atan2(s.velocity.x);
            assert!((0.5..=1.5 + 1e-12).contains(&speed), "{speed}");
            assert!(
                (0.2 - 1e-12..=0.4 + 1e-12).contains(&direction),
                "{direction}"
            );
            assert_eq!(s.acceleration, Vector2::zeros());
            assert_eq!(c.sample(7.0), s);
            seen.push(speed);
        }
        assert!(seen.iter().any(|&v| v < 0.8) && seen.iter().any(|&v| v > 1.2));
    }

    #[test]
    fn the_rate_of_the_sines_is_their_derivative() {
        let mut c = parse(
            r#"{"kind": "sines", "count": 3, "amplitude": [0.1, 0.3], "frequency": [0.1, 2]}"#,
        )
        .build(&mut stream_rng(4, 2));
        let h = 1e-6;
        for t in [0.0, 0.37, 5.2] {
            let (before, here, after) = (c.sample(t - h), c.sample(t), c.sample(t + h));
            let fd = (after.velocity - before.velocity) / (2.0 * h);
            assert!(
                (fd - here.acceleration).norm() <= 1e-6,
                "{fd} {}",
                here.acceleration
            );
            assert!(here.velocity.amax() <= 0.9);
        }
        assert!(c.is_smooth());
    }

    #[test]
    fn gusts_have_their_standard_deviation_and_drift_back() {
        let mut c = parse(r#"{"kind": "ornstein_uhlenbeck", "sigma": [0.3, 0.1], "tau_c": 0.5}"#)
            .build(&mut stream_rng(9, 0));
        assert!(!c.is_smooth());
        let n = 200_000;
        let (mut sq, mut drift_corr) = (Vector2::zeros(), 0.0);
        for k in 1..=n {
            let s = c.sample(k as f64 * 0.01);
            sq += s.velocity.component_mul(&s.velocity);
            // The rate is the drift −u/τc: it always points back to zero.
            drift_corr += s.velocity.dot(&s.acceleration);
            assert_eq!(s.acceleration, -s.velocity / 0.5);
        }
        let sd = (sq / n as f64).map(f64::sqrt);
        assert!(
            (sd.x / 0.3 - 1.0).abs() < 0.05 && (sd.y / 0.1 - 1.0).abs() < 0.05,
            "{sd}"
        );
        assert!(drift_corr < 0.0);
    }

    #[test]
    fn a_current_changes_neither_the_reference_nor_the_disturbance() {
        let still = ScenarioConfig::random_tracking();
        let mut flowing = still.clone();
        flowing.current = parse(
            r#"{"kind": "sum", "terms": [{"kind": "constant"}, {"kind": "ornstein_uhlenbeck", "sigma": [0.2, 0.2]}]}"#,
        );
        let mut a = Scenario::new(&still, 20.0, &mut stream_rng(3, 1)).unwrap();
        let mut b = Scenario::new(&flowing, 20.0, &mut stream_rng(3, 1)).unwrap();
        let mut b2 = Scenario::new(&flowing, 20.0, &mut stream_rng(3, 1)).unwrap();
        let mut c = Scenario::new(&flowing, 20.0, &mut stream_rng(4, 1)).unwrap();
        let (mut moved, mut differs) = (false, false);
        for k in 0..2000 {
            let t = k as f64 * 0.01;
            assert_eq!(a.sample_reference(t), b.sample_reference(t));
            assert_eq!(a.sample_disturbance(t), b.sample_disturbance(t));
            assert_eq!(a.sample_current(t), CurrentSample::default());
            let (u, u2, u3) = (
                b.sample_current(t),
                b2.sample_current(t),
                c.sample_current(t),
            );
            assert_eq!(u, u2);
            moved |= u.velocity.norm() > 0.0;
            differs |= u != u3;
        }
        assert!(moved && differs);
    }

    #[test]
    fn json_round_trip() {
        let config = ScenarioConfig {
            current: parse(r#"{"kind": "sines", "count": 2}"#),
            ..ScenarioConfig::paper()
        };
        let json = serde_json::to_string(&config).unwrap();
        assert_eq!(
            serde_json::from_str::<ScenarioConfig>(&json).unwrap(),
            config
        );
        let err = Scenario::new(
            &ScenarioConfig {
                current: parse(
                    r#"{"kind": "sum", "terms": [{"kind": "constant", "speed": [0, 9]}]}"#,
                ),
                ..ScenarioConfig::paper()
            },
            1.0,
            &mut stream_rng(0, 0),
        )
        .unwrap_err();
        assert!(
            err.to_string().contains("`current.terms[0].speed[1]` = 9"),
            "{err}"
        );
    }
}
