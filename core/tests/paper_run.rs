//! The paper's Section 5 run, reproduced from `config/paper.toml` with the default scenario
//! (start (-2, -1, pi/2) at rest, goal the origin, 50 s).

use holdfast_core::control::ControllerConfig;
use holdfast_core::sim::{simulate, Sample, Scenario};

fn paper_run() -> (ControllerConfig, Vec<Sample>) {
    let cfg = ControllerConfig::from_toml(include_str!("../../config/paper.toml")).unwrap();
    let out = simulate(&cfg, &Scenario::default()).unwrap();
    (cfg, out)
}

#[test]
fn final_pose_matches_the_paper() {
    let (_, out) = paper_run();
    let last = out.last().unwrap();
    assert!((last.t - 50.0).abs() < 1e-9);
    let (dx, dy) = (last.pose.x - 0.011, last.pose.y - 0.092);
    assert!(
        dx.hypot(dy) < 0.03,
        "final ({:.4}, {:.4}) vs paper (0.011, 0.092)",
        last.pose.x,
        last.pose.y
    );
    assert!(
        last.pose.psi.abs() < 0.01,
        "heading error {}",
        last.pose.psi
    );
}

#[test]
fn mcc_switches_off_once_between_22_and_32_s() {
    let (_, out) = paper_run();
    assert!(
        out[0].step.mcc_on,
        "the MCC starts on (z2_inf > z2_tol2 at the start)"
    );
    let switches: Vec<(f64, bool)> = out
        .windows(2)
        .filter(|w| w[0].step.mcc_on != w[1].step.mcc_on)
        .map(|w| (w[1].t, w[1].step.mcc_on))
        .collect();
    assert_eq!(switches.len(), 1, "switches: {switches:?}");
    let (t_off, on) = switches[0];
    assert!(
        !on && (22.0..=32.0).contains(&t_off),
        "MCC off at {t_off} s"
    );
    assert!(out.iter().all(|s| s.step.fallback.is_none()));
}

#[test]
fn lyapunov_v_decays_with_time_constant_t_v() {
    let (cfg, out) = paper_run();
    let l = cfg.limits;
    // Samples where the MCC is on and the command it asks for is inside the limits.
    let pts: Vec<(f64, f64)> = out
        .iter()
        .filter(|s| {
            let t = s.step.tau_sf + s.step.tau_mc;
            s.step.mcc_on && t[0] > l.tau_x_min && t[0] < l.tau_x_max && t[1].abs() < l.tau_y_max
        })
        .map(|s| (s.t, s.step.lyapunov_v.unwrap().ln()))
        .collect();
    assert!(
        pts.len() > 100,
        "only {} unsaturated MCC samples",
        pts.len()
    );
    let n = pts.len() as f64;
    let (mt, mv) = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let slope = pts.iter().map(|p| (p.0 - mt) * (p.1 - mv)).sum::<f64>()
        / pts.iter().map(|p| (p.0 - mt).powi(2)).sum::<f64>();
    let t_fit = -1.0 / slope;
    assert!(
        (t_fit - cfg.mcc.t_v).abs() < 0.1 * cfg.mcc.t_v,
        "fitted T_V = {t_fit:.3} s"
    );
    // After the switch-off V stays below V_tol = z2_tol1^2 / 2 (Figure 7).
    let v_tol = 0.5 * cfg.mcc.z2_tol1.powi(2);
    let off = out
        .iter()
        .position(|s| s.t > 1.0 && !s.step.mcc_on)
        .unwrap();
    assert!(out[off..]
        .iter()
        .all(|s| s.step.lyapunov_v.unwrap() < v_tol * 1.02));
}
