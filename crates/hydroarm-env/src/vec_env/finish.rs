//! The end of an agent step: reward and its terms, termination and
//! truncation, episode metrics and the same-step autoreset.

use super::batch::Slots;
use super::block::EpisodeLanes;
use super::observation::{write_observation, ObservationLanes};
use super::reset::reset_one;
use super::{Phase, Shared, REWARD_TERMS};
use crate::config::Autoreset;

/// Why an episode terminated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum Divergence {
    /// It did not.
    #[default]
    None = 0,
    /// A tracking error exceeded `max_error`.
    MaxError = 1,
    /// The state stopped being finite (it was left at its last finite value).
    NonFinite = 2,
}

/// What one agent step of an environment added up over its ticks.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct StepTotals {
    pub(super) abs_e: [f64; 2],
    /// The sum of the measured tracking error `θd − y` over the ticks.
    pub(super) measured_e: [f64; 2],
    pub(super) tau_sq: [f64; 2],
    pub(super) power: [f64; 2],
    pub(super) ticks: u32,
    pub(super) last_tau: [f64; 2],
    pub(super) divergence: Divergence,
}

/// Rewards, flags, observation and episode end of environment `i` after
/// the ticks of its agent step; lane `l` of `observation` holds its
/// observation's features at its new state, and lane `l` of `resident`, if
/// given, its running episode's closed loop and metric sums (which its own
/// slots then lack).
#[allow(clippy::too_many_arguments)]
pub(super) fn finish_step<const L: usize>(
    shared: &Shared,
    s: &mut Slots<'_>,
    i: usize,
    totals: &StepTotals,
    observation: &ObservationLanes<L>,
    l: usize,
    resident: Option<&EpisodeLanes<L>>,
) {
    let config = &shared.config;
    let dim = s.action_dim;
    let StepTotals {
        abs_e,
        measured_e,
        tau_sq,
        power,
        ticks,
        last_tau,
        divergence,
    } = *totals;
    s.last_tau[i] = last_tau;
    s.steps[i] += 1;
    let n = ticks as f64;
    let tracking = (abs_e[0] + abs_e[1]) / n;
    let torque = (tau_sq[0] + tau_sq[1]) / n;
    let power = (power[0] + power[1]) / n;
    s.step_error[i] = [measured_e[0] / n, measured_e[1] / n];
    let a = &s.actions[dim * i..dim * (i + 1)];
    // The rate and the copy in one pass: a copy of its own, of a length
    // known only at run time, would be a call of `memcpy` for two values.
    let mut action_rate = 0.0;
    for (p, &a) in s.prev_action[i].iter_mut().zip(a) {
        action_rate += (a - *p).powi(2);
        *p = a;
    }
    let w = &config.reward;
    s.out.rewards[i] =
        -tracking / w.e_scale - w.w_u * torque - w.w_da * action_rate - w.w_p * power;
    s.out.reward_terms[REWARD_TERMS * i..REWARD_TERMS * (i + 1)].copy_from_slice(&[
        tracking,
        torque,
        action_rate,
        power,
    ]);
    // The second line behind the config's domains: an observation or a reward
    // that would not be finite ends the episode as a divergence, and the
    // outputs carry zeros in its place.
    let obs_finite = write_observation(shared, s, i, observation, l, false);
    let reward_finite = s.out.rewards[i].is_finite();
    if !reward_finite {
        s.out.rewards[i] = 0.0;
        s.out.reward_terms[REWARD_TERMS * i..REWARD_TERMS * (i + 1)].fill(0.0);
    }
    let divergence = if divergence == Divergence::None && !(obs_finite && reward_finite) {
        Divergence::NonFinite
    } else {
        divergence
    };
    let terminated = divergence != Divergence::None;
    let truncated = !terminated && s.steps[i] >= shared.episode_steps;
    s.out.terminated[i] = terminated;
    s.out.truncated[i] = truncated;
    s.out.diverged[i] = divergence as u8;
    if terminated || truncated {
        if let Some(lanes) = resident {
            lanes.write_back(l, &mut s.lanes[i], &mut s.metrics[i]);
        }
        s.finished[i] = s.metrics[i].finish();
        s.phase[i] = Phase::Ended;
        if config.autoreset == Autoreset::SameStep {
            write_observation(shared, s, i, observation, l, true);
            let (reward, diverged) = (s.out.rewards[i], s.out.diverged[i]);
            let saved: [f64; REWARD_TERMS] = s.out.reward_terms
                [REWARD_TERMS * i..REWARD_TERMS * (i + 1)]
                .try_into()
                .expect("width");
            reset_one(shared, s, i);
            // The step's outcome stays visible beside the new episode's first observation.
            s.out.rewards[i] = reward;
            s.out.terminated[i] = terminated;
            s.out.truncated[i] = truncated;
            s.out.diverged[i] = diverged;
            s.out.reward_terms[REWARD_TERMS * i..REWARD_TERMS * (i + 1)].copy_from_slice(&saved);
            s.out.has_final[i] = true;
        }
    }
}
