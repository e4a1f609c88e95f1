//! The Jacobians of the derivative and of one RK4 step (docs/model.md §6.2)
//! against central finite differences of `derivative_in` and `rk4_step_in`.
//!
//! Error measure: each Jacobian is scaled by the size of its inputs
//! (`J_ij s_j`, `s_j = max(1, |z_j|)`, so that angle, rate and torque columns
//! are comparable) and the error of a row is its largest entry error over the
//! row's largest entry, for `A` and `B` separately.
//!
//! Differences: central, at `h` and `h/2`, Richardson-extrapolated (error
//! `O(h⁴)` where the map is smooth, plus rounding `ε |f| / h`), with
//! `h = 1e-3 s_j`. The drag `|v| v` has a third derivative that jumps where
//! the root of `v` crosses a link end, and is only C¹ where a link's relative
//! velocity vanishes along its whole length, so near such points the
//! differences, not the Jacobians, lose accuracy (a shrunk proptest case
//! with zero rates and no current sits exactly on one; the sweep avoids
//! them). One RK4 step's torque columns are small next to the state they
//! perturb (`B ≈ dt²/2 Mw⁻¹` in the angle rows), so their steps are chosen to
//! move the angles by 1e-6 and the rates by 1e-4 of their size, above the
//! rounding of the step's `θ + Δθ`.
//!
//! Largest errors seen (`cargo test --test jacobian -- --nocapture` prints
//! the sweep's): derivative A 3e-8, B 5e-10; RK4 step A 1e-8, B 3e-8. The
//! tolerance is 1e-6.

mod common;

use common::{angles_strategy, params_strategy, rates_strategy, seeded, ADDED_MASS};
use hydroarm_plant::{
    AddedMass, Current, Jacobians, Matrix2, Plant, PlantParams, State, Trig, Vector2,
};
use nalgebra::{DMatrix, Matrix4, Matrix4x2};
use proptest::prelude::*;

/// Largest row-relative error the derivative's Jacobians may show.
const DERIVATIVE_TOL: f64 = 1e-6;
/// Largest row-relative error the RK4 step's Jacobians may show.
const STEP_TOL: f64 = 1e-6;

/// `z = (x, τ)` → the map's value.
type Map<'a> = dyn Fn(&[f64; 6]) -> [f64; 4] + 'a;

/// Central differences with step `h` and `h/2`, Richardson-extrapolated:
/// `(4 D(h/2) − D(h)) / 3`, error `O(h⁴)` where the map is smooth.
fn central_differences(f: &Map<'_>, z: [f64; 6], h: [f64; 6]) -> DMatrix<f64> {
    let once = |h: &[f64; 6]| {
        let mut j = DMatrix::zeros(4, 6);
        for c in 0..6 {
            let (mut up, mut down) = (z, z);
            up[c] += h[c];
            down[c] -= h[c];
            let (fu, fd) = (f(&up), f(&down));
            for r in 0..4 {
                j[(r, c)] = (fu[r] - fd[r]) / (up[c] - down[c]);
            }
        }
        j
    };
    (once(&h.map(|v| 0.5 * v)) * 4.0 - once(&h)) / 3.0
}

fn joined(j: &Jacobians) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(4, 6);
    m.view_mut((0, 0), (4, 4)).copy_from(&j.a);
    m.view_mut((0, 4), (4, 2)).copy_from(&j.b);
    m
}

/// Row-relative error of `got` against `want` over the columns `cols`, both scaled by `s`.
fn row_error(
    got: &DMatrix<f64>,
    want: &DMatrix<f64>,
    s: &[f64; 6],
    cols: std::ops::Range<usize>,
) -> f64 {
    let mut worst = 0.0f64;
    for r in 0..4 {
        let (mut err, mut size) = (0.0f64, 0.0f64);
        for c in cols.clone() {
            err = err.max((got[(r, c)] - want[(r, c)]).abs() * s[c]);
            size = size.max(want[(r, c)].abs() * s[c]);
        }
        if size > 0.0 {
            worst = worst.max(err / size);
        } else {
            assert!(err < 1e-12, "row {r}: zero row off by {err}");
        }
    }
    worst
}

fn z_of(state: &State, tau: &Vector2<f64>) -> [f64; 6] {
    let x = state.to_array();
    [x[0], x[1], x[2], x[3], tau[0], tau[1]]
}

