//! Closed-loop metrics (docs/model.md §13).
//!
//! Samples are the control ticks in `[t0, T]`, observer estimates taken
//! before their update at that tick. Per joint: mean, RMS and max of
//! `|θd − θ|` and of the observer errors `x̂1 − θ`, `x̂2 − θ̇`, `x̂3 − x3`;
//! peak `|τ|`, RMS `τ`, control energy `∫ |τ θ̇| dt` and the chattering index
//! `RMS(Δτ / dt_ctrl)` over consecutive samples; the disturbance recovery
//! time of [`crate::recovery`].

use hydroarm_numerics::{Lanes, Mask, Pair};
use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

use crate::recovery::{RecoveryLanes, RecoveryRule};

/// Mean, RMS and max of `|x|` over the samples, per lane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct AbsStats<const L: usize> {
    sum_abs: Pair<L>,
    sum_sq: Pair<L>,
    max_abs: Pair<L>,
}

impl<const L: usize> Default for AbsStats<L> {
    fn default() -> Self {
        Self {
            sum_abs: [Lanes::splat(0.0); 2],
            sum_sq: [Lanes::splat(0.0); 2],
            max_abs: [Lanes::splat(0.0); 2],
        }
    }
}

impl<const L: usize> AbsStats<L> {
    /// Adds `x` in the lanes of `on`. A lane not in `on` adds `+0` to each
    /// sum and to the maximum, which leaves their bits as they were (every
    /// one is `+0` or more), so one select per value serves all three.
    #[inline(always)]
    fn add(&mut self, x: &Pair<L>, on: Mask<L>) {
        for j in 0..2 {
            let a = on.select(x[j].abs(), Lanes::splat(0.0));
            self.sum_abs[j] = self.sum_abs[j] + a;
            self.sum_sq[j] = self.sum_sq[j] + a * a;
            // `f64::max` of values of at least `+0`, by one comparison: a
            // NaN `a` compares false and keeps the maximum, as `f64::max` does.
            self.max_abs[j] = a.gt(self.max_abs[j]).select(a, self.max_abs[j]);
        }
    }

    fn copy_lane<const M: usize>(&mut self, l: usize, from: &AbsStats<M>, k: usize) {
        for j in 0..2 {
            self.sum_abs[j].0[l] = from.sum_abs[j].0[k];
            self.sum_sq[j].0[l] = from.sum_sq[j].0[k];
            self.max_abs[j].0[l] = from.max_abs[j].0[k];
        }
    }

    fn mean(&self, n: f64) -> [f64; 2] {
        [self.sum_abs[0].0[0] / n, self.sum_abs[1].0[0] / n]
    }

    fn rms(&self, n: f64) -> [f64; 2] {
        [
            (self.sum_sq[0].0[0] / n).sqrt(),
            (self.sum_sq[1].0[0] / n).sqrt(),
        ]
    }

    fn max(&self) -> [f64; 2] {
        [self.max_abs[0].0[0], self.max_abs[1].0[0]]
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
    /// Impulse events of the disturbance that first act at this tick.
    pub onsets: u32,
}

/// [`Sample`]s of `L` lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleLanes<const L: usize> {
    /// Tracking error `θd − θ`.
    pub tracking: Pair<L>,
    /// `x̂1 − θ`.
    pub observer_angle: Pair<L>,
    /// `x̂2 − θ̇`.
    pub observer_velocity: Pair<L>,
    /// `x̂3 − x3`.
    pub observer_disturbance: Pair<L>,
    /// Applied torque `τ`.
    pub tau: Pair<L>,
    /// Joint rates `θ̇`.
    pub theta_dot: Pair<L>,
    /// Impulse events of the disturbance that first act at this tick.
    pub onsets: [u32; L],
}

impl From<&Sample> for SampleLanes<1> {
    fn from(s: &Sample) -> Self {
        let p = |v: [f64; 2]| [Lanes([v[0]]), Lanes([v[1]])];
        Self {
            tracking: p(s.tracking),
            observer_angle: p(s.observer_angle),
            observer_velocity: p(s.observer_velocity),
            observer_disturbance: p(s.observer_disturbance),
            tau: p(s.tau),
            theta_dot: p(s.theta_dot),
            onsets: [s.onsets],
        }
    }
}

