//! Extended state observers (docs/model.md §9; paper eq. 22 and its refs. [28], [29]).
//!
//! Per joint, with `x̃1 = x̂1 − y`:
//!
//! ```text
//! x̂̇1 = x̂2 − k1 φ1(x̃1)
//! x̂̇2 = x̂3 + Mw⁻¹(y) τ − k2 φ2(x̃1)
//! x̂̇3 = − k3 φ3(x̃1)
//! ```
//!
//! | observer | φ1 | φ2 | φ3 |
//! |---|---|---|---|
//! | [`Eso`] (linear) | x̃1 | x̃1 | x̃1 |
//! | [`FtesoRef29`] | sig^¾ | sig^¾ | sig^½ |
//! | [`Fteso`] (eq. 22) | sig^α1 + (η1/k1) sgn | sig^α2 + (η2/k2) sgn | sig^α3 + (η3/k3) sgn |
//!
//! [`StateObserver`] (`none`) is the linear observer of `(θ, θ̇)` alone: the
//! ESO with `k3 = 0` and `x̂3 ≡ 0` (docs/model.md §9.1).
//!
//! The right-hand side is evaluated in two parts because the applied torque
//! is known only after the control law has used `x̂̇1`: [`Observer::rates`]
//! gives everything but the input term, and [`ObserverRates::euler_step`]
//! adds `Mw⁻¹(y) τ` and advances the estimates by forward Euler.

use hydroarm_numerics::fast::{pow, sgn};
use hydroarm_numerics::{Lanes, Pair};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::error::{check, Result};
use crate::gains::{GainLanes, Gains, Param};

/// The estimates `x̂1` (angle), `x̂2` (velocity), `x̂3` (lumped disturbance),
/// and the rest of the controller's state: the PID law's error integral,
/// which resets, batches and snapshots with the estimates.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ObserverState {
    /// Angle estimate `x̂1` (rad).
    pub xhat1: Vector2<f64>,
    /// Velocity estimate `x̂2` (rad/s).
    pub xhat2: Vector2<f64>,
    /// Lumped-disturbance estimate `x̂3` (rad/s²).
    pub xhat3: Vector2<f64>,
    /// The PID law's clamped integral of the tracking error `∫e dt` (rad·s);
    /// zero for every other law (docs/model.md §10.7).
    pub integral: Vector2<f64>,
}

/// The observer's right-hand side at one tick, without the input term.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObserverRates {
    /// `x̂̇1`, which the control laws use for the error rate.
    pub xhat1_dot: Vector2<f64>,
    /// `x̂̇2 − Mw⁻¹(y) τ`.
    pub xhat2_dot_free: Vector2<f64>,
    /// `x̂̇3`.
    pub xhat3_dot: Vector2<f64>,
}

impl ObserverRates {
    /// Forward-Euler step of length `dt` with the input acceleration
    /// `Mw⁻¹(y) τ` of the torque actually applied (docs/model.md §11 step 4).
    #[inline]
    pub fn euler_step(
        &self,
        xhat: &ObserverState,
        input_accel: &Vector2<f64>,
        dt: f64,
    ) -> ObserverState {
        RatesLanes::from(self)
            .euler_step(&ObserverLanes::from(xhat), &pair(input_accel), dt)
            .get(0)
    }
}

/// `L` observer states, one lane each: the batched form of [`ObserverState`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObserverLanes<const L: usize> {
    /// Angle estimates `x̂1` (rad).
    pub xhat1: Pair<L>,
    /// Velocity estimates `x̂2` (rad/s).
    pub xhat2: Pair<L>,
    /// Lumped-disturbance estimates `x̂3` (rad/s²).
    pub xhat3: Pair<L>,
    /// The PID law's error integrals `∫e dt` (rad·s).
    pub integral: Pair<L>,
}