fn split(z: &[f64; 6]) -> (State, Vector2<f64>) {
    (
        State::from_array([z[0], z[1], z[2], z[3]]),
        Vector2::new(z[4], z[5]),
    )
}

fn scales(z: &[f64; 6]) -> [f64; 6] {
    z.map(|v| v.abs().max(1.0))
}

/// `(A error, B error)` of the derivative's Jacobians.
fn derivative_errors(
    plant: &Plant,
    state: &State,
    tau: &Vector2<f64>,
    d: &Vector2<f64>,
    current: &Current,
) -> (f64, f64) {
    let z = z_of(state, tau);
    let s = scales(&z);
    let f = |z: &[f64; 6]| {
        let (x, t) = split(z);
        plant.derivative_in(&x, &t, d, current).to_array()
    };
    let fd = central_differences(&f, z, s.map(|v| 1e-3 * v));
    let j = joined(&plant.derivative_jacobian(state, tau, d, current));
    (row_error(&j, &fd, &s, 0..4), row_error(&j, &fd, &s, 4..6))
}

/// `(A error, B error)` of the step's Jacobians.
fn step_errors(
    plant: &Plant,
    state: &State,
    tau: &Vector2<f64>,
    d: &Vector2<f64>,
    current: &Current,
    dt: f64,
) -> (f64, f64) {
    let z = z_of(state, tau);
    let s = scales(&z);
    let f = |z: &[f64; 6]| {
        let (x, t) = split(z);
        plant.rk4_step_in(&x, &t, d, current, dt).to_array()
    };
    // State columns: h = 1e-3 s. Torque columns: steps that move the angle
    // rows (B ≈ dt²/2 Mw⁻¹) and the rate rows (B ≈ dt Mw⁻¹) by 1e-6 and 1e-4
    // of their size, far above the rounding of the step's `θ + Δθ`.
    let h = s.map(|v| 1e-3 * v);
    let fd = central_differences(&f, z, h);
    let inv = plant
        .mass_matrix(&state.theta)
        .try_inverse()
        .unwrap()
        .amax();
    let x = state.to_array();
    let torque_step = |target: f64, gain: f64| {
        let mut h = h;
        h[4] = target / gain;
        h[5] = target / gain;
        central_differences(&f, z, h)
    };
    let angle_rows = torque_step(
        1e-6 * x[0].abs().max(x[1].abs()).max(1.0),
        0.5 * dt * dt * inv,
    );
    let rate_rows = torque_step(1e-4 * x[2].abs().max(x[3].abs()).max(1.0), dt * inv);
    let mut fd = fd;
    for c in 4..6 {
        for r in 0..4 {
            fd[(r, c)] = if r < 2 {
                angle_rows[(r, c)]
            } else {
                rate_rows[(r, c)]
            };
        }
    }
    let (next, jac) = plant.step_jacobian(state, tau, d, current, dt);
    assert_eq!(next, plant.rk4_step_in(state, tau, d, current, dt));
    let j = joined(&jac);
    (row_error(&j, &fd, &s, 0..4), row_error(&j, &fd, &s, 4..6))
}

fn current_strategy() -> impl Strategy<Value = Current> {
    (0.0..2.0f64, -4.0..4.0f64, 0.0..5.0f64, -4.0..4.0f64).prop_map(|(u, phi, a, psi)| Current {
        velocity: [u * phi.cos(), u * phi.sin()],
        acceleration: [a * psi.cos(), a * psi.sin()],
    })
}

fn torque_strategy() -> impl Strategy<Value = [f64; 2]> {
    [-20.0..20.0f64, -20.0..20.0f64]
}

fn disturbance_strategy() -> impl Strategy<Value = [f64; 2]> {
    [-5.0..5.0f64, -5.0..5.0f64]
}

/// Joint rates that put the root of link `link`'s relative normal velocity
/// at fraction `r` of the link, the other rate `w`.
fn rates_with_root(
    p: &PlantParams,
    theta: [f64; 2],
    current: &Current,
    link: usize,
    r: f64,
    w: f64,
) -> [f64; 2] {
    let t = Trig::of(theta[0], theta[1]);
    let [ux, uy] = current.velocity;
    let (c1, s1, c2) = (t.c1.0[0], t.s1.0[0], t.c2.0[0]);
    let (c12, s12) = (t.c12.0[0], t.s12.0[0]);
    if link == 1 {
        // v1 = θ̇1 s − un1 vanishes at s = r L1.
        let un1 = uy * c1 - ux * s1;
        [un1 / (r * p.l1), w]
    } else {
        // v2 = θ̇1 L1 c2 − un2 + (θ̇1 + θ̇2) s vanishes at s = r L2.
        let un2 = uy * c12 - ux * s12;
        let a = w * p.l1 * c2 - un2;
        [w, -a / (r * p.l2) - w]
    }
}

