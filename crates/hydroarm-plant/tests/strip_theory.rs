//! The closed-form water terms against the strip-theory integrals of
//! docs/model.md §4 evaluated by adaptive quadrature.
//!
//! The oracle knows only where each point of each link is (`common::point`):
//! the normal velocity `v_n(s)` and the virtual displacement `∂p/∂θ_j` of a
//! strip are derivatives of that, the force per length is `½ ρ Cd D |v_n| v_n`
//! (drag) or `Cm ρ π D²/4 · d v_n/dt` (added mass, the paper's form) along the
//! link normal, and the joint torque is its virtual work `∫ f n · ∂p/∂θ_j ds`.
//! The quadrature is adaptive Simpson, not told where `v_n` changes sign.
//! Errors are measured against the magnitude integral (`∫ |n · ∂p/∂θ_j| v_n² ds`
//! for drag), because where `v_n` changes sign inside link 2 the signed
//! integral nearly cancels.

mod common;

use common::{
    angles_strategy, integrate, jacobian_column, length, normal, normal_velocity, params_strategy,
    rates_strategy, rough_integral, seeded, strip_added_mass, strip_drag, Dual, LINKS,
};
use hydroarm_plant::{AddedMass, Plant, PlantParams, Trig, Vector2};
use proptest::prelude::*;

/// Relative agreement required of the closed forms.
const AGREEMENT: f64 = 1e-12;
/// Relative tolerance the quadrature is run to.
const QUADRATURE: f64 = 1e-14;
/// Initial panels of the drag quadrature (see `common::integrate` for why).
const DRAG_PANELS: usize = 512;
/// Initial panels for the smooth (polynomial) added-mass integrands.
const SMOOTH_PANELS: usize = 16;

/// `n · ∂p/∂θ_j` at `s` on `link`: the moment arm of a normal force.
fn lever(p: &PlantParams, q: [f64; 2], link: common::Link, s: f64, j: usize) -> f64 {
    common::dot(normal(p, q, link), jacobian_column(p, q, link, s, j))
}

/// `(τd, scale)` by quadrature: `τd = −Q` with `Q_j` the virtual work of the
/// drag force per length `−½ ρ Cd D |v_n| v_n n` over both links.
fn drag_by_quadrature(p: &PlantParams, q: [f64; 2], qd: [f64; 2]) -> ([f64; 2], [f64; 2]) {
    let mut scale = [0.0; 2];
    for (j, sc) in scale.iter_mut().enumerate() {
        for link in LINKS {
            let c = strip_drag(p, link);
            *sc += rough_integral(
                |s| {
                    let vn = normal_velocity(p, q, qd, link, s);
                    c * lever(p, q, link, s, j).abs() * vn * vn
                },
                0.0,
                length(p, link),
            );
        }
    }
    let mut tau = [0.0; 2];
    for (j, t) in tau.iter_mut().enumerate() {
        let mut work = 0.0;
        for link in LINKS {
            let c = strip_drag(p, link);
            let force_work = |s: f64| {
                let vn = normal_velocity(p, q, qd, link, s);
                -c * vn.abs() * vn * lever(p, q, link, s, j)
            };
            work += integrate(
                &force_work,
                0.0,
                length(p, link),
                DRAG_PANELS,
                QUADRATURE * scale[j],
            );
        }
        *t = -work;
    }
    (tau, scale)
}

