//! The equation of motion of the arm in water (docs/model.md §1–§5, paper eqs. 1–19).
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
use serde::{Deserialize, Serialize};

use crate::drag::signed_square_moments_lanes;
use crate::error::Result;
use crate::params::{AddedMass, PlantParams};
use crate::trig::Trig;
use crate::water::{Current, Still, Water};
use hydroarm_numerics::{Lanes, Mask, Pair};

/// Joint angles and rates `x = [θ1, θ2, θ̇1, θ̇2]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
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

/// `L` states, one lane each: the batched form of [`State`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StateLanes<const L: usize> {
    /// Joint angles `θ` (rad).
    pub theta: Pair<L>,
    /// Joint rates `θ̇` (rad/s).
    pub theta_dot: Pair<L>,
}

impl<const L: usize> StateLanes<L> {
    /// Lane `l` is `f(l)`.
    #[inline]
    pub fn from_fn(mut f: impl FnMut(usize) -> State) -> Self {
        let mut out = Self::default();
        for l in 0..L {
            out.set(l, &f(l));
        }
        out
    }

    /// Lane `l`.
    #[inline]
    pub fn get(&self, l: usize) -> State {
        State {
            theta: Vector2::new(self.theta[0].0[l], self.theta[1].0[l]),
            theta_dot: Vector2::new(self.theta_dot[0].0[l], self.theta_dot[1].0[l]),
        }
    }

    /// Sets lane `l`.
    #[inline]
    pub fn set(&mut self, l: usize, s: &State) {
        for j in 0..2 {
            self.theta[j].0[l] = s.theta[j];
            self.theta_dot[j].0[l] = s.theta_dot[j];
        }
    }

    /// Zero in the lanes whose state is finite, NaN in the others ([`Lanes::nan_probe`]).
    #[inline(always)]
    pub fn nan_probe(&self) -> Lanes<L> {
        let [a, b] = self.theta;
        let [c, d] = self.theta_dot;
        Lanes::nan_probe(&[a, b, c, d])
    }

    /// Lanes of `self` where `mask` is set, of `other` elsewhere.
    #[inline(always)]
    pub fn select(mask: Mask<L>, a: &Self, b: &Self) -> Self {
        let pick = |x: &Pair<L>, y: &Pair<L>| [mask.select(x[0], y[0]), mask.select(x[1], y[1])];
        Self {
            theta: pick(&a.theta, &b.theta),
            theta_dot: pick(&a.theta_dot, &b.theta_dot),
        }
    }
}

/// A symmetric 2×2 matrix per lane (`Mw`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sym<const L: usize> {
    /// Entry (1, 1).
    pub m11: Lanes<L>,
    /// Entries (1, 2) and (2, 1).
    pub m12: Lanes<L>,
    /// Entry (2, 2).
    pub m22: Lanes<L>,
}

impl<const L: usize> Sym<L> {
    /// Solves `M x = r` by the closed-form inverse.
    #[inline(always)]
    pub fn solve(&self, r: &Pair<L>) -> Pair<L> {
        let inv_det = 1.0 / (self.m11 * self.m22 - self.m12 * self.m12);
        [
            (self.m22 * r[0] - self.m12 * r[1]) * inv_det,
            (self.m11 * r[1] - self.m12 * r[0]) * inv_det,
        ]
    }

    /// `M v`.
    #[inline(always)]
    pub fn mul(&self, v: &Pair<L>) -> Pair<L> {
        [
            self.m11 * v[0] + self.m12 * v[1],
            self.m12 * v[0] + self.m22 * v[1],
        ]
    }

    /// Lane `l` as a matrix.
    pub fn matrix(&self, l: usize) -> Matrix2<f64> {
        let (a, b, c) = (self.m11.0[l], self.m12.0[l], self.m22.0[l]);
        Matrix2::new(a, b, b, c)
    }
}

#[inline(always)]
pub(crate) fn add<const L: usize>(a: Pair<L>, b: Pair<L>) -> Pair<L> {
    [a[0] + b[0], a[1] + b[1]]
}

#[inline(always)]
fn sub<const L: usize>(a: Pair<L>, b: Pair<L>) -> Pair<L> {
    [a[0] - b[0], a[1] - b[1]]
}

