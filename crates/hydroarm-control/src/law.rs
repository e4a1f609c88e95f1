//! Control laws (docs/model.md §10): the paper's sliding-mode laws (eqs.
//! 48–53, 67, 68) and the classical PD, PID and computed-torque baselines.
//!
//! With `e = θd − x̂1`, `ė = θ̇d − x̂̇1` and `r = p/q`, element-wise:
//!
//! ```text
//! GFTSMC  S = ė + K1 e + K2 sig^r(e)
//!         τw = Mw(y) [ θ̈d − x̂3 + K1 ė + r K2 |e|^(r−1) ė + ε tanh(ψ S) + ϖ S ]
//! SMC     S = ė + K1 e
//!         τw = Mw(y) [ θ̈d − x̂3 + K1 ė + ε tanh(ψ S) + ϖ S ]
//! FTSMC   S = ė + K2 sig^r(e)
//!         τw = Mw(y) [ θ̈d − x̂3 + r K2 |e|^(r−1) ė + ε tanh(ψ S) + ϖ S ]
//! PD      τw = Kp e + Kd ė + β − Mw(y) x̂3
//! PID     τw = Kp e + Ki ∫e dt + Kd ė + β − Mw(y) x̂3
//! CTC     τw = Mw(y) [ θ̈d + Kp e + Kd ė − x̂3 ] + β
//! ```
//!
//! `β` is the nominal model's torque the classical laws compensate when the
//! observer estimates no disturbance (`none`, `x̂3 ≡ 0`): `Ĝ(y)` for PD and
//! PID, `b̂(y, v̂)` for CTC ([`ModelTerm`]); with a disturbance observer
//! `β = 0` and `−Mw x̂3` takes its place (docs/model.md §10.5–§10.9).

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use hydroarm_numerics::fast::{pow, tanh};
use hydroarm_numerics::{Lanes, Pair};
use hydroarm_plant::{Plant, PlantParams, Sym};

use crate::error::{check, ControlError, Result};
use crate::gains::{GainLanes, Gains, Param};
use crate::observer::pair;

/// What a law sees at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawInput {
    /// Tracking error on the estimate, `e = θd − x̂1`.
    pub e: Vector2<f64>,
    /// Its rate, `ė = θ̇d − x̂̇1` (or `θ̇d − x̂2`).
    pub e_dot: Vector2<f64>,
    /// Reference acceleration `θ̈d`.
    pub theta_d_ddot: Vector2<f64>,
    /// Lumped-disturbance estimate `x̂3`.
    pub xhat3: Vector2<f64>,
    /// Nominal inertia `Mw(y)` at the measured angles.
    pub mass_matrix: Matrix2<f64>,
    /// The clamped error integral `∫e dt` (PID only).
    pub integral: Vector2<f64>,
    /// The nominal model torque `β` (classical laws only; see [`ModelTerm`]).
    pub model_torque: Vector2<f64>,
}

/// [`LawInput`] for `L` lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawInputLanes<const L: usize> {
    /// `e = θd − x̂1`.
    pub e: Pair<L>,
    /// `ė`.
    pub e_dot: Pair<L>,
    /// `θ̈d`.
    pub theta_d_ddot: Pair<L>,
    /// `x̂3`.
    pub xhat3: Pair<L>,
    /// `Mw(y)`.
    pub mass_matrix: Sym<L>,
    /// `∫e dt` (PID only).
    pub integral: Pair<L>,
    /// `β` (classical laws only).
    pub model_torque: Pair<L>,
}

/// A control law giving the commanded torque `τw`.
pub trait ControlLaw {
    /// `τw` for this tick, for `L` lanes, each with its own gains.
    fn torque_lanes<const L: usize>(
        &self,
        gains: &GainLanes<L>,
        input: &LawInputLanes<L>,
    ) -> Pair<L>;

    /// The values the law was built with, which [`ControlLaw::torque`] uses.
    fn own_gains(&self) -> &Gains;

    /// `τw` for this tick with the law's own gains.
    fn torque(&self, input: &LawInput) -> Vector2<f64> {
        let m = &input.mass_matrix;
        let lanes = LawInputLanes {
            e: pair(&input.e),
            e_dot: pair(&input.e_dot),
            theta_d_ddot: pair(&input.theta_d_ddot),
            xhat3: pair(&input.xhat3),
            mass_matrix: Sym {
                m11: Lanes([m[(0, 0)]]),
                m12: Lanes([m[(0, 1)]]),
                m22: Lanes([m[(1, 1)]]),
            },
            integral: pair(&input.integral),
            model_torque: pair(&input.model_torque),
        };
        let tau = self.torque_lanes(&GainLanes::splat(self.own_gains()), &lanes);
        Vector2::new(tau[0].0[0], tau[1].0[0])
    }
}

