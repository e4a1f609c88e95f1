//! The arm in a uniform current (docs/model.md §4.3) against strip theory
//! evaluated by adaptive quadrature.
//!
//! The oracle knows where each point of each link is (`common::point`), the
//! link normal `n`, and the water's velocity `u_c` and acceleration `u̇_c`.
//! Per length, the drag is `½ ρ Cd D |v_r| v_r` on the relative normal
//! velocity `v_r = (v − u_c) · n`, and an accelerating current pushes with
//! `(1 + Cm) ρ π D²/4 · u̇_c · n` along `n`; each joint torque is the virtual
//! work `∫ f n · ∂p/∂θ_j ds`. The quadrature is not told where `v_r`
//! changes sign (with a current it may do so inside either link).

mod common;

use std::f64::consts::PI;

use common::{
    angles_strategy, dot, integrate, jacobian_column, length, normal, normal_velocity,
    params_strategy, rates_strategy, rough_integral, seeded, strip_drag, LINKS,
};
use hydroarm_plant::{AddedMass, Current, Plant, PlantParams, State, Trig, Vector2};
use proptest::prelude::*;

/// Relative agreement required of the closed forms.
const AGREEMENT: f64 = 1e-12;
/// Relative tolerance the quadrature is run to.
const QUADRATURE: f64 = 1e-14;
/// Initial panels of the drag quadrature (see `common::integrate`).
const DRAG_PANELS: usize = 512;

fn lever(p: &PlantParams, q: [f64; 2], link: common::Link, s: f64, j: usize) -> f64 {
    dot(normal(p, q, link), jacobian_column(p, q, link, s, j))
}

fn diameter(p: &PlantParams, link: common::Link) -> f64 {
    match link {
        common::Link::One => p.d1,
        common::Link::Two => p.d2,
    }
}

/// The relative normal velocity `(v(s) − u_c) · n` of the strip at `s`.
fn relative_normal_velocity(
    p: &PlantParams,
    q: [f64; 2],
    qd: [f64; 2],
    u: [f64; 2],
    link: common::Link,
    s: f64,
) -> f64 {
    normal_velocity(p, q, qd, link, s) - dot(u, normal(p, q, link))
}

/// `(τd, scale)` in the current `u` by quadrature.
fn drag_by_quadrature(
    p: &PlantParams,
    q: [f64; 2],
    qd: [f64; 2],
    u: [f64; 2],
) -> ([f64; 2], [f64; 2]) {
    let mut scale = [0.0; 2];
    let mut tau = [0.0; 2];
    for j in 0..2 {
        for link in LINKS {
            let c = strip_drag(p, link);
            let vr = |s| relative_normal_velocity(p, q, qd, u, link, s);
            scale[j] += rough_integral(
                |s| c * lever(p, q, link, s, j).abs() * vr(s) * vr(s),
                0.0,
                length(p, link),
            );
        }
        for link in LINKS {
            let c = strip_drag(p, link);
            let work = |s: f64| {
                let v = relative_normal_velocity(p, q, qd, u, link, s);
                -c * v.abs() * v * lever(p, q, link, s, j)
            };
            tau[j] -= integrate(
                &work,
                0.0,
                length(p, link),
                DRAG_PANELS,
                QUADRATURE * scale[j],
            );
        }
    }
    (tau, scale)
}

/// `τf` of the acceleration `a` by quadrature: minus the virtual work of
/// `(1 + Cm) ρ π D²/4 (a · n) n` per length.
fn fluid_inertia_by_quadrature(p: &PlantParams, q: [f64; 2], a: [f64; 2]) -> ([f64; 2], f64) {
    let cm = match p.added_mass {
        AddedMass::None => 0.0,
        _ => p.cm,
    };
    let mut tau = [0.0; 2];
    let mut scale = 0.0;
    for (j, t) in tau.iter_mut().enumerate() {
        for link in LINKS {
            let d = diameter(p, link);
            let k = (1.0 + cm) * p.rho * PI * d * d / 4.0 * dot(a, normal(p, q, link));
            let work = |s: f64| k * lever(p, q, link, s, j);
            let magnitude = rough_integral(
                |s| (k * lever(p, q, link, s, j)).abs(),
                0.0,
                length(p, link),
            );
            scale += magnitude;
            *t -= integrate(
                &work,
                0.0,
                length(p, link),
                16,
                QUADRATURE * magnitude.max(1e-300),
            );
        }
    }
    (tau, scale)
}

fn current_strategy() -> impl Strategy<Value = [f64; 2]> {
    [-2.0..2.0f64, -2.0..2.0f64]
}

