//! The controller parameters that may differ from lane to lane
//! (docs/model.md §12.2): the observer's gains, the law's gains and the
//! limiter's ramp and bound, one value per joint.
//!
//! A [`Baseline`](crate::Baseline) keeps what defines its structure (the
//! observer and law kinds, the exponents, the velocity signal, the nominal
//! model, whether the limiter is on); the values of the [`Param`]s come with
//! each call, as a [`GainLanes`] of `L` lanes, so that every environment of
//! a batch may run its own gains through the one kernel. A lane computes
//! exactly what the scalar path computes with the same values: the gains
//! enter the same IEEE operations in the same order whether they are
//! splatted constants or per-lane values.

use hydroarm_numerics::{Lanes, Pair};
use serde::{Deserialize, Serialize};

use crate::error::{ControlError, Result};
use crate::law::{ClassicalParams, LawKind, SlidingModeParams};
use crate::limiter::LimiterParams;
use crate::observer::ObserverParams;

/// The part of a baseline a parameter belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Section {
    /// The observer (`observer_params`).
    Observer,
    /// The control law (`law_params` or `classical_params`).
    Law,
    /// The output limiter (`limiter`).
    Limiter,
}

impl Section {
    /// Its name in schedules, reset options and randomisation ranges.
    pub fn name(self) -> &'static str {
        match self {
            Section::Observer => "observer",
            Section::Law => "law",
            Section::Limiter => "limiter",
        }
    }
}

/// A controller parameter that may differ from lane to lane.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Param {
    /// Observer gain `k1` of the angle channel.
    ObserverK1,
    /// Observer gain `k2` of the velocity channel.
    ObserverK2,
    /// Observer gain `k3` of the disturbance channel.
    ObserverK3,
    /// FTESO switching gain `η1`.
    Eta1,
    /// FTESO switching gain `η2`.
    Eta2,
    /// FTESO switching gain `η3`.
    Eta3,
    /// Linear sliding gain `K1` (1/s).
    K1,
    /// Terminal sliding gain `K2`.
    K2,
    /// Switching gain `ε` of `ε tanh(ψ S)`.
    Epsilon,
    /// Boundary sharpness `ψ`.
    Psi,
    /// Proportional reaching gain `ϖ`.
    Varpi,
    /// The classical law's proportional gain `Kp`.
    Kp,
    /// PID's integral gain `Ki`.
    Ki,
    /// The classical law's derivative gain `Kd`.
    Kd,
    /// PID's anti-windup bound on `∫e dt` (rad·s).
    IntegralLimit,
    /// The limiter's ramp rate `μ` (1/s).
    Mu,
    /// The limiter's torque bound `φ` (N·m).
    PhiMax,
}

/// The number of [`Param`]s.
pub const PARAMS: usize = 17;

impl Param {
    /// Every parameter, in the order of a [`Gains`] array.
    pub const ALL: [Param; PARAMS] = [
        Param::ObserverK1,
        Param::ObserverK2,
        Param::ObserverK3,
        Param::Eta1,
        Param::Eta2,
        Param::Eta3,
        Param::K1,
        Param::K2,
        Param::Epsilon,
        Param::Psi,
        Param::Varpi,
        Param::Kp,
        Param::Ki,
        Param::Kd,
        Param::IntegralLimit,
        Param::Mu,
        Param::PhiMax,
    ];

    /// Its section.
    pub fn section(self) -> Section {
        use Param::*;
        match self {
            ObserverK1 | ObserverK2 | ObserverK3 | Eta1 | Eta2 | Eta3 => Section::Observer,
            Mu | PhiMax => Section::Limiter,
            _ => Section::Law,
        }
    }

