//! The maps of `holdfast_core::maps` against direct closed-loop runs: the offline `simulate`
//! (global-frame plant, RK4 at 0.01 s, controller at 10 Hz) with the MCC switched off, so that
//! only the state-feedback law of Figure 2 acts.

use holdfast_core::control::{ControllerConfig, DpController};
use holdfast_core::maps::manifold::z2_inf_at_rest;
use holdfast_core::maps::roc::{converges, roc_cell, state, RocGrid};
use holdfast_core::maps::Axis;
use holdfast_core::model::frames::pose_from_state;
use holdfast_core::model::Pose;
use holdfast_core::sim::{simulate, Sample, Scenario};

fn paper() -> ControllerConfig {
    ControllerConfig::from_toml(include_str!("../../config/paper.toml")).unwrap()
}

/// State feedback only: hysteresis thresholds no prediction reaches.
fn no_mcc(mut cfg: ControllerConfig) -> ControllerConfig {
    cfg.mcc.z2_tol1 = 1e9;
    cfg.mcc.z2_tol2 = 1e9;
    cfg
}

/// Simulate from the state `x` (goal at the origin) for `seconds`.
fn direct(cfg: &ControllerConfig, x: &holdfast_core::model::vessel::State, seconds: f64) -> Sample {
    let goal = Pose::new(0.0, 0.0, 0.0);
    let sc = Scenario {
        start: pose_from_state(x, &goal),
        start_nu: [x[0], x[1], x[2]],
        goal,
        duration: seconds,
        ..Scenario::default()
    };
    *simulate(&no_mcc(*cfg), &sc).unwrap().last().unwrap()
}

/// `x5` at rest at the goal's axis: the end of a converged run.
fn settled(s: &Sample) -> bool {
    let x = holdfast_core::model::frames::relative_state(&s.pose, &s.nu, &Pose::new(0.0, 0.0, 0.0));
    [x[0], x[1], x[2]].iter().all(|v| v.abs() < 0.01) && x[3].abs() < 0.05 && x[5].abs() < 0.01
}

#[test]
fn region_of_convergence_agrees_with_direct_runs() {
    let cfg = paper();
    let dp = DpController::new(&cfg).unwrap();
    let p = dp.predictor();
    // Cells across the boundary of the white band (z2 ~ 110-180 m at these v, see the README),
    // two values of each sampled state.
    let g = RocGrid {
        v: Axis::new(-2.0, 2.0, 3),
        z2: Axis::new(-180.0, 180.0, 5),
        u: Axis::new(-1.0, 1.0, 2),
        r: Axis::new(-0.2, 0.2, 2),
        z1: Axis::new(-10.0, 10.0, 2),
        psi: Axis::new(-1.0, 1.0, 2),
    };
    let samples = g.samples();
    let (mut agree, mut total, mut conv) = (0, 0, 0);
    let mut disagree = vec![];
    for (k, (v, z2)) in g.cells().into_iter().enumerate() {
        // Every third sample of the cell, run directly.
        for (i, s) in samples.iter().enumerate() {
            if (i + k) % 3 != 0 {
                continue;
            }
            let x = state(v, z2, s);
            let map = converges(p, &x);
            let end = direct(&cfg, &x, 200.0);
            total += 1;
            conv += usize::from(map);
            if map == settled(&end) {
                agree += 1;
            } else {
                disagree.push(format!("v {v} z2 {z2} {s:?}: map {map}"));
            }
        }
    }
    assert!(
        conv > 0 && conv < total,
        "the points straddle the boundary ({conv} of {total})"
    );
    // The map's 0.5 s RK4 closed loop and the 0.01 s plant under a 10 Hz zero-order hold differ
    // a little near the boundary: at most one point in 20 may disagree.
    assert!(
        disagree.len() * 20 <= total,
        "{agree} of {total} agree; disagree: {disagree:?}"
    );
}

#[test]
fn manifold_z2_inf_is_where_direct_runs_end() {
    let cfg = paper();
    let dp = DpController::new(&cfg).unwrap();
    for (x, y, psi) in [
        (10.0, 0.0, 0.0),
        (0.0, 5.0, 0.0),
        (-10.0, 3.0, 1.0),
        (8.0, -6.0, -2.0),
        (15.0, 20.0, 1.0),
    ] {
        let z = z2_inf_at_rest(dp.predictor(), x, y, psi).unwrap();
        let x0 = holdfast_core::model::frames::relative_state(
            &Pose::new(x, y, psi),
            &nalgebra::Vector3::zeros(),
            &Pose::new(0.0, 0.0, 0.0),
        );
        let end = direct(&cfg, &x0, 200.0);
        assert!(settled(&end), "({x}, {y}, {psi}) did not settle");
        // The predictor's feedback is continuous, the run's a 10 Hz zero-order hold: they part
        // by a few centimetres over a 10-20 m manoeuvre (5 cm measured at (-10, 3, 1)).
        assert!(
            (end.pose.y - z).abs() < 0.1,
            "({x}, {y}, {psi}): map z2_inf {z:.3}, direct run ends at Y {:.3}",
            end.pose.y
        );
    }
}

#[test]
fn the_trivial_line_is_on_the_manifold() {
    let dp = DpController::new(&paper()).unwrap();
    for x in [-20.0, -5.0, 5.0, 20.0] {
        let z = z2_inf_at_rest(dp.predictor(), x, 0.0, 0.0).unwrap();
        assert!(z.abs() < 1e-9, "(X, 0, 0) with X = {x}: z2_inf {z}");
    }
}

/// Section 3.4: the sweeps see the config's known force (through the controller's predictor).
#[test]
fn the_known_disturbance_enters_the_maps() {
    let calm = paper();
    let mut ahead = calm;
    ahead.disturbance.force_east = 20.0;
    let mut across = calm;
    across.disturbance.force_north = 20.0;
    let z = |cfg: &ControllerConfig| {
        let dp = DpController::new(cfg).unwrap();
        z2_inf_at_rest(dp.predictor(), -10.0, 3.0, 1.0)
    };
    let (a, b) = (z(&calm).unwrap(), z(&ahead).unwrap());
    // 7 cm measured; the predictor is good to 1 mm (predictor.rs tests), so 1 cm is a change.
    assert!(
        (a - b).abs() > 0.01,
        "20 N along the goal heading moves z2_inf: {a} vs {b}"
    );
    assert_eq!(
        z(&across),
        None,
        "a force across the goal heading cannot be held"
    );
    let dp = DpController::new(&across).unwrap();
    let g = RocGrid {
        v: Axis::point(0.0),
        z2: Axis::point(0.0),
        ..RocGrid::default()
    };
    assert_eq!(
        roc_cell(dp.predictor(), 0.0, 0.0, &g.samples()).converged,
        0
    );
}
