//! Sums of sinusoids per joint, `x_j(t) = o_j + Σ_k a_jk sin(ω_jk t + φ_jk)`,
//! shared by the multi-sine reference, the sine disturbance and the slow bias.

use std::ops::{Add, Mul, Sub};

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::range::UniformRange;
use crate::rng::{uniform, ScenarioRng};

/// One sinusoid per joint: amplitude `a`, angular frequency `ω` (rad/s), phase `φ`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct SineTerm {
    /// Amplitude `a` per joint.
    pub amp: [f64; 2],
    /// Angular frequency `ω = 2π f` per joint (rad/s).
    pub omega: [f64; 2],
    /// Phase `φ` per joint (rad).
    pub phase: [f64; 2],
}

/// `offset + Σ_k a_k sin(ω_k t + φ_k)` per joint, with its exact derivatives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SineSum {
    pub(crate) offset: [f64; 2],
    pub(crate) terms: Vec<SineTerm>,
}

/// The random draws of one [`SineSum`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct SineDraw {
    /// Number of sinusoids per joint.
    pub count: usize,
    /// Amplitude range.
    pub amplitude: UniformRange,
    /// Frequency range (Hz).
    pub frequency: UniformRange,
    /// Phase range (rad).
    pub phase: UniformRange,
    /// Offset range; `None` for no offset (nothing drawn).
    pub offset: Option<UniformRange>,
}

impl SineSum {
    /// Draws a sum: per joint the offset (if any), then per sinusoid and joint
    /// amplitude, frequency and phase, in that order.
    pub(crate) fn draw(spec: &SineDraw, rng: &mut ScenarioRng) -> Self {
        let mut offset = [0.0; 2];
        if let Some(range) = spec.offset {
            for o in &mut offset {
                *o = uniform(rng, range);
            }
        }
        let terms = (0..spec.count)
            .map(|_| {
                let mut term = SineTerm {
                    amp: [0.0; 2],
                    omega: [0.0; 2],
                    phase: [0.0; 2],
                };
                for j in 0..2 {
                    term.amp[j] = uniform(rng, spec.amplitude);
                    term.omega[j] = std::f64::consts::TAU * uniform(rng, spec.frequency);
                    term.phase[j] = uniform(rng, spec.phase);
                }
                term
            })
            .collect();
        Self { offset, terms }
    }

    /// Scales the amplitudes of joint `j` by `factor` (the offset is kept).
    pub(crate) fn scale_joint(&mut self, j: usize, factor: f64) {
        for term in &mut self.terms {
            term.amp[j] *= factor;
        }
    }

    /// The offset of joint `j`.
    pub(crate) fn offset(&self, j: usize) -> f64 {
        self.offset[j]
    }

    /// Triangle-inequality bounds of joint `j`: `(Σ|a|, Σ|a|ω, Σ|a|ω²)`, so
    /// that `|x - o| ≤ Σ|a|`, `|ẋ| ≤ Σ|a|ω`, `|ẍ| ≤ Σ|a|ω²` for all t.
    pub(crate) fn bounds(&self, j: usize) -> (f64, f64, f64) {
        self.terms.iter().fold((0.0, 0.0, 0.0), |(x, v, a), term| {
            let amp = term.amp[j].abs();
            let w = term.omega[j];
            (x + amp, v + amp * w, a + amp * w * w)
        })
    }

    /// The value at `t`.
    #[inline]
    pub fn value(&self, t: f64) -> Vector2<f64> {
        let mut x = self.offset;
        for term in &self.terms {
            for (j, xj) in x.iter_mut().enumerate() {
                *xj += term.amp[j] * (term.omega[j] * t + term.phase[j]).sin();
            }
        }
        Vector2::from(x)
    }