/// Running sums of the metrics of `L` episodes or runs, one lane each;
/// allocation-free. A [`MetricsAccumulator`] holds one lane of it and that
/// lane's impulse-recovery state, which stays in the accumulator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MetricsLanes<const L: usize> {
    #[serde(with = "BigArray")]
    count: [u64; L],
    #[serde(with = "BigArray")]
    pairs: [u64; L],
    tracking: AbsStats<L>,
    observer_angle: AbsStats<L>,
    observer_velocity: AbsStats<L>,
    observer_disturbance: AbsStats<L>,
    torque: AbsStats<L>,
    energy: Pair<L>,
    chatter_sq: Pair<L>,
    last_tau: Pair<L>,
    has_last: Mask<L>,
    #[serde(with = "BigArray")]
    dt: [f64; L],
}

impl<const L: usize> Default for MetricsLanes<L> {
    fn default() -> Self {
        Self {
            count: [0; L],
            pairs: [0; L],
            tracking: AbsStats::default(),
            observer_angle: AbsStats::default(),
            observer_velocity: AbsStats::default(),
            observer_disturbance: AbsStats::default(),
            torque: AbsStats::default(),
            energy: [Lanes::splat(0.0); 2],
            chatter_sq: [Lanes::splat(0.0); 2],
            last_tau: [Lanes::splat(0.0); 2],
            has_last: Mask::splat(false),
            dt: [0.0; L],
        }
    }
}

impl<const L: usize> MetricsLanes<L> {
    /// Adds one control tick of length `dt` in the lanes of `on`: its sums
    /// here, and lane `l`'s impulse recoveries in `accumulators[l]`, in
    /// place (they change only around impulses, so they are not packed into
    /// lanes; a lane past the end of `accumulators`, a block's padding, has
    /// none). `recovery` is the recovery rule at that `dt`. `pending` holds
    /// the lanes with impulses not yet recovered
    /// ([`MetricsLanes::pending`]) and is kept up to date: a tick with no
    /// onset in a lane not pending leaves its recoveries as they are, so
    /// such a tick does not look at the accumulators.
    #[inline(always)]
    pub fn add(
        &mut self,
        s: &SampleLanes<L>,
        dt: f64,
        recovery: &RecoveryRule,
        on: Mask<L>,
        pending: &mut Mask<L>,
        accumulators: &mut [MetricsAccumulator],
    ) {
        let onset = Mask(std::array::from_fn(|l| s.onsets[l] > 0));
        let busy = on & (onset | *pending);
        if busy.any() {
            // Sample `count[l]` of each lane (counted from 0) for the
            // recovery time.
            for (l, acc) in accumulators.iter_mut().enumerate().take(L) {
                if busy.0[l] {
                    let e = [s.tracking[0].0[l], s.tracking[1].0[l]];
                    let lane = acc.recovery.lane(0);
                    lane.add_busy(e, s.onsets[l], self.count[l], recovery);
                    pending.0[l] = lane.pending();
                }
            }
        }
        self.add_sums(s, dt, on);
    }

    /// The lanes of `accumulators` with impulses not yet recovered, which
    /// [`MetricsLanes::add`] looks at whether or not a tick has an onset.
    pub fn pending(accumulators: &[MetricsAccumulator]) -> Mask<L> {
        let mut pending = Mask::splat(false);
        for (l, acc) in accumulators.iter().enumerate().take(L) {
            pending.0[l] = acc.recovery.pending(0);
        }
        pending
    }

    /// The sums of [`MetricsLanes::add`].
    #[inline(always)]
    fn add_sums(&mut self, s: &SampleLanes<L>, dt: f64, on: Mask<L>) {
        for l in 0..L {
            if on.0[l] {
                self.count[l] += 1;
                self.pairs[l] += u64::from(self.has_last.0[l]);
                self.dt[l] = dt;
            }
        }
        self.tracking.add(&s.tracking, on);
        self.observer_angle.add(&s.observer_angle, on);
        self.observer_velocity.add(&s.observer_velocity, on);
        self.observer_disturbance.add(&s.observer_disturbance, on);
        self.torque.add(&s.tau, on);
        // Σ (Δτ)² over consecutive samples, divided by dt² once in `finish`.
        let chatter = on & self.has_last;
        // As in `AbsStats::add`, a lane not counted adds `+0`.
        let zero = Lanes::splat(0.0);
        for j in 0..2 {
            let power = on.select((s.tau[j] * s.theta_dot[j]).abs(), zero);
            self.energy[j] = self.energy[j] + power * dt;
            let step = chatter.select(s.tau[j] - self.last_tau[j], zero);
            self.chatter_sq[j] = self.chatter_sq[j] + step * step;
            self.last_tau[j] = on.select(s.tau[j], self.last_tau[j]);
        }
        self.has_last = self.has_last | on;
    }