/// Largest errors seen, printed by `--nocapture` runs.
fn report(name: &str, errors: (f64, f64)) {
    println!("{name}: A {:.2e}, B {:.2e}", errors.0, errors.1);
}

proptest! {
    #![proptest_config(seeded(200))]

    #[test]
    fn derivative_jacobian_matches_finite_differences(
        kind in 0usize..3,
        p_ in params_strategy(AddedMass::Paper),
        q in angles_strategy(),
        w in rates_strategy(),
        tau in torque_strategy(),
        d in disturbance_strategy(),
        current in current_strategy(),
    ) {
        let plant = Plant::new(PlantParams { added_mass: ADDED_MASS[kind], ..p_ }).unwrap();
        let state = State::from_array([q[0], q[1], w[0], w[1]]);
        let (ea, eb) = derivative_errors(&plant, &state, &tau.into(), &d.into(), &current);
        prop_assert!(ea < DERIVATIVE_TOL && eb < DERIVATIVE_TOL, "A {ea:e}, B {eb:e}");
    }

    #[test]
    fn step_jacobian_matches_finite_differences(
        kind in 0usize..3,
        p_ in params_strategy(AddedMass::Paper),
        q in angles_strategy(),
        w in rates_strategy(),
        tau in torque_strategy(),
        d in disturbance_strategy(),
        current in current_strategy(),
        log_dt in -4.0..-2.0f64,
    ) {
        let plant = Plant::new(PlantParams { added_mass: ADDED_MASS[kind], ..p_ }).unwrap();
        let state = State::from_array([q[0], q[1], w[0], w[1]]);
        let dt = 10f64.powf(log_dt);
        let (ea, eb) = step_errors(&plant, &state, &tau.into(), &d.into(), &current, dt);
        prop_assert!(ea < STEP_TOL && eb < STEP_TOL, "dt {dt}: A {ea:e}, B {eb:e}");
    }

    #[test]
    fn jacobians_match_where_the_relative_velocity_changes_sign_inside_a_link(
        kind in 0usize..3,
        p_ in params_strategy(AddedMass::Paper),
        q in angles_strategy(),
        w in -10.0..10.0f64,
        link in 1usize..3,
        r in 0.02..0.98f64,
        tau in torque_strategy(),
        current in current_strategy(),
    ) {
        let plant = Plant::new(PlantParams { added_mass: ADDED_MASS[kind], ..p_ }).unwrap();
        let rates = rates_with_root(&p_, q, &current, link, r, w);
        prop_assume!(rates.iter().all(|v| v.abs() < 50.0));
        let state = State::from_array([q[0], q[1], rates[0], rates[1]]);
        let d = Vector2::zeros();
        let (ea, eb) = derivative_errors(&plant, &state, &tau.into(), &d, &current);
        prop_assert!(ea < DERIVATIVE_TOL && eb < DERIVATIVE_TOL, "A {ea:e}, B {eb:e}");
        let (ea, eb) = step_errors(&plant, &state, &tau.into(), &d, &current, 1e-3);
        prop_assert!(ea < STEP_TOL && eb < STEP_TOL, "A {ea:e}, B {eb:e}");
    }

    #[test]
    fn derivative_b_is_the_inverse_inertia_and_a_integrates_the_rates(
        p_ in params_strategy(AddedMass::Paper),
        q in angles_strategy(),
        w in rates_strategy(),
        tau in torque_strategy(),
        current in current_strategy(),
    ) {
        let plant = Plant::new(p_).unwrap();
        let state = State::from_array([q[0], q[1], w[0], w[1]]);
        let j = plant.derivative_jacobian(&state, &tau.into(), &Vector2::zeros(), &current);
        let inv = plant.mass_matrix(&state.theta).try_inverse().unwrap();
        let lower: Matrix2<f64> = j.b.fixed_view::<2, 2>(2, 0).into();
        prop_assert!((lower - inv).norm() <= 1e-13 * inv.norm(), "{lower} vs {inv}");
        prop_assert_eq!(j.b.fixed_view::<2, 2>(0, 0).norm(), 0.0);
        let top: Matrix2<f64> = j.a.fixed_view::<2, 2>(0, 2).into();
        prop_assert_eq!(top, Matrix2::identity());
        prop_assert_eq!(j.a.fixed_view::<2, 2>(0, 0).norm(), 0.0);
    }
}

