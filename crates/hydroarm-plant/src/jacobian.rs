//! Jacobians of the plant's derivative and of one RK4 step (docs/model.md §6.2).
//!
//! With `x = [θ, θ̇]` and `ẋ = f(x, τ, d, u_c) = [θ̇, θ̈]`,
//!
//! ```text
//! θ̈ = Mw(θ2)⁻¹ (τ + d − b(θ, θ̇)),          b = C θ̇ + cm + τd + τf + G
//! ∂θ̈/∂θ = −Mw⁻¹ (∂b/∂θ + [0, ∂Mw/∂θ2 θ̈]),  ∂θ̈/∂θ̇ = −Mw⁻¹ ∂b/∂θ̇,  ∂θ̈/∂τ = Mw⁻¹
//! ```
//!
//! so `∂f/∂x = [[0, I], [∂θ̈/∂θ, ∂θ̈/∂θ̇]]` and `∂f/∂τ = [0; Mw⁻¹]`. Each term
//! of `b` is differentiated by hand from the same trigonometry the model
//! evaluates it at ([`Trig`]: `∂c1/∂θ1 = −s1`, `∂c12/∂θ2 = −s12`, …). The
//! drag's closed form needs the moments of `|v|` (the derivative of `|v| v`
//! is `2 |v|`), which are continuous where `v` changes sign:
//!
//! ```text
//! ∂I_k/∂a = 2 J_k,  ∂I_k/∂b = 2 J_{k+1},   J_m = ∫₀ᴸ s^m |a + b s| ds
//! ```
//!
//! The step Jacobian carries the tangents of `(x, τ)` through the four RK4
//! stages of [`Model::rk4_in`], each stage linearised at the stage values the
//! step computes (its accelerations come from the model's own code).

use hydroarm_numerics::Lanes;
use nalgebra::{Matrix2, Matrix2x6, Matrix4, Matrix4x2, Vector2};

use crate::model::{Model, Plant, State};
use crate::params::AddedMass;
use crate::trig::Trig;
use crate::water::Current;

/// The Jacobians `A = ∂g/∂x` (4×4) and `B = ∂g/∂τ` (4×2) of a map `g(x, τ)`
/// of the state `x = [θ1, θ2, θ̇1, θ̇2]` and the torque. The disturbance
/// enters with the torque (`τ + d`), so `B` is also `∂g/∂d`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jacobians {
    /// `∂g/∂x`.
    pub a: Matrix4<f64>,
    /// `∂g/∂τ`.
    pub b: Matrix4x2<f64>,
}

/// `1/3`.
const THIRD: f64 = 1.0 / 3.0;

/// `(J_0, J_1, J_2)` with `J_m = ∫₀ˡ s^m |a + b s| ds`, split at the root of
/// `a + b s` where it lies inside the link, as `signed_square_moments` is.
pub fn abs_moments(a: f64, b: f64, l: f64) -> [f64; 3] {
    let end = a + b * l;
    if (a > 0.0 && end < 0.0) || (a < 0.0 && end > 0.0) {
        // v = b w with w = s − root: ∫ |w| = |w| w/2, ∫ w|w| = |w| w²/3, ∫ w²|w| = |w| w³/4.
        let root = -a / b;
        let (w0, w1) = (-root, l - root);
        let g1 = |w: f64| w.abs() * w * 0.5;
        let g2 = |w: f64| w.abs() * w * w * THIRD;
        let g3 = |w: f64| w.abs() * w * w * w * 0.25;
        let (d1, d2, d3) = (g1(w1) - g1(w0), g2(w1) - g2(w0), g3(w1) - g3(w0));
        let k = b.abs();
        [
            k * d1,
            k * (root * d1 + d2),
            k * (root * root * d1 + 2.0 * root * d2 + d3),
        ]
    } else {
        let mid = a + 0.5 * b * l;
        let sign = if mid > 0.0 {
            1.0
        } else if mid < 0.0 {
            -1.0
        } else {
            0.0
        };
        let (l2, l3, l4) = (l * l, l * l * l, l * l * l * l);
        [
            sign * (a * l + 0.5 * b * l2),
            sign * (0.5 * a * l2 + THIRD * b * l3),
            sign * (THIRD * a * l3 + 0.25 * b * l4),
        ]
    }
}

