//! The rigid-body and added-mass terms against Euler–Lagrange equations of
//! energies written from the bodies, differentiated exactly by dual numbers.
//!
//! Rigid body: `T = Σ ½ m_i |v_ci|² + ½ I_i ω_i² + ½ m_p |v_tip|²` (centre-of-
//! mass velocities and link rates from the forward kinematics), `V` the
//! buoyancy-reduced weight of the links plus the payload's full weight; then
//! `d/dt ∂T/∂θ̇ − ∂T/∂θ = M θ̈ + C θ̇` and `G = ∂V/∂θ`. With no added mass and
//! no drag, `bias_torque = C θ̇ + G`. Added mass: the fluid kinetic energy
//! `T_f = ½ ∫ ca v_n² ds` of both links gives, by the same equations, the
//! `Mm` of every model and the `cm` of `added_mass = "lagrangian"`.
//!
//! The derivatives are exact to rounding, so the tolerance is 1e-12 relative,
//! tighter than a finite-difference oracle could check.

mod common;

use common::{
    angles_strategy, euler_lagrange, gravity_gradient, max_abs, params_strategy, rates_strategy,
    seeded, Fluid, KineticEnergy, Num, Rigid,
};
use hydroarm_plant::{AddedMass, Matrix2, Plant, PlantParams, Trig, Vector2};
use proptest::prelude::*;

const TOL: f64 = 1e-12;

/// Rigid plus fluid kinetic energy.
#[derive(Debug)]
struct Total<'a>(&'a PlantParams);

impl KineticEnergy for Total<'_> {
    fn eval<N: Num>(&self, q: [N; 2], qd: [N; 2]) -> N {
        Rigid(self.0).eval(q, qd) + Fluid(self.0).eval(q, qd)
    }
}

fn plant(params: PlantParams, added_mass: AddedMass, g: f64) -> Plant {
    Plant::new(PlantParams {
        added_mass,
        g,
        cd: 0.0,
        ..params
    })
    .unwrap()
}

fn matrix(m: [[f64; 2]; 2]) -> Matrix2<f64> {
    Matrix2::new(m[0][0], m[0][1], m[1][0], m[1][1])
}

fn assert_matrix_close(
    got: &Matrix2<f64>,
    want: &Matrix2<f64>,
    what: &str,
) -> Result<(), TestCaseError> {
    let scale = max_abs(want.as_slice());
    prop_assert!(
        (got - want).amax() <= TOL * scale,
        "{}: got {}, want {}",
        what,
        got,
        want
    );
    Ok(())
}

fn assert_torque_close(
    got: &Vector2<f64>,
    want: [f64; 2],
    scale: f64,
    what: &str,
) -> Result<(), TestCaseError> {
    for j in 0..2 {
        prop_assert!(
            (got[j] - want[j]).abs() <= TOL * scale + f64::MIN_POSITIVE,
            "{} joint {}: got {}, want {:?} (scale {})",
            what,
            j + 1,
            got,
            want,
            scale
        );
    }
    Ok(())
}

/// Torque scale of velocity terms: `|M| |θ̇|²`.
fn velocity_scale(m: &Matrix2<f64>, qd: [f64; 2]) -> f64 {
    max_abs(m.as_slice()) * max_abs(&qd).powi(2)
}