/// Gains of the three sliding-mode laws; `Default` is the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SlidingModeParams {
    /// Diagonal of `K1` (linear sliding gain).
    pub k1: [f64; 2],
    /// Diagonal of `K2` (terminal sliding gain).
    pub k2: [f64; 2],
    /// Numerator `p` of the terminal exponent `p/q` (odd).
    pub p: u32,
    /// Denominator `q` of the terminal exponent `p/q` (odd, `q < p < 2q`).
    pub q: u32,
    /// Switching gain `ε` of the `tanh` reaching term.
    pub epsilon: f64,
    /// Boundary sharpness `ψ` of `tanh(ψ S)`.
    pub psi: f64,
    /// Proportional reaching gain `ϖ`.
    pub varpi: f64,
}

impl Default for SlidingModeParams {
    fn default() -> Self {
        Self {
            k1: [60.0, 60.0],
            k2: [60.0, 60.0],
            p: 7,
            q: 5,
            epsilon: 10.0,
            psi: 5.0,
            varpi: 80.0,
        }
    }
}

impl SlidingModeParams {
    /// Checks every field against its domain (`k1`, `k2` in (0, 1e5] 1/s,
    /// `epsilon` and `varpi` in [0, 1e5], `psi` in [0, 1e4], odd `q < p < 2q`
    /// with `p` at most 99); the error names the field and the value.
    pub fn validate(&self) -> Result<()> {
        for (field, v) in [
            ("k1[0]", self.k1[0]),
            ("k1[1]", self.k1[1]),
            ("k2[0]", self.k2[0]),
            ("k2[1]", self.k2[1]),
        ] {
            check(field, v, v > 0.0 && v <= 1e5, "must be in (0, 1e5]")?;
        }
        for (field, v, hi, reason) in [
            ("epsilon", self.epsilon, 1e5, "must be in [0, 1e5]"),
            ("psi", self.psi, 1e4, "must be in [0, 1e4]"),
            ("varpi", self.varpi, 1e5, "must be in [0, 1e5]"),
        ] {
            check(field, v, (0.0..=hi).contains(&v), reason)?;
        }
        let (p, q) = (self.p, self.q);
        check("p", p as f64, p <= 99, "must be at most 99")?;
        check("p", p as f64, p % 2 == 1, "must be odd")?;
        check("q", q as f64, q % 2 == 1, "must be odd")?;
        check("p", p as f64, q < p && p < 2 * q, "must satisfy q < p < 2q")?;
        Ok(())
    }

    fn ratio(&self) -> f64 {
        self.p as f64 / self.q as f64
    }
}

/// Which law a baseline uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LawKind {
    /// [`Gftsmc`], eqs. 48–53.
    Gftsmc,
    /// [`Smc`], eq. 67.
    Smc,
    /// [`Ftsmc`], eq. 68.
    Ftsmc,
    /// [`Pd`], PD with gravity compensation.
    Pd,
    /// [`Pid`], PID with gravity compensation and a clamped integral.
    Pid,
    /// [`Ctc`], computed-torque control.
    Ctc,
}

impl LawKind {
    /// Every kind: the paper's three, then the classical ones.
    pub const ALL: [LawKind; 6] = [
        LawKind::Gftsmc,
        LawKind::Smc,
        LawKind::Ftsmc,
        LawKind::Pd,
        LawKind::Pid,
        LawKind::Ctc,
    ];

    /// The name used in baseline names.
    pub fn name(self) -> &'static str {
        match self {
            LawKind::Gftsmc => "gftsmc",
            LawKind::Smc => "smc",
            LawKind::Ftsmc => "ftsmc",
            LawKind::Pd => "pd",
            LawKind::Pid => "pid",
            LawKind::Ctc => "ctc",
        }
    }

    /// The nominal model torque `β` the law adds when the observer gives no
    /// disturbance estimate.
    pub fn model_term(self) -> ModelTerm {
        match self {
            LawKind::Gftsmc | LawKind::Smc | LawKind::Ftsmc => ModelTerm::None,
            LawKind::Pd | LawKind::Pid => ModelTerm::Gravity,
            LawKind::Ctc => ModelTerm::Bias,
        }
    }
}

impl std::str::FromStr for LawKind {
    type Err = ControlError;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| ControlError::UnknownName {
                what: "law",
                name: s.to_owned(),
                expected: Self::ALL.map(LawKind::name).join(", "),
            })
    }
}

