//! Issue 13's two findings on the paper's vessel (offline `simulate`, 120 s from rest, no
//! noise): the sideways start on the trivial line, where eq (24)'s input gradient vanishes, and
//! the starts behind the goal and at (5..15, +-20), where the clipped eq (24) chattered between
//! opposite box corners with the boat at rest.

use holdfast_core::control::mcc::{mcc_directions, mcc_move, MccMove};
use holdfast_core::control::{ControllerConfig, DpController};
use holdfast_core::model::vessel::State;
use holdfast_core::model::Pose;
use holdfast_core::sim::{simulate, Sample, Scenario};

fn run(start: Pose, seconds: f64) -> (ControllerConfig, Vec<Sample>) {
    let cfg = ControllerConfig::from_toml(include_str!("../../config/paper.toml")).unwrap();
    let sc = Scenario {
        start,
        goal: Pose::new(0.0, 0.0, 0.0),
        duration: seconds,
        ..Scenario::default()
    };
    let out = simulate(&cfg, &sc).unwrap();
    (cfg, out)
}

#[test]
fn on_the_trivial_line_at_rest_the_input_gradient_is_zero_and_the_mcc_probes() {
    let cfg = ControllerConfig::paper();
    let dp = DpController::new(&cfg).unwrap();
    let p = dp.predictor();
    let x = State::from([0.0, 0.0, 0.0, 0.0, 5.0, 0.0]);
    let (pred, g) = p
        .predict_with_directional(&x, &mcc_directions(&p.cl, &x))
        .unwrap();
    assert!((pred.z2_inf - 5.0).abs() < 1e-6);
    assert!(
        g[0].abs() < 1e-9 && g[1].abs() < 1e-9,
        "g B = ({}, {}): not the degenerate point",
        g[0],
        g[1]
    );
    match mcc_move(p, &x, pred.z2_inf, &g, &cfg.mcc) {
        MccMove::Probe(t) => assert!(t.norm() > 0.1, "probe {t:?}"),
        other => panic!("expected a probe, got {other:?}"),
    }
}

#[test]
fn pure_sideways_start_converges_without_noise() {
    let (cfg, out) = run(Pose::new(0.0, 5.0, 0.0), 120.0);
    assert!(
        out[0].step.mcc_on && out[0].step.tau.norm() > 0.1,
        "first command {:?}",
        out[0].step.tau
    );
    let last = out.last().unwrap();
    let err = last.pose.x.hypot(last.pose.y);
    assert!(
        err <= cfg.mcc.z2_tol2 && last.pose.psi.abs() < 0.01,
        "ends at ({:.3}, {:.3}, {:.3})",
        last.pose.x,
        last.pose.y,
        last.pose.psi
    );
}

#[test]
fn starts_behind_the_goal_and_wide_abeam_converge() {
    let pi = std::f64::consts::PI;
    let mut starts = vec![];
    for x in [-5.0, -7.5, -10.0, -12.5, -15.0, -20.0] {
        starts.push(Pose::new(x, 0.0, pi));
        // The issue's `--start=-10,0,3.14159`: just short of pi.
        starts.push(Pose::new(x, 0.0, pi - 2.65e-6));
        starts.push(Pose::new(x, 1.0, pi));
    }
    for (x, y) in [(15.0, 20.0), (15.0, -20.0), (5.0, 20.0), (5.0, -20.0)] {
        starts.push(Pose::new(x, y, 0.0));
    }
    let mut failed = vec![];
    for s in &starts {
        let (cfg, out) = run(*s, 120.0);
        let last = out.last().unwrap();
        // Within z2_tol2 (+1 cm for the x and heading still decaying at 120 s): the MCC may
        // hand a point with a vanishing input gradient to the state feedback inside the band.
        let err = last.pose.x.hypot(last.pose.y);
        if err > cfg.mcc.z2_tol2 + 0.01 || last.pose.psi.abs() > 0.01 {
            failed.push(format!(
                "({}, {}, {:.5}) -> ({:.3}, {:.3}, {:.3})",
                s.x, s.y, s.psi, last.pose.x, last.pose.y, last.pose.psi
            ));
        }
    }
    assert!(
        failed.is_empty(),
        "{} of {} starts did not converge: {failed:?}",
        failed.len(),
        starts.len()
    );
}

/// Finding (2) is a defect, not the region of convergence: from rest at each of these starts the
/// state-feedback law converges (the map's test, `holdfast maps`), and `z2_inf` is finite and
/// moderate, so the MCC had a well-defined target; it is the clipped eq (24) that stalled.
#[test]
fn the_stalled_starts_are_inside_the_region_of_convergence() {
    let dp = DpController::new(&ControllerConfig::paper()).unwrap();
    let pi = std::f64::consts::PI;
    for (x, y, psi) in [
        (-5.0, 0.0, pi),
        (-10.0, 0.0, pi - 2.65e-6),
        (-20.0, 0.0, pi),
        (15.0, 20.0, 0.0),
        (15.0, -20.0, 0.0),
        (5.0, 20.0, 0.0),
    ] {
        let z = holdfast_core::maps::manifold::z2_inf_at_rest(dp.predictor(), x, y, psi);
        assert!(
            z.is_some_and(|z| z.abs() < 30.0),
            "({x}, {y}, {psi}): z2_inf {z:?}"
        );
    }
}
