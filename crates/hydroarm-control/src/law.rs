//! Sliding-mode control laws (docs/model.md §10; paper eqs. 48–53, 67, 68).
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
//! ```

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use hydroarm_numerics::fast::{pow, tanh};
use hydroarm_numerics::{Lanes, Pair};
use hydroarm_plant::Sym;

use crate::error::{check, ControlError, Result};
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
}

/// A control law giving the commanded torque `τw`.
pub trait ControlLaw {
    /// `τw` for this tick, for `L` lanes.
    fn torque_lanes<const L: usize>(&self, input: &LawInputLanes<L>) -> Pair<L>;

    /// `τw` for this tick.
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
        };
        let tau = self.torque_lanes(&lanes);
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
}

impl LawKind {
    /// Every kind.
    pub const ALL: [LawKind; 3] = [LawKind::Gftsmc, LawKind::Smc, LawKind::Ftsmc];

    /// The name used in baseline names.
    pub fn name(self) -> &'static str {
        match self {
            LawKind::Gftsmc => "gftsmc",
            LawKind::Smc => "smc",
            LawKind::Ftsmc => "ftsmc",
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
                expected: "gftsmc, smc, ftsmc".to_owned(),
            })
    }
}

/// One sliding-mode law of the family: which of the linear and terminal
/// terms are on decides GFTSMC, SMC or FTSMC.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SlidingMode {
    params: SlidingModeParams,
    linear: bool,
    terminal: bool,
    ratio: f64,
}

impl SlidingMode {
    fn new(params: &SlidingModeParams, linear: bool, terminal: bool) -> Result<Self> {
        params.validate()?;
        Ok(Self {
            params: *params,
            linear,
            terminal,
            ratio: params.ratio(),
        })
    }

    #[inline(always)]
    fn torque<const L: usize>(&self, input: &LawInputLanes<L>) -> Pair<L> {
        let p = &self.params;
        let mut bracket = [Lanes::splat(0.0); 2];
        for i in 0..2 {
            let (e, e_dot) = (input.e[i], input.e_dot[i]);
            let mut s = e_dot;
            let mut b = input.theta_d_ddot[i] - input.xhat3[i];
            if self.linear {
                s = s + p.k1[i] * e;
                b = b + p.k1[i] * e_dot;
            }
            if self.terminal {
                // |e|^(r−1), and sig^r(e) = |e|^(r−1) e.
                let pow = pow(e.abs(), self.ratio - 1.0);
                s = s + p.k2[i] * pow * e;
                b = b + self.ratio * p.k2[i] * pow * e_dot;
            }
            bracket[i] = b + p.epsilon * tanh(s * p.psi) + p.varpi * s;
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
            fn torque_lanes<const L: usize>(&self, input: &LawInputLanes<L>) -> Pair<L> {
                self.0.torque(input)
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

/// Any of the laws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnyLaw {
    /// GFTSMC.
    Gftsmc(Gftsmc),
    /// SMC.
    Smc(Smc),
    /// FTSMC.
    Ftsmc(Ftsmc),
}

impl AnyLaw {
    /// Builds the law of `kind` from `params`.
    pub fn new(kind: LawKind, params: &SlidingModeParams) -> Result<Self> {
        Ok(match kind {
            LawKind::Gftsmc => AnyLaw::Gftsmc(Gftsmc::new(params)?),
            LawKind::Smc => AnyLaw::Smc(Smc::new(params)?),
            LawKind::Ftsmc => AnyLaw::Ftsmc(Ftsmc::new(params)?),
        })
    }
}

impl ControlLaw for AnyLaw {
    #[inline(always)]
    fn torque_lanes<const L: usize>(&self, input: &LawInputLanes<L>) -> Pair<L> {
        match self {
            AnyLaw::Gftsmc(l) => l.torque_lanes(input),
            AnyLaw::Smc(l) => l.torque_lanes(input),
            AnyLaw::Ftsmc(l) => l.torque_lanes(input),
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
}