/// `(τm, scale)` by quadrature, with the strip acceleration
/// `a(s) = d v_n(s)/dt` along the motion `θ(t)` with rates `qd` and
/// accelerations `qdd`, taken by a dual number in time.
fn added_mass_by_quadrature(
    p: &PlantParams,
    q: [f64; 2],
    qd: [f64; 2],
    qdd: [f64; 2],
) -> ([f64; 2], [f64; 2]) {
    let moving = |x: [f64; 2], dx: [f64; 2]| [Dual::new(x[0], dx[0]), Dual::new(x[1], dx[1])];
    let fixed = |x: [f64; 2]| moving(x, [0.0; 2]);
    // d v_n/dt, and its parts from θ̈ (θ held) and from θ̇ (θ̇ held).
    let accel = |link, s| normal_velocity(p, moving(q, qd), moving(qd, qdd), link, s).d;
    let accel_qdd = |link, s| normal_velocity(p, fixed(q), moving(qd, qdd), link, s).d;
    let accel_qd = |link, s| normal_velocity(p, moving(q, qd), fixed(qd), link, s).d;
    let mut scale = [0.0; 2];
    for (j, sc) in scale.iter_mut().enumerate() {
        for link in LINKS {
            let ca = strip_added_mass(p, link);
            *sc += rough_integral(
                |s| {
                    let parts = accel_qdd(link, s).abs() + accel_qd(link, s).abs();
                    ca * lever(p, q, link, s, j).abs() * parts
                },
                0.0,
                length(p, link),
            );
        }
    }
    let mut tau = [0.0; 2];
    for (j, t) in tau.iter_mut().enumerate() {
        let mut work = 0.0;
        for link in LINKS {
            let ca = strip_added_mass(p, link);
            let force_work = |s: f64| -ca * accel(link, s) * lever(p, q, link, s, j);
            work += integrate(
                &force_work,
                0.0,
                length(p, link),
                SMOOTH_PANELS,
                QUADRATURE * scale[j],
            );
        }
        *t = -work;
    }
    (tau, scale)
}

fn check_drag(p: &PlantParams, q: [f64; 2], qd: [f64; 2]) -> Result<(), TestCaseError> {
    let plant = Plant::new(*p).unwrap();
    let got = plant.drag_torque(&Trig::of(q[0], q[1]), &Vector2::from(qd));
    let (want, scale) = drag_by_quadrature(p, q, qd);
    for j in 0..2 {
        prop_assert!(
            (got[j] - want[j]).abs() <= AGREEMENT * scale[j] + f64::MIN_POSITIVE,
            "joint {}: closed form {} vs quadrature {} (scale {}), q {:?} qd {:?}",
            j + 1,
            got[j],
            want[j],
            scale[j],
            q,
            qd
        );
    }
    Ok(())
}

/// `(θ2, θ̇1, θ̇2)` such that link 2's normal velocity `θ̇1 L1 cos θ2 + (θ̇1 + θ̇2) s`
/// vanishes at `s = fraction · L2`, strictly inside the link.
fn crossing_rates(p: &PlantParams, theta2: f64, w1: f64, fraction: f64) -> [f64; 2] {
    let a = w1 * p.l1 * theta2.cos();
    let b = -a / (fraction * p.l2);
    [w1, b - w1]
}

/// Whether link 2's normal velocity, from the oracle, changes sign inside it.
fn link2_velocity_changes_sign(p: &PlantParams, q: [f64; 2], qd: [f64; 2]) -> bool {
    let root = normal_velocity(p, q, qd, common::Link::Two, 0.0);
    let tip = normal_velocity(p, q, qd, common::Link::Two, p.l2);
    root * tip < 0.0
}