/// The nominal model torque `β` a classical law compensates in place of
/// `−Mw x̂3` when there is no disturbance estimate (docs/model.md §10.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ModelTerm {
    /// `β = 0`.
    None,
    /// `β = Ĝ(y)`, equivalent gravity of the nominal model at the measured angles.
    Gravity,
    /// `β = b̂(y, v̂)`, the nominal model's Coriolis, added-mass velocity,
    /// drag and gravity torque at the measured angles and the velocity estimate.
    Bias,
}

/// Gains of a PD law (diagonal, per joint); part of [`ClassicalParams`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdGains {
    /// Proportional gain `Kp` (N·m/rad, or s⁻² for CTC's outer loop).
    pub kp: [f64; 2],
    /// Derivative gain `Kd` (N·m·s/rad, or s⁻¹ for CTC's outer loop).
    pub kd: [f64; 2],
}

/// Gains of the PID law (diagonal, per joint); part of [`ClassicalParams`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidGains {
    /// Proportional gain `Kp` (N·m/rad).
    pub kp: [f64; 2],
    /// Integral gain `Ki` (N·m/(rad·s)).
    pub ki: [f64; 2],
    /// Derivative gain `Kd` (N·m·s/rad).
    pub kd: [f64; 2],
    /// Anti-windup bound: `∫e dt` is clamped to `±integral_limit` (rad·s).
    pub integral_limit: [f64; 2],
}

/// Gains of the classical laws. `Default` is [`ClassicalParams::matching`]
/// the paper's sliding-mode gains on the paper's plant (docs/model.md §10.9).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClassicalParams {
    /// PD with gravity compensation, `τw = Kp e + Kd ė + Ĝ(y)`.
    pub pd: PdGains,
    /// PID, `τw = Kp e + Ki ∫e dt + Kd ė + Ĝ(y)`.
    pub pid: PidGains,
    /// Computed torque's outer loop, `τw = Mw (θ̈d + Kp e + Kd ė) + b̂`.
    pub ctc: PdGains,
}

impl Default for ClassicalParams {
    fn default() -> Self {
        let plant = Plant::new(PlantParams::default()).expect("the default plant is valid");
        Self::matching(
            &SlidingModeParams::default(),
            &plant,
            crate::LimiterParams::default().phi_max,
        )
    }
}

impl ClassicalParams {
    /// Gains whose closed loops have the poles of the sliding-mode law's
    /// linear part (docs/model.md §10.9): near `S = 0`, with `x̂3 = x3`, the
    /// SMC/GFTSMC error obeys `ë + (K1 + ϖ') ė + K1 ϖ' e = 0` with
    /// `ϖ' = ϖ + ε ψ` (the slope of `ε tanh(ψ S)` at 0), poles `−K1`, `−ϖ'`.
    ///
    /// - CTC: `Kp = K1 ϖ'`, `Kd = K1 + ϖ'` (s⁻², s⁻¹);
    /// - PD, PID: the same scaled by the nominal `Mw_ii` at `θ2 = 0`;
    /// - PID: `Ki = Kp K1 / 10` (integral corner a decade below the slower
    ///   pole) and `integral_limit = (φ / 5) / Ki` (the integral term supplies
    ///   at most a fifth of the limiter's bound `phi_max`).
    pub fn matching(sliding: &SlidingModeParams, nominal: &Plant, phi_max: f64) -> Self {
        let m = nominal.mass_matrix_cos(1.0);
        let inertia = [m[(0, 0)], m[(1, 1)]];
        let varpi = sliding.varpi + sliding.epsilon * sliding.psi;
        let (mut kp, mut kd) = ([0.0; 2], [0.0; 2]);
        for i in 0..2 {
            kp[i] = sliding.k1[i] * varpi;
            kd[i] = sliding.k1[i] + varpi;
        }
        let ctc = PdGains { kp, kd };
        let pd = PdGains {
            kp: [inertia[0] * kp[0], inertia[1] * kp[1]],
            kd: [inertia[0] * kd[0], inertia[1] * kd[1]],
        };
        let ki = [
            pd.kp[0] * sliding.k1[0] / 10.0,
            pd.kp[1] * sliding.k1[1] / 10.0,
        ];
        let pid = PidGains {
            kp: pd.kp,
            ki,
            kd: pd.kd,
            integral_limit: [0.2 * phi_max / ki[0], 0.2 * phi_max / ki[1]],
        };
        Self { pd, pid, ctc }
    }

