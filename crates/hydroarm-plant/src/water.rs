//! The water around the arm: still, or a uniform current (docs/model.md §4.3).
//!
//! A current `u_c = (u_x, u_y)` in the arm's plane (x horizontal, y up)
//! counts through its component normal to each link,
//! `u_nk = u_c · n_k` with `n1 = (−sin θ1, cos θ1)`, `n2 = (−sin(θ1+θ2), cos(θ1+θ2))`:
//!
//! - the drag acts on the velocity relative to the water, `v_k(s) − u_nk`,
//!   still linear in `s`, so the closed form with the split at the root holds
//!   (on link 1 the root may now fall inside the link);
//! - an accelerating current pushes with the Froude–Krylov force plus the
//!   added mass of the accelerating water, `(1 + Cm) ρ π D²/4 · u̇_c · n_k`
//!   per length along `n_k`, which enters the left side as
//!
//! ```text
//! τf1 = −[kf1 (u̇_c·n1) L1²/2 + kf2 (u̇_c·n2) (L1 c2 L2 + L2²/2)]
//! τf2 = −kf2 (u̇_c·n2) L2²/2,          kf_k = (1 + Cm) ρ π D_k² / 4
//! ```
//!
//! [`Still`] is the paper's water and costs nothing: the model's code for it
//! is the drag of §4.1 alone. With a zero current [`Flow`] gives the same
//! torques to rounding.

use hydroarm_numerics::{Lanes, Pair};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::drag::signed_square_moments_lanes;
use crate::model::{add, Model};
use crate::trig::Trig;

/// What the water does to the arm: the drag and fluid-inertia torque at a
/// configuration and joint rates.
pub trait Water<const L: usize>: Copy {
    /// The water's torque on the left side of the equation of motion.
    fn torque(&self, model: &Model<L>, trig: &Trig<L>, w: &Pair<L>) -> Pair<L>;
}

/// Water at rest: the drag of docs/model.md §4.1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Still;

impl<const L: usize> Water<L> for Still {
    #[inline(always)]
    fn torque(&self, model: &Model<L>, trig: &Trig<L>, w: &Pair<L>) -> Pair<L> {
        model.drag(trig, w)
    }
}

/// A uniform current at one instant, `L` lanes: its velocity `u_c` (m/s)
/// and acceleration `u̇_c` (m/s²), each `[x, y]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flow<const L: usize> {
    /// `u_c = [u_x, u_y]`.
    pub velocity: Pair<L>,
    /// `u̇_c = [u̇_x, u̇_y]`.
    pub acceleration: Pair<L>,
}

impl<const L: usize> Default for Flow<L> {
    fn default() -> Self {
        Self {
            velocity: [Lanes::splat(0.0); 2],
            acceleration: [Lanes::splat(0.0); 2],
        }
    }
}

impl<const L: usize> Water<L> for Flow<L> {
    #[inline(always)]
    fn torque(&self, model: &Model<L>, trig: &Trig<L>, w: &Pair<L>) -> Pair<L> {
        add(
            model.drag_in_current(trig, w, &self.velocity),
            model.fluid_inertia(trig, &self.acceleration),
        )
    }
}

/// The normal components `[u · n1, u · n2]` of an in-plane vector `u`.
#[inline(always)]
fn normal_components<const L: usize>(trig: &Trig<L>, u: &Pair<L>) -> Pair<L> {
    let [ux, uy] = *u;
    [uy * trig.c1 - ux * trig.s1, uy * trig.c12 - ux * trig.s12]
}

impl<const L: usize> Model<L> {
    /// Morison drag on the velocity relative to a current `u_c` (docs/model.md §4.3).
    #[inline(always)]
    pub fn drag_in_current(&self, trig: &Trig<L>, w: &Pair<L>, current: &Pair<L>) -> Pair<L> {
        let [w1, w2] = *w;
        let [un1, un2] = normal_components(trig, current);
        let (_, j1) = signed_square_moments_lanes(-un1, w1, self.l1);
        let arm = self.l1 * trig.c2;
        let (i0, i1) = signed_square_moments_lanes(w1 * arm - un2, w1 + w2, self.l2);
        [
            self.kd1_strip * j1 + self.kd2 * (arm * i0 + i1),
            self.kd2 * i1,
        ]
    }

    /// The push of an accelerating current `u̇_c`, Froude–Krylov plus the
    /// added mass of the accelerating water, as a left-side torque `τf`.
    #[inline(always)]
    pub fn fluid_inertia(&self, trig: &Trig<L>, acceleration: &Pair<L>) -> Pair<L> {
        let [an1, an2] = normal_components(trig, acceleration);
        let (l1, l2) = (self.l1, self.l2);
        let half_l2_sq = 0.5 * l2 * l2;
        let link2 = self.kf2 * an2;
        [
            -(self.kf1 * an1 * (0.5 * l1 * l1) + link2 * (l1 * trig.c2 * l2 + half_l2_sq)),
            -(link2 * half_l2_sq),
        ]
    }
}

/// A uniform current at one instant, for one arm: the scalar form of
/// [`Flow`]. Serialisable; the default is still water.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Current {
    /// `u_c = [u_x, u_y]` (m/s), x horizontal, y up.
    pub velocity: [f64; 2],
    /// `u̇_c` (m/s²).
    pub acceleration: [f64; 2],
}

/// The fastest current the plant accepts (m/s): strong tidal flow.
pub const MAX_CURRENT_SPEED: f64 = 2.0;

impl Current {
    /// A steady current of `velocity` (m/s).
    pub fn steady(velocity: Vector2<f64>) -> Self {
        Self {
            velocity: velocity.into(),
            acceleration: [0.0; 2],
        }
    }

    /// The current as a batch of one.
    pub fn flow(&self) -> Flow<1> {
        let one = |v: [f64; 2]| [Lanes([v[0]]), Lanes([v[1]])];
        Flow {
            velocity: one(self.velocity),
            acceleration: one(self.acceleration),
        }
    }
}
