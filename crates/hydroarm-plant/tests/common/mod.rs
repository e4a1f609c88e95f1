//! Test-only oracle of the arm, shared by the integration tests.
//!
//! Nothing here uses the crate's closed forms. Everything starts from the
//! forward kinematics (where each point of each link is, [`point`]) and the
//! definitions of the model: velocities, Jacobians, link normals and angular
//! rates are derivatives of positions, taken exactly by nested dual numbers
//! ([`Dual`]); kinetic and potential energies are written from the bodies
//! (centre-of-mass velocity, rotational inertia, point payload); the strip
//! integrals are done by adaptive Simpson quadrature ([`integrate`]) without
//! being told where the integrand has its kink.

// Each test binary uses its own subset of this module.
#![allow(dead_code)]

use std::f64::consts::PI;
use std::ops::{Add, Mul, Neg, Sub};

use hydroarm_plant::{AddedMass, PlantParams};
use proptest::prelude::*;

// ---------------------------------------------------------------------------
// Numbers: f64 and (nested) dual numbers.

/// What the kinematics and energies need of a number type.
pub trait Num:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self>
{
    /// A constant.
    fn cst(x: f64) -> Self;
    /// Sine.
    fn sin(self) -> Self;
    /// Cosine.
    fn cos(self) -> Self;
}

impl Num for f64 {
    fn cst(x: f64) -> Self {
        x
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn cos(self) -> Self {
        f64::cos(self)
    }
}

/// `v + d ε` with `ε² = 0`: `f(v + d ε) = f(v) + f'(v) d ε` exactly.
/// Nesting (`Dual<Dual<f64>>`) gives exact higher derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual<T> {
    /// Value.
    pub v: T,
    /// Derivative part.
    pub d: T,
}

impl<T: Num> Dual<T> {
    /// `v + d ε`.
    pub fn new(v: T, d: T) -> Self {
        Self { v, d }
    }
}

impl<T: Num> Add for Dual<T> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.v + o.v, self.d + o.d)
    }
}

impl<T: Num> Sub for Dual<T> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.v - o.v, self.d - o.d)
    }
}

impl<T: Num> Mul for Dual<T> {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Self::new(self.v * o.v, self.v * o.d + self.d * o.v)
    }
}

impl<T: Num> Neg for Dual<T> {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.v, -self.d)
    }
}

impl<T: Num> Num for Dual<T> {
    fn cst(x: f64) -> Self {
        Self::new(T::cst(x), T::cst(0.0))
    }
    fn sin(self) -> Self {
        Self::new(self.v.sin(), self.d * self.v.cos())
    }
    fn cos(self) -> Self {
        Self::new(self.v.cos(), -(self.d * self.v.sin()))
    }
}

/// Second-order dual numbers: two independent infinitesimals.
pub type D2 = Dual<Dual<f64>>;

fn d2(re: f64, inner: f64, outer: f64, both: f64) -> D2 {
    Dual::new(Dual::new(re, inner), Dual::new(outer, both))
}

// ---------------------------------------------------------------------------
// Geometry of the arm.

/// Which link a point is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// Link 1, `s` measured from joint 1.
    One,
    /// Link 2, `s` measured from joint 2.
    Two,
}

/// Both links.
pub const LINKS: [Link; 2] = [Link::One, Link::Two];

/// Length of a link.
pub fn length(p: &PlantParams, link: Link) -> f64 {
    match link {
        Link::One => p.l1,
        Link::Two => p.l2,
    }
}

/// Position (x, y; y up) of the point at distance `s` along `link`, for joint
/// angles `q` (q1 from the horizontal, q2 relative to link 1).
pub fn point<N: Num>(p: &PlantParams, q: [N; 2], link: Link, s: f64) -> [N; 2] {
    let along = |angle: N, r: f64| [N::cst(r) * angle.cos(), N::cst(r) * angle.sin()];
    match link {
        Link::One => along(q[0], s),
        Link::Two => {
            let elbow = along(q[0], p.l1);
            let rest = along(q[0] + q[1], s);
            [elbow[0] + rest[0], elbow[1] + rest[1]]
        }
    }
}

/// Velocity of that point for joint rates `qd`: the derivative of [`point`]
/// along `qd`, by a dual number.
pub fn velocity<N: Num>(p: &PlantParams, q: [N; 2], qd: [N; 2], link: Link, s: f64) -> [N; 2] {
    let moved = [Dual::new(q[0], qd[0]), Dual::new(q[1], qd[1])];
    let x = point(p, moved, link, s);
    [x[0].d, x[1].d]
}

