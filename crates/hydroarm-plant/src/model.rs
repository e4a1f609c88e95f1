//! The equation of motion of the arm in water (MODEL.md §1, paper eqs. 1–19).
//!
//! ```text
//! Mw(θ) θ̈ + C(θ,θ̇) θ̇ + cm(θ,θ̇) + τd(θ,θ̇) + G(θ) = τ + d_w          (eq. 17)
//! Mw = M + Mm
//! ```
//!
//! `M`, `C θ̇`: rigid body (eq. 1); `Mm`, `cm`: added mass (eqs. 10–15);
//! `τd`: Morison drag by strip theory (eqs. 3–9), in closed form;
//! `G`: weight minus buoyancy (eq. 16). [`Plant::bias_torque`] is the sum
//! `C θ̇ + cm + τd + G`.

use nalgebra::{Matrix2, Vector2};

use crate::drag::signed_square_moments;
use crate::error::Result;
use crate::params::{AddedMass, PlantParams};
use crate::trig::Trig;

/// Joint angles and rates `x = [θ1, θ2, θ̇1, θ̇2]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    /// Joint angles `θ` (rad): θ1 from the horizontal, θ2 relative to link 1.
    pub theta: Vector2<f64>,
    /// Joint rates `θ̇` (rad/s).
    pub theta_dot: Vector2<f64>,
}

impl State {
    /// State from `[θ1, θ2, θ̇1, θ̇2]`.
    pub fn from_array(x: [f64; 4]) -> Self {
        Self {
            theta: Vector2::new(x[0], x[1]),
            theta_dot: Vector2::new(x[2], x[3]),
        }
    }

    /// `[θ1, θ2, θ̇1, θ̇2]`.
    pub fn to_array(&self) -> [f64; 4] {
        [
            self.theta[0],
            self.theta[1],
            self.theta_dot[0],
            self.theta_dot[1],
        ]
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// The arm with its parameters validated and the constant parts of every term
/// precomputed. Cheap to copy; all methods are allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    params: PlantParams,
    // Mw11 = w11 + w11c c2 + w11cc c2², Mw12 = w12 + w12c c2, Mw22 = w22.
    w11: f64,
    w11c: f64,
    w11cc: f64,
    w12: f64,
    w12c: f64,
    w22: f64,
    // h = −hc sin θ2 (rigid Coriolis coefficient, payload included).
    hc: f64,
    // Added-mass strip coefficient of link 2, ca2 = Cm ρ π D2² / 4 (0 if off).
    ca2: f64,
    // Drag: link 1 term kd1 |θ̇1| θ̇1, link 2 prefactor kd2 = ½ ρ Cd D2.
    kd1: f64,
    kd2: f64,
    // Gravity: G1 = g1 cos θ1 + g12 cos(θ1+θ2), G2 = g12 cos(θ1+θ2).
    g1: f64,
    g12: f64,
}

impl Plant {
    /// Builds the plant, rejecting invalid parameters.
    pub fn new(params: PlantParams) -> Result<Self> {
        params.validate()?;
        let p = &params;
        let [i1, i2] = p.link_inertias();
        let (lc1, lc2) = (0.5 * p.l1, 0.5 * p.l2);
        let mp = p.payload_mass;
        let hc = p.m2 * p.l1 * lc2 + mp * p.l1 * p.l2;
        let m22 = i2 + p.m2 * lc2 * lc2 + mp * p.l2 * p.l2;
        let m11 = i1
            + i2
            + p.m1 * lc1 * lc1
            + p.m2 * (p.l1 * p.l1 + lc2 * lc2)
            + mp * (p.l1 * p.l1 + p.l2 * p.l2);
        let (ca1, ca2) = match p.added_mass {
            AddedMass::None => (0.0, 0.0),
            AddedMass::Paper | AddedMass::Lagrangian => {
                let strip = |d: f64| p.cm * p.rho * std::f64::consts::PI * d * d / 4.0;
                (strip(p.d1), strip(p.d2))
            }
        };
        let (l1, l2) = (p.l1, p.l2);
        let l2_sq = l2 * l2;
        let l2_cu = l2_sq * l2;
        let kappa = 1.0 - p.rho / p.rho_m;
        Ok(Self {
            params,
            w11: m11 + ca1 * l1 * l1 * l1 / 3.0 + ca2 * l2_cu / 3.0,
            w11c: 2.0 * hc + ca2 * l2_sq * l1,
            w11cc: ca2 * l2 * l1 * l1,
            w12: m22 + ca2 * l2_cu / 3.0,
            w12c: hc + ca2 * l1 * l2_sq / 2.0,
            w22: m22 + ca2 * l2_cu / 3.0,
            hc,
            ca2,
            kd1: 0.5 * p.rho * p.cd * p.d1 * l1.powi(4) / 4.0,
            kd2: 0.5 * p.rho * p.cd * p.d2,
            g1: kappa * p.g * (p.m1 * lc1 + p.m2 * l1) + mp * p.g * l1,
            g12: kappa * p.g * p.m2 * lc2 + mp * p.g * l2,
        })
    }

