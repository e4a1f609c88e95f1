//! A baseline controller = observer + law + limiter, with its own nominal
//! plant model (docs/model.md §11–§12).
//!
//! One control tick, in the order of docs/model.md §11 (the plant step is the
//! caller's):
//!
//! 1. [`Baseline::command`]: observer right-hand side at `(x̂_k, y_k)`, then
//!    the law's `τw_k` with `ė = θ̇d − x̂̇1` (or `θ̇d − x̂2`);
//! 2. the caller may add a residual to `τw_k`, then [`Baseline::limit`] gives
//!    the applied `τ_k`;
//! 3. [`Baseline::observe`]: forward-Euler observer step with `τ_k`.

use hydroarm_numerics::fast::sin_cos;
use hydroarm_numerics::{Lanes, Pair};
use hydroarm_plant::{solve_symmetric, Model, Plant, PlantParams, Sym, Trig};
use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use crate::error::{ControlError, Result};
use crate::gains::{GainLanes, Gains, Param, Section};
use crate::law::{
    AnyLaw, ClassicalParams, ControlLaw, LawInputLanes, LawKind, ModelTerm, SlidingModeParams,
};
use crate::limiter::{Limiter, LimiterParams};
use crate::observer::{
    pair, AnyObserver, Observer, ObserverKind, ObserverLanes, ObserverParams, ObserverRates,
    ObserverState, RatesLanes,
};

/// Which signal stands for `ė`'s velocity part.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Velocity {
    /// `ė = θ̇d − x̂̇1`, the observer's first right-hand side (paper eq. 50).
    #[default]
    Xhat1Dot,
    /// `ė = θ̇d − x̂2`.
    Xhat2,
}

/// The five configurations compared in the paper (docs/model.md §12).
pub const PAPER_BASELINES: [&str; 5] = [
    "eso-gftsmc",
    "fteso-smc",
    "fteso-ftsmc",
    "fteso-gftsmc-unlimited",
    "fteso-gftsmc",
];

/// Everything that defines a baseline. Serialisable; `Default` is the
/// proposed `fteso-gftsmc` with the paper's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaselineConfig {
    /// The observer.
    pub observer: ObserverKind,
    /// The control law.
    pub law: LawKind,
    /// Whether the output limiter (ramp and clamp) is on.
    pub limited: bool,
    /// Observer gains (paper Table 3).
    pub observer_params: ObserverParams,
    /// Gains of the sliding-mode laws.
    pub law_params: SlidingModeParams,
    /// Gains of the classical laws (`pd`, `pid`, `ctc`).
    pub classical_params: ClassicalParams,
    /// Limiter parameters.
    pub limiter: LimiterParams,
    /// The velocity signal of the error rate.
    pub velocity: Velocity,
    /// The controller's model of the arm (its `Mw`); may differ from the true plant.
    pub nominal: PlantParams,
}

impl Default for BaselineConfig {
    fn default() -> Self {
        Self {
            observer: ObserverKind::Fteso,
            law: LawKind::Gftsmc,
            limited: true,
            observer_params: ObserverParams::default(),
            law_params: SlidingModeParams::default(),
            classical_params: ClassicalParams::default(),
            limiter: LimiterParams::default(),
            velocity: Velocity::default(),
            nominal: PlantParams::default(),
        }
    }
}

impl BaselineConfig {
    /// The configuration called `name`: `<observer>-<law>[-unlimited]`, e.g.
    /// `fteso-gftsmc`, `eso-gftsmc`, `fteso-ref29-smc-unlimited`, `none-pd`.
    pub fn from_name(name: &str) -> Result<Self> {
        let unknown = || ControlError::UnknownName {
            what: "baseline",
            name: name.to_owned(),
            expected: list_baselines().join(", "),
        };
        let (rest, limited) = match name.strip_suffix("-unlimited") {
            Some(rest) => (rest, false),
            None => (name, true),
        };
        let (observer, law) = rest.rsplit_once('-').ok_or_else(unknown)?;
        let observer = ObserverKind::ALL
            .into_iter()
            .find(|k| k.name() == observer)
            .ok_or_else(unknown)?;
        let law: LawKind = law.parse().map_err(|_| unknown())?;
        Ok(Self {
            observer,
            law,
            limited,
            ..Default::default()
        })
    }