impl<const L: usize> ObserverLanes<L> {
    /// Lane `l`.
    #[inline]
    pub fn get(&self, l: usize) -> ObserverState {
        let v = |p: &Pair<L>| Vector2::new(p[0].0[l], p[1].0[l]);
        ObserverState {
            xhat1: v(&self.xhat1),
            xhat2: v(&self.xhat2),
            xhat3: v(&self.xhat3),
            integral: v(&self.integral),
        }
    }

    /// Sets lane `l`.
    #[inline]
    pub fn set(&mut self, l: usize, x: &ObserverState) {
        for j in 0..2 {
            self.xhat1[j].0[l] = x.xhat1[j];
            self.xhat2[j].0[l] = x.xhat2[j];
            self.xhat3[j].0[l] = x.xhat3[j];
            self.integral[j].0[l] = x.integral[j];
        }
    }

    /// Zero in the lanes whose estimates are finite, NaN in the others
    /// ([`Lanes::nan_probe`]). The integral is not checked: it accumulates
    /// errors of estimates that were.
    #[inline(always)]
    pub fn nan_probe(&self) -> Lanes<L> {
        let [a, b] = self.xhat1;
        let [c, d] = self.xhat2;
        let [e, f] = self.xhat3;
        Lanes::nan_probe(&[a, b, c, d, e, f])
    }

    /// Lanes of `a` where `mask` is set, of `b` elsewhere.
    #[inline(always)]
    pub fn select(mask: hydroarm_numerics::Mask<L>, a: &Self, b: &Self) -> Self {
        let pick = |x: &Pair<L>, y: &Pair<L>| [mask.select(x[0], y[0]), mask.select(x[1], y[1])];
        Self {
            xhat1: pick(&a.xhat1, &b.xhat1),
            xhat2: pick(&a.xhat2, &b.xhat2),
            xhat3: pick(&a.xhat3, &b.xhat3),
            integral: pick(&a.integral, &b.integral),
        }
    }
}

impl From<&ObserverState> for ObserverLanes<1> {
    fn from(x: &ObserverState) -> Self {
        Self {
            xhat1: pair(&x.xhat1),
            xhat2: pair(&x.xhat2),
            xhat3: pair(&x.xhat3),
            integral: pair(&x.integral),
        }
    }
}

/// The batched form of [`ObserverRates`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RatesLanes<const L: usize> {
    /// `x̂̇1`.
    pub xhat1_dot: Pair<L>,
    /// `x̂̇2 − Mw⁻¹(y) τ`.
    pub xhat2_dot_free: Pair<L>,
    /// `x̂̇3`.
    pub xhat3_dot: Pair<L>,
}

impl<const L: usize> RatesLanes<L> {
    /// Forward-Euler step of length `dt` with the input acceleration `Mw⁻¹(y) τ`.
    #[inline(always)]
    pub fn euler_step(
        &self,
        xhat: &ObserverLanes<L>,
        input_accel: &Pair<L>,
        dt: f64,
    ) -> ObserverLanes<L> {
        let mut out = *xhat;
        for j in 0..2 {
            out.xhat1[j] = xhat.xhat1[j] + self.xhat1_dot[j] * dt;
            out.xhat2[j] = xhat.xhat2[j] + (self.xhat2_dot_free[j] + input_accel[j]) * dt;
            out.xhat3[j] = xhat.xhat3[j] + self.xhat3_dot[j] * dt;
        }
        out
    }

    /// Lane `l`.
    pub fn get(&self, l: usize) -> ObserverRates {
        let v = |p: &Pair<L>| Vector2::new(p[0].0[l], p[1].0[l]);
        ObserverRates {
            xhat1_dot: v(&self.xhat1_dot),
            xhat2_dot_free: v(&self.xhat2_dot_free),
            xhat3_dot: v(&self.xhat3_dot),
        }
    }
}