    /// The parameters this plant was built from.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// `Mw(θ) = M + Mm`, which depends on `θ2` only, from `cos θ2`.
    #[inline]
    pub fn mass_matrix_cos(&self, c2: f64) -> Matrix2<f64> {
        let m11 = self.w11 + (self.w11c + self.w11cc * c2) * c2;
        let m12 = self.w12 + self.w12c * c2;
        Matrix2::new(m11, m12, m12, self.w22)
    }

    /// The total inertia matrix `Mw(θ) = M + Mm` (eq. 18).
    pub fn mass_matrix(&self, theta: &Vector2<f64>) -> Matrix2<f64> {
        self.mass_matrix_cos(theta[1].cos())
    }

    /// Rigid-body Coriolis and centripetal torque `C(θ, θ̇) θ̇` (eq. 1).
    #[inline]
    pub fn coriolis_torque(&self, trig: &Trig, theta_dot: &Vector2<f64>) -> Vector2<f64> {
        let h = -self.hc * trig.s2;
        let (w1, w2) = (theta_dot[0], theta_dot[1]);
        Vector2::new(h * w2 * (2.0 * w1 + w2), -h * w1 * w1)
    }

    /// Velocity-dependent part `cm(θ, θ̇)` of the added-mass torque (eqs. 10–15).
    #[inline]
    pub fn added_mass_velocity_torque(
        &self,
        trig: &Trig,
        theta_dot: &Vector2<f64>,
    ) -> Vector2<f64> {
        let (l1, l2) = (self.params.l1, self.params.l2);
        let (w1, w2) = (theta_dot[0], theta_dot[1]);
        let a = l1 * trig.c2;
        let k = self.ca2 * l1 * trig.s2;
        let half_l2_sq = 0.5 * l2 * l2;
        match self.params.added_mass {
            AddedMass::Paper => {
                let q = -k * w1 * w2;
                Vector2::new(q * (a * l2 + half_l2_sq), q * half_l2_sq)
            }
            AddedMass::Lagrangian => Vector2::new(
                -k * w2 * ((2.0 * a * l2 + 2.0 * half_l2_sq) * w1 + half_l2_sq * w2),
                k * (a * l2 + half_l2_sq) * w1 * w1,
            ),
            AddedMass::None => Vector2::zeros(),
        }
    }

    /// Morison drag torque `τd(θ, θ̇)` (eqs. 3–9), integrals in closed form.
    #[inline]
    pub fn drag_torque(&self, trig: &Trig, theta_dot: &Vector2<f64>) -> Vector2<f64> {
        let (w1, w2) = (theta_dot[0], theta_dot[1]);
        let a = w1 * self.params.l1 * trig.c2;
        let (i0, i1) = signed_square_moments(a, w1 + w2, self.params.l2);
        let arm = self.params.l1 * trig.c2;
        Vector2::new(
            self.kd1 * w1.abs() * w1 + self.kd2 * (arm * i0 + i1),
            self.kd2 * i1,
        )
    }

