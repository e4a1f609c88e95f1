//! A scenario: one reference trajectory and one disturbance, drawn together.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::current::{CurrentConfig, CurrentSample, CurrentSignal};
use crate::disturbance::{
    Disturbance, DisturbanceConfig, ImpulsesConfig, NoiseGenerator, OrnsteinUhlenbeckConfig,
    SinesConfig,
};
use crate::error::Result;
use crate::range::UniformRange;
use crate::reference::{RandomSplineConfig, Reference, ReferenceConfig};
use crate::rng::{child_rng, ScenarioRng};
use crate::sample::RefSample;

/// What an episode tracks and what disturbs it. The `Default` is
/// [`ScenarioConfig::paper`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioConfig {
    /// The reference trajectory `θd(t)`.
    pub reference: ReferenceConfig,
    /// The disturbance torque `d_w(t)`.
    pub disturbance: DisturbanceConfig,
    /// The ocean current `u_c(t)`; still water by default.
    pub current: CurrentConfig,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self::paper()
    }
}

impl ScenarioConfig {
    /// The paper's scenario: `θd = [sin t, sin t]`,
    /// `d_w = [sin(0.2π t), sin(0.4π t)]`.
    pub fn paper() -> Self {
        Self {
            reference: ReferenceConfig::Paper {},
            disturbance: DisturbanceConfig::Paper {},
            current: CurrentConfig::default(),
        }
    }

    /// Random tracking: a random C² spline reference (`|θd| ≤ 1.2` rad,
    /// `|θ̇d| ≤ 2` rad/s, `|θ̈d| ≤ 5` rad/s²) under three sinusoids per joint
    /// (0.2–1 N·m, 0.05–1 Hz), Ornstein–Uhlenbeck noise (σ = 0.5 N·m,
    /// τc = 0.2 s) and occasional contact loads (0.1 events/s, ±3 N·m, pulses
    /// of 20–200 ms, one in five a step). Within reach of the FTESO-GFTSMC
    /// baseline at `|τ| ≤ 50` N·m.
    pub fn random_tracking() -> Self {
        Self {
            reference: ReferenceConfig::RandomSpline(RandomSplineConfig::default()),
            disturbance: DisturbanceConfig::Sum {
                terms: vec![
                    DisturbanceConfig::Sines(SinesConfig {
                        count: 3,
                        amplitude: UniformRange::new(0.2, 1.0),
                        frequency: UniformRange::new(0.05, 1.0),
                        phase: UniformRange::new(0.0, std::f64::consts::TAU),
                    }),
                    DisturbanceConfig::OrnsteinUhlenbeck(OrnsteinUhlenbeckConfig {
                        sigma: [0.5, 0.5],
                        tau_c: 0.2,
                        generator: NoiseGenerator::default(),
                    }),
                    DisturbanceConfig::Impulses(ImpulsesConfig {
                        rate: 0.1,
                        amplitude: UniformRange::new(-3.0, 3.0),
                        pulse_duration: UniformRange::new(0.02, 0.2),
                        step_probability: 0.2,
                    }),
                ],
            },
            current: CurrentConfig::default(),
        }
    }

    /// This config with every Ornstein–Uhlenbeck term of its disturbance and
    /// current drawing from `generator`.
    pub fn with_noise_generator(mut self, generator: NoiseGenerator) -> Self {
        self.disturbance.set_noise_generator(generator);
        self.current.set_noise_generator(generator);
        self
    }

    /// Checks every part; errors name the field as `reference.…`,
    /// `disturbance.…` or `current.…`.
    pub fn validate(&self) -> Result<()> {
        self.reference.validate_at("reference")?;
        self.disturbance.validate_at("disturbance")?;
        self.current.validate_at("current")
    }
}

/// A built scenario: sample the reference at any time, the disturbance at
/// non-decreasing times.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Scenario {
    /// The reference trajectory.
    pub reference: Reference,
    /// The disturbance torque.
    pub disturbance: Disturbance,
    /// The ocean current.
    pub current: CurrentSignal,
}