proptest! {
    #![proptest_config(seeded(256))]

    #[test]
    fn rigid_body_terms_equal_euler_lagrange(
        params in params_strategy(AddedMass::None),
        q in angles_strategy(),
        qd in rates_strategy(),
    ) {
        let (m_el, c_el) = euler_lagrange(&Rigid(&params), q, qd);
        let m_el = matrix(m_el);
        let theta = Vector2::from(q);

        // M: the plant with no water inertia.
        let rigid = plant(params, AddedMass::None, params.g);
        assert_matrix_close(&rigid.mass_matrix(&theta), &m_el, "M")?;

        // C θ̇: the bias with gravity off.
        let weightless = plant(params, AddedMass::None, 0.0);
        let c = weightless.bias_torque(&theta, &Vector2::from(qd));
        assert_torque_close(&c, c_el, velocity_scale(&m_el, qd), "C θ̇")?;
        let c_direct = weightless.coriolis_torque(&Trig::of(q[0], q[1]), &Vector2::from(qd));
        assert_torque_close(&c_direct, c_el, velocity_scale(&m_el, qd), "coriolis_torque")?;

        // G: the bias at rest, and the whole bias.
        let g_el = gravity_gradient(&params, q);
        let weight = params.g
            * (params.m1 + params.m2 + params.payload_mass)
            * (params.l1 + params.l2);
        let at_rest = rigid.bias_torque(&theta, &Vector2::zeros());
        assert_torque_close(&at_rest, g_el, weight, "G")?;
        let bias = rigid.bias_torque(&theta, &Vector2::from(qd));
        let want = [c_el[0] + g_el[0], c_el[1] + g_el[1]];
        assert_torque_close(&bias, want, weight + velocity_scale(&m_el, qd), "C θ̇ + G")?;
    }

    #[test]
    fn lagrangian_added_mass_equals_euler_lagrange_of_fluid_energy(
        params in params_strategy(AddedMass::Lagrangian),
        q in angles_strategy(),
        qd in rates_strategy(),
    ) {
        let theta = Vector2::from(q);
        let trig = Trig::of(q[0], q[1]);
        let lagrangian = plant(params, AddedMass::Lagrangian, 0.0);

        // Mw = M + Mm = Hessian of T + T_f in θ̇.
        let (m_total, c_total) = euler_lagrange(&Total(&params), q, qd);
        let m_total = matrix(m_total);
        assert_matrix_close(&lagrangian.mass_matrix(&theta), &m_total, "Mw")?;

        // cm alone from T_f, and the whole velocity torque from T + T_f.
        let (m_fluid, c_fluid) = euler_lagrange(&Fluid(&params), q, qd);
        let scale = velocity_scale(&m_total, qd);
        let cm = lagrangian.added_mass_velocity_torque(&trig, &Vector2::from(qd));
        assert_torque_close(&cm, c_fluid, scale, "cm (lagrangian)")?;
        let bias = lagrangian.bias_torque(&theta, &Vector2::from(qd));
        assert_torque_close(&bias, c_total, scale, "C θ̇ + cm (lagrangian)")?;

        // The paper's model has the same Mm ...
        let paper = plant(params, AddedMass::Paper, 0.0);
        assert_matrix_close(&paper.mass_matrix(&theta), &m_total, "Mw (paper)")?;
        // ... and a cm that differs from the Lagrangian one by a torque that
        // does no work: θ̇ᵀ(cm_paper − cm_lagrangian) = 0.
        let cm_paper = paper.added_mass_velocity_torque(&trig, &Vector2::from(qd));
        let gyro = cm_paper - Vector2::from(c_fluid);
        let power_scale = scale * max_abs(&qd);
        prop_assert!(
            gyro.dot(&Vector2::from(qd)).abs() <= TOL * power_scale,
            "paper − lagrangian cm does work: {} · {:?}", gyro, qd
        );
        // Mm itself, the Hessian of T_f, is positive semidefinite.
        let m_fluid = matrix(m_fluid);
        prop_assert!(m_fluid[(0, 0)] >= 0.0 && m_fluid.determinant() >= -TOL * m_fluid.norm_squared());
    }
}

#[test]
fn paper_and_lagrangian_velocity_terms_really_differ() {
    // The gyroscopic difference is zero only for special states; at a generic
    // one it is of the size of cm itself, so the options are distinct models.
    let params = PlantParams::default();
    let (q, qd) = ([0.4, 1.1], [2.0, 1.0]);
    let (_, c_fluid) = euler_lagrange(&Fluid(&params), q, qd);
    let paper = Plant::new(params).unwrap();
    let cm = paper.added_mass_velocity_torque(&Trig::of(q[0], q[1]), &Vector2::from(qd));
    let diff = cm - Vector2::from(c_fluid);
    assert!(diff.norm() > 0.1 * cm.norm(), "{cm} vs {c_fluid:?}");
    // Power-free means perpendicular to θ̇ in joint space.
    assert!(diff.dot(&Vector2::from(qd)).abs() < 1e-12 * diff.norm());
}