impl From<&ObserverRates> for RatesLanes<1> {
    fn from(r: &ObserverRates) -> Self {
        Self {
            xhat1_dot: pair(&r.xhat1_dot),
            xhat2_dot_free: pair(&r.xhat2_dot_free),
            xhat3_dot: pair(&r.xhat3_dot),
        }
    }
}

/// One lane holding `v`.
pub(crate) fn pair(v: &Vector2<f64>) -> Pair<1> {
    [Lanes([v[0]]), Lanes([v[1]])]
}

/// An extended state observer of the per-joint double integrator
/// `θ̈ = x3 + Mw⁻¹ τ`.
pub trait Observer {
    /// The right-hand side terms that do not depend on the input, for `L`
    /// lanes (each lane its own joint pair and its own gains).
    fn rates_lanes<const L: usize>(
        &self,
        gains: &GainLanes<L>,
        xhat: &ObserverLanes<L>,
        y: &Pair<L>,
    ) -> RatesLanes<L>;

    /// The right-hand side terms that do not depend on the input.
    fn rates(&self, gains: &Gains, xhat: &ObserverState, y: &Vector2<f64>) -> ObserverRates {
        self.rates_lanes(
            &GainLanes::splat(gains),
            &ObserverLanes::from(xhat),
            &pair(y),
        )
        .get(0)
    }
}

/// Observer gains and exponents; `Default` is the paper's Table 3, the same
/// gains for all three observers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObserverParams {
    /// Gain `k1` of the angle channel.
    pub k1: f64,
    /// Gain `k2` of the velocity channel.
    pub k2: f64,
    /// Gain `k3` of the disturbance channel.
    pub k3: f64,
    /// FTESO exponent `α1` (default 0.7).
    pub alpha1: f64,
    /// FTESO exponent `α2 = 2α1 − 1` (default 0.4).
    pub alpha2: f64,
    /// FTESO exponent `α3 = 3α1 − 2` (default 0.1).
    pub alpha3: f64,
    /// FTESO switching gain `η1`.
    pub eta1: f64,
    /// FTESO switching gain `η2`.
    pub eta2: f64,
    /// FTESO switching gain `η3`.
    pub eta3: f64,
}

impl Default for ObserverParams {
    fn default() -> Self {
        Self {
            k1: 180.0,
            k2: 16_880.0,
            k3: 30_000.0,
            alpha1: 0.7,
            alpha2: 0.4,
            alpha3: 0.1,
            eta1: 1e-4,
            eta2: 1e-4,
            eta3: 1e-4,
        }
    }
}

impl ObserverParams {
    /// Checks every field against its domain (`k1` in (0, 1e6], `k2` in (0, 1e10],
    /// `k3` in (0, 1e14], `alpha1..3` in (0, 1], `eta1..3` in [0, 1e4]); the error
    /// names the field and the value.
    pub fn validate(&self) -> Result<()> {
        for (field, v, hi, reason) in [
            ("k1", self.k1, 1e6, "must be in (0, 1e6]"),
            ("k2", self.k2, 1e10, "must be in (0, 1e10]"),
            ("k3", self.k3, 1e14, "must be in (0, 1e14]"),
        ] {
            check(field, v, v > 0.0 && v <= hi, reason)?;
        }
        for (field, v) in [
            ("alpha1", self.alpha1),
            ("alpha2", self.alpha2),
            ("alpha3", self.alpha3),
        ] {
            check(field, v, v > 0.0 && v <= 1.0, "must be in (0, 1]")?;
        }
        for (field, v) in [
            ("eta1", self.eta1),
            ("eta2", self.eta2),
            ("eta3", self.eta3),
        ] {
            check(field, v, (0.0..=1e4).contains(&v), "must be in [0, 1e4]")?;
        }
        Ok(())
    }
}

/// The lanes of the gains `k1, k2, k3`.
#[inline(always)]
fn channel_gains<const L: usize>(g: &GainLanes<L>) -> [&Pair<L>; 3] {
    [
        g.at(Param::ObserverK1),
        g.at(Param::ObserverK2),
        g.at(Param::ObserverK3),
    ]
}

