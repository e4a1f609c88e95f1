//! Output limiter (docs/model.md §10.4; paper eqs. 54–55):
//! `τ = clamp(τw (1 − exp(−μ t)), −φ, φ)` element-wise, `t` the time since
//! the episode started. The smooth start removes the initial torque spike;
//! the clamp respects the actuator.

use hydroarm_numerics::fast::exp;
use hydroarm_numerics::{Lanes, Pair};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::error::{check, Result};
use crate::gains::{GainLanes, Gains, Param};

/// Past this `μ t`, `exp(−μ t)` is below half an ulp of 1, so the ramp is
/// exactly 1 and its `exp` is skipped without changing a bit.
const RAMP_DONE: f64 = 40.0;

/// Limiter parameters; `Default` is the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimiterParams {
    /// Ramp rate `μ` of the smooth start (1/s).
    pub mu: f64,
    /// Torque bound `φ` (N·m); the actuator peak is 60 N·m.
    pub phi_max: f64,
}

impl Default for LimiterParams {
    fn default() -> Self {
        Self {
            mu: 5000.0,
            phi_max: 50.0,
        }
    }
}

/// The limiter; when disabled, both the ramp and the clamp are off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limiter {
    params: LimiterParams,
    enabled: bool,
}

impl Limiter {
    /// Builds the limiter, switched on or off.
    pub fn new(params: LimiterParams, enabled: bool) -> Result<Self> {
        check(
            "mu",
            params.mu,
            params.mu > 0.0 && params.mu <= 1e8,
            "must be in (0, 1e8] 1/s",
        )?;
        check(
            "phi_max",
            params.phi_max,
            params.phi_max > 0.0 && params.phi_max <= 1e4,
            "must be in (0, 1e4] N·m",
        )?;
        Ok(Self { params, enabled })
    }

    /// The parameters.
    pub fn params(&self) -> &LimiterParams {
        &self.params
    }

    /// Whether ramp and clamp are on.
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// The smooth-start factor `1 − exp(−μ t)` with the limiter's own `μ`.
    #[inline]
    pub fn ramp(&self, t: f64) -> f64 {
        ramp_lanes(Lanes([self.params.mu]), Lanes([t])).0[0]
    }

    /// The applied torque for the commanded `τw` at time `t`, with the
    /// limiter's own `μ` and `φ`.
    #[inline]
    pub fn apply(&self, tau_w: &Vector2<f64>, t: f64) -> Vector2<f64> {
        let mut gains = Gains::default();
        gains.set(Param::Mu, [self.params.mu; 2]);
        gains.set(Param::PhiMax, [self.params.phi_max; 2]);
        let tau = self.apply_lanes(
            &GainLanes::splat(&gains),
            &[Lanes([tau_w[0]]), Lanes([tau_w[1]])],
            Lanes([t]),
        );
        Vector2::new(tau[0].0[0], tau[1].0[0])
    }

    /// [`Limiter::apply`] for `L` lanes, each at its own time `t` with its
    /// own `μ` and `φ` (per joint).
    #[inline(always)]
    pub fn apply_lanes<const L: usize>(
        &self,
        g: &GainLanes<L>,
        tau_w: &Pair<L>,
        t: Lanes<L>,
    ) -> Pair<L> {
        if !self.enabled {
            return *tau_w;
        }
        let (mu, phi) = (g.at(Param::Mu), g.at(Param::PhiMax));
        std::array::from_fn(|j| {
            let ramp = ramp_lanes(mu[j], t);
            (tau_w[j] * ramp).clamp_lanes(-phi[j], phi[j])
        })
    }
}

/// The smooth-start factor `1 − exp(−μ t)` for `L` lanes; `exp` is skipped
/// once every lane is past the ramp.
#[inline(always)]
fn ramp_lanes<const L: usize>(mu: Lanes<L>, t: Lanes<L>) -> Lanes<L> {
    let x = t * mu;
    let done = x.gt(Lanes::splat(RAMP_DONE));
    if done.all() {
        return Lanes::splat(1.0);
    }
    done.select(Lanes::splat(1.0), 1.0 - exp(-x))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_starts_at_zero_and_reaches_one() {
        let lim = Limiter::new(LimiterParams::default(), true).unwrap();
        assert_eq!(lim.ramp(0.0), 0.0);
        let t = 1.0 / 5000.0;
        assert!((lim.ramp(t) - (1.0 - (-1.0f64).exp())).abs() < 1e-16);
        // The shortcut changes no bit.
        let just_past = RAMP_DONE / 5000.0 * 1.000001;
        assert_eq!(1.0 - (-5000.0 * just_past).exp(), 1.0);
        assert_eq!(lim.ramp(just_past), 1.0);
    }

    #[test]
    fn clamps_at_phi_and_passes_through_inside() {
        let lim = Limiter::new(LimiterParams::default(), true).unwrap();
        let out = lim.apply(&Vector2::new(80.0, -75.0), 1.0);
        assert_eq!(out, Vector2::new(50.0, -50.0));
        let out = lim.apply(&Vector2::new(12.5, -3.0), 1.0);
        assert_eq!(out, Vector2::new(12.5, -3.0));
        assert_eq!(lim.apply(&Vector2::new(80.0, -75.0), 0.0), Vector2::zeros());
    }

    #[test]
    fn disabled_limiter_is_identity() {
        let lim = Limiter::new(LimiterParams::default(), false).unwrap();
        assert_eq!(
            lim.apply(&Vector2::new(98.0, -120.0), 0.0),
            Vector2::new(98.0, -120.0)
        );
    }

    #[test]
    fn rejects_bad_parameters() {
        let msg = Limiter::new(
            LimiterParams {
                phi_max: 0.0,
                ..Default::default()
            },
            true,
        )
        .unwrap_err()
        .to_string();
        assert!(msg.contains("phi_max"), "{msg}");
        let msg = Limiter::new(
            LimiterParams {
                mu: f64::NAN,
                ..Default::default()
            },
            true,
        )
        .unwrap_err()
        .to_string();
        assert!(msg.contains("mu") && msg.contains("finite"), "{msg}");
    }
}