    /// Copies lane `k` of `from` into lane `l`.
    fn copy_lane<const M: usize>(&mut self, l: usize, from: &MetricsLanes<M>, k: usize) {
        self.count[l] = from.count[k];
        self.pairs[l] = from.pairs[k];
        self.tracking.copy_lane(l, &from.tracking, k);
        self.observer_angle.copy_lane(l, &from.observer_angle, k);
        self.observer_velocity
            .copy_lane(l, &from.observer_velocity, k);
        self.observer_disturbance
            .copy_lane(l, &from.observer_disturbance, k);
        self.torque.copy_lane(l, &from.torque, k);
        for j in 0..2 {
            self.energy[j].0[l] = from.energy[j].0[k];
            self.chatter_sq[j].0[l] = from.chatter_sq[j].0[k];
            self.last_tau[j].0[l] = from.last_tau[j].0[k];
        }
        self.has_last.0[l] = from.has_last.0[k];
        self.dt[l] = from.dt[k];
    }

    /// Packs the sums of `accumulators` into the first lanes.
    pub fn gather(accumulators: &[MetricsAccumulator]) -> Self {
        let mut out = Self::default();
        for (l, acc) in accumulators.iter().enumerate() {
            out.copy_lane(l, &acc.sums, 0);
        }
        out
    }

    /// Writes the sums of the first lanes back into `accumulators`.
    pub fn scatter(&self, accumulators: &mut [MetricsAccumulator]) {
        for (l, acc) in accumulators.iter_mut().enumerate() {
            self.scatter_lane(l, acc);
        }
    }

    /// Writes the sums of lane `l` into `accumulator`.
    pub fn scatter_lane(&self, l: usize, accumulator: &mut MetricsAccumulator) {
        accumulator.sums.copy_lane(0, self, l);
    }
}

/// Running sums of the metrics of one episode or run; allocation-free.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MetricsAccumulator {
    sums: MetricsLanes<1>,
    recovery: RecoveryLanes<1>,
}

impl MetricsAccumulator {
    /// Adds one control tick of length `dt`; `recovery` is the recovery
    /// rule at that `dt`.
    #[inline]
    pub fn add(&mut self, s: &Sample, dt: f64, recovery: &RecoveryRule) {
        let on = [true];
        let lanes = SampleLanes::from(s);
        let e = [lanes.tracking[0].0, lanes.tracking[1].0];
        self.recovery
            .add(&e, &lanes.onsets, &self.sums.count, recovery, on);
        self.sums.add_sums(&lanes, dt, Mask(on));
    }

    /// Number of samples so far.
    pub fn count(&self) -> u64 {
        self.sums.count[0]
    }

    /// The metrics of the samples so far (zeros if there are none).
    pub fn finish(&self) -> Metrics {
        let m = &self.sums;
        let n = m.count[0].max(1) as f64;
        let pairs = m.pairs[0].max(1) as f64;
        let (t, a, v, d) = (
            &m.tracking,
            &m.observer_angle,
            &m.observer_velocity,
            &m.observer_disturbance,
        );
        let dt = m.dt[0].max(f64::MIN_POSITIVE);
        let (impulses, recovery) = self.recovery.finish(m.count[0], m.dt[0]);
        Metrics {
            samples: m.count[0],
            tracking_mean_abs: t.mean(n),
            tracking_rms: t.rms(n),
            tracking_max: t.max(),
            observer_angle_mean_abs: a.mean(n),
            observer_angle_rms: a.rms(n),
            observer_angle_max: a.max(),
            observer_velocity_mean_abs: v.mean(n),
            observer_velocity_rms: v.rms(n),
            observer_velocity_max: v.max(),
            observer_disturbance_mean_abs: d.mean(n),
            observer_disturbance_rms: d.rms(n),
            observer_disturbance_max: d.max(),
            peak_torque: m.torque.max(),
            rms_torque: m.torque.rms(n),
            energy: [m.energy[0].0[0], m.energy[1].0[0]],
            chattering: [0, 1].map(|j| (m.chatter_sq[j].0[0] / pairs).sqrt() / dt),
            recovery_mean: recovery.map(|r| r.mean),
            recovery_max: recovery.map(|r| r.max),
            recovery_unrecovered: recovery.map(|r| r.unrecovered),
            recovery_impulses: [impulses as f64; 2],
            recovery_overflow: recovery.map(|r| r.overflow),
        }
    }
}

