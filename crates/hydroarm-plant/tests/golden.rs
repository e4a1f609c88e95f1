//! The plant against reference values from an independent implementation
//! (`tests/data/plant.json`: rigid body derived symbolically, water terms
//! integrated numerically along the links).

use hydroarm_plant::{Plant, PlantParams, State, Vector2};
use serde_json::Value;

fn vec(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn close(got: &[f64], want: &[f64], what: &str, case: usize) {
    let scale = want.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
    for (g, w) in got.iter().zip(want) {
        assert!(
            (g - w).abs() <= 1e-12 * scale,
            "case {case} {what}: got {got:?}, want {want:?}"
        );
    }
}

#[test]
fn matches_golden_values() {
    let text = include_str!("data/plant.json");
    let doc: Value = serde_json::from_str(text).unwrap();
    let cases = doc["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 24);
    for (i, case) in cases.iter().enumerate() {
        let params: PlantParams = serde_json::from_value(case["params"].clone()).unwrap();
        let plant = Plant::new(params).unwrap();
        let theta = Vector2::from_vec(vec(&case["theta"]));
        let theta_dot = Vector2::from_vec(vec(&case["theta_dot"]));
        let tau = Vector2::from_vec(vec(&case["tau"]));
        let d = Vector2::from_vec(vec(&case["d"]));
        let state = State { theta, theta_dot };

        let m = plant.mass_matrix(&theta);
        let want_m: Vec<f64> = case["mass_matrix"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(vec)
            .collect();
        close(
            &[m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]],
            &want_m,
            "mass_matrix",
            i,
        );
        close(
            plant.bias_torque(&theta, &theta_dot).as_slice(),
            &vec(&case["bias_torque"]),
            "bias_torque",
            i,
        );
        close(
            &plant.derivative(&state, &tau, &d).to_array(),
            &vec(&case["derivative"]),
            "derivative",
            i,
        );
        close(
            &plant.rk4_step(&state, &tau, &d, 1e-3).to_array(),
            &vec(&case["rk4_step_dt_1e_3"]),
            "rk4_step",
            i,
        );
    }
}
