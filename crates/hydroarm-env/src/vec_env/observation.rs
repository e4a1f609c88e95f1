//! The observation (docs/model.md §12) and the render state of one
//! environment, written from its lane.

use hydroarm_control::GainLanes;
use hydroarm_numerics::{Lanes, Mask, Pair};
use hydroarm_scenario::{ReferenceLanes, Scenario};

use super::batch::Slots;
use super::{Shared, RENDER_WIDTH};
use crate::config::ObservationConfig;
use crate::tick::{Ahead, Block};

/// Per-joint observation features, in order; each is two values (joint 1,
/// joint 2), but for `previous_action`, which is the whole previous action
/// (two values per channel: the torque, then each scheduled parameter's
/// `a = ln(factor) / ln R`).
pub const OBSERVATION_FEATURES: [&str; 11] = [
    "tracking_error",
    "error_rate",
    "sin_theta",
    "cos_theta",
    "velocity_estimate",
    "theta_d",
    "theta_d_dot",
    "theta_d_ddot",
    "disturbance_estimate",
    "baseline_torque",
    "previous_action",
];

/// Features appended when `observation.privileged` is on.
pub const PRIVILEGED_FEATURES: [&str; 2] = ["true_theta", "true_theta_dot"];

/// The feature appended last when `observation.mean_error` is on.
pub const MEAN_ERROR_FEATURE: &str = "mean_tracking_error";

/// The length of an observation with `action_dim` action components.
pub(super) fn obs_dim(o: &ObservationConfig, action_dim: usize) -> usize {
    2 * HEAD_FEATURES
        + action_dim
        + 2 * PRIVILEGED_FEATURES.len() * usize::from(o.privileged)
        + 2 * usize::from(o.mean_error)
}

/// `(sin x, cos x)` of each lane by the kernel's polynomial (docs/model.md
/// §6.1), so that observations do not depend on the platform's libm; past
/// the polynomial's reduction range (|x| ≥ 1e5 rad, a state far gone) by libm.
#[inline(always)]
fn sin_cos<const L: usize>(x: Lanes<L>) -> (Lanes<L>, Lanes<L>) {
    let (mut sin, mut cos) = hydroarm_numerics::fast::sin_cos(x);
    let far = !x.abs().lt(Lanes::splat(1e5));
    if far.any() {
        for l in 0..L {
            if far.0[l] {
                (sin.0[l], cos.0[l]) = x.0[l].sin_cos();
            }
        }
    }
    (sin, cos)
}

/// Clamps into `f32`'s finite range (observations stay finite whatever the state).
fn to_f32(x: f64) -> f32 {
    x.clamp(-1e30, 1e30) as f32
}

/// [`to_f32`] of each lane, or 0 where a lane is not finite, as an
/// observation writes it.
#[inline(always)]
fn to_f32_lanes<const L: usize>(x: Lanes<L>, finite: Mask<L>) -> [f32; L] {
    let x = finite.select(x.clamp(-1e30, 1e30), Lanes::splat(0.0));
    let mut out = [0.0; L];
    for l in 0..L {
        out[l] = x.0[l] as f32;
    }
    out
}

/// The per-joint features of [`OBSERVATION_FEATURES`] before the previous
/// action.
const HEAD_FEATURES: usize = OBSERVATION_FEATURES.len() - 1;

/// The per-joint features computed in lanes: the [`HEAD_FEATURES`], then
/// the [`PRIVILEGED_FEATURES`].
const LANE_FEATURES: usize = HEAD_FEATURES + PRIVILEGED_FEATURES.len();

/// The observation features of a block's lanes, the first twelve of
/// [`write_observation`]'s (all but the mean tracking error) as they are
/// written, and the render state's time, true state and reference `θd`.
#[derive(Debug, Clone, Copy)]
pub(super) struct ObservationLanes<const L: usize> {
    /// Feature `k`, joint `j`, lane `l` at `[k][j][l]`: clamped into `f32`'s
    /// range, or 0 where it is not finite.
    features: [[[f32; L]; 2]; LANE_FEATURES],
    /// The lanes whose [`HEAD_FEATURES`] are all finite.
    finite: Mask<L>,
    /// The lanes whose privileged features are both finite.
    finite_privileged: Mask<L>,
    t: Lanes<L>,
    theta: Pair<L>,
    theta_dot: Pair<L>,
    theta_d: Pair<L>,
}

