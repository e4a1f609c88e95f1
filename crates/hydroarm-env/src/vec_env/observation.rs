//! The observation (docs/model.md §12) and the render state of one
//! environment, written from its lane.

use super::batch::Slots;
use super::{Shared, RENDER_WIDTH};
use crate::config::ObservationConfig;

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

/// Clamps into `f32`'s finite range (observations stay finite whatever the state).
fn to_f32(x: f64) -> f32 {
    x.clamp(-1e30, 1e30) as f32
}

/// Writes environment `i`'s observation (into `final_obs` if `final_slot`) and
/// its render state; returns whether every feature was finite (a non-finite
/// one is written as 0).
pub(super) fn write_observation(
    shared: &Shared,
    s: &mut Slots<'_>,
    i: usize,
    final_slot: bool,
) -> bool {
    let o = &shared.config.observation;
    let lane = &s.lanes[i];
    let t = lane.tick as f64 * shared.settings.dt_ctrl;
    let r = s.scenarios[i].sample_reference(t);
    let y = lane.y;
    let command = shared.baseline.command(
        &s.active[i],
        &lane.xhat,
        &y,
        &r.theta_d,
        &r.theta_d_dot,
        &r.theta_d_ddot,
    );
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
        features[2][j] = y[j].sin();
        features[3][j] = y[j].cos();
        features[4][j] = lane.xhat.xhat2[j] / o.velocity_scale;
        features[5][j] = r.theta_d[j] / o.angle_scale;
        features[6][j] = r.theta_d_dot[j] / o.velocity_scale;
        features[7][j] = r.theta_d_ddot[j] / o.acceleration_scale;
        features[8][j] = lane.xhat.xhat3[j] / o.disturbance_scale;
        features[9][j] = command.tau_w[j] / shared.phi;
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
