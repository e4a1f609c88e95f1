//! The integrator: `rk4_step` is classical RK4 of `derivative` (its shared,
//! angle-sum trigonometry changes nothing but rounding, checked on its own
//! and through whole steps), and it converges at fourth order on a smooth
//! problem.

mod common;

use common::{angles_strategy, params_strategy, rates_strategy, seeded, ADDED_MASS};
use hydroarm_numerics::Lanes;
use hydroarm_plant::{AddedMass, Plant, PlantParams, State, Trig, Vector2};
use proptest::prelude::*;

fn axpy(x: &State, h: f64, k: &State) -> State {
    State {
        theta: x.theta + k.theta * h,
        theta_dot: x.theta_dot + k.theta_dot * h,
    }
}

/// Textbook RK4 on `ẋ = derivative(x)`, each stage's angles evaluated afresh.
fn textbook_rk4(plant: &Plant, x: &State, tau: &Vector2<f64>, d: &Vector2<f64>, h: f64) -> State {
    let f = |s: &State| plant.derivative(s, tau, d);
    let k1 = f(x);
    let k2 = f(&axpy(x, 0.5 * h, &k1));
    let k3 = f(&axpy(x, 0.5 * h, &k2));
    let k4 = f(&axpy(x, h, &k3));
    let mut out = *x;
    for (k, w) in [(k1, 1.0), (k2, 2.0), (k3, 2.0), (k4, 1.0)] {
        out = axpy(&out, w * h / 6.0, &k);
    }
    out
}

/// A stage increment of the angles, from each branch of `Trig::advanced`.
fn increment() -> impl Strategy<Value = f64> {
    prop_oneof![-3e-3..3e-3f64, -0.15..0.15f64, -0.6..0.6f64]
}

fn check_against_textbook(
    plant: &Plant,
    x: &State,
    tau: &Vector2<f64>,
    d: &Vector2<f64>,
    dt: f64,
) -> Result<(), TestCaseError> {
    let got = plant.rk4_step(x, tau, d, dt).to_array();
    let want = textbook_rk4(plant, x, tau, d, dt).to_array();
    let rate = plant.derivative(x, tau, d).to_array();
    let x0 = x.to_array();
    for i in 0..4 {
        let scale = x0[i].abs() + dt * rate[i].abs() + (got[i] - x0[i]).abs();
        prop_assert!(
            (got[i] - want[i]).abs() <= 1e-12 * scale,
            "component {}: rk4_step {} vs textbook {} (scale {})",
            i,
            got[i],
            want[i],
            scale
        );
    }
    Ok(())
}