/// Partial derivatives of a joint-space torque: columns `∂/∂θ1, ∂/∂θ2` and
/// `∂/∂θ̇1, ∂/∂θ̇2`.
#[derive(Debug, Clone, Copy, Default)]
struct Partials {
    theta: Matrix2<f64>,
    rate: Matrix2<f64>,
}

impl std::ops::Add for Partials {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            theta: self.theta + o.theta,
            rate: self.rate + o.rate,
        }
    }
}

fn one(x: Lanes<1>) -> f64 {
    x.0[0]
}

/// The scalar trigonometry `[c1, s1, c2, s2, c12, s12]`.
fn values(t: &Trig<1>) -> [f64; 6] {
    [t.c1, t.s1, t.c2, t.s2, t.c12, t.s12].map(one)
}

/// One model evaluation linearised: `θ̈` and its partials.
struct Stage {
    acceleration: Vector2<f64>,
    d_theta: Matrix2<f64>,
    d_rate: Matrix2<f64>,
    mw_inv: Matrix2<f64>,
}

impl Model<1> {
    /// Rigid Coriolis `C θ̇` (docs/model.md §2).
    fn coriolis_partials(&self, t: &[f64; 6], w: [f64; 2]) -> Partials {
        let [_, _, c2, s2, _, _] = *t;
        let [w1, w2] = w;
        let h = -one(self.hc) * s2;
        let dh = -one(self.hc) * c2;
        Partials {
            theta: Matrix2::new(0.0, dh * w2 * (2.0 * w1 + w2), 0.0, -dh * w1 * w1),
            rate: Matrix2::new(2.0 * h * w2, 2.0 * h * (w1 + w2), -2.0 * h * w1, 0.0),
        }
    }

    /// Added-mass velocity torque `cm` (docs/model.md §4.2).
    fn added_mass_partials(&self, t: &[f64; 6], w: [f64; 2]) -> Partials {
        let [_, _, c2, s2, _, _] = *t;
        let [w1, w2] = w;
        let (l1, l2) = (one(self.l1), one(self.l2));
        let ca2 = one(self.ca2);
        let (a, da) = (l1 * c2, -l1 * s2);
        let (k, dk) = (ca2 * l1 * s2, ca2 * l1 * c2);
        let hl = 0.5 * l2 * l2;
        match self.added_mass {
            AddedMass::Paper => {
                // cm = q [a L2 + hl, hl], q = −k θ̇1 θ̇2.
                let q = -k * w1 * w2;
                let dq = -dk * w1 * w2;
                let lever = a * l2 + hl;
                Partials {
                    theta: Matrix2::new(0.0, dq * lever + q * da * l2, 0.0, dq * hl),
                    rate: Matrix2::new(
                        -k * w2 * lever,
                        -k * w1 * lever,
                        -k * w2 * hl,
                        -k * w1 * hl,
                    ),
                }
            }
            AddedMass::Lagrangian => {
                // cm1 = −k θ̇2 (P θ̇1 + hl θ̇2), P = 2 a L2 + 2 hl; cm2 = k (a L2 + hl) θ̇1².
                let p = 2.0 * a * l2 + 2.0 * hl;
                let dp = 2.0 * da * l2;
                let lever = a * l2 + hl;
                Partials {
                    theta: Matrix2::new(
                        0.0,
                        -dk * w2 * (p * w1 + hl * w2) - k * w2 * dp * w1,
                        0.0,
                        (dk * lever + k * da * l2) * w1 * w1,
                    ),
                    rate: Matrix2::new(
                        -k * w2 * p,
                        -k * (p * w1 + 2.0 * hl * w2),
                        2.0 * k * lever * w1,
                        0.0,
                    ),
                }
            }
            AddedMass::None => Partials::default(),
        }
    }