fn check_drag(
    p: &PlantParams,
    q: [f64; 2],
    qd: [f64; 2],
    u: [f64; 2],
) -> Result<(), TestCaseError> {
    let plant = Plant::new(*p).unwrap();
    let got = plant.drag_torque_in(&Trig::of(q[0], q[1]), &Vector2::from(qd), &Vector2::from(u));
    let (want, scale) = drag_by_quadrature(p, q, qd, u);
    for j in 0..2 {
        let got = got[j];
        prop_assert!(
            (got - want[j]).abs() <= AGREEMENT * scale[j] + f64::MIN_POSITIVE,
            "joint {}: closed form {} vs quadrature {} (scale {}), q {:?} qd {:?} u {:?}",
            j + 1,
            got,
            want[j],
            scale[j],
            q,
            qd,
            u
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(seeded(384))]

    #[test]
    fn drag_in_a_current_equals_quadrature(
        params in params_strategy(AddedMass::Paper),
        q in angles_strategy(),
        qd in rates_strategy(),
        u in current_strategy(),
    ) {
        check_drag(&params, q, qd, u)?;
    }

    #[test]
    fn drag_of_an_arm_at_rest_in_a_current_equals_quadrature(
        params in params_strategy(AddedMass::Paper),
        q in angles_strategy(),
        u in current_strategy(),
    ) {
        // The relative velocity is uniform along each link: no root at all.
        check_drag(&params, q, [0.0, 0.0], u)?;
    }

    #[test]
    fn fluid_inertia_equals_quadrature(
        params in params_strategy(AddedMass::Paper),
        none in any::<bool>(),
        q in angles_strategy(),
        a in [-5.0..5.0f64, -5.0..5.0f64],
    ) {
        let p = PlantParams {
            added_mass: if none { AddedMass::None } else { AddedMass::Paper },
            ..params
        };
        let plant = Plant::new(p).unwrap();
        let got = plant.fluid_inertia_torque(&Trig::of(q[0], q[1]), &Vector2::from(a));
        let (want, scale) = fluid_inertia_by_quadrature(&p, q, a);
        for j in 0..2 {
            prop_assert!(
                (got[j] - want[j]).abs() <= AGREEMENT * scale + f64::MIN_POSITIVE,
                "joint {}: closed form {} vs quadrature {}", j + 1, got[j], want[j]
            );
        }
    }

    #[test]
    fn still_current_is_still_water(
        params in params_strategy(AddedMass::Paper),
        q in angles_strategy(),
        qd in rates_strategy(),
    ) {
        let plant = Plant::new(params).unwrap();
        let (theta, rates) = (Vector2::from(q), Vector2::from(qd));
        let still = plant.bias_torque(&theta, &rates);
        let zero = plant.bias_torque_in(&theta, &rates, &Current::default());
        let scale = plant.drag_torque(&Trig::of(q[0], q[1]), &rates).abs()
            + plant.gravity_torque(&Trig::of(q[0], q[1])).abs()
            + Vector2::repeat(1e-300);
        for j in 0..2 {
            prop_assert!((still[j] - zero[j]).abs() <= 1e-13 * (scale[j] + still[j].abs()));
        }
    }
}

#[test]
fn drag_where_the_relative_velocity_changes_sign_on_link_1() {
    // θ1 = 0: n1 = (0, 1), so u_n1 = u_y; v1(s) = θ̇1 s − u_y vanishes at s = u_y/θ̇1.
    let p = PlantParams::default();
    for fraction in [1e-9, 0.25, 0.5, 0.999_999] {
        let w1 = 2.0;
        let u = [0.3, w1 * fraction * p.l1];
        check_drag(&p, [0.0, 0.8], [w1, -1.0], u).unwrap();
    }
}

#[test]
fn a_steady_current_drags_the_arm_downstream() {
    // Arm straight up (θ1 = π/2), at rest, in a current along +x: the water
    // pushes every strip towards +x, which turns the arm clockwise (θ̇1 < 0).
    let plant = Plant::new(PlantParams::default()).unwrap();
    let up = State::from_array([PI / 2.0, 0.0, 0.0, 0.0]);
    let z = Vector2::zeros();
    // Hold gravity off the comparison: the difference with still water.
    let current = Current::steady(Vector2::new(1.0, 0.0));
    let still = plant.derivative(&up, &z, &z);
    let moving = plant.derivative_in(&up, &z, &z, &current);
    assert!(
        moving.theta_dot[0] < still.theta_dot[0],
        "{moving:?} vs {still:?}"
    );
    // Reversing the current reverses the push by the same amount (|v|v is odd).
    let back = plant.derivative_in(&up, &z, &z, &Current::steady(Vector2::new(-1.0, 0.0)));
    let (push, pull) = (
        moving.theta_dot - still.theta_dot,
        back.theta_dot - still.theta_dot,
    );
    assert!(
        ((push + pull).norm()) <= 1e-12 * push.norm(),
        "{push} {pull}"
    );
    // A current along the link (θ1 = π/2, current along y) has no normal part.
    let along = plant.derivative_in(&up, &z, &z, &Current::steady(Vector2::new(0.0, 1.5)));
    assert!((along.theta_dot - still.theta_dot).norm() <= 1e-14);
}

#[test]
fn the_observers_lumped_disturbance_contains_the_current() {
    let plant = Plant::new(PlantParams::default()).unwrap();
    let x = State::from_array([0.3, -0.4, 0.5, 0.2]);
    let d = Vector2::new(0.1, -0.2);
    let current = Current {
        velocity: [0.5, -0.3],
        acceleration: [0.2, 0.1],
    };
    // x3 = θ̈ with τ = 0: the derivative and the lumped disturbance agree.
    let x3 = plant.lumped_disturbance_in(&x, &d, &current);
    let f = plant.derivative_in(&x, &Vector2::zeros(), &d, &current);
    assert_eq!(x3, f.theta_dot);
    assert!((x3 - plant.lumped_disturbance(&x, &d)).norm() > 1e-3);
    // RK4 in a current held over the step keeps its order: the local error
    // of one step, against two half steps, is O(dt⁵), so halving dt divides
    // it by about 2⁵ (a first-order slip would give 2², a lost stage 2³ or 2⁴).
    let step = |dt: f64, n: usize| {
        (0..n).fold(x, |s, _| {
            plant.rk4_step_in(&s, &Vector2::zeros(), &d, &current, dt)
        })
    };
    let err = |dt: f64| (step(dt, 1).to_array()[2] - step(dt / 2.0, 2).to_array()[2]).abs();
    let ratio = err(0.02) / err(0.01);
    assert!((24.0..40.0).contains(&ratio), "{ratio}");
}
