//! Disturbance recovery time (docs/model.md §13).
//!
//! Per impulse event of the disturbance and per joint `j`: the onset tick
//! `k` is the first control tick at which the event's load acts (the
//! disturbance is sampled at `t_k` and held over the period). The impulse is
//! recovered at the first sample `m ≥ k` from which `|θd_j − θ_j| <
//! tolerance` at every sample `m, m + 1, …, m + H`, where `H = ⌈hold /
//! dt_ctrl⌉`; its recovery time is `t_m − t_k` (zero if the error never
//! reached the tolerance). An impulse not recovered when the samples end
//! counts as the rest of the samples, `T − t_k` with `T` the end of the last
//! sampled control period, and is counted as unrecovered. Every impulse is
//! measured from its own onset, whatever the others do.
//!
//! The state per joint is small and fixed. Impulses whose error has been at
//! or above the tolerance since their onset share their fate (they all
//! recover at the start of the same run of `H + 1` samples below the
//! tolerance), so they are kept as a count, a sum and the first of their
//! onsets. Impulses whose error has stayed below the tolerance since their
//! onset recover `H` ticks after it unless the error rises first; their
//! onsets are kept in a ring of [`RECOVERY_CAPACITY`]. An impulse that finds
//! that ring full (more than [`RECOVERY_CAPACITY`] onsets within one hold
//! window, all with the error below the tolerance) is not measured and is
//! counted as an overflow.

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

use crate::error::{check, Result};

/// Onsets of the impulses still below the tolerance since their onset that
/// one joint of one lane keeps; see the module documentation.
pub const RECOVERY_CAPACITY: usize = 8;

/// The largest `recovery.tolerance` (rad), the domain of `max_error`.
pub const MAX_RECOVERY_TOLERANCE: f64 = 100.0;
/// The longest `recovery.hold` (s), the longest episode.
pub const MAX_RECOVERY_HOLD: f64 = 1e5;

/// When an impulse counts as recovered from: `|θd − θ| < tolerance` for
/// `hold` seconds. JSON: `{"tolerance": 0.002, "hold": 0.5}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecoveryConfig {
    /// Tracking-error tolerance per joint (rad), `> 0`.
    pub tolerance: f64,
    /// How long the error must stay below the tolerance (s), `≥ 0`;
    /// rounded up to whole control periods.
    pub hold: f64,
}

impl Default for RecoveryConfig {
    /// 2 mrad for 0.5 s (docs/model.md §13).
    fn default() -> Self {
        Self {
            tolerance: 2e-3,
            hold: 0.5,
        }
    }
}

impl RecoveryConfig {
    /// Checks both fields; the error names `recovery.tolerance` or
    /// `recovery.hold` and the value.
    pub fn validate(&self) -> Result<()> {
        check(
            "recovery.tolerance",
            self.tolerance,
            self.tolerance > 0.0 && self.tolerance <= MAX_RECOVERY_TOLERANCE,
            "must be in (0, 100] rad",
        )?;
        check(
            "recovery.hold",
            self.hold,
            self.hold >= 0.0 && self.hold <= MAX_RECOVERY_HOLD,
            "must be in [0, 1e5] s",
        )
    }

    /// The rule at control period `dt_ctrl`: the hold in ticks, rounded up
    /// (a hold within 1e-9 relative of a whole number of ticks is that number).
    pub fn rule(&self, dt_ctrl: f64) -> RecoveryRule {
        let ticks = self.hold / dt_ctrl;
        let nearest = ticks.round();
        let hold_ticks = if (ticks - nearest).abs() <= 1e-9 * nearest.max(1.0) {
            nearest
        } else {
            ticks.ceil()
        };
        RecoveryRule {
            tolerance: self.tolerance,
            hold_ticks: hold_ticks.max(0.0) as u64,
        }
    }
}

/// A [`RecoveryConfig`] at a control period: what the accumulator applies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryRule {
    /// Tracking-error tolerance (rad).
    pub tolerance: f64,
    /// `H`: samples after the first one below the tolerance that must be
    /// below it too.
    pub hold_ticks: u64,
}

