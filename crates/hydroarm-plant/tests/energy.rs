//! Energy balance of the integrated plant.
//!
//! With drag, gravity, input and disturbance off, the arm and its added mass
//! form a conservative system: `½ θ̇ᵀ Mw θ̇` is constant (for the paper's
//! added mass because its power equals d/dt of the added kinetic energy; for
//! the Lagrangian one by construction). With gravity on, the kinetic energy
//! plus the oracle's potential energy is constant. With drag on, energy only
//! leaves.

mod common;

use common::potential_energy;
use hydroarm_plant::{AddedMass, Plant, PlantParams, State, Vector2};

const DT: f64 = 1e-4;
const STEPS: usize = 100_000; // 10 s

fn kinetic_energy(plant: &Plant, x: &State) -> f64 {
    0.5 * x
        .theta_dot
        .dot(&(plant.mass_matrix(&x.theta) * x.theta_dot))
}

/// Runs `STEPS` RK4 steps with no input, calling `visit(step, state)` after each.
fn run(plant: &Plant, x0: [f64; 4], mut visit: impl FnMut(usize, &State)) {
    let zero = Vector2::zeros();
    let mut x = State::from_array(x0);
    for k in 0..STEPS {
        x = plant.rk4_step(&x, &zero, &zero, DT);
        visit(k, &x);
    }
    assert!(x.is_finite());
}

/// Initial states `[θ1, θ2, θ̇1, θ̇2]`, each with a tip payload (kg).
const STARTS: [([f64; 4], f64); 3] = [
    ([0.3, 0.5, 2.0, -3.0], 0.0),
    ([-1.0, 2.5, -4.0, 1.0], 0.7),
    ([0.0, 0.0, 1.0, 6.0], 0.0),
];

#[test]
fn kinetic_energy_is_conserved_without_drag_gravity_and_input() {
    for added_mass in [AddedMass::Paper, AddedMass::Lagrangian, AddedMass::None] {
        for (x0, payload_mass) in STARTS {
            let plant = Plant::new(PlantParams {
                cd: 0.0,
                g: 0.0,
                payload_mass,
                added_mass,
                ..Default::default()
            })
            .unwrap();
            {
                let e0 = kinetic_energy(&plant, &State::from_array(x0));
                let mut worst = 0.0f64;
                let mut elbow_travel = 0.0f64;
                run(&plant, x0, |_, x| {
                    worst = worst.max((kinetic_energy(&plant, x) - e0).abs());
                    elbow_travel = elbow_travel.max((x.theta[1] - x0[1]).abs());
                });
                assert!(
                    worst <= 1e-8 * e0,
                    "{added_mass:?} payload {payload_mass} from {x0:?}: drift {:.3e} relative",
                    worst / e0
                );
                // The test means something only if Mw(θ2) actually changed.
                assert!(
                    elbow_travel > 0.25,
                    "{added_mass:?} {x0:?}: θ2 moved {elbow_travel}"
                );
            }
        }
    }
}

#[test]
fn kinetic_plus_potential_energy_is_conserved_with_gravity() {
    for added_mass in [AddedMass::Paper, AddedMass::Lagrangian, AddedMass::None] {
        let params = PlantParams {
            cd: 0.0,
            payload_mass: 0.4,
            added_mass,
            ..Default::default()
        };
        let plant = Plant::new(params).unwrap();
        let energy = |x: &State| {
            kinetic_energy(&plant, x) + potential_energy(&params, [x.theta[0], x.theta[1]])
        };
        for (x0, _) in &STARTS[..2] {
            let x0 = *x0;
            let e0 = energy(&State::from_array(x0));
            let mut worst = 0.0f64;
            let mut swing = 0.0f64; // largest kinetic energy seen: the scale of the exchange
            run(&plant, x0, |_, x| {
                worst = worst.max((energy(x) - e0).abs());
                swing = swing.max(kinetic_energy(&plant, x));
            });
            assert!(
                worst <= 1e-8 * swing,
                "{added_mass:?} from {x0:?}: drift {:.3e} of {swing:.3e}",
                worst
            );
        }
    }
}

#[test]
fn drag_never_adds_energy() {
    for added_mass in [AddedMass::Paper, AddedMass::Lagrangian, AddedMass::None] {
        let plant = Plant::new(PlantParams {
            g: 0.0,
            added_mass,
            ..Default::default()
        })
        .unwrap();
        for (x0, _) in &STARTS[..2] {
            let x0 = *x0;
            let mut last = kinetic_energy(&plant, &State::from_array(x0));
            let first = last;
            run(&plant, x0, |k, x| {
                let e = kinetic_energy(&plant, x);
                assert!(
                    e <= last,
                    "{added_mass:?} from {x0:?}: energy rose at step {k}: {last} -> {e}"
                );
                last = e;
            });
            // And the drag is doing something: most of the energy is gone.
            assert!(
                last < 0.2 * first,
                "{added_mass:?} from {x0:?}: {first} -> {last}"
            );
        }
    }
}