    /// Checks every gain: `Kp`, `Ki`, `Kd` finite and in [0, 1e7],
    /// `integral_limit` finite and in (0, 1e4]; the error names the field
    /// (`pd.kp[0]`, `pid.integral_limit[1]`, …) and the value.
    pub fn validate(&self) -> Result<()> {
        let (pd, pid, ctc) = (&self.pd, &self.pid, &self.ctc);
        for (field, v) in [
            ("pd.kp[0]", pd.kp[0]),
            ("pd.kp[1]", pd.kp[1]),
            ("pd.kd[0]", pd.kd[0]),
            ("pd.kd[1]", pd.kd[1]),
            ("pid.kp[0]", pid.kp[0]),
            ("pid.kp[1]", pid.kp[1]),
            ("pid.ki[0]", pid.ki[0]),
            ("pid.ki[1]", pid.ki[1]),
            ("pid.kd[0]", pid.kd[0]),
            ("pid.kd[1]", pid.kd[1]),
            ("ctc.kp[0]", ctc.kp[0]),
            ("ctc.kp[1]", ctc.kp[1]),
            ("ctc.kd[0]", ctc.kd[0]),
            ("ctc.kd[1]", ctc.kd[1]),
        ] {
            check(field, v, (0.0..=1e7).contains(&v), "must be in [0, 1e7]")?;
        }
        for (field, v) in [
            ("pid.integral_limit[0]", pid.integral_limit[0]),
            ("pid.integral_limit[1]", pid.integral_limit[1]),
        ] {
            check(field, v, v > 0.0 && v <= 1e4, "must be in (0, 1e4]")?;
        }
        Ok(())
    }
}

/// One sliding-mode law of the family: which of the linear and terminal
/// terms are on decides GFTSMC, SMC or FTSMC.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SlidingMode {
    gains: Gains,
    linear: bool,
    terminal: bool,
    ratio: f64,
}

impl SlidingMode {
    fn new(params: &SlidingModeParams, linear: bool, terminal: bool) -> Result<Self> {
        params.validate()?;
        let gains = Gains::new(
            &Default::default(),
            params,
            &ClassicalParams::default(),
            LawKind::Gftsmc,
            &Default::default(),
        );
        Ok(Self {
            gains,
            linear,
            terminal,
            ratio: params.ratio(),
        })
    }

    #[inline(always)]
    fn torque<const L: usize>(&self, g: &GainLanes<L>, input: &LawInputLanes<L>) -> Pair<L> {
        let (k1, k2) = (g.at(Param::K1), g.at(Param::K2));
        let (epsilon, psi, varpi) = (g.at(Param::Epsilon), g.at(Param::Psi), g.at(Param::Varpi));
        let mut bracket = [Lanes::splat(0.0); 2];
        for i in 0..2 {
            let (e, e_dot) = (input.e[i], input.e_dot[i]);
            let mut s = e_dot;
            let mut b = input.theta_d_ddot[i] - input.xhat3[i];
            if self.linear {
                s = s + k1[i] * e;
                b = b + k1[i] * e_dot;
            }
            if self.terminal {
                // |e|^(r−1), and sig^r(e) = |e|^(r−1) e.
                let pow = pow(e.abs(), self.ratio - 1.0);
                s = s + k2[i] * pow * e;
                b = b + self.ratio * k2[i] * pow * e_dot;
            }
            bracket[i] = b + epsilon[i] * tanh(s * psi[i]) + varpi[i] * s;
        }
        input.mass_matrix.mul(&bracket)
    }
}

macro_rules! sliding_law {
    ($(#[$doc:meta])* $name:ident, $linear:expr, $terminal:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $name(SlidingMode);

        impl $name {
            /// Builds the law from `params`.
            pub fn new(params: &SlidingModeParams) -> Result<Self> {
                SlidingMode::new(params, $linear, $terminal).map(Self)
            }
        }

        impl ControlLaw for $name {
            #[inline(always)]
            fn torque_lanes<const L: usize>(
                &self,
                gains: &GainLanes<L>,
                input: &LawInputLanes<L>,
            ) -> Pair<L> {
                self.0.torque(gains, input)
            }

            fn own_gains(&self) -> &Gains {
                &self.0.gains
            }
        }
    };
}

sliding_law!(
    /// Global fast terminal sliding mode control (eqs. 48–53).
    Gftsmc, true, true
);
sliding_law!(
    /// Conventional sliding mode control (eq. 67).
    Smc, true, false
);
sliding_law!(
    /// Fast terminal sliding mode control (eq. 68).
    Ftsmc, false, true
);

/// PD with gravity and buoyancy compensation (docs/model.md §10.6):
/// `τw = Kp e + Kd ė + β − Mw(y) x̂3`, with `β = Ĝ(y)` and `x̂3 ≡ 0` without
/// a disturbance observer, `β = 0` with one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pd {
    gains: Gains,
}