/// One joint's pending impulses and recovered totals; times in ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
struct JointRecovery {
    /// Impulses whose error has reached the tolerance since their onset.
    late: u64,
    /// The sum of their onsets.
    late_onsets: u64,
    /// The first of their onsets.
    late_first: u64,
    /// Whether the current sample and those since `run_start` are below the
    /// tolerance (kept while `late > 0`).
    running: bool,
    /// First sample of the current run below the tolerance.
    run_start: u64,
    /// Onsets of the impulses whose error has stayed below the tolerance,
    /// oldest first from `held_head`.
    held: [u64; RECOVERY_CAPACITY],
    held_head: u8,
    held_len: u8,
    /// Recovered impulses, the sum and the max of their recovery times.
    recovered: u64,
    recovered_sum: u64,
    recovered_max: u64,
    /// Impulses not measured: the ring was full.
    overflow: u64,
}

impl JointRecovery {
    fn pending(&self) -> bool {
        self.late > 0 || self.held_len > 0
    }

    fn held_at(&self, i: usize) -> u64 {
        self.held[(self.held_head as usize + i) % RECOVERY_CAPACITY]
    }

    fn record(&mut self, ticks: u64) {
        self.recovered += 1;
        self.recovered_sum += ticks;
        self.recovered_max = self.recovered_max.max(ticks);
    }

    /// Adds an impulse of onset `k` to the late ones; the current sample is
    /// at or above the tolerance.
    fn make_late(&mut self, k: u64) {
        self.late_first = if self.late == 0 {
            k
        } else {
            self.late_first.min(k)
        };
        self.late += 1;
        self.late_onsets += k;
        self.running = false;
    }

    /// Sample `n` (`below`: its `|e| < tolerance`) with `onsets` impulses
    /// starting at it.
    fn add(&mut self, below: bool, onsets: u32, n: u64, hold: u64) {
        if self.late > 0 {
            if !below {
                self.running = false;
            } else {
                if !self.running {
                    self.running = true;
                    self.run_start = n;
                }
                if n - self.run_start >= hold {
                    // All late impulses recover at `run_start`.
                    let m = self.run_start;
                    self.recovered += self.late;
                    self.recovered_sum += self.late * m - self.late_onsets;
                    self.recovered_max = self.recovered_max.max(m - self.late_first);
                    self.late = 0;
                    self.late_onsets = 0;
                }
            }
        }
        if self.held_len > 0 {
            if below {
                while self.held_len > 0 && n - self.held_at(0) >= hold {
                    self.held_head = ((self.held_head as usize + 1) % RECOVERY_CAPACITY) as u8;
                    self.held_len -= 1;
                    self.record(0);
                }
            } else {
                for i in 0..self.held_len as usize {
                    self.make_late(self.held_at(i));
                }
                self.held_len = 0;
            }
        }
        for _ in 0..onsets {
            if !below {
                self.make_late(n);
            } else if hold == 0 {
                self.record(0);
            } else if (self.held_len as usize) < RECOVERY_CAPACITY {
                let slot = (self.held_head as usize + self.held_len as usize) % RECOVERY_CAPACITY;
                self.held[slot] = n;
                self.held_len += 1;
            } else {
                self.overflow += 1;
            }
        }
    }

    /// The figures when the samples end at tick `end` (one past the last),
    /// with control period `dt`.
    fn finish(&self, end: u64, dt: f64) -> JointFigures {
        let held = (0..self.held_len as usize).map(|i| self.held_at(i));
        let unrecovered = self.late + self.held_len as u64;
        let mut sum = self.recovered_sum + self.late * end - self.late_onsets;
        let mut max = self.recovered_max;
        if self.late > 0 {
            max = max.max(end - self.late_first);
        }
        for k in held {
            sum += end - k;
            max = max.max(end - k);
        }
        let measured = self.recovered + unrecovered;
        let (mean, max) = if measured == 0 {
            (f64::NAN, f64::NAN)
        } else {
            (sum as f64 * dt / measured as f64, max as f64 * dt)
        };
        JointFigures {
            mean,
            max,
            unrecovered: unrecovered as f64,
            overflow: self.overflow as f64,
        }
    }
}