/// Linear ESO (paper ref. \[28\]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eso;

impl Eso {
    /// Builds the observer after checking `params` (whose gains `k1, k2,
    /// k3` come with each call, [`crate::Gains`]).
    pub fn new(params: &ObserverParams) -> Result<Self> {
        params.validate()?;
        Ok(Self)
    }
}

impl Observer for Eso {
    #[inline(always)]
    fn rates_lanes<const L: usize>(
        &self,
        g: &GainLanes<L>,
        xhat: &ObserverLanes<L>,
        y: &Pair<L>,
    ) -> RatesLanes<L> {
        let k = channel_gains(g);
        let mut out = RatesLanes::default();
        for i in 0..2 {
            let err = xhat.xhat1[i] - y[i];
            out.xhat1_dot[i] = xhat.xhat2[i] - err * k[0][i];
            out.xhat2_dot_free[i] = xhat.xhat3[i] - err * k[1][i];
            out.xhat3_dot[i] = -err * k[2][i];
        }
        out
    }
}

/// The linear observer of `(θ, θ̇)` alone, `none` in baseline names: the
/// [`Eso`] with `k3 = 0` and `x̂3 ≡ 0`, so that a law gets a velocity
/// estimate but no disturbance compensation (docs/model.md §9.1). Uses `k1`
/// and `k2` of the parameters; `k3` is ignored.
///
/// ```text
/// x̂̇1 = x̂2 − k1 x̃1
/// x̂̇2 = Mw⁻¹(y) τ − k2 x̃1
/// x̂̇3 = 0
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateObserver;

impl StateObserver {
    /// Builds the observer after checking `params`.
    pub fn new(params: &ObserverParams) -> Result<Self> {
        params.validate()?;
        Ok(Self)
    }
}

impl Observer for StateObserver {
    #[inline(always)]
    fn rates_lanes<const L: usize>(
        &self,
        g: &GainLanes<L>,
        xhat: &ObserverLanes<L>,
        y: &Pair<L>,
    ) -> RatesLanes<L> {
        let k = channel_gains(g);
        let mut out = RatesLanes::default();
        for i in 0..2 {
            let err = xhat.xhat1[i] - y[i];
            out.xhat1_dot[i] = xhat.xhat2[i] - err * k[0][i];
            out.xhat2_dot_free[i] = -err * k[1][i];
        }
        out
    }
}

/// Finite-time ESO of the paper's ref. \[29\]: `φ1 = φ2 = sig^¾`, `φ3 = sig^½`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FtesoRef29;

impl FtesoRef29 {
    /// Builds the observer after checking `params`.
    pub fn new(params: &ObserverParams) -> Result<Self> {
        params.validate()?;
        Ok(Self)
    }
}

impl Observer for FtesoRef29 {
    #[inline(always)]
    fn rates_lanes<const L: usize>(
        &self,
        g: &GainLanes<L>,
        xhat: &ObserverLanes<L>,
        y: &Pair<L>,
    ) -> RatesLanes<L> {
        let k = channel_gains(g);
        let mut out = RatesLanes::default();
        for i in 0..2 {
            let err = xhat.xhat1[i] - y[i];
            let s = sgn(err);
            let half = err.abs().sqrt();
            let three_quarters = half * half.sqrt();
            out.xhat1_dot[i] = xhat.xhat2[i] - k[0][i] * three_quarters * s;
            out.xhat2_dot_free[i] = xhat.xhat3[i] - k[1][i] * three_quarters * s;
            out.xhat3_dot[i] = -k[2][i] * half * s;
        }
        out
    }
}

/// The paper's finite-time ESO (eq. 22).
///
/// `|x̃1|^α` is computed by one `powf` per joint: when `α1` and `α2` are
/// integer multiples of `α3` (the defaults 0.7 = 7 × 0.1, 0.4 = 4 × 0.1), the
/// other two powers are integer powers of `|x̃1|^α3`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fteso {
    alpha: [f64; 3],
    multiples: Option<(u32, u32)>,
}

