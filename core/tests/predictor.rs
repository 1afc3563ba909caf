//! The z2_inf predictor (Section 3.4): accuracy against a converged reference, agreement of
//! the two gradient methods, and the "did not converge" result.

use holdfast_core::control::closed_loop::ClosedLoop;
use holdfast_core::control::{
    lqr_gain, ControllerConfig, PredictError, Predictor, PredictorParams,
};
use holdfast_core::model::frames::relative_state;
use holdfast_core::model::vessel::State;
use holdfast_core::model::{Disturbance, Pose};
use nalgebra::Vector3;

fn predictor(cfg: &ControllerConfig, params: PredictorParams) -> Predictor {
    let gain = lqr_gain(&cfg.vessel, &cfg.lqr).unwrap();
    Predictor::new(
        ClosedLoop::new(cfg.vessel, &gain, cfg.limits, cfg.disturbance),
        params,
    )
}

/// A fine, long, tight-tolerance run: the "converged reference".
fn reference(cfg: &ControllerConfig) -> Predictor {
    predictor(
        cfg,
        PredictorParams {
            dt: 0.005,
            horizon: 400.0,
            tol: 1e-9,
        },
    )
}

fn paper_x0() -> State {
    relative_state(
        &Pose::new(-2.0, -1.0, std::f64::consts::FRAC_PI_2),
        &Vector3::zeros(),
        &Pose::default(),
    )
}

fn states() -> Vec<State> {
    vec![
        paper_x0(),
        State::from([0.3, 0.0, 0.0, 3.0, 2.0, 0.5]),
        State::from([0.1, -0.1, 0.05, -1.0, -1.5, -0.8]),
        State::from([0.0, 0.05, -0.02, 0.5, 0.3, 0.1]),
    ]
}

#[test]
fn default_predictor_within_1mm_of_converged_reference() {
    let cfg = ControllerConfig::paper();
    let fast = predictor(&cfg, PredictorParams::default());
    let reference = reference(&cfg);
    for x in states() {
        let a = fast.predict(&x).unwrap();
        let b = reference.predict(&x).unwrap();
        assert!(
            (a.z2_inf - b.z2_inf).abs() < 1e-3,
            "x = {x:?}: {} vs reference {}",
            a.z2_inf,
            b.z2_inf
        );
        // The tail must be a small correction, not the answer.
        assert!(a.tail.abs() < 0.05, "tail {} at {x:?}", a.tail);
    }
}

#[test]
fn tail_matches_running_to_the_end() {
    // Same step, one run stopped early with the closed-form tail, one integrated much longer.
    let cfg = ControllerConfig::paper();
    let early = predictor(
        &cfg,
        PredictorParams {
            dt: 0.05,
            horizon: 400.0,
            tol: 1e-3,
        },
    );
    let late = predictor(
        &cfg,
        PredictorParams {
            dt: 0.05,
            horizon: 400.0,
            tol: 1e-10,
        },
    );
    for x in states() {
        let a = early.predict(&x).unwrap();
        let b = late.predict(&x).unwrap();
        assert!(a.t_settle < b.t_settle);
        assert!(
            (a.z2_inf - b.z2_inf).abs() < 2e-4,
            "{} vs {}",
            a.z2_inf,
            b.z2_inf
        );
    }
}

#[test]
fn at_rest_on_the_y_axis_z2_inf_is_the_offset() {
    // Figure 3's blue line: (0, Y, 0) at rest is already on the final line; z2_inf = Y.
    let cfg = ControllerConfig::paper();
    let p = predictor(&cfg, PredictorParams::default());
    let x = State::from([0.0, 0.0, 0.0, 0.0, 1.25, 0.0]);
    let (pred, g) = p.predict_with_gradient(&x).unwrap();
    assert!((pred.z2_inf - 1.25).abs() < 1e-12, "{}", pred.z2_inf);
    // There, z2 only shifts the final line: d z2_inf / d z2 = 1.
    assert!((g[4] - 1.0).abs() < 1e-9, "{g:?}");
}

fn rel_err(a: f64, b: f64, scale: f64) -> f64 {
    (a - b).abs() / scale
}

#[test]
fn finite_differences_agree_with_forward_sensitivity() {
    for (name, cfg) in [
        ("paper", ControllerConfig::paper()),
        ("coupled, no coriolis, with force", {
            let mut c = ControllerConfig::paper();
            c.vessel.a23 = 0.04;
            c.vessel.a32 = -0.03;
            c.vessel.coriolis = false;
            c.disturbance = Disturbance {
                force_east: 3.0,
                force_north: 0.0,
            };
            c
        }),
    ] {
        let p = predictor(&cfg, PredictorParams::default());
        for x in states() {
            let (pa, g_sens) = p.predict_with_gradient(&x).unwrap();
            let (pb, g_fd) = p.gradient_fd(&x, 1e-7).unwrap();
            assert_eq!(pa.steps, pb.steps);
            assert!((pa.z2_inf - pb.z2_inf).abs() < 1e-12);
            let scale = g_sens.amax().max(1e-3);
            for k in 0..6 {
                let e = rel_err(g_sens[k], g_fd[k], scale);
                assert!(
                    e < 1e-4,
                    "{name} x={x:?} k={k}: sens {} fd {} (rel {e:.2e})",
                    g_sens[k],
                    g_fd[k]
                );
            }
        }
    }
}

