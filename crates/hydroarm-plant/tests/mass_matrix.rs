//! `Mw(θ)` is symmetric positive definite for every valid parameter set and
//! every configuration, for each added-mass model; added mass only adds
//! inertia, and the paper and Lagrangian models share the same `Mm`.

mod common;

use common::{angles_strategy, params_strategy, seeded, ADDED_MASS};
use hydroarm_plant::{AddedMass, Matrix2, Plant, PlantParams, Vector2};
use proptest::prelude::*;

/// Both eigenvalues of a symmetric 2×2 matrix, smaller first.
fn eigenvalues(m: &Matrix2<f64>) -> (f64, f64) {
    let (a, b, d) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
    let mean = 0.5 * (a + d);
    let radius = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    (mean - radius, mean + radius)
}

/// Symmetric, and positive definite with a margin well above rounding: the
/// smallest eigenvalue (computed stably as det / largest) is positive.
fn assert_spd(m: &Matrix2<f64>, what: &str) -> Result<(), TestCaseError> {
    prop_assert_eq!(m[(0, 1)], m[(1, 0)], "{} not symmetric: {}", what, m);
    let (_, big) = eigenvalues(m);
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    let small = det / big;
    prop_assert!(
        m[(0, 0)] > 0.0 && m[(1, 1)] > 0.0 && small > 1e-12 * big,
        "{} not positive definite: {} (eigenvalues {} {})",
        what,
        m,
        small,
        big
    );
    Ok(())
}

fn plant_with(params: PlantParams, added_mass: AddedMass) -> Plant {
    Plant::new(PlantParams {
        added_mass,
        ..params
    })
    .unwrap()
}

proptest! {
    #![proptest_config(seeded(512))]

    #[test]
    fn mass_matrix_is_symmetric_positive_definite(
        params in params_strategy(AddedMass::Paper),
        theta in angles_strategy(),
    ) {
        let theta = Vector2::from(theta);
        for am in ADDED_MASS {
            let m = plant_with(params, am).mass_matrix(&theta);
            assert_spd(&m, &format!("{am:?}"))?;
        }
    }

    #[test]
    fn added_mass_is_positive_semidefinite_and_shared(
        params in params_strategy(AddedMass::Paper),
        theta in angles_strategy(),
        x in [-1.0..1.0f64, -1.0..1.0f64],
    ) {
        let theta = Vector2::from(theta);
        let x = Vector2::from(x);
        let rigid = plant_with(params, AddedMass::None).mass_matrix(&theta);
        let paper = plant_with(params, AddedMass::Paper).mass_matrix(&theta);
        let lagrangian = plant_with(params, AddedMass::Lagrangian).mass_matrix(&theta);
        prop_assert_eq!(paper, lagrangian);
        let mm = paper - rigid;
        // xᵀ Mm x = ∫ ca (normal velocity of the strip)² ds ≥ 0 for any x.
        let scale = paper.norm() * x.norm_squared();
        prop_assert!(x.dot(&(mm * x)) >= -1e-14 * scale, "Mm = {}", mm);
    }
}

#[test]
fn mass_matrix_depends_on_the_elbow_angle_only() {
    let plant = Plant::new(PlantParams::default()).unwrap();
    let a = plant.mass_matrix(&Vector2::new(0.3, 1.1));
    let b = plant.mass_matrix(&Vector2::new(-2.0, 1.1));
    assert_eq!(a, b);
    // ...and is largest stretched out, smallest folded.
    let straight = plant.mass_matrix(&Vector2::new(0.0, 0.0));
    let folded = plant.mass_matrix(&Vector2::new(0.0, std::f64::consts::PI));
    assert!(straight[(0, 0)] > a[(0, 0)] && a[(0, 0)] > folded[(0, 0)]);
}