    /// Equivalent gravity `G(θ)`: weight minus buoyancy, plus the payload's weight (eq. 16).
    #[inline]
    pub fn gravity_torque(&self, trig: &Trig) -> Vector2<f64> {
        let g2 = self.g12 * trig.c12;
        Vector2::new(self.g1 * trig.c1 + g2, g2)
    }

    #[inline]
    fn bias_torque_trig(&self, trig: &Trig, theta_dot: &Vector2<f64>) -> Vector2<f64> {
        self.coriolis_torque(trig, theta_dot)
            + self.added_mass_velocity_torque(trig, theta_dot)
            + self.drag_torque(trig, theta_dot)
            + self.gravity_torque(trig)
    }

    /// Everything on the left of the equation of motion but `Mw θ̈`:
    /// `C(θ,θ̇) θ̇ + cm(θ,θ̇) + τd(θ,θ̇) + G(θ)`.
    pub fn bias_torque(&self, theta: &Vector2<f64>, theta_dot: &Vector2<f64>) -> Vector2<f64> {
        self.bias_torque_trig(&Trig::new(theta[0], theta[1]), theta_dot)
    }

    /// `θ̈ = Mw⁻¹ (τ + d − bias)` given the trigonometry and `u = τ + d`.
    #[inline]
    fn acceleration(
        &self,
        trig: &Trig,
        theta_dot: &Vector2<f64>,
        u: &Vector2<f64>,
    ) -> Vector2<f64> {
        let r = u - self.bias_torque_trig(trig, theta_dot);
        solve_symmetric(&self.mass_matrix_cos(trig.c2), &r)
    }

    /// The lumped disturbance the observers estimate,
    /// `x3 = Mw⁻¹ (d_w − C θ̇ − cm − τd − G)` (MODEL.md §3).
    pub fn lumped_disturbance(&self, state: &State, d: &Vector2<f64>) -> Vector2<f64> {
        let trig = Trig::new(state.theta[0], state.theta[1]);
        self.acceleration(&trig, &state.theta_dot, d)
    }

    /// `ẋ = [θ̇, Mw⁻¹(τ + d − C θ̇ − cm − τd − G)]`.
    pub fn derivative(&self, state: &State, tau: &Vector2<f64>, d: &Vector2<f64>) -> State {
        let trig = Trig::new(state.theta[0], state.theta[1]);
        State {
            theta: state.theta_dot,
            theta_dot: self.acceleration(&trig, &state.theta_dot, &(tau + d)),
        }
    }

    /// One classical RK4 step of length `dt`, torque and disturbance held.
    #[inline]
    pub fn rk4_step(&self, state: &State, tau: &Vector2<f64>, d: &Vector2<f64>, dt: f64) -> State {
        let u = tau + d;
        self.rk4(state, [u; 3], dt).0
    }

    /// [`Plant::rk4_step`], also returning the lumped disturbance
    /// [`Plant::lumped_disturbance`] at the start of the step, from the first
    /// stage's model evaluation.
    #[inline]
    pub fn rk4_step_lumped(
        &self,
        state: &State,
        tau: &Vector2<f64>,
        d: &Vector2<f64>,
        dt: f64,
    ) -> (State, Vector2<f64>) {
        let u = tau + d;
        let (next, bias, mass_matrix) = self.rk4(state, [u; 3], dt);
        (next, solve_symmetric(&mass_matrix, &(d - bias)))
    }