    /// The canonical name of this configuration's structure.
    pub fn name(&self) -> String {
        let suffix = if self.limited { "" } else { "-unlimited" };
        format!("{}-{}{}", self.observer.name(), self.law.name(), suffix)
    }
}

/// Every baseline name: the paper's five first, then the other combinations
/// (observers `eso`, `fteso-ref29`, `fteso`, `none`; laws `gftsmc`, `smc`,
/// `ftsmc`, `pd`, `pid`, `ctc`).
pub fn list_baselines() -> Vec<String> {
    let mut names: Vec<String> = PAPER_BASELINES.iter().map(|s| s.to_string()).collect();
    for observer in ObserverKind::ALL {
        for law in LawKind::ALL {
            for suffix in ["", "-unlimited"] {
                let name = format!("{}-{}{}", observer.name(), law.name(), suffix);
                if !names.contains(&name) {
                    names.push(name);
                }
            }
        }
    }
    names
}

/// The baseline's work at one tick before the torque is applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// The observer's right-hand side (without the input term).
    pub rates: ObserverRates,
    /// The law's commanded torque `τw`.
    pub tau_w: Vector2<f64>,
    /// Nominal `Mw(y)`.
    pub mass_matrix: Matrix2<f64>,
    /// The law's tracking error `e = θd − x̂1`, which PID integrates.
    pub e: Vector2<f64>,
}

/// [`Command`] for `L` lanes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CommandLanes<const L: usize> {
    /// The observer's right-hand side without the input term.
    pub rates: RatesLanes<L>,
    /// The law's commanded torque `τw` (N·m).
    pub tau_w: Pair<L>,
    /// The nominal `Mw(y)` the law and the observer's input term use.
    pub mass_matrix: Sym<L>,
    /// The law's tracking error `e = θd − x̂1`, which PID integrates.
    pub e: Pair<L>,
}

/// A built baseline controller. Immutable; the observer state is the caller's.
///
/// Its structure (observer and law kinds, exponents, velocity signal,
/// nominal model, limiter on or off) is fixed; the values of the [`Param`]s
/// come with each call, so that one baseline serves lanes of different
/// gains. [`Baseline::gains`] are the configuration's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baseline {
    config: BaselineConfig,
    gains: Gains,
    observer: AnyObserver,
    law: AnyLaw,
    limiter: Limiter,
    nominal: Plant,
    model_term: ModelTerm,
}

impl Baseline {
    /// Builds and validates the baseline.
    pub fn new(config: BaselineConfig) -> Result<Self> {
        // A classical law compensates the nominal model only when no x̂3 does.
        let model_term = if config.observer.estimates_disturbance() {
            ModelTerm::None
        } else {
            config.law.model_term()
        };
        Ok(Self {
            observer: AnyObserver::new(config.observer, &config.observer_params)?,
            law: AnyLaw::new(config.law, &config.law_params, &config.classical_params)?,
            model_term,
            limiter: Limiter::new(config.limiter, config.limited)?,
            nominal: Plant::new(config.nominal)?,
            gains: Gains::new(
                &config.observer_params,
                &config.law_params,
                &config.classical_params,
                config.law,
                &config.limiter,
            ),
            config,
        })
    }

    /// The configuration's values of every [`Param`].
    pub fn gains(&self) -> &Gains {
        &self.gains
    }