/// The [`Gains`] of a classical law of `kind` built from `params`.
fn classical_gains(params: &ClassicalParams, kind: LawKind) -> Result<Gains> {
    params.validate()?;
    Ok(Gains::new(
        &Default::default(),
        &Default::default(),
        params,
        kind,
        &Default::default(),
    ))
}

impl Pd {
    /// Builds the law from `params.pd`, after checking all of `params`.
    pub fn new(params: &ClassicalParams) -> Result<Self> {
        Ok(Self {
            gains: classical_gains(params, LawKind::Pd)?,
        })
    }
}

/// `Kp e + Kd ė + β − Mw x̂3`, plus `extra` (PID's integral term).
#[inline(always)]
fn pd_torque<const L: usize>(
    kp: &Pair<L>,
    kd: &Pair<L>,
    extra: Pair<L>,
    input: &LawInputLanes<L>,
) -> Pair<L> {
    let compensation = input.mass_matrix.mul(&input.xhat3);
    std::array::from_fn(|i| {
        kp[i] * input.e[i] + extra[i] + kd[i] * input.e_dot[i] + input.model_torque[i]
            - compensation[i]
    })
}

impl ControlLaw for Pd {
    #[inline(always)]
    fn torque_lanes<const L: usize>(&self, g: &GainLanes<L>, input: &LawInputLanes<L>) -> Pair<L> {
        let zero = [Lanes::splat(0.0); 2];
        pd_torque(g.at(Param::Kp), g.at(Param::Kd), zero, input)
    }

    fn own_gains(&self) -> &Gains {
        &self.gains
    }
}

/// PID with gravity and buoyancy compensation and a clamped integral
/// (docs/model.md §10.7): `τw = Kp e + Ki I + Kd ė + β − Mw(y) x̂3`, where
/// `I` is the error integral before this tick, advanced by [`Pid::integrate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pid {
    gains: Gains,
}

impl Pid {
    /// Builds the law from `params.pid`, after checking all of `params`.
    pub fn new(params: &ClassicalParams) -> Result<Self> {
        Ok(Self {
            gains: classical_gains(params, LawKind::Pid)?,
        })
    }

    /// `I_{k+1} = clamp(I_k + e_k dt, −integral_limit, integral_limit)`,
    /// each lane with its own bound.
    #[inline(always)]
    pub fn integrate<const L: usize>(
        &self,
        g: &GainLanes<L>,
        integral: &Pair<L>,
        e: &Pair<L>,
        dt: f64,
    ) -> Pair<L> {
        let limit = g.at(Param::IntegralLimit);
        std::array::from_fn(|i| (integral[i] + e[i] * dt).clamp_lanes(-limit[i], limit[i]))
    }
}

impl ControlLaw for Pid {
    #[inline(always)]
    fn torque_lanes<const L: usize>(&self, g: &GainLanes<L>, input: &LawInputLanes<L>) -> Pair<L> {
        let ki = g.at(Param::Ki);
        let integral = std::array::from_fn(|i| ki[i] * input.integral[i]);
        pd_torque(g.at(Param::Kp), g.at(Param::Kd), integral, input)
    }

    fn own_gains(&self) -> &Gains {
        &self.gains
    }
}

/// Computed-torque control (docs/model.md §10.8):
/// `τw = Mw(y) [θ̈d + Kp e + Kd ė − x̂3] + β`, with `β = b̂(y, v̂)` and
/// `x̂3 ≡ 0` without a disturbance observer, `β = 0` with one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ctc {
    gains: Gains,
}

impl Ctc {
    /// Builds the law from `params.ctc`, after checking all of `params`.
    pub fn new(params: &ClassicalParams) -> Result<Self> {
        Ok(Self {
            gains: classical_gains(params, LawKind::Ctc)?,
        })
    }
}

impl ControlLaw for Ctc {
    #[inline(always)]
    fn torque_lanes<const L: usize>(&self, g: &GainLanes<L>, input: &LawInputLanes<L>) -> Pair<L> {
        let (kp, kd) = (g.at(Param::Kp), g.at(Param::Kd));
        let v: Pair<L> = std::array::from_fn(|i| {
            input.theta_d_ddot[i] + kp[i] * input.e[i] + kd[i] * input.e_dot[i] - input.xhat3[i]
        });
        let tau = input.mass_matrix.mul(&v);
        std::array::from_fn(|i| tau[i] + input.model_torque[i])
    }