#[inline(always)]
fn scale<const L: usize>(a: Pair<L>, k: f64) -> Pair<L> {
    [a[0] * k, a[1] * k]
}

/// The model of `L` arms, one lane each, sharing the added-mass form: the
/// constant parts of every term, precomputed. [`Plant`] is one lane of it;
/// [`Model::gather`] packs several plants into a batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model<const L: usize> {
    pub(crate) added_mass: AddedMass,
    // Mw11 = w11 + w11c c2 + w11cc c2², Mw12 = w12 + w12c c2, Mw22 = w22.
    w11: Lanes<L>,
    pub(crate) w11c: Lanes<L>,
    pub(crate) w11cc: Lanes<L>,
    w12: Lanes<L>,
    pub(crate) w12c: Lanes<L>,
    w22: Lanes<L>,
    // h = −hc sin θ2 (rigid Coriolis coefficient, payload included).
    pub(crate) hc: Lanes<L>,
    // Added-mass strip coefficient of link 2, ca2 = Cm ρ π D2² / 4 (0 if off).
    pub(crate) ca2: Lanes<L>,
    // Drag: link 1 term kd1 |θ̇1| θ̇1, link 2 prefactor kd2 = ½ ρ Cd D2.
    kd1: Lanes<L>,
    pub(crate) kd2: Lanes<L>,
    // Gravity: G1 = g1 cos θ1 + g12 cos(θ1+θ2), G2 = g12 cos(θ1+θ2).
    pub(crate) g1: Lanes<L>,
    pub(crate) g12: Lanes<L>,
    pub(crate) l1: Lanes<L>,
    pub(crate) l2: Lanes<L>,
    // In a current (docs/model.md §4.3): link 1's drag prefactor ½ ρ Cd D1,
    // and the fluid-inertia strip coefficients (1 + Cm) ρ π D_k² / 4.
    pub(crate) kd1_strip: Lanes<L>,
    pub(crate) kf1: Lanes<L>,
    pub(crate) kf2: Lanes<L>,
}

impl<const L: usize> Model<L> {
    /// The plants `plants[l]` in lane `l`; lanes past the end repeat the first
    /// plant (padding whose results are not used).
    ///
    /// # Panics
    /// If `plants` is empty or longer than `L`, or its plants differ in their
    /// added-mass form.
    pub fn gather(plants: &[Plant]) -> Self {
        assert!(!plants.is_empty() && plants.len() <= L, "1 to {L} plants");
        let first = &plants[0].model;
        let kind = first.added_mass;
        assert!(
            plants.iter().all(|p| p.model.added_mass == kind),
            "plants of one batch share their added-mass form"
        );
        let lane = |l: usize| &plants.get(l).unwrap_or(&plants[0]).model;
        macro_rules! pack {
            ($($field:ident),*) => {
                Self {
                    added_mass: kind,
                    $($field: Lanes::from_fn(|l| lane(l).$field.0[0]),)*
                }
            };
        }
        pack!(
            w11, w11c, w11cc, w12, w12c, w22, hc, ca2, kd1, kd2, g1, g12, l1, l2, kd1_strip, kf1,
            kf2
        )
    }

    /// `Mw(θ) = M + Mm`, which depends on `θ2` only, from `cos θ2`.
    #[inline(always)]
    pub fn mass_matrix(&self, c2: Lanes<L>) -> Sym<L> {
        Sym {
            m11: self.w11 + (self.w11c + self.w11cc * c2) * c2,
            m12: self.w12 + self.w12c * c2,
            m22: self.w22,
        }
    }

    /// Rigid-body Coriolis and centripetal torque `C(θ, θ̇) θ̇` (eq. 1).
    #[inline(always)]
    pub fn coriolis(&self, trig: &Trig<L>, w: &Pair<L>) -> Pair<L> {
        let h = -self.hc * trig.s2;
        let [w1, w2] = *w;
        [h * w2 * (2.0 * w1 + w2), -h * w1 * w1]
    }