/// One joint's recovery figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct JointFigures {
    pub(crate) mean: f64,
    pub(crate) max: f64,
    pub(crate) unrecovered: f64,
    pub(crate) overflow: f64,
}

/// Recovery state of one lane.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub(crate) struct LaneRecovery {
    /// Impulses with onset at a sample.
    impulses: u64,
    joints: [JointRecovery; 2],
}

impl LaneRecovery {
    /// Sample `n` of the lane: tracking errors `e`, `onsets` impulses
    /// starting at it. A lane with nothing pending and no onset is left as
    /// it is, so a tick without impulses costs a few comparisons.
    #[inline(always)]
    pub(crate) fn add(&mut self, e: [f64; 2], onsets: u32, n: u64, rule: &RecoveryRule) {
        if onsets > 0 || self.pending() {
            self.add_busy(e, onsets, n, rule);
        }
    }

    /// Whether an impulse of the lane is not yet recovered: a sample with no
    /// onset changes the lane only then.
    #[inline(always)]
    pub(crate) fn pending(&self) -> bool {
        self.joints[0].pending() || self.joints[1].pending()
    }

    /// [`LaneRecovery::add`] of a lane with an onset or a pending impulse.
    pub(crate) fn add_busy(&mut self, e: [f64; 2], onsets: u32, n: u64, rule: &RecoveryRule) {
        self.impulses += u64::from(onsets);
        for (j, joint) in self.joints.iter_mut().enumerate() {
            let below = e[j].abs() < rule.tolerance;
            joint.add(below, onsets, n, rule.hold_ticks);
        }
    }
}

/// Recovery state of `L` lanes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct RecoveryLanes<const L: usize> {
    #[serde(with = "BigArray")]
    lanes: [LaneRecovery; L],
}

impl<const L: usize> Default for RecoveryLanes<L> {
    fn default() -> Self {
        Self {
            lanes: [LaneRecovery::default(); L],
        }
    }
}

impl<const L: usize> RecoveryLanes<L> {
    /// Sample `n[l]` of the lanes of `on`: tracking errors `e`, `onsets`
    /// impulses starting at it ([`LaneRecovery::add`]).
    #[inline(always)]
    pub(crate) fn add(
        &mut self,
        e: &[[f64; L]; 2],
        onsets: &[u32; L],
        n: &[u64; L],
        rule: &RecoveryRule,
        on: [bool; L],
    ) {
        for l in 0..L {
            if on[l] {
                self.lanes[l].add([e[0][l], e[1][l]], onsets[l], n[l], rule);
            }
        }
    }

    /// Whether lane `l` has an impulse not yet recovered
    /// ([`LaneRecovery::pending`]).
    pub(crate) fn pending(&self, l: usize) -> bool {
        self.lanes[l].pending()
    }

    /// Lane `l`.
    #[inline(always)]
    pub(crate) fn lane(&mut self, l: usize) -> &mut LaneRecovery {
        &mut self.lanes[l]
    }