    /// Drag on the velocity relative to the current (docs/model.md §4.1, §4.3).
    fn drag_partials(&self, t: &[f64; 6], w: [f64; 2], u: [f64; 2]) -> Partials {
        let [c1, s1, c2, s2, c12, s12] = *t;
        let [w1, w2] = w;
        let [ux, uy] = u;
        let (l1, l2) = (one(self.l1), one(self.l2));
        let (kd1, kd2) = (one(self.kd1_strip), one(self.kd2));
        let (un1, un2) = (uy * c1 - ux * s1, uy * c12 - ux * s12);
        // ∂un1/∂θ1 (∂un1/∂θ2 = 0) and ∂un2/∂θ1 = ∂un2/∂θ2.
        let (dun1, dun2) = (-uy * s1 - ux * c1, -uy * s12 - ux * c12);
        // Link 1: J1 = ∫ s |v| v, v = −un1 + θ̇1 s.
        let j = abs_moments(-un1, w1, l1);
        let (dj1_da, dj1_db) = (2.0 * j[1], 2.0 * j[2]);
        // Link 2: v = a + b s, a = θ̇1 L1 c2 − un2, b = θ̇1 + θ̇2.
        let arm = l1 * c2;
        let darm = -l1 * s2;
        let (a, b) = (w1 * arm - un2, w1 + w2);
        let (i0, _) = crate::drag::signed_square_moments(a, b, l2);
        let k = abs_moments(a, b, l2);
        let di0 = |da: f64, db: f64| 2.0 * (k[0] * da + k[1] * db);
        let di1 = |da: f64, db: f64| 2.0 * (k[1] * da + k[2] * db);
        // (∂a, ∂b) along θ1, θ2, θ̇1, θ̇2.
        let dirs = [
            (-dun2, 0.0),
            (w1 * darm - dun2, 0.0),
            (arm, 1.0),
            (0.0, 1.0),
        ];
        let link1 = [-dun1 * dj1_da, 0.0, dj1_db, 0.0];
        let darms = [0.0, darm, 0.0, 0.0];
        let col = |n: usize| {
            let (da, db) = dirs[n];
            let d1 = kd1 * link1[n] + kd2 * (darms[n] * i0 + arm * di0(da, db) + di1(da, db));
            Vector2::new(d1, kd2 * di1(da, db))
        };
        Partials {
            theta: Matrix2::from_columns(&[col(0), col(1)]),
            rate: Matrix2::from_columns(&[col(2), col(3)]),
        }
    }

    /// The accelerating current's push `τf` (docs/model.md §4.3).
    fn fluid_inertia_partials(&self, t: &[f64; 6], acc: [f64; 2]) -> Partials {
        let [c1, s1, c2, s2, c12, s12] = *t;
        let [ax, ay] = acc;
        let (l1, l2) = (one(self.l1), one(self.l2));
        let (kf1, kf2) = (one(self.kf1), one(self.kf2));
        let an2 = ay * c12 - ax * s12;
        let (dan1, dan2) = (-ay * s1 - ax * c1, -ay * s12 - ax * c12);
        let (hl1, hl2) = (0.5 * l1 * l1, 0.5 * l2 * l2);
        let lever = l1 * c2 * l2 + hl2;
        let row2 = -kf2 * dan2 * hl2;
        Partials {
            theta: Matrix2::new(
                -(kf1 * dan1 * hl1 + kf2 * dan2 * lever),
                -(kf2 * dan2 * lever - kf2 * an2 * l1 * s2 * l2),
                row2,
                row2,
            ),
            rate: Matrix2::zeros(),
        }
    }

    /// Equivalent gravity `G` (docs/model.md §3).
    fn gravity_partials(&self, t: &[f64; 6]) -> Partials {
        let [_, s1, _, _, _, s12] = *t;
        let (g1, g12) = (one(self.g1), one(self.g12));
        let e = -g12 * s12;
        Partials {
            theta: Matrix2::new(-g1 * s1 + e, e, e, e),
            rate: Matrix2::zeros(),
        }
    }