    /// Velocity-dependent part `cm(θ, θ̇)` of the added-mass torque (eqs. 10–15).
    ///
    /// With the paper's acceleration `a = d v_n/dt` of each strip this is
    /// `−ca2 L1 s2 θ̇1 θ̇2 [L1 c2 L2 + L2²/2, L2²/2]`; the Lagrangian form
    /// (from the fluid kinetic energy `½ ∫ ca v_n² ds`) adds a power-free
    /// gyroscopic torque (see `docs/model.md`).
    #[inline(always)]
    pub fn added_mass_velocity(&self, trig: &Trig<L>, w: &Pair<L>) -> Pair<L> {
        let (l1, l2) = (self.l1, self.l2);
        let [w1, w2] = *w;
        let a = l1 * trig.c2;
        let k = self.ca2 * l1 * trig.s2;
        let half_l2_sq = 0.5 * l2 * l2;
        match self.added_mass {
            AddedMass::Paper => {
                let q = -k * w1 * w2;
                [q * (a * l2 + half_l2_sq), q * half_l2_sq]
            }
            AddedMass::Lagrangian => [
                -k * w2 * ((2.0 * a * l2 + 2.0 * half_l2_sq) * w1 + half_l2_sq * w2),
                k * (a * l2 + half_l2_sq) * w1 * w1,
            ],
            AddedMass::None => [Lanes::splat(0.0); 2],
        }
    }

    /// Morison drag torque `τd(θ, θ̇)` (eqs. 3–9), integrals in closed form.
    #[inline(always)]
    pub fn drag(&self, trig: &Trig<L>, w: &Pair<L>) -> Pair<L> {
        let [w1, w2] = *w;
        let arm = self.l1 * trig.c2;
        let (i0, i1) = signed_square_moments_lanes(w1 * arm, w1 + w2, self.l2);
        [
            self.kd1 * w1.abs() * w1 + self.kd2 * (arm * i0 + i1),
            self.kd2 * i1,
        ]
    }

    /// Equivalent gravity `G(θ)`: weight minus buoyancy, plus the payload's weight (eq. 16).
    #[inline(always)]
    pub fn gravity(&self, trig: &Trig<L>) -> Pair<L> {
        let g2 = self.g12 * trig.c12;
        [self.g1 * trig.c1 + g2, g2]
    }

    /// `C(θ,θ̇) θ̇ + cm(θ,θ̇) + τd(θ,θ̇) + G(θ)`, in still water.
    #[inline(always)]
    pub fn bias(&self, trig: &Trig<L>, w: &Pair<L>) -> Pair<L> {
        self.bias_in(trig, w, &Still)
    }

    /// The bias in `water`: `C θ̇ + cm + τd + τf + G`, where the drag `τd`
    /// acts on the velocity relative to the water and `τf` is the push of an
    /// accelerating current (docs/model.md §4.3).
    #[inline(always)]
    pub fn bias_in<W: Water<L>>(&self, trig: &Trig<L>, w: &Pair<L>, water: &W) -> Pair<L> {
        add(
            add(
                add(self.coriolis(trig, w), self.added_mass_velocity(trig, w)),
                water.torque(self, trig, w),
            ),
            self.gravity(trig),
        )
    }

    /// `θ̈ = Mw⁻¹ (u − bias)` given the trigonometry and `u = τ + d`.
    #[inline(always)]
    pub fn acceleration(&self, trig: &Trig<L>, w: &Pair<L>, u: &Pair<L>) -> Pair<L> {
        self.acceleration_in(trig, w, u, &Still)
    }

    /// [`Model::acceleration`] in `water`.
    #[inline(always)]
    pub fn acceleration_in<W: Water<L>>(
        &self,
        trig: &Trig<L>,
        w: &Pair<L>,
        u: &Pair<L>,
        water: &W,
    ) -> Pair<L> {
        let r = sub(*u, self.bias_in(trig, w, water));
        self.mass_matrix(trig.c2).solve(&r)
    }

    /// The lumped disturbance the observers estimate,
    /// `x3 = Mw⁻¹ (d_w − C θ̇ − cm − τd − G)` (docs/model.md §5).
    #[inline(always)]
    pub fn lumped_disturbance(&self, state: &StateLanes<L>, d: &Pair<L>) -> Pair<L> {
        self.lumped_disturbance_in(state, d, &Still)
    }