    /// Whether this baseline uses `p`: the observer's gains (`k3` not
    /// without a disturbance observer, `η` only in the FTESO), the law's
    /// (`K1` with a linear surface, `K2` with a terminal one, `ε`, `ψ`, `ϖ`
    /// in the sliding-mode laws; `Kp`, `Kd` in the classical ones, `Ki` and
    /// the integral bound in PID), the limiter's when it is on.
    pub fn uses(&self, p: Param) -> bool {
        let (observer, law) = (self.config.observer, self.config.law);
        match p.section() {
            Section::Observer => match p {
                Param::ObserverK1 | Param::ObserverK2 => true,
                Param::ObserverK3 => observer.estimates_disturbance(),
                _ => observer == ObserverKind::Fteso,
            },
            Section::Limiter => self.config.limited,
            Section::Law => matches!(
                (law, p),
                (LawKind::Gftsmc | LawKind::Smc, Param::K1)
                    | (LawKind::Gftsmc | LawKind::Ftsmc, Param::K2)
                    | (
                        LawKind::Gftsmc | LawKind::Smc | LawKind::Ftsmc,
                        Param::Epsilon | Param::Psi | Param::Varpi,
                    )
                    | (
                        LawKind::Pd | LawKind::Pid | LawKind::Ctc,
                        Param::Kp | Param::Kd
                    )
                    | (LawKind::Pid, Param::Ki | Param::IntegralLimit)
            ),
        }
    }

    /// The baseline called `name`, with the paper's parameters.
    pub fn from_name(name: &str) -> Result<Self> {
        Self::new(BaselineConfig::from_name(name)?)
    }

    /// Its configuration.
    pub fn config(&self) -> &BaselineConfig {
        &self.config
    }

    /// Its limiter.
    pub fn limiter(&self) -> &Limiter {
        &self.limiter
    }

    /// Its nominal plant model.
    pub fn nominal(&self) -> &Plant {
        &self.nominal
    }

    /// Steps 2–3 of docs/model.md §11 up to the law: observer right-hand
    /// side and `τw`, with the values `gains`.
    #[inline]
    pub fn command(
        &self,
        gains: &Gains,
        xhat: &ObserverState,
        y: &Vector2<f64>,
        theta_d: &Vector2<f64>,
        theta_d_dot: &Vector2<f64>,
        theta_d_ddot: &Vector2<f64>,
    ) -> Command {
        let c = self.command_lanes(
            &GainLanes::splat(gains),
            &ObserverLanes::from(xhat),
            &pair(y),
            &[pair(theta_d), pair(theta_d_dot), pair(theta_d_ddot)],
        );
        Command {
            rates: c.rates.get(0),
            tau_w: Vector2::new(c.tau_w[0].0[0], c.tau_w[1].0[0]),
            mass_matrix: c.mass_matrix.matrix(0),
            e: Vector2::new(c.e[0].0[0], c.e[1].0[0]),
        }
    }

    /// [`Baseline::command`] for `L` lanes, each with its own gains;
    /// `reference` is `[θd, θ̇d, θ̈d]`.
    #[inline(always)]
    pub fn command_lanes<const L: usize>(
        &self,
        gains: &GainLanes<L>,
        xhat: &ObserverLanes<L>,
        y: &Pair<L>,
        reference: &[Pair<L>; 3],
    ) -> CommandLanes<L> {
        let [theta_d, theta_d_dot, theta_d_ddot] = reference;
        let rates = self.observer.rates_lanes(gains, xhat, y);
        let mass_matrix = self.nominal.model().mass_matrix_lanes(sin_cos(y[1]).1);
        let velocity = match self.config.velocity {
            Velocity::Xhat1Dot => rates.xhat1_dot,
            Velocity::Xhat2 => xhat.xhat2,
        };
        // β of the classical laws without a disturbance observer (docs/model.md §10.5);
        // decided once per block, so the sliding-mode laws never compute it.
        let model_torque = match self.model_term {
            ModelTerm::None => [Lanes::splat(0.0); 2],
            ModelTerm::Gravity => self.nominal_lanes().gravity(&Trig::new(y[0], y[1])),
            ModelTerm::Bias => self.nominal_lanes().bias(&Trig::new(y[0], y[1]), &velocity),
        };
        let e = [theta_d[0] - xhat.xhat1[0], theta_d[1] - xhat.xhat1[1]];
        let input = LawInputLanes {
            e,
            e_dot: [theta_d_dot[0] - velocity[0], theta_d_dot[1] - velocity[1]],
            theta_d_ddot: *theta_d_ddot,
            xhat3: xhat.xhat3,
            mass_matrix,
            integral: xhat.integral,
            model_torque,
        };
        CommandLanes {
            rates,
            tau_w: self.law.torque_lanes(gains, &input),
            mass_matrix,
            e,
        }
    }