    /// `θ̈` at `trig`, `θ̇ = w`, input `u = τ + d`, and its partials.
    fn stage(&self, trig: &Trig<1>, w: [f64; 2], u: [f64; 2], current: &Current) -> Stage {
        let lanes = |v: [f64; 2]| [Lanes([v[0]]), Lanes([v[1]])];
        let acc = self.acceleration_in(trig, &lanes(w), &lanes(u), &current.flow());
        let acceleration = Vector2::new(one(acc[0]), one(acc[1]));
        let t = values(trig);
        let bias = self.coriolis_partials(&t, w)
            + self.added_mass_partials(&t, w)
            + self.drag_partials(&t, w, current.velocity)
            + self.fluid_inertia_partials(&t, current.acceleration)
            + self.gravity_partials(&t);
        let mw = self.mass_matrix(trig.c2);
        let (m11, m12, m22) = (one(mw.m11), one(mw.m12), one(mw.m22));
        let inv_det = 1.0 / (m11 * m22 - m12 * m12);
        let mw_inv = Matrix2::new(m22, -m12, -m12, m11) * inv_det;
        // ∂Mw/∂θ2 θ̈ (Mw depends on θ2 through c2 only).
        let [_, _, c2, s2, _, _] = t;
        let dm11 = -s2 * (one(self.w11c) + 2.0 * one(self.w11cc) * c2);
        let dm12 = -s2 * one(self.w12c);
        let dmw_acc = Matrix2::new(dm11, dm12, dm12, 0.0) * acceleration;
        let mut d_theta = bias.theta;
        d_theta.set_column(1, &(bias.theta.column(1) + dmw_acc));
        Stage {
            acceleration,
            d_theta: -mw_inv * d_theta,
            d_rate: -mw_inv * bias.rate,
            mw_inv,
        }
    }
}

impl Plant {
    /// `∂ẋ/∂x` and `∂ẋ/∂τ` of [`Plant::derivative_in`] at `(state, τ, d)` in
    /// `current`: `A = [[0, I], [∂θ̈/∂θ, ∂θ̈/∂θ̇]]`, `B = [0; Mw⁻¹]`.
    pub fn derivative_jacobian(
        &self,
        state: &State,
        tau: &Vector2<f64>,
        d: &Vector2<f64>,
        current: &Current,
    ) -> Jacobians {
        let trig = Trig::of(state.theta[0], state.theta[1]);
        let u = tau + d;
        let s = self
            .model()
            .stage(&trig, state.theta_dot.into(), u.into(), current);
        let mut a = Matrix4::zeros();
        a.fixed_view_mut::<2, 2>(0, 2)
            .copy_from(&Matrix2::identity());
        a.fixed_view_mut::<2, 2>(2, 0).copy_from(&s.d_theta);
        a.fixed_view_mut::<2, 2>(2, 2).copy_from(&s.d_rate);
        let mut b = Matrix4x2::zeros();
        b.fixed_view_mut::<2, 2>(2, 0).copy_from(&s.mw_inv);
        Jacobians { a, b }
    }