/// Jacobian column `∂ point / ∂ q_j`.
pub fn jacobian_column<N: Num>(p: &PlantParams, q: [N; 2], link: Link, s: f64, j: usize) -> [N; 2] {
    let mut e = [N::cst(0.0); 2];
    e[j] = N::cst(1.0);
    velocity(p, q, e, link, s)
}

/// Unit vector along the link, from its two end points.
pub fn direction<N: Num>(p: &PlantParams, q: [N; 2], link: Link) -> [N; 2] {
    let l = length(p, link);
    let a = point(p, q, link, 0.0);
    let b = point(p, q, link, l);
    let k = N::cst(1.0 / l);
    [(b[0] - a[0]) * k, (b[1] - a[1]) * k]
}

/// Unit normal of the link in the plane (the sign does not matter to any
/// force below: each is odd in `n` twice).
pub fn normal<N: Num>(p: &PlantParams, q: [N; 2], link: Link) -> [N; 2] {
    let t = direction(p, q, link);
    [-t[1], t[0]]
}

/// Angular rate of the link, `t × dt/dt` of its direction vector.
pub fn angular_rate<N: Num>(p: &PlantParams, q: [N; 2], qd: [N; 2], link: Link) -> N {
    let moved = [Dual::new(q[0], qd[0]), Dual::new(q[1], qd[1])];
    let t = direction(p, moved, link);
    t[0].v * t[1].d - t[1].v * t[0].d
}

pub fn dot<N: Num>(a: [N; 2], b: [N; 2]) -> N {
    a[0] * b[0] + a[1] * b[1]
}

/// Velocity of the point normal to its link.
pub fn normal_velocity<N: Num>(p: &PlantParams, q: [N; 2], qd: [N; 2], link: Link, s: f64) -> N {
    dot(velocity(p, q, qd, link, s), normal(p, q, link))
}

// ---------------------------------------------------------------------------
// Energies.

/// Moment of inertia of a solid cylinder (mass m, diameter d, length l) about
/// a transverse axis through its centre.
pub fn cylinder_inertia(m: f64, d: f64, l: f64) -> f64 {
    let r = 0.5 * d;
    m * (r * r / 4.0 + l * l / 12.0)
}

/// Rigid-body kinetic energy: each link's centre-of-mass translation plus its
/// rotation about the centre, plus the tip payload as a point mass.
pub fn rigid_kinetic_energy<N: Num>(p: &PlantParams, q: [N; 2], qd: [N; 2]) -> N {
    let half = N::cst(0.5);
    let mut t = N::cst(0.0);
    for (link, m, d) in [(Link::One, p.m1, p.d1), (Link::Two, p.m2, p.d2)] {
        let l = length(p, link);
        let vc = velocity(p, q, qd, link, 0.5 * l);
        let w = angular_rate(p, q, qd, link);
        t = t + half * N::cst(m) * dot(vc, vc) + half * N::cst(cylinder_inertia(m, d, l)) * w * w;
    }
    let vt = velocity(p, q, qd, Link::Two, p.l2);
    t + half * N::cst(p.payload_mass) * dot(vt, vt)
}

/// Potential energy with gravity along −y: the links' weight less their
/// buoyancy acts at the centre of mass; the payload has its full weight.
pub fn potential_energy<N: Num>(p: &PlantParams, q: [N; 2]) -> N {
    let kappa = 1.0 - p.rho / p.rho_m;
    let y1 = point(p, q, Link::One, 0.5 * p.l1)[1];
    let y2 = point(p, q, Link::Two, 0.5 * p.l2)[1];
    let yt = point(p, q, Link::Two, p.l2)[1];
    N::cst(kappa * p.g * p.m1) * y1
        + N::cst(kappa * p.g * p.m2) * y2
        + N::cst(p.payload_mass * p.g) * yt
}

/// Added-mass coefficient per length, `Cm ρ π D² / 4`.
pub fn strip_added_mass(p: &PlantParams, link: Link) -> f64 {
    let d = match link {
        Link::One => p.d1,
        Link::Two => p.d2,
    };
    p.cm * p.rho * PI * d * d / 4.0
}

/// Drag coefficient per length, `½ ρ Cd D`.
pub fn strip_drag(p: &PlantParams, link: Link) -> f64 {
    let d = match link {
        Link::One => p.d1,
        Link::Two => p.d2,
    };
    0.5 * p.rho * p.cd * d
}