impl Scenario {
    /// Validates `config` and draws a scenario over `[0, duration]` s.
    ///
    /// The reference, the disturbance and the current each draw from their
    /// own generator derived from `rng` (in that order), so changing one part
    /// of the config does not change the realisation of the others. Still
    /// water draws nothing, so a config without a current gives the same
    /// scenarios as before currents existed.
    pub fn new(config: &ScenarioConfig, duration: f64, rng: &mut ScenarioRng) -> Result<Self> {
        config.validate()?;
        let mut reference_rng = child_rng(rng);
        let mut disturbance_rng = child_rng(rng);
        let current = if config.current.is_none() {
            CurrentSignal::Still
        } else {
            config.current.build(&mut child_rng(rng))
        };
        Ok(Self {
            reference: config.reference.build(duration, &mut reference_rng)?,
            disturbance: config.disturbance.build(duration, &mut disturbance_rng)?,
            current,
        })
    }

    /// The current's velocity and rate at `t` (non-decreasing from call to call).
    #[inline]
    pub fn sample_current(&mut self, t: f64) -> CurrentSample {
        self.current.sample(t)
    }

    /// `θd`, `θ̇d`, `θ̈d` at `t`.
    #[inline]
    pub fn sample_reference(&self, t: f64) -> RefSample {
        self.reference.sample(t)
    }

    /// Number of impulse events of the disturbance with onset in
    /// `(after, until]` ([`Disturbance::onsets_in`]).
    #[inline]
    pub fn impulse_onsets(&self, after: f64, until: f64) -> u32 {
        self.disturbance.onsets_in(after, until)
    }

