//! The paper scenario (docs/model.md §12–§13) closed loop: accuracy of the proposed
//! controller, its comparisons, the limiter, and the execution order.

use hydroarm_control::{Baseline, BaselineConfig, LawKind, ObserverKind, SlidingModeParams};
use hydroarm_env::{evaluate, EvaluateConfig, Evaluation};
use hydroarm_plant::{solve_symmetric, Plant, PlantParams, State, Vector2};

fn run(name: &str) -> Evaluation {
    let config = EvaluateConfig {
        baseline: BaselineConfig::from_name(name).unwrap(),
        ..Default::default()
    };
    let out = evaluate(&config).unwrap();
    assert!(!out.diverged, "{name} diverged");
    assert_eq!(out.traces.len(), 200_001);
    out
}

fn pair(v: &[f64], k: usize) -> Vector2<f64> {
    Vector2::new(v[2 * k], v[2 * k + 1])
}

#[test]
fn proposed_controller_tracks_to_order_1e4_and_beats_eso() {
    let fteso = run("fteso-gftsmc");
    let eso = run("eso-gftsmc");
    let mf = fteso.traces.metrics(0.0);
    let me = eso.traces.metrics(0.0);
    for j in 0..2 {
        assert!(
            mf.tracking_mean_abs[j] < 5e-4,
            "joint {j}: {:?}",
            mf.tracking_mean_abs
        );
        assert!(
            mf.tracking_mean_abs[j] > 2e-5,
            "suspiciously exact: {:?}",
            mf.tracking_mean_abs
        );
        assert!(
            me.tracking_mean_abs[j] > 2.5 * mf.tracking_mean_abs[j],
            "ESO {:?} vs FTESO {:?}",
            me.tracking_mean_abs,
            mf.tracking_mean_abs
        );
    }
    // The finite-time observer's velocity estimate is far better past the transient.
    let (sf, se) = (fteso.traces.metrics(2.0), eso.traces.metrics(2.0));
    for j in 0..2 {
        assert!(
            se.observer_velocity_rms[j] > 10.0 * sf.observer_velocity_rms[j],
            "ESO {:?} vs FTESO {:?}",
            se.observer_velocity_rms,
            sf.observer_velocity_rms
        );
    }
}

#[test]
fn limiter_bounds_the_torque_and_unlimited_peak_is_analytic() {
    let limited = run("fteso-gftsmc");
    let tau = limited.traces.get("tau").unwrap();
    assert!(tau.iter().all(|t| t.abs() <= 50.0));
    assert_eq!(
        &tau[..2],
        &[0.0, 0.0],
        "the smooth start begins at zero torque"
    );

    let unlimited = run("fteso-gftsmc-unlimited");
    let tau_u = unlimited.traces.get("tau").unwrap();
    let m = unlimited.traces.metrics(0.0);
    assert!(
        m.peak_torque[0] > 50.0,
        "unlimited run should exceed φ at the start: {:?}",
        m.peak_torque
    );
    // At t = 0: e = 0, ė = θ̇d = 1, S = 1, so τw = (K1 + ε tanh ψ + ϖ) Mw [1, 1].
    let p = SlidingModeParams::default();
    let b = p.k1[0] + p.epsilon * p.psi.tanh() + p.varpi;
    let mw = Plant::new(PlantParams::default())
        .unwrap()
        .mass_matrix(&Vector2::zeros());
    let want = b * (mw[(0, 0)] + mw[(0, 1)]);
    assert!(
        (tau_u[0] - want).abs() < 1e-12 * want,
        "{} vs {want}",
        tau_u[0]
    );
    assert!(
        (m.peak_torque[0] - want).abs() < 1e-12 * want,
        "peak {:?} vs {want}",
        m.peak_torque
    );
    assert!((want - 74.1).abs() < 0.1);
}