    /// The value and its first two time derivatives at `t`.
    #[inline]
    pub fn value_and_derivatives(&self, t: f64) -> [Vector2<f64>; 3] {
        let mut x = self.offset;
        let mut v = [0.0; 2];
        let mut a = [0.0; 2];
        for term in &self.terms {
            for j in 0..2 {
                let (s, c) = (term.omega[j] * t + term.phase[j]).sin_cos();
                let w = term.omega[j];
                let amp = term.amp[j];
                x[j] += amp * s;
                v[j] += amp * w * c;
                a[j] -= amp * w * w * s;
            }
        }
        [Vector2::from(x), Vector2::from(v), Vector2::from(a)]
    }
}

/// Steps between exact re-evaluations of a [`SineOscillator`]'s phasors.
const RESYNC: u32 = 256;

/// A [`SineSum`] sampled at non-decreasing times (a disturbance).
///
/// At a fixed time step `Δ` the phasor `(sin, cos)` of each sinusoid is
/// advanced by the rotation through `ω Δ` (four multiplications) instead of
/// a fresh `sin`; it is recomputed exactly every 256 steps, whenever the step
/// changes by more than one part in 10⁹, and for any irregular time. The
/// value then differs from [`SineSum::value`] by round-off (~1e-12 N·m).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SineOscillator {
    pub(crate) sum: SineSum,
    /// Per sinusoid and joint: `[sin, cos]` of the phase at `t`.
    pub(crate) phasors: Vec<[[f64; 2]; 2]>,
    /// Per sinusoid and joint: `[sin, cos]` of `ω dt`.
    pub(crate) rotations: Vec<[[f64; 2]; 2]>,
    /// Time of the current value.
    pub(crate) t: f64,
    /// Step the rotations were computed for.
    pub(crate) dt: f64,
    /// Value at `t`.
    pub(crate) value: Vector2<f64>,
    /// Rotations since the last exact evaluation.
    pub(crate) since_sync: u32,
    /// Whether `t`, `value` and the phasors hold a sample.
    pub(crate) synced: bool,
}

impl SineOscillator {
    /// An oscillator for `sum`, not yet sampled.
    pub(crate) fn new(sum: SineSum) -> Self {
        let n = sum.terms.len();
        Self {
            sum,
            phasors: vec![[[0.0; 2]; 2]; n],
            rotations: vec![[[0.0; 2]; 2]; n],
            t: f64::NAN,
            dt: f64::NAN,
            value: Vector2::zeros(),
            since_sync: 0,
            synced: false,
        }
    }

    /// The sum this oscillator samples.
    pub fn sum(&self) -> &SineSum {
        &self.sum
    }

    /// Whether the value at `t` is one rotation of the phasors: `t` one
    /// more step of the step the rotations hold, within the resync count.
    #[inline(always)]
    pub(crate) fn rotates_to(&self, t: f64) -> bool {
        let dt = t - self.t;
        self.synced
            && dt > 0.0
            && (dt - self.dt).abs() <= 1e-9 * self.dt
            && self.since_sync < RESYNC
    }

    /// The value at `t`.
    #[inline]
    pub fn sample(&mut self, t: f64) -> Vector2<f64> {
        if self.synced && t == self.t {
            return self.value;
        }
        let mut x = self.sum.offset;
        if self.rotates_to(t) {
            for (term, (ph, rot)) in self
                .sum
                .terms
                .iter()
                .zip(self.phasors.iter_mut().zip(&self.rotations))
            {
                for j in 0..2 {
                    x[j] = rotate(&mut ph[j], rot[j], term.amp[j], x[j]);
                }
            }
            self.since_sync += 1;
        } else {
            let dt = t - self.t;
            let same_step = (dt - self.dt).abs() <= 1e-9 * self.dt;
            if self.synced && dt > 0.0 && !same_step {
                self.dt = dt;
                for (term, rot) in self.sum.terms.iter().zip(&mut self.rotations) {
                    for (r, omega) in rot.iter_mut().zip(term.omega) {
                        let (s, c) = (omega * dt).sin_cos();
                        *r = [s, c];
                    }
                }
            }
            for (term, ph) in self.sum.terms.iter().zip(&mut self.phasors) {
                for j in 0..2 {
                    let (s, c) = (term.omega[j] * t + term.phase[j]).sin_cos();
                    ph[j] = [s, c];
                    x[j] += term.amp[j] * s;
                }
            }
            self.since_sync = 0;
        }
        self.synced = true;
        self.t = t;
        self.value = Vector2::from(x);
        self.value
    }
}