proptest! {
    #![proptest_config(seeded(512))]

    #[test]
    fn drag_equals_quadrature(
        params in params_strategy(AddedMass::Paper),
        q in angles_strategy(),
        qd in rates_strategy(),
    ) {
        check_drag(&params, q, qd)?;
    }

    #[test]
    fn drag_equals_quadrature_where_link_2_velocity_changes_sign(
        params in params_strategy(AddedMass::Paper),
        q in angles_strategy(),
        w1 in prop_oneof![-10.0..-0.1f64, 0.1..10.0f64],
        fraction in 0.001..0.999f64,
    ) {
        prop_assume!(q[1].cos().abs() > 0.05);
        let qd = crossing_rates(&params, q[1], w1, fraction);
        prop_assert!(link2_velocity_changes_sign(&params, q, qd));
        check_drag(&params, q, qd)?;
    }

    #[test]
    fn added_mass_equals_quadrature(
        params in params_strategy(AddedMass::Paper),
        q in angles_strategy(),
        qd in rates_strategy(),
        qdd in [-300.0..300.0f64, -300.0..300.0f64],
    ) {
        let paper = Plant::new(params).unwrap();
        let rigid = Plant::new(PlantParams { added_mass: AddedMass::None, ..params }).unwrap();
        let theta = Vector2::from(q);
        let mm = paper.mass_matrix(&theta) - rigid.mass_matrix(&theta);
        let cm = paper.added_mass_velocity_torque(&Trig::of(q[0], q[1]), &Vector2::from(qd));
        let got = mm * Vector2::from(qdd) + cm;
        let (want, scale) = added_mass_by_quadrature(&params, q, qd, qdd);
        // Mm is only reachable as Mw(paper) − Mw(none): where the added mass
        // is tiny beside the rigid inertia, that difference carries the
        // rounding of the rigid part, which no formula can do better than.
        let total = paper.mass_matrix(&theta).abs() + rigid.mass_matrix(&theta).abs();
        let rounding = total * Vector2::from(qdd).abs() * (16.0 * f64::EPSILON);
        for j in 0..2 {
            prop_assert!(
                (got[j] - want[j]).abs() <= AGREEMENT * scale[j] + rounding[j] + f64::MIN_POSITIVE,
                "joint {}: closed form {} vs quadrature {} (scale {})",
                j + 1, got[j], want[j], scale[j]
            );
        }
        // With no added mass the term is absent.
        let none = rigid.added_mass_velocity_torque(&Trig::of(q[0], q[1]), &Vector2::from(qd));
        prop_assert_eq!(none, Vector2::zeros());
    }
}

#[test]
fn drag_at_edge_cases_of_the_sign_change() {
    let p = PlantParams::default();
    let tip_root = -p.l1 / p.l2; // θ2 = 0, θ̇1 = 1: v2 vanishes exactly at the tip
    let cases: [([f64; 2], [f64; 2]); 10] = [
        ([0.3, 0.0], [1.0, tip_root - 1.0]),
        ([0.3, 0.7], [0.0, 2.0]), // v2 vanishes at the elbow
        ([0.3, 0.7], [0.0, -2.0]),
        ([0.3, 0.7], [1.5, -1.5]), // v2 uniform along link 2
        ([0.3, 2.6], [2.0, 0.5]),  // elbow folded: the lever about joint 1 changes sign too
        ([0.3, 2.6], [2.0, -3.0]),
        ([0.0, 0.0], [0.0, 0.0]),
        ([1.0, -0.4], crossing_rates(&p, -0.4, 3.0, 1e-9)),
        ([1.0, -0.4], crossing_rates(&p, -0.4, -3.0, 1.0 - 1e-9)),
        ([1.0, -0.4], crossing_rates(&p, -0.4, 7.0, 0.5)),
    ];
    for (q, qd) in cases {
        check_drag(&p, q, qd).unwrap();
    }
    // Link 2 only, link 1 at rest: τd2 and the link-2 part of τd1 alone.
    let p = PlantParams { cd: 2.0, ..p };
    check_drag(&p, [0.0, 1.2], crossing_rates(&p, 1.2, 1e-3, 0.3)).unwrap();
}

#[test]
fn drag_opposes_the_motion() {
    // The drag power θ̇ᵀ τd is the integral of |v_n|³ > 0 over the links.
    let plant = Plant::new(PlantParams::default()).unwrap();
    for (q, qd) in [
        ([0.2, 0.4], [1.0, -3.0]),
        ([2.0, -2.5], [-0.5, 4.0]),
        ([0.0, 3.0], [0.0, 1e-3]),
    ] {
        let qd = Vector2::from(qd);
        let tau = plant.drag_torque(&Trig::of(q[0], q[1]), &qd);
        assert!(qd.dot(&tau) > 0.0, "{q:?} {qd}: {tau}");
    }
}