#[test]
fn same_seed_gives_identical_traces() {
    let config = EvaluateConfig {
        duration: 1.0,
        sensor_noise: 1e-4,
        seed: 7,
        ..Default::default()
    };
    let a = evaluate(&config).unwrap();
    let b = evaluate(&config).unwrap();
    assert_eq!(a.traces, b.traces);
    let c = evaluate(&EvaluateConfig { seed: 8, ..config }).unwrap();
    assert_ne!(a.traces.get("theta"), c.traces.get("theta"));
}

/// Rebuilds every tick of a run from its own trace with the parts of the
/// controller, in the order of docs/model.md §11, and demands the same numbers.
#[test]
fn traces_follow_the_execution_order() {
    let config = EvaluateConfig {
        duration: 0.05,
        ..Default::default()
    };
    let out = evaluate(&config).unwrap();
    let tr = &out.traces;
    let g = |name| tr.get(name).unwrap();
    let baseline = Baseline::new(config.baseline).unwrap();
    assert_eq!(
        (baseline.config().observer, baseline.config().law),
        (ObserverKind::Fteso, LawKind::Gftsmc)
    );
    let plant = Plant::new(config.plant).unwrap();
    let dt = config.dt_ctrl;
    for k in 0..tr.len() - 1 {
        let theta = pair(g("theta"), k);
        let xhat = hydroarm_control::ObserverState {
            xhat1: pair(g("xhat1"), k),
            xhat2: pair(g("xhat2"), k),
            xhat3: pair(g("xhat3"), k),
            integral: Vector2::zeros(),
        };
        // Steps 1–3: measure (no noise), observer right-hand side, law, limiter.
        let cmd = baseline.command(
            baseline.gains(),
            &xhat,
            &theta,
            &pair(g("theta_d"), k),
            &pair(g("theta_d_dot"), k),
            &pair(g("theta_d_ddot"), k),
        );
        assert_eq!(cmd.tau_w, pair(g("tau_w"), k), "tick {k}: law");
        let tau = baseline.limit(baseline.gains(), &cmd.tau_w, tr.t[k]);
        assert_eq!(tau, pair(g("tau"), k), "tick {k}: limiter");
        // Step 4: Euler observer step with the applied torque.
        let next = cmd
            .rates
            .euler_step(&xhat, &solve_symmetric(&cmd.mass_matrix, &tau), dt);
        assert_eq!(next.xhat1, pair(g("xhat1"), k + 1), "tick {k}: observer");
        assert_eq!(next.xhat2, pair(g("xhat2"), k + 1), "tick {k}: observer");
        assert_eq!(next.xhat3, pair(g("xhat3"), k + 1), "tick {k}: observer");
        // Step 5: plant RK4 with τ and d held.
        let state = State {
            theta,
            theta_dot: pair(g("theta_dot"), k),
        };
        let moved = plant.rk4_step(&state, &tau, &pair(g("d"), k), dt);
        assert_eq!(moved.theta, pair(g("theta"), k + 1), "tick {k}: plant");
        assert_eq!(
            moved.theta_dot,
            pair(g("theta_dot"), k + 1),
            "tick {k}: plant"
        );
        // x3 is the true lumped disturbance.
        let x3 = plant.lumped_disturbance(&state, &pair(g("d"), k));
        assert!((x3 - pair(g("x3"), k)).norm() <= 1e-12 * x3.norm().max(1.0));
    }
}

#[test]
fn metrics_window_excludes_the_transient() {
    let out = run("fteso-gftsmc");
    let all = out.traces.metrics(0.0);
    let late = out.traces.metrics(2.0);
    assert_eq!(late.samples, 180_001);
    assert_eq!(all.samples, 200_001);
    // The transient holds the largest errors: strictly larger than any past 2 s.
    for j in 0..2 {
        assert!(late.tracking_max[j] < all.tracking_max[j], "joint {j}");
    }
    assert!(late.observer_disturbance_rms[0] < all.observer_disturbance_rms[0]);
    // The window's mean is the mean over exactly the samples with t ≥ 2 s.
    let (theta, theta_d) = (
        out.traces.get("theta").unwrap(),
        out.traces.get("theta_d").unwrap(),
    );
    let first = out.traces.t.iter().position(|&t| t >= 2.0 - 1e-12).unwrap();
    let n = (out.traces.len() - first) as f64;
    let mean0: f64 = (first..out.traces.len())
        .map(|k| (theta_d[2 * k] - theta[2 * k]).abs())
        .sum::<f64>()
        / n;
    assert!((late.tracking_mean_abs[0] - mean0).abs() <= 1e-12 * mean0);
}