    /// The nominal plant in every one of `L` lanes.
    #[inline(always)]
    fn nominal_lanes<const L: usize>(&self) -> Model<L> {
        Model::gather(std::slice::from_ref(&self.nominal))
    }

    /// [`Baseline::observe`] for `L` lanes, each with its own gains.
    #[inline(always)]
    pub fn observe_lanes<const L: usize>(
        &self,
        gains: &GainLanes<L>,
        xhat: &ObserverLanes<L>,
        command: &CommandLanes<L>,
        tau: &Pair<L>,
        dt: f64,
    ) -> ObserverLanes<L> {
        let input_accel = command.mass_matrix.solve(tau);
        let mut next = command.rates.euler_step(xhat, &input_accel, dt);
        next.integral = self.law.integrate(gains, &xhat.integral, &command.e, dt);
        next
    }

    /// The applied torque for a commanded `τw` at time `t` since the
    /// episode start, with the limiter's values of `gains`.
    #[inline]
    pub fn limit(&self, gains: &Gains, tau_w: &Vector2<f64>, t: f64) -> Vector2<f64> {
        let tau = self.limit_lanes(&GainLanes::splat(gains), &pair(tau_w), Lanes([t]));
        Vector2::new(tau[0].0[0], tau[1].0[0])
    }

    /// [`Baseline::limit`] for `L` lanes, each at its own time and with its own values.
    #[inline(always)]
    pub fn limit_lanes<const L: usize>(
        &self,
        gains: &GainLanes<L>,
        tau_w: &Pair<L>,
        t: Lanes<L>,
    ) -> Pair<L> {
        self.limiter.apply_lanes(gains, tau_w, t)
    }