impl Fteso {
    /// Builds the observer from the exponents of `params`, after checking
    /// all of it (the gains `k` and `η` come with each call).
    pub fn new(params: &ObserverParams) -> Result<Self> {
        params.validate()?;
        let alpha = [params.alpha1, params.alpha2, params.alpha3];
        let multiple = |a: f64| {
            let r = a / alpha[2];
            let n = r.round();
            ((r - n).abs() < 1e-9 && (1.0..=64.0).contains(&n)).then_some(n as u32)
        };
        let multiples = multiple(alpha[0]).zip(multiple(alpha[1]));
        Ok(Self { alpha, multiples })
    }

    /// `(|x|^α1, |x|^α2, |x|^α3)` for `x ≥ 0`.
    #[inline(always)]
    fn powers<const L: usize>(&self, x: Lanes<L>) -> (Lanes<L>, Lanes<L>, Lanes<L>) {
        match self.multiples {
            Some((n1, n2)) => {
                let p3 = pow(x, self.alpha[2]);
                (int_pow(p3, n1), int_pow(p3, n2), p3)
            }
            None => (
                pow(x, self.alpha[0]),
                pow(x, self.alpha[1]),
                pow(x, self.alpha[2]),
            ),
        }
    }
}

impl Observer for Fteso {
    #[inline(always)]
    fn rates_lanes<const L: usize>(
        &self,
        g: &GainLanes<L>,
        xhat: &ObserverLanes<L>,
        y: &Pair<L>,
    ) -> RatesLanes<L> {
        let k = channel_gains(g);
        let eta = [g.at(Param::Eta1), g.at(Param::Eta2), g.at(Param::Eta3)];
        let mut out = RatesLanes::default();
        for i in 0..2 {
            let err = xhat.xhat1[i] - y[i];
            let s = sgn(err);
            let (p1, p2, p3) = self.powers(err.abs());
            out.xhat1_dot[i] = xhat.xhat2[i] - (k[0][i] * p1 + eta[0][i]) * s;
            out.xhat2_dot_free[i] = xhat.xhat3[i] - (k[1][i] * p2 + eta[1][i]) * s;
            out.xhat3_dot[i] = -(k[2][i] * p3 + eta[2][i]) * s;
        }
        out
    }
}

/// `x^n` for a small positive `n` by repeated squaring, inlined (`powi`
/// becomes a library call).
#[inline(always)]
fn int_pow<const L: usize>(x: Lanes<L>, n: u32) -> Lanes<L> {
    let (mut result, mut base, mut n) = (Lanes::splat(1.0), x, n);
    while n > 0 {
        if n & 1 == 1 {
            result = result * base;
        }
        base = base * base;
        n >>= 1;
    }
    result
}

/// Which observer a baseline uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ObserverKind {
    /// [`Eso`].
    #[serde(rename = "eso")]
    Eso,
    /// [`FtesoRef29`].
    #[serde(rename = "fteso-ref29")]
    FtesoRef29,
    /// [`Fteso`].
    #[serde(rename = "fteso")]
    Fteso,
    /// [`StateObserver`]: no disturbance observer.
    #[serde(rename = "none")]
    None,
}

impl ObserverKind {
    /// Every kind, in the order of the paper's comparison, then `none`.
    pub const ALL: [ObserverKind; 4] = [
        ObserverKind::Eso,
        ObserverKind::FtesoRef29,
        ObserverKind::Fteso,
        ObserverKind::None,
    ];