    /// [`Model::lumped_disturbance`] in `water`: the current's forces are part
    /// of what the observers estimate.
    #[inline(always)]
    pub fn lumped_disturbance_in<W: Water<L>>(
        &self,
        state: &StateLanes<L>,
        d: &Pair<L>,
        water: &W,
    ) -> Pair<L> {
        let trig = Trig::new(state.theta[0], state.theta[1]);
        self.acceleration_in(&trig, &state.theta_dot, d, water)
    }

    /// One classical RK4 step of length `dt` with the input `u = τ + d` at the
    /// stage times `t, t + dt/2, t + dt`; also returns the lumped disturbance
    /// `Mw⁻¹ (d_start − bias)` at the start of the step, from the first stage.
    #[inline(always)]
    pub fn rk4(
        &self,
        state: &StateLanes<L>,
        u: [Pair<L>; 3],
        d_start: &Pair<L>,
        dt: f64,
    ) -> (StateLanes<L>, Pair<L>) {
        self.rk4_in(state, u, d_start, [Still; 3], dt)
    }

    /// [`Model::rk4`] in `water`, given at the stage times `t, t + dt/2, t + dt`
    /// (the same value three times for a current held over the step).
    #[inline(always)]
    pub fn rk4_in<W: Water<L>>(
        &self,
        state: &StateLanes<L>,
        u: [Pair<L>; 3],
        d_start: &Pair<L>,
        water: [W; 3],
        dt: f64,
    ) -> (StateLanes<L>, Pair<L>) {
        let [u_start, u_mid, u_end] = u;
        let [water_start, water_mid, water_end] = water;
        let half = 0.5 * dt;
        let v1 = state.theta_dot;
        let t1 = Trig::new(state.theta[0], state.theta[1]);
        let bias1 = self.bias_in(&t1, &v1, &water_start);
        let mw1 = self.mass_matrix(t1.c2);
        let a1 = mw1.solve(&sub(u_start, bias1));

        let v2 = add(v1, scale(a1, half));
        let t2 = t1.advanced(v1[0] * half, v1[1] * half);
        let a2 = self.acceleration_in(&t2, &v2, &u_mid, &water_mid);

        let v3 = add(v1, scale(a2, half));
        let t3 = t1.advanced(v2[0] * half, v2[1] * half);
        let a3 = self.acceleration_in(&t3, &v3, &u_mid, &water_mid);

        let v4 = add(v1, scale(a3, dt));
        let t4 = t1.advanced(v3[0] * dt, v3[1] * dt);
        let a4 = self.acceleration_in(&t4, &v4, &u_end, &water_end);

        let sixth = dt / 6.0;
        let combine = |k1: Pair<L>, k2: Pair<L>, k3: Pair<L>, k4: Pair<L>| {
            scale(add(add(k1, scale(add(k2, k3), 2.0)), k4), sixth)
        };
        let next = StateLanes {
            theta: add(state.theta, combine(v1, v2, v3, v4)),
            theta_dot: add(state.theta_dot, combine(a1, a2, a3, a4)),
        };
        (next, mw1.solve(&sub(*d_start, bias1)))
    }
}

impl Model<1> {
    /// `Mw` of this one plant at `M` values of `cos θ2` (a nominal model seen
    /// by a batch of controllers).
    #[inline(always)]
    pub fn mass_matrix_lanes<const M: usize>(&self, c2: Lanes<M>) -> Sym<M> {
        let w = |x: Lanes<1>| x.0[0];
        Sym {
            m11: w(self.w11) + (w(self.w11c) + w(self.w11cc) * c2) * c2,
            m12: w(self.w12) + w(self.w12c) * c2,
            m22: Lanes::splat(w(self.w22)),
        }
    }
}

/// The arm with its parameters validated and the constant parts of every term
/// precomputed. Cheap to copy; all methods are allocation-free.
///
/// The scalar methods here are one lane of [`Model`], the batched model the
/// control tick runs on, so both give the same bits.
///
/// It serialises as its [`PlantParams`] and is rebuilt from them, which
/// gives the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(into = "PlantParams", try_from = "PlantParams")]
pub struct Plant {
    params: PlantParams,
    model: Model<1>,
}

fn lanes(v: &Vector2<f64>) -> Pair<1> {
    [Lanes([v[0]]), Lanes([v[1]])]
}

