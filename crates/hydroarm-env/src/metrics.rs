//! Closed-loop metrics (MODEL.md §7).
//!
//! Samples are the control ticks in `[t0, T]`, observer estimates taken
//! before their update at that tick. Per joint: mean, RMS and max of
//! `|θd − θ|` and of the observer errors `x̂1 − θ`, `x̂2 − θ̇`, `x̂3 − x3`;
//! peak `|τ|`, RMS `τ`, control energy `∫ |τ θ̇| dt` and the chattering index
//! `RMS(Δτ / dt_ctrl)` over consecutive samples.

use serde::{Deserialize, Serialize};

/// Mean, RMS and max of `|x|` over the samples.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct AbsStats {
    sum_abs: [f64; 2],
    sum_sq: [f64; 2],
    max_abs: [f64; 2],
}

impl AbsStats {
    #[inline]
    fn add(&mut self, x: [f64; 2]) {
        for j in 0..2 {
            let a = x[j].abs();
            self.sum_abs[j] += a;
            self.sum_sq[j] += a * a;
            self.max_abs[j] = self.max_abs[j].max(a);
        }
    }

    fn mean(&self, n: f64) -> [f64; 2] {
        self.sum_abs.map(|s| s / n)
    }

    fn rms(&self, n: f64) -> [f64; 2] {
        self.sum_sq.map(|s| (s / n).sqrt())
    }
}

/// One tick's sample for the metrics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Tracking error `θd − θ`.
    pub tracking: [f64; 2],
    /// `x̂1 − θ`.
    pub observer_angle: [f64; 2],
    /// `x̂2 − θ̇`.
    pub observer_velocity: [f64; 2],
    /// `x̂3 − x3`.
    pub observer_disturbance: [f64; 2],
    /// Applied torque `τ`.
    pub tau: [f64; 2],
    /// Joint rates `θ̇`.
    pub theta_dot: [f64; 2],
}

/// Running sums of the metrics of one episode or run; allocation-free.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MetricsAccumulator {
    count: u64,
    pairs: u64,
    tracking: AbsStats,
    observer_angle: AbsStats,
    observer_velocity: AbsStats,
    observer_disturbance: AbsStats,
    torque: AbsStats,
    energy: [f64; 2],
    chatter_sq: [f64; 2],
    last_tau: Option<[f64; 2]>,
    dt: f64,
}

impl MetricsAccumulator {
    /// Adds one control tick of length `dt`.
    #[inline]
    pub fn add(&mut self, s: &Sample, dt: f64) {
        self.count += 1;
        self.tracking.add(s.tracking);
        self.observer_angle.add(s.observer_angle);
        self.observer_velocity.add(s.observer_velocity);
        self.observer_disturbance.add(s.observer_disturbance);
        self.torque.add(s.tau);
        for j in 0..2 {
            self.energy[j] += (s.tau[j] * s.theta_dot[j]).abs() * dt;
        }
        if let Some(last) = self.last_tau {
            // Σ (Δτ)², divided by dt² once in `finish`.
            self.pairs += 1;
            for j in 0..2 {
                let step = s.tau[j] - last[j];
                self.chatter_sq[j] += step * step;
            }
        }
        self.dt = dt;
        self.last_tau = Some(s.tau);
    }

    /// Number of samples so far.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The metrics of the samples so far (zeros if there are none).
    pub fn finish(&self) -> Metrics {
        let n = self.count.max(1) as f64;
        let pairs = self.pairs.max(1) as f64;
        let (t, a, v, d) = (
            &self.tracking,
            &self.observer_angle,
            &self.observer_velocity,
            &self.observer_disturbance,
        );
        Metrics {
            samples: self.count,
            tracking_mean_abs: t.mean(n),
            tracking_rms: t.rms(n),
            tracking_max: t.max_abs,
            observer_angle_mean_abs: a.mean(n),
            observer_angle_rms: a.rms(n),
            observer_angle_max: a.max_abs,
            observer_velocity_mean_abs: v.mean(n),
            observer_velocity_rms: v.rms(n),
            observer_velocity_max: v.max_abs,
            observer_disturbance_mean_abs: d.mean(n),
            observer_disturbance_rms: d.rms(n),
            observer_disturbance_max: d.max_abs,
            peak_torque: self.torque.max_abs,
            rms_torque: self.torque.rms(n),
            energy: self.energy,
            chattering: self
                .chatter_sq
                .map(|s| (s / pairs).sqrt() / self.dt.max(f64::MIN_POSITIVE)),
        }
    }
}