impl<const L: usize> ObservationLanes<L> {
    /// Zeros, for [`ObservationLanes::write`] to overwrite.
    pub(super) fn zeros() -> Self {
        Self {
            features: [[[0.0; L]; 2]; LANE_FEATURES],
            finite: Mask::splat(false),
            finite_privileged: Mask::splat(false),
            t: Lanes::splat(0.0),
            theta: [Lanes::splat(0.0); 2],
            theta_dot: [Lanes::splat(0.0); 2],
            theta_d: [Lanes::splat(0.0); 2],
        }
    }

    /// Writes the observation features of the lanes of `block` (those
    /// outside `alive` are not used), lane `l` with `scenarios[l]`, its
    /// reference sampled by `reference`, and lane `l` of `gains`: one call
    /// of the baseline's command (what the controller commands at the next
    /// tick before any action) for the whole block. The reference and the
    /// command are also those of the block's next tick, and are written
    /// into `ahead` for it. Both are written in place: they are kilobytes
    /// of lanes, which a returned value would copy.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn write(
        &mut self,
        ahead: &mut Ahead<L>,
        shared: &Shared,
        gains: &GainLanes<L>,
        block: &Block<L>,
        scenarios: &[Scenario],
        reference: &mut ReferenceLanes<L>,
        alive: Mask<L>,
    ) {
        let o = &shared.config.observation;
        let dt = shared.settings.dt_ctrl;
        let t = Lanes::from_fn(|l| block.tick[l] as f64 * dt);
        reference.sample(scenarios, t, alive, &mut ahead.reference);
        let r = &ahead.reference;
        ahead.command = shared
            .baseline
            .command_lanes(gains, &block.xhat, &block.y, r);
        let (xhat, y, state) = (&block.xhat, &block.y, &block.state);
        let mut features = [[Lanes::<L>::splat(0.0); 2]; LANE_FEATURES];
        for j in 0..2 {
            features[0][j] = (r[0][j] - y[j]) / o.error_scale;
            features[1][j] = (r[1][j] - xhat.xhat2[j]) / o.velocity_scale;
            (features[2][j], features[3][j]) = sin_cos(y[j]);
            features[4][j] = xhat.xhat2[j] / o.velocity_scale;
            features[5][j] = r[0][j] / o.angle_scale;
            features[6][j] = r[1][j] / o.velocity_scale;
            features[7][j] = r[2][j] / o.acceleration_scale;
            features[8][j] = xhat.xhat3[j] / o.disturbance_scale;
            features[9][j] = ahead.command.tau_w[j] / shared.phi;
            features[10][j] = state.theta[j] / o.angle_scale;
            features[11][j] = state.theta_dot[j] / o.velocity_scale;
        }
        let (mut finite, mut finite_privileged) = (Mask::splat(true), Mask::splat(true));
        for (k, (written, features)) in self.features.iter_mut().zip(&features).enumerate() {
            for (written, &x) in written.iter_mut().zip(features) {
                let ok = x.is_finite();
                if k < HEAD_FEATURES {
                    finite = finite & ok;
                } else {
                    finite_privileged = finite_privileged & ok;
                }
                *written = to_f32_lanes(x, ok);
            }
        }
        self.finite = finite;
        self.finite_privileged = finite_privileged;
        self.t = t;
        self.theta = state.theta;
        self.theta_dot = state.theta_dot;
        self.theta_d = r[0];
    }

    /// Environment `i`'s, computed for it alone (the same lane arithmetic as
    /// a block's, so the same bits).
    pub(super) fn of(shared: &Shared, s: &Slots<'_>, i: usize) -> ObservationLanes<1> {
        let scenarios = std::slice::from_ref(&s.scenarios[i]);
        let mut lanes = ObservationLanes::zeros();
        lanes.write(
            &mut Ahead::default(),
            shared,
            &GainLanes::<1>::splat(&s.active[i]),
            &Block::<1>::gather(std::slice::from_ref(&s.lanes[i])),
            scenarios,
            &mut ReferenceLanes::new(scenarios),
            Mask::splat(true),
        );
        lanes
    }
}