/// Fluid kinetic energy of strip theory, `½ Σ ∫ ca v_n² ds`. The integrand is
/// a polynomial of degree 2 in `s` (and stays one under differentiation in q,
/// q̇), so 3-point Gauss–Legendre on each link is exact.
pub fn fluid_kinetic_energy<N: Num>(p: &PlantParams, q: [N; 2], qd: [N; 2]) -> N {
    let x = (0.6f64).sqrt();
    let rule = [(-x, 5.0 / 9.0), (0.0, 8.0 / 9.0), (x, 5.0 / 9.0)];
    let mut t = N::cst(0.0);
    for link in LINKS {
        let l = length(p, link);
        let ca = strip_added_mass(p, link);
        for (xi, w) in rule {
            let s = 0.5 * l * (1.0 + xi);
            let vn = normal_velocity(p, q, qd, link, s);
            t = t + N::cst(0.5 * ca * w * 0.5 * l) * vn * vn;
        }
    }
    t
}

/// A kinetic energy `T(q, q̇)` as a generic function.
pub trait KineticEnergy {
    /// `T(q, q̇)`.
    fn eval<N: Num>(&self, q: [N; 2], qd: [N; 2]) -> N;
}

/// Rigid-body kinetic energy of a parameter set.
#[derive(Debug)]
pub struct Rigid<'a>(pub &'a PlantParams);

impl KineticEnergy for Rigid<'_> {
    fn eval<N: Num>(&self, q: [N; 2], qd: [N; 2]) -> N {
        rigid_kinetic_energy(self.0, q, qd)
    }
}

/// Strip-theory fluid kinetic energy of a parameter set.
#[derive(Debug)]
pub struct Fluid<'a>(pub &'a PlantParams);

impl KineticEnergy for Fluid<'_> {
    fn eval<N: Num>(&self, q: [N; 2], qd: [N; 2]) -> N {
        fluid_kinetic_energy(self.0, q, qd)
    }
}

/// Euler–Lagrange terms of a kinetic energy at `(q, q̇)`:
/// `d/dt ∂T/∂q̇ − ∂T/∂q = M(q) q̈ + c(q, q̇)`, returned as `(M, c)` with
/// `M_ij = ∂²T/∂q̇_i∂q̇_j` and `c_i = Σ_j ∂²T/∂q̇_i∂q_j q̇_j − ∂T/∂q_i`.
pub fn euler_lagrange<E: KineticEnergy>(
    e: &E,
    q: [f64; 2],
    qd: [f64; 2],
) -> ([[f64; 2]; 2], [f64; 2]) {
    // Coordinates with chosen inner (ε) and outer (η) directions.
    let lift = |x: [f64; 2], inner: [f64; 2], outer: [f64; 2]| {
        [0, 1].map(|k| d2(x[k], inner[k], outer[k], 0.0))
    };
    let unit = |i: usize| [0, 1].map(|k| if k == i { 1.0 } else { 0.0 });
    let none = [0.0; 2];
    // M_ij: q̇ moved along e_j (ε) and e_i (η); the εη part.
    let m =
        [0, 1].map(|i| [0, 1].map(|j| e.eval(lift(q, none, none), lift(qd, unit(j), unit(i))).d.d));
    let c = [0, 1].map(|i| {
        // ∂/∂q̇_i (η) of the derivative of T along q̇ in q (ε).
        let mixed = e.eval(lift(q, qd, none), lift(qd, none, unit(i))).d.d;
        // ∂T/∂q_i (η).
        let dt_dq = e.eval(lift(q, none, unit(i)), lift(qd, none, none)).d.v;
        mixed - dt_dq
    });
    (m, c)
}

/// `G = ∂V/∂q`.
pub fn gravity_gradient(p: &PlantParams, q: [f64; 2]) -> [f64; 2] {
    let mut g = [0.0; 2];
    for (i, gi) in g.iter_mut().enumerate() {
        let mut qq = [Dual::new(q[0], 0.0), Dual::new(q[1], 0.0)];
        qq[i].d = 1.0;
        *gi = potential_energy(p, qq).d;
    }
    g
}

// ---------------------------------------------------------------------------
// Quadrature.