/// The metrics of docs/model.md §13, each per joint. Two are equal when
/// every figure has the same bits (a NaN, no impulse, equals itself).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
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
    /// Mean disturbance recovery time over the measured impulses (s); NaN
    /// without one ([`crate::recovery`]).
    pub recovery_mean: [f64; 2],
    /// Longest recovery time (s); NaN without a measured impulse.
    pub recovery_max: [f64; 2],
    /// Impulses not recovered from when the samples end (counted in the mean
    /// and max as the rest of the samples).
    pub recovery_unrecovered: [f64; 2],
    /// Impulse events with onset at a sample (the same for both joints).
    pub recovery_impulses: [f64; 2],
    /// Impulses not measured: the joint's ring of [`crate::RECOVERY_CAPACITY`]
    /// was full.
    pub recovery_overflow: [f64; 2],
}

impl PartialEq for Metrics {
    fn eq(&self, other: &Self) -> bool {
        let bits = |m: &Metrics| m.entries().map(|(_, v)| v.map(f64::to_bits));
        self.samples == other.samples && bits(self) == bits(other)
    }
}

impl Metrics {
    /// The number of per-joint metrics, the length of [`Metrics::entries`].
    pub const ENTRIES: usize = 21;

    /// Every per-joint metric by name, in a fixed order.
    pub fn entries(&self) -> [(&'static str, [f64; 2]); Self::ENTRIES] {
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
            ("recovery_mean", self.recovery_mean),
            ("recovery_max", self.recovery_max),
            ("recovery_unrecovered", self.recovery_unrecovered),
            ("recovery_impulses", self.recovery_impulses),
            ("recovery_overflow", self.recovery_overflow),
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
                &crate::RecoveryConfig::default().rule(0.5),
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

    /// A block's lanes, gathered for steps of several ticks, keep each
    /// lane's sums and impulse recoveries as its own accumulator does, tick
    /// for tick: errors that cross the tolerance often, onsets at any tick
    /// of a step, lanes that skip ticks, and a padding lane.
    #[test]
    fn lanes_accumulate_as_each_lane_alone() {
        const L: usize = 4;
        let rule = crate::RecoveryConfig {
            tolerance: 1.0,
            hold: 0.05,
        }
        .rule(0.01);
        assert_eq!(rule.hold_ticks, 5);
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut alone = [MetricsAccumulator::default(); L - 1];
        let mut block = alone;
        let mut e = [[0.5; 2]; L];
        for step in 0..400 {
            let mut lanes = MetricsLanes::<L>::gather(&block);
            let mut pending = MetricsLanes::<L>::pending(&block);
            for k in 0..10 {
                let zero = [Lanes::splat(0.0); 2];
                let mut s = SampleLanes::<L> {
                    tracking: zero,
                    observer_angle: zero,
                    observer_velocity: zero,
                    observer_disturbance: zero,
                    tau: zero,
                    theta_dot: zero,
                    onsets: [0; L],
                };
                let mut on = Mask::splat(false);
                for l in 0..L - 1 {
                    on.0[l] = (step * 10 + k + l) % 7 != 0;
                    let onsets = match uniform() {
                        u if u < 0.04 => 1,
                        u if u < 0.05 => 2,
                        _ => 0,
                    };
                    for j in 0..2 {
                        e[l][j] = (e[l][j] + 0.6 * (uniform() - 0.5)).clamp(0.0, 2.0);
                    }
                    let sample = Sample {
                        tracking: e[l],
                        tau: [uniform(), -uniform()],
                        theta_dot: [uniform(), uniform()],
                        onsets,
                        ..Default::default()
                    };
                    for j in 0..2 {
                        s.tracking[j].0[l] = sample.tracking[j];
                        s.tau[j].0[l] = sample.tau[j];
                        s.theta_dot[j].0[l] = sample.theta_dot[j];
                    }
                    s.onsets[l] = onsets;
                    if on.0[l] {
                        alone[l].add(&sample, 0.01, &rule);
                    }
                }
                lanes.add(&s, 0.01, &rule, on, &mut pending, &mut block);
            }
            lanes.scatter(&mut block);
            assert_eq!(block, alone, "step {step}");
        }
        // The recoveries were exercised: impulses recovered after a while,
        // and others pending at the end.
        let m: Vec<Metrics> = alone.iter().map(MetricsAccumulator::finish).collect();
        assert!(m.iter().all(|m| m.recovery_impulses[0] > 20.0), "{m:?}");
        assert!(m.iter().all(|m| m.recovery_max[0] > 0.05), "{m:?}");
        assert!(m
            .iter()
            .all(|m| m.recovery_unrecovered[0] < m.recovery_impulses[0]));
    }
}
