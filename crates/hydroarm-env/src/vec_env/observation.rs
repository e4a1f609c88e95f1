//! The observation (docs/model.md §12) and the render state of one
//! environment, written from its lane.

use hydroarm_control::GainLanes;
use hydroarm_numerics::{Lanes, Mask};
use hydroarm_scenario::{RefSample, Scenario};

use super::batch::Slots;
use super::{Shared, RENDER_WIDTH};
use crate::config::ObservationConfig;
use crate::tick::Block;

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
    2 * (OBSERVATION_FEATURES.len() - 1)
        + action_dim
        + 2 * PRIVILEGED_FEATURES.len() * usize::from(o.privileged)
        + 2 * usize::from(o.mean_error)
}

/// `(sin x, cos x)` by the kernel's polynomial (docs/model.md §6.1), so that
/// observations do not depend on the platform's libm; past the polynomial's
/// reduction range (|x| ≥ 1e5 rad, a state far gone) by libm.
fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() < 1e5 {
        hydroarm_numerics::fast::scalar::sin_cos(x)
    } else {
        x.sin_cos()
    }
}

/// Clamps into `f32`'s finite range (observations stay finite whatever the state).
fn to_f32(x: f64) -> f32 {
    x.clamp(-1e30, 1e30) as f32
}

/// What an observation reads besides the environment's slots: the reference
/// at the environment's time and the baseline's command `τw` there (what the
/// controller commands at the next tick before any action).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct ObservationInputs {
    reference: RefSample,
    tau_w: [f64; 2],
}

/// The [`ObservationInputs`] of the lanes of `block` in `alive` (the others
/// get zeros), lane `l` with `scenarios[l]` and lane `l` of `gains`: one
/// call of the baseline's command for the whole block.
#[inline(always)]
pub(super) fn observation_inputs<const L: usize>(
    shared: &Shared,
    gains: &GainLanes<L>,
    block: &Block<L>,
    scenarios: &[Scenario],
    alive: Mask<L>,
) -> [ObservationInputs; L] {
    let mut samples = [RefSample::default(); L];
    let mut reference = [[Lanes::<L>::splat(0.0); 2]; 3];
    for (l, scenario) in scenarios.iter().enumerate().take(L) {
        if !alive.0[l] {
            continue;
        }
        let r = scenario.sample_reference(block.tick[l] as f64 * shared.settings.dt_ctrl);
        for j in 0..2 {
            reference[0][j].0[l] = r.theta_d[j];
            reference[1][j].0[l] = r.theta_d_dot[j];
            reference[2][j].0[l] = r.theta_d_ddot[j];
        }
        samples[l] = r;
    }
    let command = shared
        .baseline
        .command_lanes(gains, &block.xhat, &block.y, &reference);
    std::array::from_fn(|l| ObservationInputs {
        reference: samples[l],
        tau_w: [command.tau_w[0].0[l], command.tau_w[1].0[l]],
    })
}

/// Environment `i`'s [`ObservationInputs`], computed for it alone (the same
/// lane arithmetic as a block's, so the same bits).
pub(super) fn inputs_of(shared: &Shared, s: &Slots<'_>, i: usize) -> ObservationInputs {
    let [inputs] = observation_inputs(
        shared,
        &GainLanes::<1>::splat(&s.active[i]),
        &Block::<1>::gather(std::slice::from_ref(&s.lanes[i])),
        std::slice::from_ref(&s.scenarios[i]),
        Mask::splat(true),
    );
    inputs
}

/// Writes environment `i`'s observation (into `final_obs` if `final_slot`) and
/// its render state from its slots and `inputs`; returns whether every
/// feature was finite (a non-finite one is written as 0).
pub(super) fn write_observation(
    shared: &Shared,
    s: &mut Slots<'_>,
    i: usize,
    inputs: &ObservationInputs,
    final_slot: bool,
) -> bool {
    let o = &shared.config.observation;
    let lane = &s.lanes[i];
    let t = lane.tick as f64 * shared.settings.dt_ctrl;
    let (r, tau_w) = (&inputs.reference, inputs.tau_w);
    let y = lane.y;
    let d = shared.obs_dim;
    let buf = if final_slot {
        &mut s.out.final_obs[d * i..d * (i + 1)]
    } else {
        &mut s.out.obs[d * i..d * (i + 1)]
    };
    let mut features: [[f64; 2]; 13] = [[0.0; 2]; 13];
    for j in 0..2 {
        features[0][j] = (r.theta_d[j] - y[j]) / o.error_scale;
        features[1][j] = (r.theta_d_dot[j] - lane.xhat.xhat2[j]) / o.velocity_scale;
        (features[2][j], features[3][j]) = sin_cos(y[j]);
        features[4][j] = lane.xhat.xhat2[j] / o.velocity_scale;
        features[5][j] = r.theta_d[j] / o.angle_scale;
        features[6][j] = r.theta_d_dot[j] / o.velocity_scale;
        features[7][j] = r.theta_d_ddot[j] / o.acceleration_scale;
        features[8][j] = lane.xhat.xhat3[j] / o.disturbance_scale;
        features[9][j] = tau_w[j] / shared.phi;
        features[10][j] = lane.state.theta[j] / o.angle_scale;
        features[11][j] = lane.state.theta_dot[j] / o.velocity_scale;
        features[12][j] = s.step_error[i][j] / o.error_scale;
    }
    // The first ten features, the previous action, then the optional ones.
    let head = features[..10].iter().flatten();
    let privileged = features[10..12]
        .iter()
        .flatten()
        .take(if o.privileged { 4 } else { 0 });
    let mean = features[12].iter().take(if o.mean_error { 2 } else { 0 });
    let values = head
        .chain(s.prev_action[i].iter())
        .chain(privileged)
        .chain(mean);
    let mut finite = true;
    for (v, &x) in buf.iter_mut().zip(values) {
        finite &= x.is_finite();
        *v = if x.is_finite() { to_f32(x) } else { 0.0 };
    }
    let tau = s.last_tau[i];
    let st = &lane.state;
    s.out.render_state[RENDER_WIDTH * i..RENDER_WIDTH * (i + 1)].copy_from_slice(&[
        st.theta[0],
        st.theta[1],
        st.theta_dot[0],
        st.theta_dot[1],
        r.theta_d[0],
        r.theta_d[1],
        tau[0],
        tau[1],
        t,
    ]);
    finite
}