    /// One RK4 step [`Plant::rk4_step_in`] (torque, disturbance and current
    /// held) and its Jacobians `A = ∂x⁺/∂x`, `B = ∂x⁺/∂τ`: the tangents of
    /// `(x, τ)` carried through the four stages. The returned state is the
    /// step's own result, to the bit.
    pub fn step_jacobian(
        &self,
        state: &State,
        tau: &Vector2<f64>,
        d: &Vector2<f64>,
        current: &Current,
        dt: f64,
    ) -> (State, Jacobians) {
        let model = self.model();
        let u: [f64; 2] = (tau + d).into();
        let half = 0.5 * dt;
        let theta: [f64; 2] = state.theta.into();
        // Tangents with respect to z = (θ, θ̇, τ), 2×6 each.
        let mut d_theta0 = Matrix2x6::zeros();
        d_theta0
            .fixed_view_mut::<2, 2>(0, 0)
            .copy_from(&Matrix2::identity());
        let mut d_v1 = Matrix2x6::zeros();
        d_v1.fixed_view_mut::<2, 2>(0, 2)
            .copy_from(&Matrix2::identity());
        let mut d_u = Matrix2x6::zeros();
        d_u.fixed_view_mut::<2, 2>(0, 4)
            .copy_from(&Matrix2::identity());
        let tangent = |s: &Stage, dth: &Matrix2x6<f64>, dv: &Matrix2x6<f64>| -> Matrix2x6<f64> {
            s.d_theta * dth + s.d_rate * dv + s.mw_inv * d_u
        };
        let step = |v: [f64; 2], k: Vector2<f64>, h: f64| [v[0] + k[0] * h, v[1] + k[1] * h];

        let v1: [f64; 2] = state.theta_dot.into();
        let t1 = Trig::of(theta[0], theta[1]);
        let s1 = model.stage(&t1, v1, u, current);
        let da1 = tangent(&s1, &d_theta0, &d_v1);

        let v2 = step(v1, s1.acceleration, half);
        let t2 = t1.advanced(Lanes([v1[0] * half]), Lanes([v1[1] * half]));
        let s2 = model.stage(&t2, v2, u, current);
        let (dth2, dv2) = (d_theta0 + d_v1 * half, d_v1 + da1 * half);
        let da2 = tangent(&s2, &dth2, &dv2);

        let v3 = step(v1, s2.acceleration, half);
        let t3 = t1.advanced(Lanes([v2[0] * half]), Lanes([v2[1] * half]));
        let s3 = model.stage(&t3, v3, u, current);
        let (dth3, dv3) = (d_theta0 + dv2 * half, d_v1 + da2 * half);
        let da3 = tangent(&s3, &dth3, &dv3);

        let v4 = step(v1, s3.acceleration, dt);
        let t4 = t1.advanced(Lanes([v3[0] * dt]), Lanes([v3[1] * dt]));
        let s4 = model.stage(&t4, v4, u, current);
        let (dth4, dv4) = (d_theta0 + dv3 * dt, d_v1 + da3 * dt);
        let da4 = tangent(&s4, &dth4, &dv4);

        let sixth = dt / 6.0;
        let combine = |k1: f64, k2: f64, k3: f64, k4: f64| ((k1 + (k2 + k3) * 2.0) + k4) * sixth;
        let next = State::from_array([
            theta[0] + combine(v1[0], v2[0], v3[0], v4[0]),
            theta[1] + combine(v1[1], v2[1], v3[1], v4[1]),
            v1[0]
                + combine(
                    s1.acceleration[0],
                    s2.acceleration[0],
                    s3.acceleration[0],
                    s4.acceleration[0],
                ),
            v1[1]
                + combine(
                    s1.acceleration[1],
                    s2.acceleration[1],
                    s3.acceleration[1],
                    s4.acceleration[1],
                ),
        ]);
        let d_theta_next = d_theta0 + (d_v1 + (dv2 + dv3) * 2.0 + dv4) * sixth;
        let d_v_next = d_v1 + (da1 + (da2 + da3) * 2.0 + da4) * sixth;
        let mut a = Matrix4::zeros();
        let mut b = Matrix4x2::zeros();
        for (rows, m) in [(0, &d_theta_next), (2, &d_v_next)] {
            a.fixed_view_mut::<2, 4>(rows, 0)
                .copy_from(&m.fixed_view::<2, 4>(0, 0));
            b.fixed_view_mut::<2, 2>(rows, 0)
                .copy_from(&m.fixed_view::<2, 2>(0, 4));
        }
        (next, Jacobians { a, b })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drag::tests::{pieces, CASES};

    /// Composite Simpson on each side of the root: exact for the linear pieces.
    fn reference(a: f64, b: f64, l: f64, m: i32) -> f64 {
        let mut total = 0.0;
        for w in pieces(a, b, l).windows(2) {
            let f = |s: f64| s.powi(m) * (a + b * s).abs();
            let (x0, x1) = (w[0], w[1]);
            let xm = 0.5 * (x0 + x1);
            total += (x1 - x0) / 6.0 * (f(x0) + 4.0 * f(xm) + f(x1));
        }
        total
    }

    #[test]
    fn abs_moments_match_piecewise_simpson() {
        for (a, b, l) in CASES {
            let j = abs_moments(a, b, l);
            let scale = (a.abs() + b.abs() * l) * l;
            for m in 0..3 {
                let want = reference(a, b, l, m);
                assert!(
                    (j[m as usize] - want).abs() <= 1e-14 * scale * l.powi(m),
                    "{a} {b} J{m}: {} vs {want}",
                    j[m as usize]
                );
            }
        }
    }

    #[test]
    fn abs_moments_are_continuous_where_the_root_leaves_the_link() {
        // The root at s = 0 (a → 0) and at s = L (a + b L → 0), from both sides.
        let (b, l) = (-2.0, 0.26);
        for a0 in [0.0, -b * l] {
            let below = abs_moments(a0 - 1e-12, b, l);
            let above = abs_moments(a0 + 1e-12, b, l);
            for m in 0..3 {
                assert!((below[m] - above[m]).abs() < 1e-11, "{a0} J{m}");
            }
        }
    }
}