    /// Lane 0's impulse count and per-joint figures when its samples end at
    /// tick `end`.
    pub(crate) fn finish(&self, end: u64, dt: f64) -> (u64, [JointFigures; 2]) {
        let lane = &self.lanes[0];
        (lane.impulses, lane.joints.map(|j| j.finish(end, dt)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs a hand-built error sequence of one joint (both joints see the
    /// same) with onsets at the given samples.
    fn run(errors: &[f64], onsets: &[u64], tolerance: f64, hold_ticks: u64) -> (u64, JointFigures) {
        let rule = RecoveryRule {
            tolerance,
            hold_ticks,
        };
        let mut r = RecoveryLanes::<1>::default();
        for (n, &e) in errors.iter().enumerate() {
            let count = onsets.iter().filter(|&&k| k == n as u64).count() as u32;
            r.add(&[[e], [e]], &[count], &[n as u64], &rule, [true]);
        }
        let (impulses, [j0, j1]) = r.finish(errors.len() as u64, 0.5);
        assert_eq!(format!("{j0:?}"), format!("{j1:?}"));
        (impulses, j0)
    }

    const HI: f64 = 1.0;
    const LO: f64 = 0.01;

    #[test]
    fn recovered_at_a_known_tick() {
        // Onset at 2; error high 2..=5, low from 6 on: recovered at 6 (4 ticks).
        let mut e = vec![LO, LO, HI, HI, HI, HI];
        e.extend([LO; 10]);
        let (impulses, f) = run(&e, &[2], 0.1, 3);
        assert_eq!(impulses, 1);
        assert_eq!(
            (f.mean, f.max, f.unrecovered, f.overflow),
            (2.0, 2.0, 0.0, 0.0)
        );
    }

    #[test]
    fn a_dip_shorter_than_the_hold_does_not_count() {
        // Low at 4..=5 (2 samples < H + 1 = 4), high at 6, low from 7 on.
        let e = [HI, HI, HI, HI, LO, LO, HI, LO, LO, LO, LO, LO, LO];
        let (_, f) = run(&e, &[1], 0.1, 3);
        assert_eq!((f.mean, f.unrecovered), (6.0 * 0.5, 0.0));
        // The run of exactly H + 1 samples, 7..=10, confirms the recovery.
        let (_, f) = run(&e[..11], &[1], 0.1, 3);
        assert_eq!((f.mean, f.unrecovered), (3.0, 0.0));
        // One sample fewer and it is not confirmed: unrecovered, T − onset.
        let (_, f) = run(&e[..10], &[1], 0.1, 3);
        assert_eq!((f.mean, f.max, f.unrecovered), (9.0 * 0.5, 4.5, 1.0));
    }

    #[test]
    fn an_impulse_never_recovered_counts_to_the_end_and_is_flagged() {
        let mut e = vec![LO; 5];
        e.extend([HI; 15]);
        // One recovered with 0 (error stays low for the hold), one never.
        let mut early = vec![LO; 8];
        early.extend(e);
        let (impulses, f) = run(&early, &[0, 10], 0.1, 3);
        assert_eq!(impulses, 2);
        assert_eq!(f.unrecovered, 1.0);
        assert_eq!(f.max, (28 - 10) as f64 * 0.5);
        assert_eq!(f.mean, (0.0 + 18.0) / 2.0 * 0.5);
    }

    #[test]
    fn overlapping_impulses_are_measured_from_their_own_onsets() {
        // Onsets at 1 and 3; high 1..=6; low from 7: both recover at 7.
        let mut e = vec![LO, HI, HI, HI, HI, HI, HI];
        e.extend([LO; 6]);
        let (impulses, f) = run(&e, &[1, 3], 0.1, 2);
        assert_eq!(impulses, 2);
        assert_eq!(f.max, 6.0 * 0.5);
        assert_eq!(f.mean, (6.0 + 4.0) / 2.0 * 0.5);
        // A second impulse during the first one's hold window, which the
        // error then leaves: the first is late again, the second too.
        let e = [HI, LO, LO, LO, HI, LO, LO, LO, LO, LO];
        let (_, f) = run(&e, &[0, 2], 0.1, 2);
        // The first recovers at 1 (samples 1..=3 are low: 1 tick); the
        // second's hold window is left at 4, so it recovers at 5 (3 ticks).
        assert_eq!((f.mean, f.max, f.unrecovered), (1.0, 1.5, 0.0));
        // Two onsets in one tick with the error low: both recover with 0.
        let (impulses, f) = run(&[LO; 6], &[1, 1], 0.1, 2);
        assert_eq!((impulses, f.mean, f.max), (2, 0.0, 0.0));
    }

    #[test]
    fn hold_zero_and_no_impulse() {
        let e = [HI, HI, LO, HI, LO];
        let (_, f) = run(&e, &[0], 0.1, 0);
        assert_eq!(f.mean, 1.0);
        let (_, f) = run(&[LO], &[0], 0.1, 0);
        assert_eq!(f.mean, 0.0);
        // No impulse: NaN mean and max, nothing unrecovered.
        let (impulses, f) = run(&e, &[], 0.1, 0);
        assert_eq!(impulses, 0);
        assert!(f.mean.is_nan() && f.max.is_nan());
        assert_eq!((f.unrecovered, f.overflow), (0.0, 0.0));
        // NaN errors are not below any tolerance.
        let (_, f) = run(&[f64::NAN, LO, LO], &[0], 0.1, 1);
        assert_eq!(f.mean, 0.5);
    }

    #[test]
    fn a_full_ring_overflows_and_says_so() {
        let n = RECOVERY_CAPACITY as u64 + 3;
        let onsets: Vec<u64> = (0..n).collect();
        let (impulses, f) = run(&vec![LO; 40], &onsets, 0.1, 20);
        assert_eq!(impulses, n);
        assert_eq!((f.overflow, f.mean, f.unrecovered), (3.0, 0.0, 0.0));
        // Late impulses have no capacity limit.
        let (_, f) = run(&[HI; 40], &onsets, 0.1, 20);
        assert_eq!((f.overflow, f.unrecovered), (0.0, n as f64));
    }

    #[test]
    fn lanes_are_independent_and_masked() {
        let rule = RecoveryRule {
            tolerance: 0.1,
            hold_ticks: 2,
        };
        let mut r = RecoveryLanes::<2>::default();
        let seq = [
            (HI, LO, 1),
            (HI, LO, 0),
            (LO, HI, 0),
            (LO, LO, 0),
            (LO, LO, 0),
        ];
        for (n, &(a, b, onset)) in seq.iter().enumerate() {
            r.add(
                &[[a, b], [a, b]],
                &[onset, onset],
                &[n as u64; 2],
                &rule,
                [true, n != 2],
            );
        }
        let mut one = RecoveryLanes::<1>::default();
        one.lanes[0] = r.lanes[1];
        let (_, [f, _]) = one.finish(5, 1.0);
        // Lane 1 never saw sample 2 (masked), its only high one: recovered
        // with 0; had it seen it, the impulse would be unrecovered.
        assert_eq!((f.mean, f.unrecovered), (0.0, 0.0));
        let (_, [f, _]) = r.finish(5, 1.0);
        assert_eq!((f.mean, f.unrecovered), (2.0, 0.0));
    }

    #[test]
    fn config_is_checked_and_rounded() {
        for (cfg, msg) in [
            (
                RecoveryConfig {
                    tolerance: 0.0,
                    ..Default::default()
                },
                "`recovery.tolerance` = 0",
            ),
            (
                RecoveryConfig {
                    tolerance: -1.0,
                    ..Default::default()
                },
                "`recovery.tolerance` = -1",
            ),
            (
                RecoveryConfig {
                    tolerance: f64::NAN,
                    ..Default::default()
                },
                "`recovery.tolerance` = NaN",
            ),
            (
                RecoveryConfig {
                    hold: -0.1,
                    ..Default::default()
                },
                "`recovery.hold` = -0.1",
            ),
            (
                RecoveryConfig {
                    hold: f64::INFINITY,
                    ..Default::default()
                },
                "`recovery.hold` = inf",
            ),
        ] {
            let err = cfg.validate().unwrap_err().to_string();
            assert!(err.contains(msg), "{err}");
        }
        RecoveryConfig {
            hold: 0.0,
            ..Default::default()
        }
        .validate()
        .unwrap();
        let rule = |hold: f64, dt: f64| {
            RecoveryConfig {
                hold,
                tolerance: 1.0,
            }
            .rule(dt)
            .hold_ticks
        };
        assert_eq!(rule(0.5, 1e-4), 5000);
        assert_eq!(rule(0.3, 0.1), 3);
        assert_eq!(rule(0.25, 0.1), 3);
        assert_eq!(rule(0.0, 0.1), 0);
        assert!(serde_json::from_str::<RecoveryConfig>(r#"{"tolerance": 1, "holds": 2}"#).is_err());
        assert_eq!(
            serde_json::from_str::<RecoveryConfig>(r#"{"hold": 2}"#).unwrap(),
            RecoveryConfig {
                hold: 2.0,
                ..Default::default()
            }
        );
    }
}