/// Advances `phasor` (`[sin, cos]` of a phase) by `rotation` (`[sin, cos]`
/// of one step's angle) and returns `x + amp · sin` of the new phase: one
/// sinusoid's step, for one value or for lanes of them.
#[inline(always)]
pub(crate) fn rotate<T>(phasor: &mut [T; 2], rotation: [T; 2], amp: T, x: T) -> T
where
    T: Copy + Add<Output = T> + Sub<Output = T> + Mul<Output = T>,
{
    let [s, c] = *phasor;
    let [sr, cr] = rotation;
    let s1 = s * cr + c * sr;
    *phasor = [s1, c * cr - s * sr];
    x + amp * s1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream_rng;

    fn spec() -> SineDraw {
        SineDraw {
            count: 3,
            amplitude: UniformRange::new(0.5, 1.0),
            frequency: UniformRange::new(0.1, 1.0),
            phase: UniformRange::new(0.0, std::f64::consts::TAU),
            offset: Some(UniformRange::new(-1.0, 1.0)),
        }
    }

    #[test]
    fn value_is_the_formula() {
        let s = SineSum::draw(&spec(), &mut stream_rng(3, 0));
        assert_eq!(s.terms.len(), 3);
        for &t in &[0.0, 0.37, 5.0, 123.4] {
            let x = s.value(t);
            for j in 0..2 {
                let want = s.offset[j]
                    + s.terms
                        .iter()
                        .map(|k| k.amp[j] * (k.omega[j] * t + k.phase[j]).sin())
                        .sum::<f64>();
                assert!((x[j] - want).abs() < 1e-12);
                assert_eq!(s.value_and_derivatives(t)[0][j], x[j]);
            }
        }
    }

    #[test]
    fn bounds_hold_and_scale() {
        let mut s = SineSum::draw(&spec(), &mut stream_rng(4, 0));
        let (x0, v0, a0) = s.bounds(1);
        s.scale_joint(1, 0.5);
        let (x1, v1, a1) = s.bounds(1);
        assert!((x1 - 0.5 * x0).abs() < 1e-12);
        assert!((v1 - 0.5 * v0).abs() < 1e-12);
        assert!((a1 - 0.5 * a0).abs() < 1e-12);
        for i in 0..2000 {
            let [x, v, a] = s.value_and_derivatives(i as f64 * 0.01);
            assert!((x[1] - s.offset(1)).abs() <= x1 + 1e-12);
            assert!(v[1].abs() <= v1 + 1e-12);
            assert!(a[1].abs() <= a1 + 1e-12);
        }
    }

    #[test]
    fn oscillator_tracks_the_formula() {
        let sum = SineSum::draw(&spec(), &mut stream_rng(5, 0));
        let mut osc = SineOscillator::new(sum.clone());
        // Fixed ticks, a change of tick, a repeated time, an irregular jump
        // and RK4-like half steps.
        let mut ts: Vec<f64> = (0..3000).map(|i| i as f64 * 1e-3).collect();
        ts.extend((0..3000).map(|i| 3.0 + i as f64 * 2.5e-4));
        ts.extend([3.75, 3.75, 10.0, 10.3]);
        ts.extend((0..2000).flat_map(|i| {
            let t = 11.0 + i as f64 * 1e-3;
            [t, t + 5e-4, t + 5e-4]
        }));
        let mut max_err: f64 = 0.0;
        for &t in &ts {
            max_err = max_err.max((osc.sample(t) - sum.value(t)).amax());
        }
        assert!(max_err < 1e-11, "{max_err}");
        assert_eq!(osc.sample(10.3), osc.sample(10.3));
        assert!(osc.sum().bounds(0).0 > 0.0);
    }
}