/// `∫ₐᵇ f` by adaptive Simpson with Richardson's error estimate, to absolute
/// tolerance `tol`, starting from `panels` equal panels and bisecting wherever
/// the estimate demands. It is not told where `f` has kinks.
///
/// Why start from many panels: a kink that lies between a node and a zero of
/// the integrand's smooth factor can be invisible at every node. The drag
/// integrand `s |v| v` with `v` vanishing at `r < h/4` from the joint (`h` the
/// first panel's width) is such a case: the Simpson estimates of that panel
/// and its halves agree exactly and are both off by `B² r⁴ / 6`, relative
/// `(2/3) (r/L)⁴` to the magnitude `∫ s v² ds`. `panels` bounds `r/L` by
/// `1/(4 panels)`: 512 panels leave at most 4e-14 unseen. Panics if it cannot
/// reach `tol`.
pub fn integrate(f: &impl Fn(f64) -> f64, a: f64, b: f64, panels: usize, tol: f64) -> f64 {
    let h = (b - a) / panels as f64;
    let mut total = 0.0;
    for k in 0..panels {
        let x0 = a + k as f64 * h;
        let x1 = if k + 1 == panels { b } else { x0 + h };
        let (f0, fm, f1) = (f(x0), f(0.5 * (x0 + x1)), f(x1));
        let whole = (x1 - x0) / 6.0 * (f0 + 4.0 * fm + f1);
        total += simpson_step(f, x0, x1, f0, fm, f1, whole, tol / panels as f64, 60);
    }
    total
}

#[allow(clippy::too_many_arguments)]
fn simpson_step(
    f: &impl Fn(f64) -> f64,
    a: f64,
    b: f64,
    fa: f64,
    fm: f64,
    fb: f64,
    whole: f64,
    tol: f64,
    depth: u32,
) -> f64 {
    let m = 0.5 * (a + b);
    let (lm, rm) = (0.5 * (a + m), 0.5 * (m + b));
    let (flm, frm) = (f(lm), f(rm));
    let left = (m - a) / 6.0 * (fa + 4.0 * flm + fm);
    let right = (b - m) / 6.0 * (fm + 4.0 * frm + fb);
    let delta = left + right - whole;
    if delta.abs() <= 15.0 * tol {
        return left + right + delta / 15.0;
    }
    assert!(depth > 0, "adaptive Simpson did not converge on [{a}, {b}]");
    simpson_step(f, a, m, fa, flm, fm, left, 0.5 * tol, depth - 1)
        + simpson_step(f, m, b, fm, frm, fb, right, 0.5 * tol, depth - 1)
}

/// Composite Simpson with `n` (even) panels: only for tolerance scales.
pub fn rough_integral(f: impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    let n = 256;
    let h = (b - a) / n as f64;
    let mut acc = f(a) + f(b);
    for i in 1..n {
        acc += if i % 2 == 1 { 4.0 } else { 2.0 } * f(a + i as f64 * h);
    }
    acc * h / 3.0
}

// ---------------------------------------------------------------------------
// Random inputs.

/// Proptest configuration with a fixed seed: the same cases on every run.
pub fn seeded(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x6879_6472_6f61_726d),
        ..ProptestConfig::default()
    }
}

/// Any valid parameter set (lengths, masses, diameters, densities,
/// coefficients and payload over wide ranges), with the given added-mass model.
pub fn params_strategy(added_mass: AddedMass) -> impl Strategy<Value = PlantParams> {
    (
        (0.05..1.0f64, 0.05..1.0f64, 0.1..10.0f64, 0.1..10.0f64),
        (0.01..0.3f64, 0.01..0.3f64, 500.0..1500.0f64, 1.05..6.0f64),
        (0.0..20.0f64, 0.0..3.0f64, 0.0..3.0f64, 0.0..5.0f64),
    )
        .prop_map(
            move |((l1, l2, m1, m2), (d1, d2, rho, ratio), (g, cd, cm, payload_mass))| {
                PlantParams {
                    l1,
                    l2,
                    m1,
                    m2,
                    d1,
                    d2,
                    rho,
                    rho_m: rho * ratio,
                    g,
                    cd,
                    cm,
                    payload_mass,
                    added_mass,
                }
            },
        )
}

/// Joint angles anywhere on the circle (and a bit beyond).
pub fn angles_strategy() -> impl Strategy<Value = [f64; 2]> {
    [-4.0..4.0f64, -4.0..4.0f64]
}

/// Joint rates up to 10 rad/s.
pub fn rates_strategy() -> impl Strategy<Value = [f64; 2]> {
    [-10.0..10.0f64, -10.0..10.0f64]
}

/// The three added-mass models.
pub const ADDED_MASS: [AddedMass; 3] = [AddedMass::Paper, AddedMass::Lagrangian, AddedMass::None];

/// Largest absolute value.
pub fn max_abs(xs: &[f64]) -> f64 {
    xs.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}