fn vector(p: Pair<1>) -> Vector2<f64> {
    Vector2::new(p[0].0[0], p[1].0[0])
}

fn state_lanes(s: &State) -> StateLanes<1> {
    StateLanes {
        theta: lanes(&s.theta),
        theta_dot: lanes(&s.theta_dot),
    }
}

impl From<Plant> for PlantParams {
    fn from(plant: Plant) -> Self {
        plant.params
    }
}

impl TryFrom<PlantParams> for Plant {
    type Error = crate::PlantError;

    fn try_from(params: PlantParams) -> Result<Self> {
        Plant::new(params)
    }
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
        // Froude–Krylov plus the added mass of the accelerating water; the
        // latter goes with the body's own added mass when that is off.
        let cm_fluid = match p.added_mass {
            AddedMass::None => 0.0,
            AddedMass::Paper | AddedMass::Lagrangian => p.cm,
        };
        let fluid_inertia = |d: f64| (1.0 + cm_fluid) * p.rho * std::f64::consts::PI * d * d / 4.0;
        let (l1, l2) = (p.l1, p.l2);
        let l2_sq = l2 * l2;
        let l2_cu = l2_sq * l2;
        let kappa = 1.0 - p.rho / p.rho_m;
        let one = |x: f64| Lanes([x]);
        Ok(Self {
            params,
            model: Model {
                added_mass: p.added_mass,
                w11: one(m11 + ca1 * l1 * l1 * l1 / 3.0 + ca2 * l2_cu / 3.0),
                w11c: one(2.0 * hc + ca2 * l2_sq * l1),
                w11cc: one(ca2 * l2 * l1 * l1),
                w12: one(m22 + ca2 * l2_cu / 3.0),
                w12c: one(hc + ca2 * l1 * l2_sq / 2.0),
                w22: one(m22 + ca2 * l2_cu / 3.0),
                hc: one(hc),
                ca2: one(ca2),
                kd1: one(0.5 * p.rho * p.cd * p.d1 * l1.powi(4) / 4.0),
                kd2: one(0.5 * p.rho * p.cd * p.d2),
                g1: one(kappa * p.g * (p.m1 * lc1 + p.m2 * l1) + mp * p.g * l1),
                g12: one(kappa * p.g * p.m2 * lc2 + mp * p.g * l2),
                l1: one(l1),
                l2: one(l2),
                kd1_strip: one(0.5 * p.rho * p.cd * p.d1),
                kf1: one(fluid_inertia(p.d1)),
                kf2: one(fluid_inertia(p.d2)),
            },
        })
    }

    /// The parameters this plant was built from.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The plant as a batch of one.
    pub fn model(&self) -> &Model<1> {
        &self.model
    }

    /// `Mw(θ) = M + Mm`, which depends on `θ2` only, from `cos θ2`.
    #[inline]
    pub fn mass_matrix_cos(&self, c2: f64) -> Matrix2<f64> {
        self.model.mass_matrix(Lanes([c2])).matrix(0)
    }

    /// The total inertia matrix `Mw(θ) = M + Mm` (eq. 18).
    pub fn mass_matrix(&self, theta: &Vector2<f64>) -> Matrix2<f64> {
        self.mass_matrix_cos(Trig::of(theta[0], theta[1]).c2.0[0])
    }

    /// Rigid-body Coriolis and centripetal torque `C(θ, θ̇) θ̇` (eq. 1).
    pub fn coriolis_torque(&self, trig: &Trig<1>, theta_dot: &Vector2<f64>) -> Vector2<f64> {
        vector(self.model.coriolis(trig, &lanes(theta_dot)))
    }

    /// Velocity-dependent part `cm(θ, θ̇)` of the added-mass torque (eqs. 10–15).
    pub fn added_mass_velocity_torque(
        &self,
        trig: &Trig<1>,
        theta_dot: &Vector2<f64>,
    ) -> Vector2<f64> {
        vector(self.model.added_mass_velocity(trig, &lanes(theta_dot)))
    }

    /// Morison drag torque `τd(θ, θ̇)` (eqs. 3–9), integrals in closed form.
    pub fn drag_torque(&self, trig: &Trig<1>, theta_dot: &Vector2<f64>) -> Vector2<f64> {
        vector(self.model.drag(trig, &lanes(theta_dot)))
    }

    /// Equivalent gravity `G(θ)`: weight minus buoyancy, plus the payload's weight (eq. 16).
    pub fn gravity_torque(&self, trig: &Trig<1>) -> Vector2<f64> {
        vector(self.model.gravity(trig))
    }

    /// Everything on the left of the equation of motion but `Mw θ̈`:
    /// `C(θ,θ̇) θ̇ + cm(θ,θ̇) + τd(θ,θ̇) + G(θ)`.
    pub fn bias_torque(&self, theta: &Vector2<f64>, theta_dot: &Vector2<f64>) -> Vector2<f64> {
        vector(
            self.model
                .bias(&Trig::of(theta[0], theta[1]), &lanes(theta_dot)),
        )
    }

    /// The lumped disturbance the observers estimate,
    /// `x3 = Mw⁻¹ (d_w − C θ̇ − cm − τd − G)` (docs/model.md §5).
    pub fn lumped_disturbance(&self, state: &State, d: &Vector2<f64>) -> Vector2<f64> {
        vector(
            self.model
                .lumped_disturbance(&state_lanes(state), &lanes(d)),
        )
    }

    /// `ẋ = [θ̇, Mw⁻¹(τ + d − C θ̇ − cm − τd − G)]`.
    pub fn derivative(&self, state: &State, tau: &Vector2<f64>, d: &Vector2<f64>) -> State {
        let trig = Trig::of(state.theta[0], state.theta[1]);
        State {
            theta: state.theta_dot,
            theta_dot: vector(self.model.acceleration(
                &trig,
                &lanes(&state.theta_dot),
                &lanes(&(tau + d)),
            )),
        }
    }

    /// One classical RK4 step of length `dt`, torque and disturbance held.
    #[inline]
    pub fn rk4_step(&self, state: &State, tau: &Vector2<f64>, d: &Vector2<f64>, dt: f64) -> State {
        self.rk4_step_lumped(state, tau, d, dt).0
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
        self.rk4_step_continuous(state, tau, &[*d; 3], dt)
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
        let u = d.map(|di| lanes(&(tau + di)));
        let (next, x3) = self.model.rk4(&state_lanes(state), u, &lanes(&d[0]), dt);
        (next.get(0), vector(x3))
    }

    /// Morison drag on the velocity relative to a current of `velocity`
    /// (m/s, `[x, y]`) (docs/model.md §4.3).
    pub fn drag_torque_in(
        &self,
        trig: &Trig<1>,
        theta_dot: &Vector2<f64>,
        velocity: &Vector2<f64>,
    ) -> Vector2<f64> {
        vector(
            self.model
                .drag_in_current(trig, &lanes(theta_dot), &lanes(velocity)),
        )
    }

    /// The push `τf` of a current accelerating at `acceleration` (m/s²),
    /// as a left-side torque (docs/model.md §4.3).
    pub fn fluid_inertia_torque(
        &self,
        trig: &Trig<1>,
        acceleration: &Vector2<f64>,
    ) -> Vector2<f64> {
        vector(self.model.fluid_inertia(trig, &lanes(acceleration)))
    }

    /// [`Plant::bias_torque`] in a current: `C θ̇ + cm + τd + τf + G` with the
    /// drag on the relative velocity (docs/model.md §4.3).
    pub fn bias_torque_in(
        &self,
        theta: &Vector2<f64>,
        theta_dot: &Vector2<f64>,
        current: &Current,
    ) -> Vector2<f64> {
        let trig = Trig::of(theta[0], theta[1]);
        vector(
            self.model
                .bias_in(&trig, &lanes(theta_dot), &current.flow()),
        )
    }

    /// [`Plant::derivative`] in a current.
    pub fn derivative_in(
        &self,
        state: &State,
        tau: &Vector2<f64>,
        d: &Vector2<f64>,
        current: &Current,
    ) -> State {
        let trig = Trig::of(state.theta[0], state.theta[1]);
        State {
            theta: state.theta_dot,
            theta_dot: vector(self.model.acceleration_in(
                &trig,
                &lanes(&state.theta_dot),
                &lanes(&(tau + d)),
                &current.flow(),
            )),
        }
    }

    /// [`Plant::lumped_disturbance`] in a current: what the observers estimate
    /// includes the current's forces.
    pub fn lumped_disturbance_in(
        &self,
        state: &State,
        d: &Vector2<f64>,
        current: &Current,
    ) -> Vector2<f64> {
        vector(
            self.model
                .lumped_disturbance_in(&state_lanes(state), &lanes(d), &current.flow()),
        )
    }

    /// [`Plant::rk4_step`] in a current held over the step.
    pub fn rk4_step_in(
        &self,
        state: &State,
        tau: &Vector2<f64>,
        d: &Vector2<f64>,
        current: &Current,
        dt: f64,
    ) -> State {
        let u = lanes(&(tau + d));
        let flow = current.flow();
        let (next, _) = self
            .model
            .rk4_in(&state_lanes(state), [u; 3], &lanes(d), [flow; 3], dt);
        next.get(0)
    }
}