    /// The name used in baseline names (`eso`, `fteso-ref29`, `fteso`, `none`).
    pub fn name(self) -> &'static str {
        match self {
            ObserverKind::Eso => "eso",
            ObserverKind::FtesoRef29 => "fteso-ref29",
            ObserverKind::Fteso => "fteso",
            ObserverKind::None => "none",
        }
    }

    /// Whether the observer estimates the lumped disturbance `x̂3` (all but `none`).
    pub fn estimates_disturbance(self) -> bool {
        self != ObserverKind::None
    }
}

/// Any of the observers, dispatched by a `match` (no allocation, no vtable).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnyObserver {
    /// Linear ESO.
    Eso(Eso),
    /// FTESO of ref. \[29\].
    FtesoRef29(FtesoRef29),
    /// FTESO of eq. 22.
    Fteso(Fteso),
    /// No disturbance observer.
    None(StateObserver),
}

impl AnyObserver {
    /// Builds the observer of `kind` from `params`.
    pub fn new(kind: ObserverKind, params: &ObserverParams) -> Result<Self> {
        Ok(match kind {
            ObserverKind::Eso => AnyObserver::Eso(Eso::new(params)?),
            ObserverKind::FtesoRef29 => AnyObserver::FtesoRef29(FtesoRef29::new(params)?),
            ObserverKind::Fteso => AnyObserver::Fteso(Fteso::new(params)?),
            ObserverKind::None => AnyObserver::None(StateObserver::new(params)?),
        })
    }
}