    /// The disturbance torque at `t` (non-decreasing from call to call).
    #[inline]
    pub fn sample_disturbance(&mut self, t: f64) -> Vector2<f64> {
        self.disturbance.sample(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream_rng;

    #[test]
    fn the_noise_generator_is_set_in_every_term() {
        let ou = OrnsteinUhlenbeckConfig::default();
        let config = ScenarioConfig {
            current: CurrentConfig::Sum {
                terms: vec![CurrentConfig::None {}, CurrentConfig::OrnsteinUhlenbeck(ou)],
            },
            ..ScenarioConfig::random_tracking()
        }
        .with_noise_generator(NoiseGenerator::Chacha8);
        let text = serde_json::to_string(&config).unwrap();
        // The disturbance's noise and the current's gusts; nothing else changed.
        assert_eq!(
            text.matches(r#""generator":"chacha8""#).count(),
            2,
            "{text}"
        );
        assert!(!text.contains("splitmix"), "{text}");
        let back = config.with_noise_generator(NoiseGenerator::Splitmix);
        assert_eq!(back.reference, ScenarioConfig::random_tracking().reference);
        assert_eq!(
            back.disturbance,
            ScenarioConfig::random_tracking().disturbance
        );
    }

    #[test]
    fn default_is_the_paper() {
        let mut s = Scenario::new(&ScenarioConfig::default(), 10.0, &mut stream_rng(0, 0)).unwrap();
        let t: f64 = 1.3;
        assert_eq!(
            s.sample_reference(t).theta_d,
            Vector2::new(t.sin(), t.sin())
        );
        let pi = std::f64::consts::PI;
        assert_eq!(
            s.sample_disturbance(t),
            Vector2::new((0.2 * pi * t).sin(), (0.4 * pi * t).sin())
        );
    }

    fn rollout(config: &ScenarioConfig, seed: u64, stream: u64) -> Vec<(RefSample, Vector2<f64>)> {
        let mut s = Scenario::new(config, 30.0, &mut stream_rng(seed, stream)).unwrap();
        (0..3000)
            .map(|i| {
                let t = i as f64 * 0.01;
                (s.sample_reference(t), s.sample_disturbance(t))
            })
            .collect()
    }

    #[test]
    fn random_tracking_reproduces_and_varies() {
        let c = ScenarioConfig::random_tracking();
        assert_eq!(rollout(&c, 1, 0), rollout(&c, 1, 0));
        assert_ne!(rollout(&c, 1, 0), rollout(&c, 1, 1));
        assert_ne!(rollout(&c, 1, 0), rollout(&c, 2, 0));
        // Moderate magnitudes: a few N·m.
        let peak = rollout(&c, 1, 0)
            .iter()
            .map(|(_, d)| d.amax())
            .fold(0.0, f64::max);
        assert!(peak > 0.3 && peak < 15.0, "{peak}");
    }

    #[test]
    fn parts_draw_from_their_own_streams() {
        let a = ScenarioConfig::random_tracking();
        let mut b = a.clone();
        b.reference = ReferenceConfig::Paper {};
        let (ra, rb) = (rollout(&a, 5, 0), rollout(&b, 5, 0));
        assert!(ra.iter().zip(&rb).all(|(x, y)| x.1 == y.1));
        assert!(ra.iter().zip(&rb).any(|(x, y)| x.0 != y.0));
    }

    /// Per joint: the mean and variance of the disturbance and the variance
    /// of its 10 ms increments, over `seeds` rollouts of `config`.
    fn disturbance_moments(config: &ScenarioConfig, seeds: u64) -> [[f64; 3]; 2] {
        let (mut sum, mut square, mut step) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let (mut n, mut steps) = (0.0, 0.0);
        for seed in 0..seeds {
            let d: Vec<Vector2<f64>> = rollout(config, seed, 0).iter().map(|x| x.1).collect();
            for j in 0..2 {
                sum[j] += d.iter().map(|x| x[j]).sum::<f64>();
                square[j] += d.iter().map(|x| x[j] * x[j]).sum::<f64>();
                step[j] += d
                    .windows(2)
                    .map(|w| (w[1][j] - w[0][j]).powi(2))
                    .sum::<f64>();
            }
            n += d.len() as f64;
            steps += (d.len() - 1) as f64;
        }
        [0, 1].map(|j| {
            let mean = sum[j] / n;
            [mean, square[j] / n - mean * mean, step[j] / steps]
        })
    }

    #[test]
    fn the_generators_give_the_tracking_scenarios_the_same_moments() {
        // The same seeds under either noise generator: the same references,
        // other noise, and the same distribution of the disturbance. Its
        // variance is about 1.7–1.9 N·m², of which the noise's is 0.25 (the
        // rest the sines' and the contact loads'); the variance of its 10 ms
        // increments (~0.031) is 79 % the noise's (2σ²(1 − e^(−dt/τc))), so a
        // noise σ off by 1 % would move it by about 1.6 %.
        let chacha =
            ScenarioConfig::random_tracking().with_noise_generator(NoiseGenerator::Chacha8);
        let splitmix = chacha
            .clone()
            .with_noise_generator(NoiseGenerator::Splitmix);
        let (a, b) = (rollout(&chacha, 7, 0), rollout(&splitmix, 7, 0));
        assert!(a.iter().zip(&b).all(|(x, y)| x.0 == y.0), "the references");
        assert!(a.iter().zip(&b).all(|(x, y)| x.1 != y.1), "the noise");
        let (a, b) = (
            disturbance_moments(&chacha, 200),
            disturbance_moments(&splitmix, 200),
        );
        for j in 0..2 {
            let [(mean_a, mean_b), (var_a, var_b), (step_a, step_b)] =
                [0, 1, 2].map(|k| (a[j][k], b[j][k]));
            assert!(
                (mean_a - mean_b).abs() < 0.02,
                "{j}: means {mean_a} {mean_b}"
            );
            assert!(
                (var_a / var_b - 1.0).abs() < 0.005,
                "{j}: variances {var_a} {var_b}"
            );
            assert!(
                (step_a / step_b - 1.0).abs() < 0.01,
                "{j}: increments {step_a} {step_b}"
            );
        }
    }

    #[test]
    fn json_round_trip_and_errors() {
        for c in [ScenarioConfig::paper(), ScenarioConfig::random_tracking()] {
            let json = serde_json::to_string_pretty(&c).unwrap();
            assert_eq!(serde_json::from_str::<ScenarioConfig>(&json).unwrap(), c);
        }
        assert_eq!(
            serde_json::from_str::<ScenarioConfig>("{}").unwrap(),
            ScenarioConfig::paper()
        );
        assert!(serde_json::from_str::<ScenarioConfig>(
            r#"{"reference": {"kind": "paper"}, "seed": 1}"#
        )
        .is_err());
        let bad: ScenarioConfig = serde_json::from_str(
            r#"{"disturbance": {"kind": "sum", "terms": [{"kind": "impulses", "rate": -1}]}}"#,
        )
        .unwrap();
        let err = Scenario::new(&bad, 1.0, &mut stream_rng(0, 0)).unwrap_err();
        assert_eq!(
            err.to_string(),
            "invalid scenario parameter `disturbance.terms[0].rate` = -1: must be non-negative"
        );
    }
}