// The two are equal up to rounding, but RK4 amplifies rounding by about
// (λ dt)³ where λ is the stiffness of the step; strong drag on a light arm
// makes λ large. So: the default arm (λ ≲ 60 /s) at steps up to 10 ms, and
// any arm without drag at steps up to 50 ms, where the stage increments of
// the angles (up to 0.5 rad) leave the Taylor branch of `Trig::advanced`.
proptest! {
    #![proptest_config(seeded(512))]

    #[test]
    fn advanced_trig_equals_direct_evaluation(
        q in angles_strategy(),
        // Each form of the increment: tiny, Taylor, and beyond (full sin_cos).
        delta in [increment(), increment()],
    ) {
        // The stage trigonometry, from the step's first one by angle sums,
        // to a few ulp (the rounding of θ + δ alone is up to 4.4e-16 here).
        let got = Trig::of(q[0], q[1]).advanced(Lanes([delta[0]]), Lanes([delta[1]]));
        let (t1, t2) = (q[0] + delta[0], q[1] + delta[1]);
        let want = [t1.cos(), t1.sin(), t2.cos(), t2.sin(), (t1 + t2).cos(), (t1 + t2).sin()];
        let got = [got.c1, got.s1, got.c2, got.s2, got.c12, got.s12].map(|v| v.0[0]);
        for (g, w) in got.iter().zip(want) {
            prop_assert!((g - w).abs() <= 2e-15, "{:?} + {:?}: {:?} vs {:?}", q, delta, got, want);
        }
    }

    #[test]
    fn rk4_step_is_classical_rk4_of_the_derivative(
        added_mass in prop::sample::select(ADDED_MASS.to_vec()),
        q in angles_strategy(),
        qd in rates_strategy(),
        tau in [-20.0..20.0f64, -20.0..20.0f64],
        d in [-2.0..2.0f64, -2.0..2.0f64],
        dt in prop_oneof![1e-5..1e-3f64, 1e-3..1e-2f64],
    ) {
        let plant = Plant::new(PlantParams { added_mass, ..Default::default() }).unwrap();
        let x = State { theta: Vector2::from(q), theta_dot: Vector2::from(qd) };
        check_against_textbook(&plant, &x, &Vector2::from(tau), &Vector2::from(d), dt)?;
    }

    #[test]
    fn rk4_step_is_classical_rk4_with_large_angle_increments(
        params in params_strategy(AddedMass::Paper),
        added_mass in prop::sample::select(ADDED_MASS.to_vec()),
        q in angles_strategy(),
        qd in rates_strategy(),
        tau in [-20.0..20.0f64, -20.0..20.0f64],
        dt in 1e-2..5e-2f64,
    ) {
        let plant = Plant::new(PlantParams { added_mass, cd: 0.0, ..params }).unwrap();
        let x = State { theta: Vector2::from(q), theta_dot: Vector2::from(qd) };
        check_against_textbook(&plant, &x, &Vector2::from(tau), &Vector2::zeros(), dt)?;
    }
}

/// States at `t = k t_end / 20`, `k = 1..=20`, integrating with `steps` RK4 steps.
fn trajectory(
    plant: &Plant,
    x0: State,
    tau: Vector2<f64>,
    d: Vector2<f64>,
    t_end: f64,
    steps: usize,
) -> Vec<State> {
    let dt = t_end / steps as f64;
    let every = steps / SAMPLES;
    let mut x = x0;
    let mut out = Vec::with_capacity(SAMPLES);
    for k in 1..=steps {
        x = plant.rk4_step(&x, &tau, &d, dt);
        if k % every == 0 {
            out.push(x);
        }
    }
    out
}

const SAMPLES: usize = 20;

/// Largest component error over the samples of a trajectory.
fn max_error(a: &[State], b: &[State]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| {
            let (x, y) = (x.to_array(), y.to_array());
            (0..4).map(move |i| (x[i] - y[i]).abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn rk4_converges_at_fourth_order() {
    // Smooth right-hand side: no drag (|v| v is not smooth where v = 0);
    // gravity, added mass, a payload and a held disturbance on. The error is
    // the largest over 20 sample times, so that a sign change of the error at
    // the final time cannot fake an order.
    let x0 = State::from_array([0.3, -0.4, 2.0, -3.0]);
    let (tau, d) = (Vector2::zeros(), Vector2::new(0.2, 0.1));
    let t_end = 1.0;
    for added_mass in ADDED_MASS {
        let plant = Plant::new(PlantParams {
            cd: 0.0,
            payload_mass: 0.3,
            added_mass,
            ..Default::default()
        })
        .unwrap();
        // dt = 1e-5: its error is (1e-5 / 6.25e-4)⁴ ≈ 7e-8 of the finest one's.
        let reference = trajectory(&plant, x0, tau, d, t_end, 100_000);
        let errors: Vec<f64> = [400, 800, 1600]
            .iter()
            .map(|&n| max_error(&trajectory(&plant, x0, tau, d, t_end, n), &reference))
            .collect();
        for pair in errors.windows(2) {
            let order = (pair[0] / pair[1]).log2();
            assert!(
                (3.7..=4.3).contains(&order),
                "{added_mass:?}: errors {errors:?}, observed order {order}"
            );
        }
        // Well above rounding (≈ 1e-13 here), so the ratios measure truncation.
        assert!(
            errors[2] > 1e-10,
            "{added_mass:?}: errors {errors:?} too small to measure"
        );
    }
}