impl Observer for AnyObserver {
    #[inline(always)]
    fn rates_lanes<const L: usize>(
        &self,
        g: &GainLanes<L>,
        xhat: &ObserverLanes<L>,
        y: &Pair<L>,
    ) -> RatesLanes<L> {
        match self {
            AnyObserver::Eso(o) => o.rates_lanes(g, xhat, y),
            AnyObserver::FtesoRef29(o) => o.rates_lanes(g, xhat, y),
            AnyObserver::Fteso(o) => o.rates_lanes(g, xhat, y),
            AnyObserver::None(o) => o.rates_lanes(g, xhat, y),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs an observer on the double integrator `θ̈ = c` (a constant lumped
    /// disturbance, no input); returns the final estimates, the true angle and
    /// rate, and the mean of `x̂3` over the last tenth of the run.
    /// The gains of `params` (the other sections at their defaults).
    fn gains(params: &ObserverParams) -> Gains {
        Gains::new(
            params,
            &Default::default(),
            &Default::default(),
            crate::LawKind::Gftsmc,
            &Default::default(),
        )
    }

    fn run_on_double_integrator(
        obs: &impl Observer,
        params: &ObserverParams,
        c: f64,
        dt: f64,
        steps: usize,
    ) -> (ObserverState, Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let mut xhat = ObserverState::default();
        let (mut th, mut w) = (Vector2::new(0.1, -0.2), Vector2::new(0.0, 0.5));
        let mut sum3 = Vector2::zeros();
        let window = steps / 10;
        for k in 0..steps {
            let rates = obs.rates(&gains(params), &xhat, &th);
            xhat = rates.euler_step(&xhat, &Vector2::zeros(), dt);
            th += w * dt + Vector2::repeat(0.5 * c * dt * dt);
            w += Vector2::repeat(c * dt);
            if k >= steps - window {
                sum3 += xhat.xhat3;
            }
        }
        (xhat, th, w, sum3 / window as f64)
    }

    #[test]
    fn linear_eso_error_decays_at_its_pole_rate() {
        // Characteristic polynomial s³ + k1 s² + k2 s + k3 with a triple pole at −ω.
        let omega: f64 = 20.0;
        let params = ObserverParams {
            k1: 3.0 * omega,
            k2: 3.0 * omega * omega,
            k3: omega.powi(3),
            ..Default::default()
        };
        let eso = Eso::new(&params).unwrap();
        let dt = 1e-5;
        // Error dynamics are linear and autonomous: e(t) = P(t) e^{−ωt} with P quadratic.
        let errors = |steps: usize| {
            let (xhat, th, _, _) = run_on_double_integrator(&eso, &params, 2.0, dt, steps);
            (xhat.xhat1 - th).norm() + (xhat.xhat3 - Vector2::repeat(2.0)).norm() / omega.powi(2)
        };
        let (e1, e2) = (errors(50_000), errors(100_000)); // t = 0.5 s and 1 s
        let rate = (e1 / e2).ln() / 0.5;
        // e^{−ωt} times a quadratic in t: the observed rate is a little below ω.
        assert!(
            rate > 0.8 * omega && rate < 1.05 * omega,
            "observed decay rate {rate}"
        );
        let (xhat, _, w, _) = run_on_double_integrator(&eso, &params, 2.0, dt, 100_000);
        assert!((xhat.xhat2 - w).norm() < 1e-4);
        assert!((xhat.xhat3 - Vector2::repeat(2.0)).norm() < 1e-2);
    }

    #[test]
    fn finite_time_observers_converge_on_a_double_integrator() {
        let params = ObserverParams::default();
        for obs in [
            AnyObserver::new(ObserverKind::FtesoRef29, &params).unwrap(),
            AnyObserver::new(ObserverKind::Fteso, &params).unwrap(),
        ] {
            let (xhat, th, w, mean3) = run_on_double_integrator(&obs, &params, 3.0, 1e-4, 30_000);
            assert!((xhat.xhat1 - th).norm() < 1e-5, "{obs:?}");
            assert!((xhat.xhat2 - w).norm() < 1e-2, "{obs:?}");
            // x̂3 rides a small discrete limit cycle (docs/model.md §11); its mean converges.
            assert!((xhat.xhat3 - Vector2::repeat(3.0)).norm() < 2.0, "{obs:?}");
            assert!(
                (mean3 - Vector2::repeat(3.0)).norm() < 0.05,
                "{obs:?}: {mean3}"
            );
        }
    }

    #[test]
    fn fteso_rates_match_equation_22() {
        let p = ObserverParams::default();
        let obs = Fteso::new(&p).unwrap();
        let xhat = ObserverState {
            xhat1: Vector2::new(0.01, -0.002),
            xhat2: Vector2::new(0.3, 0.1),
            xhat3: Vector2::new(-2.0, 1.0),
            integral: Vector2::zeros(),
        };
        let y = Vector2::new(0.0, 0.0);
        let r = obs.rates(&gains(&p), &xhat, &y);
        for i in 0..2 {
            let e: f64 = xhat.xhat1[i];
            let sig = |a: f64| e.abs().powf(a) * e.signum();
            let want1 = xhat.xhat2[i] - p.k1 * sig(0.7) - p.eta1 * e.signum();
            let want2 = xhat.xhat3[i] - p.k2 * sig(0.4) - p.eta2 * e.signum();
            let want3 = -p.k3 * sig(0.1) - p.eta3 * e.signum();
            assert!((r.xhat1_dot[i] - want1).abs() < 1e-12 * want1.abs().max(1.0));
            assert!((r.xhat2_dot_free[i] - want2).abs() < 1e-11 * want2.abs().max(1.0));
            assert!((r.xhat3_dot[i] - want3).abs() < 1e-11 * want3.abs().max(1.0));
        }
        // Zero innovation gives exactly the integrator chain (sgn(0) = 0).
        let calm = ObserverState { xhat1: y, ..xhat };
        let r0 = obs.rates(&gains(&p), &calm, &y);
        assert_eq!(r0.xhat1_dot, xhat.xhat2);
        assert_eq!(r0.xhat2_dot_free, xhat.xhat3);
        assert_eq!(r0.xhat3_dot, Vector2::zeros());
    }

    #[test]
    fn general_exponents_take_each_power() {
        let p = ObserverParams {
            alpha1: 0.8,
            alpha2: 0.6,
            alpha3: 0.33,
            ..Default::default()
        };
        let obs = Fteso::new(&p).unwrap();
        assert!(obs.multiples.is_none());
        let (a, b, c) = obs.powers(Lanes([0.5]));
        for (got, a) in [(a, 0.8), (b, 0.6), (c, 0.33)] {
            let want = 0.5f64.powf(a);
            assert!((got.0[0] - want).abs() < 1e-15 * want, "{a}");
        }
    }

    #[test]
    fn invalid_gains_are_rejected() {
        for (field, p) in [
            (
                "k2",
                ObserverParams {
                    k2: 0.0,
                    ..Default::default()
                },
            ),
            (
                "alpha1",
                ObserverParams {
                    alpha1: 1.5,
                    ..Default::default()
                },
            ),
            (
                "eta3",
                ObserverParams {
                    eta3: -1.0,
                    ..Default::default()
                },
            ),
            (
                "k1",
                ObserverParams {
                    k1: f64::NAN,
                    ..Default::default()
                },
            ),
        ] {
            let err = Fteso::new(&p).unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        }
    }

    #[test]
    fn state_observer_keeps_xhat3_at_zero_and_tracks_the_velocity() {
        let p = ObserverParams::default();
        let obs = AnyObserver::new(ObserverKind::None, &p).unwrap();
        // A ramp θ = θ0 + w t: no unmodelled acceleration, so the estimates converge exactly.
        let (xhat, th, w, mean3) = run_on_double_integrator(&obs, &p, 0.0, 1e-4, 20_000);
        assert_eq!((xhat.xhat3, mean3), (Vector2::zeros(), Vector2::zeros()));
        assert!((xhat.xhat1 - th).norm() < 1e-9, "{xhat:?}");
        assert!((xhat.xhat2 - w).norm() < 1e-7, "{xhat:?}");
        // θ = sin t with its acceleration −sin t fed as the input term.
        let dt = 1e-4;
        let mut xhat = ObserverState::default();
        for k in 0..50_000 {
            let t = k as f64 * dt;
            let y = Vector2::repeat(t.sin());
            let rates = obs.rates(&gains(&p), &xhat, &y);
            xhat = rates.euler_step(&xhat, &Vector2::repeat(-t.sin()), dt);
        }
        let t = 50_000.0 * dt;
        assert!(
            (xhat.xhat2 - Vector2::repeat(t.cos())).norm() < 1e-3,
            "{xhat:?}"
        );
        assert_eq!(xhat.xhat3, Vector2::zeros());
        // A constant unmodelled acceleration c leaves the steady offset x̃1 = −c/k2
        // (docs/model.md §9.1); x̂3 still stays at zero.
        let c = 3.0;
        let (xhat, th, _, _) = run_on_double_integrator(&obs, &p, c, 1e-4, 30_000);
        let offset = xhat.xhat1 - th;
        for j in 0..2 {
            assert!((offset[j] + c / p.k2).abs() < 1e-2 * c / p.k2, "{offset}");
        }
        assert_eq!(xhat.xhat3, Vector2::zeros());
    }

    #[test]
    fn the_nan_probe_flags_a_lane_with_any_non_finite_estimate_but_not_the_integral() {
        // Lane 0 stays finite; lane 1 + k has component k (of xhat1..3, joint
        // by joint) non-finite; the last lane has only a non-finite integral.
        let mut x = ObserverLanes::<8>::default();
        for k in 0..6 {
            let mut state = ObserverState::default();
            let bad = if k % 2 == 0 { f64::NAN } else { f64::INFINITY };
            [&mut state.xhat1, &mut state.xhat2, &mut state.xhat3][k / 2][k % 2] = bad;
            x.set(1 + k, &state);
        }
        let mut integral_only = ObserverState::default();
        integral_only.integral[1] = f64::INFINITY;
        x.set(7, &integral_only);
        let finite = x.nan_probe().is_finite().0;
        assert_eq!(
            finite,
            [true, false, false, false, false, false, false, true]
        );
    }
}
