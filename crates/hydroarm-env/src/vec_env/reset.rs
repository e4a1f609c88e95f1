//! Starting an episode: the scenario, the randomised plant and the initial
//! state drawn from the environment's stream, and the first observation.

use hydroarm_plant::{Plant, State};
use hydroarm_scenario::{stream_rng, Scenario, ScenarioRng};
use nalgebra::Vector2;
use rand::RngExt;

use super::batch::Slots;
use super::finish::Divergence;
use super::observation::{write_observation, ObservationLanes};
use super::{Phase, Shared, REWARD_TERMS};
use crate::config::Range;
use crate::metrics::MetricsAccumulator;
use crate::tick::Lane;

/// Draws from `[lo, hi]`, without touching the stream when the range is a point.
fn draw(rng: &mut ScenarioRng, r: Range) -> f64 {
    if r[0] == r[1] {
        r[0]
    } else {
        rng.random_range(r[0]..=r[1])
    }
}

/// Starts a new episode of environment `i` and writes its first observation.
pub(super) fn reset_one(shared: &Shared, s: &mut Slots<'_>, i: usize) {
    let config = &shared.config;
    let rng = &mut s.rngs[i];
    if let Some(seed) = s.seeds[i] {
        *rng = stream_rng(seed, 0);
    }
    s.scenarios[i] = Scenario::new(&shared.scenario, config.duration, rng)
        .expect("scenario validated at construction");
    let z = &config.randomize;
    let mut params = config.plant;
    for (field, range) in [
        (&mut params.cd, z.cd),
        (&mut params.cm, z.cm),
        (&mut params.payload_mass, z.payload_mass),
        (&mut params.m1, z.m1),
        (&mut params.m2, z.m2),
        (&mut params.rho, z.rho),
    ] {
        if let Some(r) = range {
            *field = draw(rng, r);
        }
    }
    s.plants[i] = Plant::new(params).expect("randomisation corners validated at construction");
    let mut gains = s.pinned[i];
    for &(p, range) in &shared.ranges.0 {
        gains.set(p, [draw(rng, range), draw(rng, range)]);
    }
    s.gains[i] = gains;
    s.active[i] = gains;
    let init = &config.initial_state;
    let (mut theta, mut theta_dot) = (Vector2::zeros(), Vector2::zeros());
    if init.relative_to_reference {
        let r = s.scenarios[i].sample_reference(0.0);
        theta = r.theta_d;
        theta_dot = r.theta_d_dot;
    }
    for j in 0..2 {
        theta[j] += draw(rng, init.theta);
        theta_dot[j] += draw(rng, init.theta_dot);
    }
    s.lanes[i] = Lane::start(State { theta, theta_dot }, &shared.settings, rng);
    let (r, y) = (s.scenarios[i].sample_reference(0.0), s.lanes[i].y);
    s.step_error[i] = [r.theta_d[0] - y[0], r.theta_d[1] - y[1]];
    s.metrics[i] = MetricsAccumulator::default();
    s.steps[i] = 0;
    s.prev_action[i].fill(0.0);
    s.last_tau[i] = [0.0; 2];
    s.phase[i] = Phase::Running;
    fresh_outputs(shared, s, i);
}

/// Environment `i`'s outputs at the start of an episode or a restored state:
/// zero reward and flags, and its observation.
pub(super) fn fresh_outputs(shared: &Shared, s: &mut Slots<'_>, i: usize) {
    s.out.rewards[i] = 0.0;
    s.out.terminated[i] = false;
    s.out.truncated[i] = false;
    s.out.has_final[i] = false;
    s.out.diverged[i] = Divergence::None as u8;
    s.out.reward_terms[REWARD_TERMS * i..REWARD_TERMS * (i + 1)].fill(0.0);
    let lanes = ObservationLanes::<1>::of(shared, s, i);
    write_observation(shared, s, i, &lanes, 0, false);
}