/// An observation row being written, value after value.
struct Row<'a> {
    buf: &'a mut [f32],
    /// The next value's index.
    k: usize,
    /// Whether every value written so far was finite.
    finite: bool,
}

impl Row<'_> {
    /// Lane `l` of `features`, written as they are (finite, in `f32`'s
    /// range): the row's bounds checked once, each value then a load and a
    /// store at offsets known where `features` has a constant length.
    fn lane<const L: usize>(&mut self, features: &[[[f32; L]; 2]], l: usize) {
        let end = self.k + 2 * features.len();
        for (out, x) in self.buf[self.k..end].chunks_exact_mut(2).zip(features) {
            out[0] = x[0][l];
            out[1] = x[1][l];
        }
        self.k = end;
    }

    /// `x`, clamped into `f32`'s range, or 0 if it is not finite.
    fn value(&mut self, x: f64) {
        self.finite &= x.is_finite();
        self.buf[self.k] = if x.is_finite() { to_f32(x) } else { 0.0 };
        self.k += 1;
    }
}

/// Writes environment `i`'s observation (into `final_obs` if `final_slot`) and
/// its render state from its slots and lane `l` of `lanes`; returns whether
/// every feature was finite (a non-finite one is written as 0).
pub(super) fn write_observation<const L: usize>(
    shared: &Shared,
    s: &mut Slots<'_>,
    i: usize,
    lanes: &ObservationLanes<L>,
    l: usize,
    final_slot: bool,
) -> bool {
    let o = &shared.config.observation;
    let d = shared.obs_dim;
    let buf = if final_slot {
        &mut s.out.final_obs[d * i..d * (i + 1)]
    } else {
        &mut s.out.obs[d * i..d * (i + 1)]
    };
    // The head features, the previous action, then the optional ones.
    let features = &lanes.features;
    let mut row = Row {
        buf,
        k: 0,
        finite: lanes.finite.0[l],
    };
    row.lane(&features[..HEAD_FEATURES], l);
    s.prev_action[i].iter().for_each(|&x| row.value(x));
    if o.privileged {
        row.lane(&features[HEAD_FEATURES..], l);
        row.finite &= lanes.finite_privileged.0[l];
    }
    if o.mean_error {
        let e = s.step_error[i];
        row.value(e[0] / o.error_scale);
        row.value(e[1] / o.error_scale);
    }
    let finite = row.finite;
    let tau = s.last_tau[i];
    let at = |p: &Pair<L>, j: usize| p[j].0[l];
    s.out.render_state[RENDER_WIDTH * i..RENDER_WIDTH * (i + 1)].copy_from_slice(&[
        at(&lanes.theta, 0),
        at(&lanes.theta, 1),
        at(&lanes.theta_dot, 0),
        at(&lanes.theta_dot, 1),
        at(&lanes.theta_d, 0),
        at(&lanes.theta_d, 1),
        tau[0],
        tau[1],
        lanes.t.0[l],
    ]);
    finite
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn features_in_lanes_are_written_as_one_value_at_a_time() {
        // Each value as `write_observation` writes a scalar one: clamped into
        // f32's range, 0 where it is not finite.
        let values = [
            1.5,
            -0.0,
            1e-310,
            3e38,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -2.75e-3,
        ];
        for chunk in values.chunks(4) {
            let x = Lanes::<4>::from_fn(|l| chunk.get(l).copied().unwrap_or(0.25));
            let finite = x.is_finite();
            let lanes = to_f32_lanes(x, finite);
            for l in 0..4 {
                let v = x.0[l];
                let one = if v.is_finite() { to_f32(v) } else { 0.0 };
                assert_eq!(lanes[l].to_bits(), one.to_bits(), "{v}");
                assert_eq!(finite.0[l], v.is_finite(), "{v}");
            }
        }
        assert_eq!(to_f32(1e300), 1e30_f32);
        assert_eq!(to_f32(-1e300), -1e30_f32);
    }
}