#[test]
fn horizon_cap_gives_not_converged() {
    // The paper's gains with box saturation converge from everywhere we scanned (|v| <= 12 m/s,
    // |z2| <= 500 m, see examples/roc_scan.rs), so the hard cap is what bounds the work: a state
    // that needs longer than the horizon to settle is "did not converge", never a guess.
    let cfg = ControllerConfig::paper();
    let p = predictor(
        &cfg,
        PredictorParams {
            horizon: 10.0,
            ..Default::default()
        },
    );
    let x = State::from([0.0, 3.0, 0.0, 0.0, 40.0, 0.0]);
    let e = p.predict(&x).unwrap_err();
    assert!(
        matches!(e, PredictError::NotConverged { horizon, .. } if horizon == 10.0),
        "{e:?}"
    );
    assert!(p.predict_with_gradient(&x).is_err());
    assert!(predictor(&cfg, PredictorParams::default())
        .predict(&x)
        .is_ok());
    let nan = State::from([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(p.predict(&nan).unwrap_err(), PredictError::NonFinite);
}

#[test]
fn an_unstable_closed_loop_is_reported_as_diverged() {
    // A gain from another vessel (b3 of the wrong sign) destabilises the heading loop.
    let cfg = ControllerConfig::paper();
    let mut wrong = cfg.vessel;
    wrong.b3 = -wrong.b3;
    let gain = lqr_gain(&wrong, &cfg.lqr).unwrap();
    let p = Predictor::new(
        ClosedLoop::new(cfg.vessel, &gain, cfg.limits, cfg.disturbance),
        PredictorParams::default(),
    );
    let e = p
        .predict(&State::from([0.0, 0.0, 0.0, 1.0, 1.0, 0.5]))
        .unwrap_err();
    assert!(
        matches!(
            e,
            PredictError::Diverged { .. } | PredictError::NotConverged { .. }
        ),
        "{e:?}"
    );
}

#[test]
fn a_force_across_the_goal_heading_cannot_be_held() {
    // A constant force to the north with the goal facing east: one thruster aligned with the
    // heading cannot cancel it without turning, so z2 drifts and the prediction says so.
    let mut cfg = ControllerConfig::paper();
    cfg.disturbance = Disturbance {
        force_east: 0.0,
        force_north: 5.0,
    };
    let p = predictor(
        &cfg,
        PredictorParams {
            horizon: 100.0,
            ..Default::default()
        },
    );
    let e = p.predict(&State::zeros()).unwrap_err();
    assert!(matches!(e, PredictError::NotConverged { .. }), "{e:?}");
    // Along the heading it can.
    cfg.disturbance = Disturbance {
        force_east: 5.0,
        force_north: 0.0,
    };
    let p = predictor(&cfg, PredictorParams::default());
    assert!(p.predict(&State::zeros()).is_ok());
}

#[test]
fn directional_derivatives_match_the_full_gradient() {
    use holdfast_core::control::mcc::{mcc_directions, tau_mc, tau_mc_directional};
    let cfg = ControllerConfig::paper();
    let p = predictor(&cfg, PredictorParams::default());
    for x in states() {
        let (_, g) = p.predict_with_gradient(&x).unwrap();
        let d = mcc_directions(&p.cl, &x);
        let (_, gd) = p.predict_with_directional(&x, &d).unwrap();
        let expect = g.transpose() * d;
        for k in 0..3 {
            assert!(
                (gd[k] - expect[k]).abs() <= 1e-9 * expect.amax().max(1.0),
                "{gd:?} vs {expect:?}"
            );
        }
        let z = p.predict(&x).unwrap().z2_inf;
        let a = tau_mc(&p.cl, &x, z, &g, 5.0);
        let b = tau_mc_directional(z, &gd, 5.0);
        assert!((a - b).norm() < 1e-9, "{a:?} vs {b:?}");
    }
}

/// Eq (20) with c_v = -V/T_V: under tau_SF + tau_MC (unsaturated), dV/dt along the model equals
/// -V/T_V. Checked by finite differences in time of the predicted z2_inf.
#[test]
fn mcc_makes_v_decay_at_rate_one_over_t_v() {
    use holdfast_core::control::mcc::tau_mc;
    let mut cfg = ControllerConfig::paper();
    cfg.limits.tau_x_max = 1e3;
    cfg.limits.tau_x_min = -1e3;
    cfg.limits.tau_y_max = 1e3;
    let p = predictor(
        &cfg,
        PredictorParams {
            dt: 0.05,
            horizon: 400.0,
            tol: 1e-7,
        },
    );
    let x = State::from([0.05, 0.0, 0.0, 0.4, 0.6, 0.1]);
    let (pred, g) = p.predict_with_gradient(&x).unwrap();
    let t_v = 5.0;
    let tau = p.cl.tau_sf(&x) + tau_mc(&p.cl, &x, pred.z2_inf, &g, t_v);
    let h = 1e-4;
    let xd = p.cl.x_dot_with(&x, &tau);
    let v = |x: &State| 0.5 * p.predict(x).unwrap().z2_inf.powi(2);
    let v_dot = (v(&(x + xd * h)) - v(&(x - xd * h))) / (2.0 * h);
    let expect = -v(&x) / t_v;
    assert!(
        (v_dot - expect).abs() < 1e-3 * expect.abs(),
        "dV/dt {v_dot} vs -V/T_V {expect}"
    );
}

#[test]
fn a_predictor_step_too_long_for_the_closed_loop_is_refused() {
    use holdfast_core::control::DpController;
    let mut cfg = ControllerConfig::paper();
    assert!(DpController::new(&cfg).is_ok());
    // Ten times stiffer yaw damping and heading weight: a fast heading mode.
    cfg.vessel.a33 = -5.0;
    cfg.lqr.q[4] = 1000.0;
    let e = DpController::new(&cfg).unwrap_err().to_string();
    assert!(e.contains("predictor.dt"), "{e}");
    cfg.predictor.dt = 0.05;
    assert!(DpController::new(&cfg).is_ok());
}