#[test]
fn the_jacobian_is_continuous_where_the_root_leaves_link_2() {
    // The root of link 2's relative velocity just inside and just outside
    // each end: the closed form switches between its split and unsplit
    // forms there, and the Jacobian must not jump.
    let p = PlantParams::default();
    let plant = Plant::new(p).unwrap();
    let current = Current {
        velocity: [0.7, -0.4],
        acceleration: [1.0, 2.0],
    };
    let q = [0.4, -1.1];
    for (link, w) in [(2, 1.5), (2, -3.0), (1, 0.8)] {
        for r in [1.0, 1e-3] {
            let at = |r: f64| {
                let rates = rates_with_root(&p, q, &current, link, r, w);
                let s = State::from_array([q[0], q[1], rates[0], rates[1]]);
                plant.derivative_jacobian(&s, &Vector2::new(1.0, -1.0), &Vector2::zeros(), &current)
            };
            let (inside, outside) = (at(r * (1.0 - 1e-9)), at(r * (1.0 + 1e-9)));
            let jump: Matrix4<f64> = inside.a - outside.a;
            assert!(
                jump.amax() <= 1e-6 * inside.a.amax(),
                "link {link} r {r}: jump {jump}"
            );
            let b_jump: Matrix4x2<f64> = inside.b - outside.b;
            assert!(b_jump.amax() <= 1e-6 * inside.b.amax());
        }
    }
}

#[test]
fn largest_errors_over_a_sweep() {
    // A deterministic sweep at the defaults, its largest errors printed
    // (`cargo test --test jacobian -- --nocapture`) and bounded.
    let plant = Plant::new(PlantParams::default()).unwrap();
    let (mut deriv, mut step) = ((0.0f64, 0.0f64), (0.0f64, 0.0f64));
    for k in 0..64 {
        let f = k as f64 + 0.5;
        let state = State::from_array([
            (0.7 * f).sin() * 3.0,
            (1.3 * f).cos() * 3.0,
            (0.37 * f).sin() * 8.0,
            (0.91 * f).cos() * 8.0,
        ]);
        let tau = Vector2::new((0.5 * f).sin() * 15.0, (0.8 * f).cos() * 15.0);
        let d = Vector2::new((0.3 * f).cos(), (0.2 * f).sin());
        let current = Current {
            velocity: [(0.6 * f).cos() * 1.4, (0.6 * f).sin() * 1.4],
            acceleration: [(0.4 * f).sin() * 3.0, (0.4 * f).cos() * 3.0],
        };
        let e = derivative_errors(&plant, &state, &tau, &d, &current);
        deriv = (deriv.0.max(e.0), deriv.1.max(e.1));
        for dt in [1e-4, 1e-3, 1e-2] {
            let e = step_errors(&plant, &state, &tau, &d, &current, dt);
            step = (step.0.max(e.0), step.1.max(e.1));
        }
    }
    report("derivative", deriv);
    report("rk4 step", step);
    assert!(deriv.0 < DERIVATIVE_TOL && deriv.1 < DERIVATIVE_TOL);
    assert!(step.0 < STEP_TOL && step.1 < STEP_TOL);
}

#[test]
fn still_water_is_the_default_current() {
    // Plant::derivative (still water) and derivative_in with no current agree
    // to rounding, so the Jacobian of either is the same.
    let plant = Plant::new(PlantParams::default()).unwrap();
    let state = State::from_array([0.3, -0.4, 1.2, -0.7]);
    let (tau, d) = (Vector2::new(0.5, -0.25), Vector2::new(0.1, 0.2));
    let still = plant.derivative(&state, &tau, &d).to_array();
    let none = plant
        .derivative_in(&state, &tau, &d, &Current::default())
        .to_array();
    for (a, b) in still.iter().zip(&none) {
        assert!((a - b).abs() <= 1e-13 * a.abs().max(1.0));
    }
}