    fn own_gains(&self) -> &Gains {
        &self.gains
    }
}

/// Any of the laws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnyLaw {
    /// GFTSMC.
    Gftsmc(Gftsmc),
    /// SMC.
    Smc(Smc),
    /// FTSMC.
    Ftsmc(Ftsmc),
    /// PD.
    Pd(Pd),
    /// PID.
    Pid(Pid),
    /// Computed torque.
    Ctc(Ctc),
}

impl AnyLaw {
    /// Builds the law of `kind` from its parameters; both sets are checked
    /// whichever law is built.
    pub fn new(
        kind: LawKind,
        sliding: &SlidingModeParams,
        classical: &ClassicalParams,
    ) -> Result<Self> {
        sliding.validate()?;
        classical.validate()?;
        Ok(match kind {
            LawKind::Gftsmc => AnyLaw::Gftsmc(Gftsmc::new(sliding)?),
            LawKind::Smc => AnyLaw::Smc(Smc::new(sliding)?),
            LawKind::Ftsmc => AnyLaw::Ftsmc(Ftsmc::new(sliding)?),
            LawKind::Pd => AnyLaw::Pd(Pd::new(classical)?),
            LawKind::Pid => AnyLaw::Pid(Pid::new(classical)?),
            LawKind::Ctc => AnyLaw::Ctc(Ctc::new(classical)?),
        })
    }

    /// The error integral after this tick: [`Pid::integrate`] for PID,
    /// unchanged for every other law.
    #[inline(always)]
    pub fn integrate<const L: usize>(
        &self,
        g: &GainLanes<L>,
        integral: &Pair<L>,
        e: &Pair<L>,
        dt: f64,
    ) -> Pair<L> {
        match self {
            AnyLaw::Pid(l) => l.integrate(g, integral, e, dt),
            _ => *integral,
        }
    }
}

impl ControlLaw for AnyLaw {
    #[inline(always)]
    fn torque_lanes<const L: usize>(&self, g: &GainLanes<L>, input: &LawInputLanes<L>) -> Pair<L> {
        match self {
            AnyLaw::Gftsmc(l) => l.torque_lanes(g, input),
            AnyLaw::Smc(l) => l.torque_lanes(g, input),
            AnyLaw::Ftsmc(l) => l.torque_lanes(g, input),
            AnyLaw::Pd(l) => l.torque_lanes(g, input),
            AnyLaw::Pid(l) => l.torque_lanes(g, input),
            AnyLaw::Ctc(l) => l.torque_lanes(g, input),
        }
    }