    /// Step 4 of docs/model.md §11: the observer's Euler step with the
    /// applied torque.
    #[inline]
    pub fn observe(
        &self,
        gains: &Gains,
        xhat: &ObserverState,
        command: &Command,
        tau: &Vector2<f64>,
        dt: f64,
    ) -> ObserverState {
        let input_accel = solve_symmetric(&command.mass_matrix, tau);
        let mut next = command.rates.euler_step(xhat, &input_accel, dt);
        let integral = self.law.integrate(
            &GainLanes::splat(gains),
            &pair(&xhat.integral),
            &pair(&command.e),
            dt,
        );
        next.integral = Vector2::new(integral[0].0[0], integral[1].0[0]);
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_names_build_the_right_parts() {
        let b = BaselineConfig::from_name("eso-gftsmc").unwrap();
        assert_eq!(
            (b.observer, b.law, b.limited),
            (ObserverKind::Eso, LawKind::Gftsmc, true)
        );
        let b = BaselineConfig::from_name("fteso-gftsmc-unlimited").unwrap();
        assert_eq!(
            (b.observer, b.law, b.limited),
            (ObserverKind::Fteso, LawKind::Gftsmc, false)
        );
        let b = BaselineConfig::from_name("fteso-ref29-smc").unwrap();
        assert_eq!(
            (b.observer, b.law),
            (ObserverKind::FtesoRef29, LawKind::Smc)
        );
        for name in list_baselines() {
            assert_eq!(BaselineConfig::from_name(&name).unwrap().name(), name);
        }
        // Four observers × six laws, limited and not.
        assert_eq!(list_baselines().len(), 48);
        for name in [
            "fteso-pd",
            "fteso-pid",
            "fteso-ctc",
            "none-pd",
            "none-pid",
            "none-ctc-unlimited",
            "none-gftsmc",
        ] {
            assert!(list_baselines().contains(&name.to_owned()), "{name}");
        }
        let b = BaselineConfig::from_name("none-pid").unwrap();
        assert_eq!((b.observer, b.law), (ObserverKind::None, LawKind::Pid));
        assert_eq!(&list_baselines()[..5], &PAPER_BASELINES.map(String::from));
    }

    #[test]
    fn unknown_names_list_the_valid_ones() {
        for bad in [
            "fteso",
            "pid",
            "fteso-pi",
            "nothing-pd",
            "foo-gftsmc",
            "fteso-gftsmc-limited",
            "",
        ] {
            let msg = BaselineConfig::from_name(bad).unwrap_err().to_string();
            assert!(
                msg.contains(&format!("`{bad}`")) && msg.contains("fteso-gftsmc"),
                "{msg}"
            );
        }
    }

    #[test]
    fn invalid_nominal_model_is_rejected() {
        let config = BaselineConfig {
            nominal: PlantParams {
                m2: -1.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let msg = Baseline::new(config).unwrap_err().to_string();
        assert!(msg.contains("m2"), "{msg}");
    }

    #[test]
    fn config_round_trips_through_json() {
        let config = BaselineConfig::from_name("fteso-ref29-ftsmc-unlimited").unwrap();
        let text = serde_json::to_string(&config).unwrap();
        assert!(text.contains("\"observer\":\"fteso-ref29\""), "{text}");
        let back: BaselineConfig = serde_json::from_str(&text).unwrap();
        assert_eq!(back, config);
        let partial: BaselineConfig =
            serde_json::from_str(r#"{"velocity": "xhat2", "law_params": {"k1": [30, 30]}}"#)
                .unwrap();
        assert_eq!(partial.velocity, Velocity::Xhat2);
        assert_eq!(partial.law_params.k1, [30.0, 30.0]);
        assert_eq!(partial.law_params.varpi, 80.0);
        assert!(serde_json::from_str::<BaselineConfig>(r#"{"gain": 1}"#).is_err());
    }

    #[test]
    fn observer_uses_the_applied_torque() {
        let b = Baseline::from_name("fteso-gftsmc").unwrap();
        let xhat = ObserverState::default();
        let z = Vector2::zeros();
        let g = b.gains();
        let cmd = b.command(g, &xhat, &z, &z, &Vector2::new(1.0, 1.0), &z);
        let tau = Vector2::new(5.0, -2.0);
        let next = b.observe(g, &xhat, &cmd, &tau, 1e-4);
        let want = solve_symmetric(&cmd.mass_matrix, &tau) * 1e-4;
        assert_eq!(next.xhat2, want);
    }

    /// A hand-built controller state and reference.
    fn hand_input() -> (ObserverState, Vector2<f64>, [Vector2<f64>; 3]) {
        let xhat = ObserverState {
            xhat1: Vector2::new(0.3, -0.2),
            xhat2: Vector2::new(0.7, 0.4),
            xhat3: Vector2::new(-3.0, 5.0),
            integral: Vector2::new(2e-4, -1e-4),
        };
        let y = Vector2::new(0.31, -0.19);
        let reference = [
            Vector2::new(0.35, -0.1),
            Vector2::new(0.9, 0.5),
            Vector2::new(-0.4, 0.2),
        ];
        (xhat, y, reference)
    }

    #[test]
    fn classical_baselines_give_their_formulas() {
        let c = ClassicalParams::default();
        let diag = |k: [f64; 2], v: Vector2<f64>| Vector2::new(k[0] * v[0], k[1] * v[1]);
        for observer in ["fteso", "none"] {
            for law in ["pd", "pid", "ctc"] {
                let name = format!("{observer}-{law}");
                let b = Baseline::from_name(&name).unwrap();
                let (mut xhat, y, [th, th_dot, th_ddot]) = hand_input();
                if observer == "none" {
                    xhat.xhat3 = Vector2::zeros();
                }
                let cmd = b.command(b.gains(), &xhat, &y, &th, &th_dot, &th_ddot);
                let rates = b.observer.rates(b.gains(), &xhat, &y);
                let (e, e_dot) = (th - xhat.xhat1, th_dot - rates.xhat1_dot);
                let plant = b.nominal();
                let m = plant.mass_matrix(&y);
                let trig = Trig::new(Lanes([y[0]]), Lanes([y[1]]));
                // With the FTESO, −Mw x̂3 replaces the model term.
                let (gravity, bias) = if observer == "fteso" {
                    (-m * xhat.xhat3, -m * xhat.xhat3)
                } else {
                    let v = rates.xhat1_dot;
                    (plant.gravity_torque(&trig), plant.bias_torque(&y, &v))
                };
                let want = match law {
                    "pd" => diag(c.pd.kp, e) + diag(c.pd.kd, e_dot) + gravity,
                    "pid" => {
                        diag(c.pid.kp, e)
                            + diag(c.pid.ki, xhat.integral)
                            + diag(c.pid.kd, e_dot)
                            + gravity
                    }
                    _ => m * (th_ddot + diag(c.ctc.kp, e) + diag(c.ctc.kd, e_dot)) + bias,
                };
                let got = cmd.tau_w;
                assert!(
                    (got - want).norm() < 1e-12 * want.norm(),
                    "{name}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn pid_integrates_the_error_in_the_observer_step() {
        let b = Baseline::from_name("fteso-pid").unwrap();
        let limit = b.config().classical_params.pid.integral_limit;
        let (xhat, y, [th, th_dot, th_ddot]) = hand_input();
        let g = b.gains();
        let cmd = b.command(g, &xhat, &y, &th, &th_dot, &th_ddot);
        let tau = Vector2::new(1.0, 2.0);
        let next = b.observe(g, &xhat, &cmd, &tau, 1e-4);
        assert_eq!(next.integral, xhat.integral + cmd.e * 1e-4);
        // The lanes path gives the same bits.
        let lanes = b.observe_lanes(
            &GainLanes::splat(g),
            &ObserverLanes::from(&xhat),
            &b.command_lanes(
                &GainLanes::splat(g),
                &ObserverLanes::from(&xhat),
                &pair(&y),
                &[pair(&th), pair(&th_dot), pair(&th_ddot)],
            ),
            &pair(&tau),
            1e-4,
        );
        assert_eq!(lanes.get(0).integral, next.integral);
        // A large step saturates at ±integral_limit.
        let next = b.observe(g, &xhat, &cmd, &tau, 1e3);
        assert_eq!(next.integral, Vector2::new(limit[0], limit[1]));
        // Other laws leave it as it is.
        let smc = Baseline::from_name("fteso-gftsmc").unwrap();
        let g = smc.gains();
        let cmd = smc.command(g, &xhat, &y, &th, &th_dot, &th_ddot);
        assert_eq!(
            smc.observe(g, &xhat, &cmd, &tau, 1e-4).integral,
            xhat.integral
        );
    }

    #[test]
    fn classical_params_are_configurable_and_checked() {
        let partial: BaselineConfig =
            serde_json::from_str(r#"{"law": "pid", "classical_params": {"pid": {"kp": [1, 2], "ki": [0, 0], "kd": [3, 4], "integral_limit": [0.5, 0.5]}}}"#)
                .unwrap();
        assert_eq!(partial.classical_params.pid.kd, [3.0, 4.0]);
        assert_eq!(partial.classical_params.pd, ClassicalParams::default().pd);
        assert!(serde_json::from_str::<BaselineConfig>(
            r#"{"classical_params": {"pd": {"kp": [1, 1], "kd": [1, 1], "ki": [1, 1]}}}"#
        )
        .is_err());
        let mut config = BaselineConfig::from_name("none-ctc").unwrap();
        config.classical_params.ctc.kp[0] = -2.0;
        let msg = Baseline::new(config).unwrap_err().to_string();
        assert!(msg.contains("`ctc.kp[0]` = -2"), "{msg}");
    }
}