    /// Its name within its section: the field name of `observer_params`,
    /// `law_params`, the classical gains or `limiter`.
    pub fn name(self) -> &'static str {
        use Param::*;
        match self {
            ObserverK1 | K1 => "k1",
            ObserverK2 | K2 => "k2",
            ObserverK3 => "k3",
            Eta1 => "eta1",
            Eta2 => "eta2",
            Eta3 => "eta3",
            Epsilon => "epsilon",
            Psi => "psi",
            Varpi => "varpi",
            Kp => "kp",
            Ki => "ki",
            Kd => "kd",
            IntegralLimit => "integral_limit",
            Mu => "mu",
            PhiMax => "phi_max",
        }
    }

    /// `section.name`, e.g. `law.k1`, `observer.k3`, `limiter.mu`.
    pub fn key(self) -> String {
        format!("{}.{}", self.section().name(), self.name())
    }

    /// The parameter called `key` (`section.name`).
    pub fn from_key(key: &str) -> Option<Param> {
        Param::ALL.into_iter().find(|p| p.key() == key)
    }

    /// Its domain `(lo, hi, lo_included)`, the one the configuration's
    /// validation enforces on the same field.
    pub fn domain(self) -> (f64, f64, bool) {
        use Param::*;
        match self {
            ObserverK1 => (0.0, 1e6, false),
            ObserverK2 => (0.0, 1e10, false),
            ObserverK3 => (0.0, 1e14, false),
            Eta1 | Eta2 | Eta3 => (0.0, 1e4, true),
            K1 | K2 => (0.0, 1e5, false),
            Epsilon | Varpi => (0.0, 1e5, true),
            Psi => (0.0, 1e4, true),
            Kp | Ki | Kd => (0.0, 1e7, true),
            IntegralLimit => (0.0, 1e4, false),
            Mu => (0.0, 1e8, false),
            PhiMax => (0.0, 1e4, false),
        }
    }

    /// Whether `value` lies in its domain.
    pub fn admits(self, value: f64) -> bool {
        let (lo, hi, lo_included) = self.domain();
        value.is_finite() && value <= hi && (value > lo || (lo_included && value == lo))
    }

    /// Its domain as a sentence, for error messages.
    pub fn domain_text(self) -> String {
        let (lo, hi, lo_included) = self.domain();
        format!(
            "must be in {}{lo:e}, {hi:e}]",
            if lo_included { "[" } else { "(" }
        )
    }
}

/// The value of every [`Param`] for both joints: one lane's controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gains(pub [[f64; 2]; PARAMS]);

impl Gains {
    /// The values of the configuration's parameter sets; `kind` picks the
    /// classical gains (`pd`, `pid` or `ctc`) that `Kp` and `Kd` take (PD's
    /// for the sliding-mode laws, which do not use them); `Ki` and the
    /// integral bound are PID's.
    pub fn new(
        observer: &ObserverParams,
        sliding: &SlidingModeParams,
        classical: &ClassicalParams,
        kind: LawKind,
        limiter: &LimiterParams,
    ) -> Self {
        let both = |v: f64| [v, v];
        let (kp, kd) = match kind {
            LawKind::Pid => (classical.pid.kp, classical.pid.kd),
            LawKind::Ctc => (classical.ctc.kp, classical.ctc.kd),
            _ => (classical.pd.kp, classical.pd.kd),
        };
        Self([
            both(observer.k1),
            both(observer.k2),
            both(observer.k3),
            both(observer.eta1),
            both(observer.eta2),
            both(observer.eta3),
            sliding.k1,
            sliding.k2,
            both(sliding.epsilon),
            both(sliding.psi),
            both(sliding.varpi),
            kp,
            classical.pid.ki,
            kd,
            classical.pid.integral_limit,
            both(limiter.mu),
            both(limiter.phi_max),
        ])
    }

    /// The values of `p` (joint 1, joint 2).
    #[inline(always)]
    pub fn get(&self, p: Param) -> [f64; 2] {
        self.0[p as usize]
    }

    /// Sets the values of `p`.
    #[inline(always)]
    pub fn set(&mut self, p: Param, values: [f64; 2]) {
        self.0[p as usize] = values;
    }