    fn own_gains(&self) -> &Gains {
        match self {
            AnyLaw::Gftsmc(l) => l.own_gains(),
            AnyLaw::Smc(l) => l.own_gains(),
            AnyLaw::Ftsmc(l) => l.own_gains(),
            AnyLaw::Pd(l) => l.own_gains(),
            AnyLaw::Pid(l) => l.own_gains(),
            AnyLaw::Ctc(l) => l.own_gains(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(e: [f64; 2], e_dot: [f64; 2]) -> LawInput {
        LawInput {
            e: Vector2::from(e),
            e_dot: Vector2::from(e_dot),
            theta_d_ddot: Vector2::new(0.3, -0.1),
            xhat3: Vector2::new(1.0, 2.0),
            mass_matrix: Matrix2::new(0.3, 0.1, 0.1, 0.09),
            integral: Vector2::new(0.004, -0.003),
            model_torque: Vector2::new(7.0, -1.5),
        }
    }

    #[test]
    fn gftsmc_matches_equation_50() {
        let p = SlidingModeParams::default();
        let law = Gftsmc::new(&p).unwrap();
        let inp = input([0.02, -0.01], [0.5, 0.2]);
        let r: f64 = 7.0 / 5.0;
        let mut bracket = Vector2::zeros();
        for i in 0..2 {
            let (e, ed): (f64, f64) = (inp.e[i], inp.e_dot[i]);
            // Odd-root form of e^(7/5): the real fifth root, to the 7th power.
            let e_pq = e.signum() * e.abs().powf(0.2).powi(7);
            let s = ed + 60.0 * e + 60.0 * e_pq;
            bracket[i] = inp.theta_d_ddot[i] - inp.xhat3[i]
                + 60.0 * ed
                + r * 60.0 * e.abs().powf(r - 1.0) * ed
                + 10.0 * (5.0 * s).tanh()
                + 80.0 * s;
        }
        let want = inp.mass_matrix * bracket;
        let got = law.torque(&inp);
        assert!((got - want).norm() < 1e-12 * want.norm(), "{got} vs {want}");
    }

    #[test]
    fn smc_and_ftsmc_drop_their_terms() {
        let p = SlidingModeParams::default();
        let inp = input([0.02, -0.01], [0.0, 0.0]);
        // With ė = 0, SMC's S = K1 e and FTSMC's S = K2 sig^r(e).
        let smc = Smc::new(&p).unwrap().torque(&inp);
        let ftsmc = Ftsmc::new(&p).unwrap().torque(&inp);
        let inv = inp.mass_matrix.try_inverse().unwrap();
        let (bs, bf) = (inv * smc, inv * ftsmc);
        for i in 0..2 {
            let e: f64 = inp.e[i];
            let base = inp.theta_d_ddot[i] - inp.xhat3[i];
            let s = 60.0 * e;
            assert!((bs[i] - (base + 10.0 * (5.0 * s).tanh() + 80.0 * s)).abs() < 1e-12);
            let s = 60.0 * e.abs().powf(1.4) * e.signum();
            assert!((bf[i] - (base + 10.0 * (5.0 * s).tanh() + 80.0 * s)).abs() < 1e-12);
        }
    }

    #[test]
    fn zero_error_torque_is_analytic() {
        // At e = 0, ė = 1: bracket = θ̈d − x̂3 + K1 + ε tanh ψ + ϖ, and the terminal term vanishes.
        let law = Gftsmc::new(&SlidingModeParams::default()).unwrap();
        let mut inp = input([0.0, 0.0], [1.0, 1.0]);
        inp.theta_d_ddot = Vector2::zeros();
        inp.xhat3 = Vector2::zeros();
        let b = 60.0 + 10.0 * 5f64.tanh() + 80.0;
        let want = inp.mass_matrix * Vector2::new(b, b);
        assert_eq!(law.torque(&inp), want);
    }

    #[test]
    fn invalid_exponents_and_gains_are_rejected() {
        let bad = [
            (
                "p",
                SlidingModeParams {
                    p: 6,
                    ..Default::default()
                },
            ),
            (
                "p",
                SlidingModeParams {
                    p: 11,
                    q: 5,
                    ..Default::default()
                },
            ),
            (
                "q",
                SlidingModeParams {
                    q: 4,
                    ..Default::default()
                },
            ),
            (
                "k2[1]",
                SlidingModeParams {
                    k2: [60.0, -1.0],
                    ..Default::default()
                },
            ),
            (
                "epsilon",
                SlidingModeParams {
                    epsilon: f64::INFINITY,
                    ..Default::default()
                },
            ),
        ];
        for (field, p) in bad {
            let msg = Gftsmc::new(&p).unwrap_err().to_string();
            assert!(msg.contains(&format!("`{field}`")), "{msg}");
        }
    }

    fn classical() -> ClassicalParams {
        ClassicalParams {
            pd: PdGains {
                kp: [120.0, 40.0],
                kd: [9.0, 3.0],
            },
            pid: PidGains {
                kp: [100.0, 30.0],
                ki: [500.0, 200.0],
                kd: [8.0, 2.0],
                integral_limit: [0.01, 0.02],
            },
            ctc: PdGains {
                kp: [900.0, 400.0],
                kd: [60.0, 40.0],
            },
        }
    }

    #[test]
    fn classical_laws_match_their_formulas() {
        let c = classical();
        let inp = input([0.02, -0.01], [0.5, 0.2]);
        let (m, e, ed) = (inp.mass_matrix, inp.e, inp.e_dot);
        let comp = m * inp.xhat3;
        let diag = |k: [f64; 2], v: Vector2<f64>| Vector2::new(k[0] * v[0], k[1] * v[1]);
        let cases = [
            (
                AnyLaw::Pd(Pd::new(&c).unwrap()),
                diag(c.pd.kp, e) + diag(c.pd.kd, ed) + inp.model_torque - comp,
            ),
            (
                AnyLaw::Pid(Pid::new(&c).unwrap()),
                diag(c.pid.kp, e)
                    + diag(c.pid.ki, inp.integral)
                    + diag(c.pid.kd, ed)
                    + inp.model_torque
                    - comp,
            ),
            (
                AnyLaw::Ctc(Ctc::new(&c).unwrap()),
                m * (inp.theta_d_ddot + diag(c.ctc.kp, e) + diag(c.ctc.kd, ed) - inp.xhat3)
                    + inp.model_torque,
            ),
        ];
        for (law, want) in cases {
            let got = law.torque(&inp);
            assert!(
                (got - want).norm() < 1e-12 * want.norm(),
                "{law:?}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn pid_integral_accumulates_and_clamps_at_its_limit() {
        let c = classical();
        let pid = Pid::new(&c).unwrap();
        let (dt, e) = (1e-3, [Lanes([3.0]), Lanes([-4.0])]);
        let mut integral = [Lanes([0.0]); 2];
        let g = GainLanes::splat(pid.own_gains());
        integral = pid.integrate(&g, &integral, &e, dt);
        assert_eq!([integral[0].0[0], integral[1].0[0]], [3e-3, -4e-3]);
        for _ in 0..100 {
            integral = pid.integrate(&g, &integral, &e, dt);
        }
        assert_eq!([integral[0].0[0], integral[1].0[0]], [0.01, -0.02]);
        // Only PID integrates.
        let pd = AnyLaw::Pd(Pd::new(&c).unwrap());
        assert_eq!(pd.integrate(&g, &integral, &e, dt), integral);
    }

    #[test]
    fn default_gains_have_the_sliding_laws_linear_poles() {
        let s = SlidingModeParams::default();
        let c = ClassicalParams::default();
        let plant = Plant::new(PlantParams::default()).unwrap();
        let m = plant.mass_matrix_cos(1.0);
        let poles = [-s.k1[0], -(s.varpi + s.epsilon * s.psi)];
        for i in 0..2 {
            // CTC's error obeys ë + Kd ė + Kp e = 0: its roots are the poles.
            for r in poles {
                let residual = r * r + c.ctc.kd[i] * r + c.ctc.kp[i];
                assert!(residual.abs() < 1e-9 * c.ctc.kp[i], "{residual}");
            }
            // PD and PID: the same per unit of the joint's inertia at θ2 = 0.
            let inertia = m[(i, i)];
            assert!((c.pd.kp[i] / inertia - c.ctc.kp[i]).abs() < 1e-9 * c.ctc.kp[i]);
            assert!((c.pd.kd[i] / inertia - c.ctc.kd[i]).abs() < 1e-9 * c.ctc.kd[i]);
            assert_eq!((c.pid.kp[i], c.pid.kd[i]), (c.pd.kp[i], c.pd.kd[i]));
            // The integral's corner a decade below the slower pole, and a fifth of φ.
            assert!((c.pid.ki[i] / c.pid.kp[i] - s.k1[i] / 10.0).abs() < 1e-12);
            let phi = crate::LimiterParams::default().phi_max;
            assert!((c.pid.ki[i] * c.pid.integral_limit[i] - phi / 5.0).abs() < 1e-9);
            // Routh: s³ + Kd s² + Kp s + Ki (per unit inertia) is stable.
            assert!(c.pid.kd[i] * c.pid.kp[i] > c.pid.ki[i] * inertia);
        }
        c.validate().unwrap();
    }

    #[test]
    fn invalid_classical_gains_are_rejected_naming_the_field() {
        let mut cases: Vec<(&str, ClassicalParams)> = Vec::new();
        let mut p = classical();
        p.pd.kp[1] = -1.0;
        cases.push(("pd.kp[1]", p));
        let mut p = classical();
        p.pd.kd[0] = f64::NAN;
        cases.push(("pd.kd[0]", p));
        let mut p = classical();
        p.pid.ki[0] = -0.5;
        cases.push(("pid.ki[0]", p));
        let mut p = classical();
        p.ctc.kd[1] = f64::INFINITY;
        cases.push(("ctc.kd[1]", p));
        for bad in [0.0, -0.01, f64::INFINITY, f64::NAN] {
            let mut p = classical();
            p.pid.integral_limit[1] = bad;
            cases.push(("pid.integral_limit[1]", p));
        }
        for (field, p) in cases {
            for kind in [LawKind::Pd, LawKind::Pid, LawKind::Ctc, LawKind::Gftsmc] {
                let msg = AnyLaw::new(kind, &SlidingModeParams::default(), &p)
                    .unwrap_err()
                    .to_string();
                assert!(msg.contains(&format!("`{field}`")), "{msg}");
            }
        }
        let msg = Pid::new(&ClassicalParams {
            pid: PidGains {
                integral_limit: [-0.1, 0.1],
                ..classical().pid
            },
            ..classical()
        })
        .unwrap_err()
        .to_string();
        assert!(msg.contains("-0.1"), "{msg}");
    }

    #[test]
    fn law_names_parse_back() {
        for kind in LawKind::ALL {
            assert_eq!(kind.name().parse::<LawKind>().unwrap(), kind);
        }
        let msg = "pi".parse::<LawKind>().unwrap_err().to_string();
        assert!(msg.contains("pd, pid, ctc"), "{msg}");
    }
}