    /// One RK4 step with the torque held and a continuous disturbance
    /// evaluated at the stage times: `d = [d(t), d(t + dt/2), d(t + dt)]`.
    /// Also returns the lumped disturbance at the start of the step.
    #[inline]
    pub fn rk4_step_continuous(
        &self,
        state: &State,
        tau: &Vector2<f64>,
        d: &[Vector2<f64>; 3],
        dt: f64,
    ) -> (State, Vector2<f64>) {
        let (next, bias, mass_matrix) = self.rk4(state, [tau + d[0], tau + d[1], tau + d[2]], dt);
        (next, solve_symmetric(&mass_matrix, &(d[0] - bias)))
    }

    /// RK4 with the input `u = τ + d` at the stage times `t, t + dt/2, t + dt`;
    /// also returns the first stage's bias torque and `Mw`.
    #[inline]
    fn rk4(
        &self,
        state: &State,
        u: [Vector2<f64>; 3],
        dt: f64,
    ) -> (State, Vector2<f64>, Matrix2<f64>) {
        let [u_start, u_mid, u_end] = u;
        let half = 0.5 * dt;
        let v1 = state.theta_dot;
        let t1 = Trig::new(state.theta[0], state.theta[1]);
        let bias1 = self.bias_torque_trig(&t1, &v1);
        let mw1 = self.mass_matrix_cos(t1.c2);
        let a1 = solve_symmetric(&mw1, &(u_start - bias1));

        let v2 = v1 + a1 * half;
        let t2 = t1.advanced(half * v1[0], half * v1[1]);
        let a2 = self.acceleration(&t2, &v2, &u_mid);

        let v3 = v1 + a2 * half;
        let t3 = t1.advanced(half * v2[0], half * v2[1]);
        let a3 = self.acceleration(&t3, &v3, &u_mid);

        let v4 = v1 + a3 * dt;
        let t4 = t1.advanced(dt * v3[0], dt * v3[1]);
        let a4 = self.acceleration(&t4, &v4, &u_end);

        let sixth = dt / 6.0;
        let next = State {
            theta: state.theta + (v1 + (v2 + v3) * 2.0 + v4) * sixth,
            theta_dot: state.theta_dot + (a1 + (a2 + a3) * 2.0 + a4) * sixth,
        };
        (next, bias1, mw1)
    }
}

/// Solves `M x = r` for a symmetric 2×2 `M` by the closed-form inverse.
#[inline]
pub fn solve_symmetric(m: &Matrix2<f64>, r: &Vector2<f64>) -> Vector2<f64> {
    let (m11, m12, m22) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
    let inv_det = 1.0 / (m11 * m22 - m12 * m12);
    Vector2::new(
        (m22 * r[0] - m12 * r[1]) * inv_det,
        (m11 * r[1] - m12 * r[0]) * inv_det,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mass_matrix_at_zero_matches_hand_computation() {
        let p = PlantParams::default();
        let plant = Plant::new(p).unwrap();
        let [i1, i2] = p.link_inertias();
        let rigid11 = i1
            + i2
            + 1.0 * 0.07f64.powi(2)
            + 2.0 * (0.14f64.powi(2) + 0.13f64.powi(2) + 2.0 * 0.14 * 0.13);
        let ca1 = 1000.0 * std::f64::consts::PI * 0.06f64.powi(2) / 4.0;
        let ca2 = 1000.0 * std::f64::consts::PI * 0.1f64.powi(2) / 4.0;
        let a = 0.14;
        let added11 = ca1 * 0.14f64.powi(3) / 3.0
            + ca2 * (a * a * 0.26 + a * 0.26f64.powi(2) + 0.26f64.powi(3) / 3.0);
        let m = plant.mass_matrix(&Vector2::zeros());
        assert!((m[(0, 0)] - (rigid11 + added11)).abs() < 1e-14);
        assert_eq!(m[(0, 1)], m[(1, 0)]);
    }

    #[test]
    fn gravity_at_rest_is_buoyancy_reduced_weight() {
        let plant = Plant::new(PlantParams::default()).unwrap();
        let kappa = 1.0 - 1000.0 / 1680.0;
        let b = plant.bias_torque(&Vector2::zeros(), &Vector2::zeros());
        assert!((b[0] - kappa * 9.8 * (0.07 + 2.0 * 0.14 + 2.0 * 0.13)).abs() < 1e-14);
        assert!((b[1] - kappa * 9.8 * 2.0 * 0.13).abs() < 1e-14);
    }

    #[test]
    fn paper_and_lagrangian_velocity_terms_differ_by_a_power_free_torque() {
        let theta_dot = Vector2::new(1.3, -0.7);
        let trig = Trig::new(0.2, 0.9);
        let mk = |am| {
            Plant::new(PlantParams {
                added_mass: am,
                ..Default::default()
            })
            .unwrap()
        };
        let diff = mk(AddedMass::Lagrangian).added_mass_velocity_torque(&trig, &theta_dot)
            - mk(AddedMass::Paper).added_mass_velocity_torque(&trig, &theta_dot);
        assert!(diff.norm() > 1e-3);
        assert!(diff.dot(&theta_dot).abs() < 1e-14);
    }

    #[test]
    fn rk4_step_lumped_agrees_with_rk4_step_and_lumped_disturbance() {
        let plant = Plant::new(PlantParams::default()).unwrap();
        let s = State::from_array([0.3, -0.2, 1.0, 2.0]);
        let (tau, d) = (Vector2::new(1.0, 2.0), Vector2::new(-0.4, 0.3));
        let (next, x3) = plant.rk4_step_lumped(&s, &tau, &d, 1e-3);
        assert_eq!(next, plant.rk4_step(&s, &tau, &d, 1e-3));
        assert!((x3 - plant.lumped_disturbance(&s, &d)).norm() < 1e-12);
    }

    #[test]
    fn continuous_disturbance_is_fourth_order_where_held_is_first() {
        // Open loop under d(t) = [sin 3t, cos 2t]: RK4 with d at the stage times
        // converges at fourth order, with d held over each step at first order.
        let plant = Plant::new(PlantParams {
            cd: 0.0,
            ..Default::default()
        })
        .unwrap();
        let d = |t: f64| Vector2::new((3.0 * t).sin(), (2.0 * t).cos());
        let run = |dt: f64, continuous: bool| {
            let mut s = State::from_array([0.2, -0.1, 0.0, 0.0]);
            let steps = (0.2 / dt).round() as usize;
            for k in 0..steps {
                let t = k as f64 * dt;
                s = if continuous {
                    plant
                        .rk4_step_continuous(
                            &s,
                            &Vector2::zeros(),
                            &[d(t), d(t + 0.5 * dt), d(t + dt)],
                            dt,
                        )
                        .0
                } else {
                    plant.rk4_step(&s, &Vector2::zeros(), &d(t), dt)
                };
            }
            s.theta
        };
        let reference = run(1e-5, true);
        let err = |dt, c| (run(dt, c) - reference).norm();
        let order = |c| (err(4e-3, c) / err(2e-3, c)).log2();
        assert!(order(true) > 3.5, "continuous order {}", order(true));
        assert!(order(false) < 1.5, "held order {}", order(false));
        let (s, t) = (
            State::from_array([0.3, -0.2, 1.0, 2.0]),
            Vector2::new(1.0, -1.0),
        );
        let held = Vector2::new(0.4, -0.3);
        assert_eq!(
            plant.rk4_step_continuous(&s, &t, &[held; 3], 1e-3).0,
            plant.rk4_step(&s, &t, &held, 1e-3)
        );
    }

    #[test]
    fn rk4_step_with_zero_dt_is_identity() {
        let plant = Plant::new(PlantParams::default()).unwrap();
        let s = State::from_array([0.3, -0.2, 1.0, 2.0]);
        let out = plant.rk4_step(&s, &Vector2::new(1.0, 2.0), &Vector2::zeros(), 0.0);
        assert_eq!(out, s);
    }
}