    /// Checks every value against its parameter's domain; the error names
    /// the parameter and the joint (`law.k1[1]`) and the value.
    pub fn validate(&self) -> Result<()> {
        for p in Param::ALL {
            for (j, v) in self.get(p).into_iter().enumerate() {
                if !p.admits(v) {
                    return Err(ControlError::InvalidGain {
                        field: format!("{}[{j}]", p.key()),
                        value: v,
                        reason: p.domain_text(),
                    });
                }
            }
        }
        Ok(())
    }
}

impl Default for Gains {
    /// The paper's parameters (with the classical PD gains).
    fn default() -> Self {
        Self::new(
            &ObserverParams::default(),
            &SlidingModeParams::default(),
            &ClassicalParams::default(),
            LawKind::Gftsmc,
            &LimiterParams::default(),
        )
    }
}

/// The [`Gains`] of `L` lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainLanes<const L: usize>(pub [Pair<L>; PARAMS]);

impl<const L: usize> GainLanes<L> {
    /// `gains` in every lane.
    #[inline]
    pub fn splat(gains: &Gains) -> Self {
        Self(gains.0.map(|[a, b]| [Lanes::splat(a), Lanes::splat(b)]))
    }

    /// Sets lane `l` to `gains`.
    #[inline]
    pub fn set(&mut self, l: usize, gains: &Gains) {
        for (lanes, [a, b]) in self.0.iter_mut().zip(gains.0) {
            lanes[0].0[l] = a;
            lanes[1].0[l] = b;
        }
    }

    /// The lanes of `p`.
    #[inline(always)]
    pub fn at(&self, p: Param) -> &Pair<L> {
        &self.0[p as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip_and_are_unique() {
        for p in Param::ALL {
            assert_eq!(Param::from_key(&p.key()), Some(p));
            assert_eq!(Param::ALL[p as usize], p);
        }
        assert_eq!(Param::from_key("law.k3"), None);
        assert_eq!(Param::from_key("observer.k1"), Some(Param::ObserverK1));
        assert_eq!(Param::from_key("law.k1"), Some(Param::K1));
    }

    #[test]
    fn gains_take_the_configured_values() {
        let mut classical = ClassicalParams::default();
        classical.ctc.kp = [11.0, 12.0];
        let g = Gains::new(
            &ObserverParams::default(),
            &SlidingModeParams {
                k1: [1.0, 2.0],
                ..Default::default()
            },
            &classical,
            LawKind::Ctc,
            &LimiterParams::default(),
        );
        assert_eq!(g.get(Param::K1), [1.0, 2.0]);
        assert_eq!(g.get(Param::Kp), [11.0, 12.0]);
        assert_eq!(g.get(Param::ObserverK2), [16_880.0; 2]);
        assert_eq!(g.get(Param::PhiMax), [50.0; 2]);
        g.validate().unwrap();
    }

    #[test]
    fn values_outside_the_domain_are_named() {
        let mut g = Gains::default();
        g.set(Param::Psi, [5.0, -1.0]);
        let msg = g.validate().unwrap_err().to_string();
        assert!(msg.contains("`law.psi[1]` = -1"), "{msg}");
        g.set(Param::Psi, [5.0, 5.0]);
        g.set(Param::ObserverK1, [0.0, 1.0]);
        let msg = g.validate().unwrap_err().to_string();
        assert!(msg.contains("`observer.k1[0]` = 0"), "{msg}");
        // Zero is inside a half-open domain that includes it.
        g.set(Param::ObserverK1, [1.0, 1.0]);
        g.set(Param::Eta2, [0.0, 0.0]);
        g.validate().unwrap();
        g.set(Param::Mu, [f64::NAN, 1.0]);
        assert!(g.validate().is_err());
    }

    #[test]
    fn lanes_hold_each_lane_its_own_values() {
        let mut lanes = GainLanes::<4>::splat(&Gains::default());
        let mut g = Gains::default();
        g.set(Param::Varpi, [3.0, 4.0]);
        lanes.set(2, &g);
        assert_eq!(lanes.at(Param::Varpi)[0].0, [80.0, 80.0, 3.0, 80.0]);
        assert_eq!(lanes.at(Param::Varpi)[1].0, [80.0, 80.0, 4.0, 80.0]);
    }
}