/// Solves `M x = r` for a symmetric 2×2 `M` by the closed-form inverse.
#[inline]
pub fn solve_symmetric(m: &Matrix2<f64>, r: &Vector2<f64>) -> Vector2<f64> {
    let sym = Sym {
        m11: Lanes([m[(0, 0)]]),
        m12: Lanes([m[(0, 1)]]),
        m22: Lanes([m[(1, 1)]]),
    };
    vector(sym.solve(&lanes(r)))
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
        let trig = Trig::of(0.2, 0.9);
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

#[cfg(test)]
mod batch_tests {
    use super::*;

    #[test]
    fn the_nan_probe_flags_a_lane_with_any_non_finite_component() {
        // Lane 0 finite (at the largest angle), lane 1 + k with component k
        // of [θ1, θ2, θ̇1, θ̇2] non-finite.
        let s = StateLanes::<5>::from_fn(|l| {
            let mut v = [f64::MAX, 0.5, -0.5, 1.0];
            if l > 0 {
                v[l - 1] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::NAN][l - 1];
            }
            State::from_array(v)
        });
        assert_eq!(
            s.nan_probe().is_finite().0,
            [true, false, false, false, false]
        );
    }

    #[test]
    fn a_lane_of_a_batch_steps_like_its_own_plant() {
        // Five different plants in a block of 8 (three padding lanes), states
        // whose stage increments take every form of `Trig::advanced` and
        // whose link-2 velocity changes sign inside the link or not.
        for added_mass in [AddedMass::Paper, AddedMass::Lagrangian, AddedMass::None] {
            let plants: Vec<Plant> = (0..5)
                .map(|k| {
                    Plant::new(PlantParams {
                        cd: 0.8 + 0.2 * k as f64,
                        m2: 1.5 + 0.3 * k as f64,
                        payload_mass: 0.1 * k as f64,
                        added_mass,
                        ..Default::default()
                    })
                    .unwrap()
                })
                .collect();
            let model = Model::<8>::gather(&plants);
            let states: Vec<State> = (0..5)
                .map(|k| {
                    let w = [0.3, -4.0, 12.0, 0.0, -30.0][k];
                    State::from_array([
                        0.4 * k as f64 - 1.0,
                        2.0 - 0.7 * k as f64,
                        w,
                        -0.6 * w + 1.0,
                    ])
                })
                .collect();
            let batch = StateLanes::<8>::from_fn(|l| states[l.min(4)]);
            let tau = [
                Lanes::from_fn(|l| l as f64 - 3.0),
                Lanes::from_fn(|l| 2.0 - l as f64),
            ];
            let d = [Lanes::splat(0.4), Lanes::splat(-0.3)];
            for dt in [1e-4, 1e-2] {
                let u = [tau[0] + d[0], tau[1] + d[1]];
                let (next, x3) = model.rk4(&batch, [u; 3], &d, dt);
                for l in 0..5 {
                    let tl = Vector2::new(tau[0].0[l], tau[1].0[l]);
                    let (want, want_x3) =
                        plants[l].rk4_step_lumped(&states[l], &tl, &Vector2::new(0.4, -0.3), dt);
                    assert_eq!(next.get(l), want, "{added_mass:?} lane {l} dt {dt}");
                    assert_eq!([x3[0].0[l], x3[1].0[l]], [want_x3[0], want_x3[1]]);
                }
            }
        }
    }
}