/// The metrics of MODEL.md §7, each per joint.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Metrics {
    /// Number of samples (control ticks).
    pub samples: u64,
    /// Mean `|θd − θ|` (rad); the paper's Table 4 figure at `t0 = 0`.
    pub tracking_mean_abs: [f64; 2],
    /// RMS of `θd − θ` (rad).
    pub tracking_rms: [f64; 2],
    /// Max `|θd − θ|` (rad).
    pub tracking_max: [f64; 2],
    /// Mean `|x̂1 − θ|` (rad).
    pub observer_angle_mean_abs: [f64; 2],
    /// RMS of `x̂1 − θ` (rad).
    pub observer_angle_rms: [f64; 2],
    /// Max `|x̂1 − θ|` (rad).
    pub observer_angle_max: [f64; 2],
    /// Mean `|x̂2 − θ̇|` (rad/s).
    pub observer_velocity_mean_abs: [f64; 2],
    /// RMS of `x̂2 − θ̇` (rad/s).
    pub observer_velocity_rms: [f64; 2],
    /// Max `|x̂2 − θ̇|` (rad/s).
    pub observer_velocity_max: [f64; 2],
    /// Mean `|x̂3 − x3|` (rad/s²).
    pub observer_disturbance_mean_abs: [f64; 2],
    /// RMS of `x̂3 − x3` (rad/s²).
    pub observer_disturbance_rms: [f64; 2],
    /// Max `|x̂3 − x3|` (rad/s²).
    pub observer_disturbance_max: [f64; 2],
    /// Peak `|τ|` (N·m).
    pub peak_torque: [f64; 2],
    /// RMS of `τ` (N·m).
    pub rms_torque: [f64; 2],
    /// Control energy `∫ |τ θ̇| dt` (J).
    pub energy: [f64; 2],
    /// Chattering index: RMS of `Δτ / dt_ctrl` (N·m/s).
    pub chattering: [f64; 2],
}

impl Metrics {
    /// Every per-joint metric by name, in a fixed order.
    pub fn entries(&self) -> [(&'static str, [f64; 2]); 16] {
        [
            ("tracking_mean_abs", self.tracking_mean_abs),
            ("tracking_rms", self.tracking_rms),
            ("tracking_max", self.tracking_max),
            ("observer_angle_mean_abs", self.observer_angle_mean_abs),
            ("observer_angle_rms", self.observer_angle_rms),
            ("observer_angle_max", self.observer_angle_max),
            (
                "observer_velocity_mean_abs",
                self.observer_velocity_mean_abs,
            ),
            ("observer_velocity_rms", self.observer_velocity_rms),
            ("observer_velocity_max", self.observer_velocity_max),
            (
                "observer_disturbance_mean_abs",
                self.observer_disturbance_mean_abs,
            ),
            ("observer_disturbance_rms", self.observer_disturbance_rms),
            ("observer_disturbance_max", self.observer_disturbance_max),
            ("peak_torque", self.peak_torque),
            ("rms_torque", self.rms_torque),
            ("energy", self.energy),
            ("chattering", self.chattering),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_of_a_known_sequence() {
        let mut acc = MetricsAccumulator::default();
        let taus = [[1.0, -2.0], [3.0, 2.0], [-1.0, 0.0]];
        for (k, tau) in taus.iter().enumerate() {
            let e = [k as f64, -(k as f64) * 2.0];
            acc.add(
                &Sample {
                    tracking: e,
                    tau: *tau,
                    theta_dot: [1.0, 0.5],
                    ..Default::default()
                },
                0.5,
            );
        }
        let m = acc.finish();
        assert_eq!(m.samples, 3);
        assert_eq!(m.tracking_mean_abs, [1.0, 2.0]);
        assert!((m.tracking_rms[0] - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert_eq!(m.tracking_max, [2.0, 4.0]);
        assert_eq!(m.peak_torque, [3.0, 2.0]);
        assert_eq!(m.energy, [(1.0 + 3.0 + 1.0) * 0.5, (1.0 + 1.0 + 0.0) * 0.5]);
        // Δτ/dt: joint 0: 4, −8 → RMS sqrt((16+64)/2) ; joint 1: 8, −4.
        assert!((m.chattering[0] - 40f64.sqrt()).abs() < 1e-12);
        assert!((m.chattering[1] - 40f64.sqrt()).abs() < 1e-12);
    }
}