#[test]
fn continuous_disturbance_is_sampled_at_the_stage_times() {
    let base = EvaluateConfig {
        duration: 0.05,
        ..Default::default()
    };
    let config = EvaluateConfig {
        continuous_disturbance: true,
        ..base.clone()
    };
    let out = evaluate(&config).unwrap();
    let held = evaluate(&base).unwrap();
    assert_ne!(out.traces.get("theta"), held.traces.get("theta"));
    let tr = &out.traces;
    let g = |name| tr.get(name).unwrap();
    let plant = Plant::new(config.plant).unwrap();
    let d = |t: f64| {
        Vector2::new(
            (0.2 * std::f64::consts::PI * t).sin(),
            (0.4 * std::f64::consts::PI * t).sin(),
        )
    };
    let h = config.dt_ctrl;
    for k in 0..tr.len() - 1 {
        let state = State {
            theta: pair(g("theta"), k),
            theta_dot: pair(g("theta_dot"), k),
        };
        let t = tr.t[k];
        let (moved, _) = plant.rk4_step_continuous(
            &state,
            &pair(g("tau"), k),
            &[pair(g("d"), k), d(t + 0.5 * h), d(t + h)],
            h,
        );
        assert_eq!(moved.theta, pair(g("theta"), k + 1), "tick {k}");
    }
    // Noise has no stage values: rejected.
    let noisy = EvaluateConfig {
        scenario: hydroarm_scenario::ScenarioConfig::random_tracking(),
        ..config
    };
    let msg = evaluate(&noisy).unwrap_err().to_string();
    assert!(msg.contains("continuous_disturbance"), "{msg}");
}

/// The classical baselines (docs/model.md §10.5–§10.9) on the paper's scenario
/// stay bounded (the torque within the limiter's bound, the angles within
/// 2 rad of a 1 rad reference) and track. The bounds are loose on purpose; a
/// loop that does not track has a mean error of the order of the
/// reference's mean `|sin t|` ≈ 0.64 rad.
///
/// - With the FTESO, `−Mw x̂3` removes what the observer estimates and the
///   error poles are the sliding-mode law's (§10.9), so the error is of the
///   proposed controller's order: below twice its own bound here (5e-4 rad,
///   `proposed_controller_tracks_to_order_1e4_and_beats_eso`).
/// - Without a disturbance observer the error also holds the observer's
///   offset `x3/k2` (§9.1, `|Mw⁻¹ G| / k2` alone is about 1e-3 rad here)
///   and whatever the nominal model leaves: 5e-2 rad, 5 % of the amplitude.
#[test]
fn classical_baselines_stay_bounded_and_track_the_paper_scenario() {
    let phi = hydroarm_control::LimiterParams::default().phi_max;
    for (name, bound) in [
        ("fteso-pd", 1e-3),
        ("fteso-pid", 1e-3),
        ("fteso-ctc", 1e-3),
        ("none-pd", 5e-2),
        ("none-pid", 5e-2),
        ("none-ctc", 5e-2),
    ] {
        let out = run(name);
        let m = out.traces.metrics(0.0);
        for j in 0..2 {
            assert!(
                m.tracking_mean_abs[j] < bound,
                "{name}: {:?}",
                m.tracking_mean_abs
            );
            assert!(m.peak_torque[j] <= phi, "{name}: {:?}", m.peak_torque);
        }
        let theta = out.traces.get("theta").unwrap();
        assert!(theta.iter().all(|t| t.abs() < 2.0), "{name}");
        if name.starts_with("none-") {
            assert!(out.traces.get("xhat3").unwrap().iter().all(|&x| x == 0.0));
        }
    }
}
