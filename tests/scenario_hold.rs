//! Hold scenarios on the lock-step harness (simulated time, the SITL's truth): HOLD pressed
//! while coasting, with and without sensor noise; DO_REPOSITION; determinism.

use holdfast::companion::PhaseKind;
use holdfast::lockstep::{Op, Scenario};

/// Pressing HOLD while the boat coasts: holdfast captures the pose at the press, takes MANUAL
/// and brings the boat back to it, within 0.5 m and 5 deg within 90 s, and stays there.
fn hold_while_coasting(s: Scenario) {
    let out = s.run().unwrap();
    let t_press = out.t_press.unwrap();
    assert!(out.saw_text("pressed"), "{:?}", out.texts);
    // Nothing to complain about on a good link: no rate asked again, nothing refused.
    for bad in ["asking again", "refused", "not reported"] {
        assert!(!out.saw_text(bad), "{bad}: {:?}", out.texts);
    }
    assert!(out.saw_text("engaged"));
    let t_engaged = out.text_time("engaged").unwrap();
    assert!(
        t_engaged - t_press < 1.0,
        "engaged {:.2} s after the press",
        t_engaged - t_press
    );
    assert_eq!(out.status.phase, PhaseKind::Engaged);
    assert_eq!(out.last_mode(), Some(0), "MANUAL while holdfast drives");
    // The boat was coasting at the press, and coasts on past the target first.
    let at_press = out.truth.iter().find(|t| t.t >= t_press).unwrap();
    assert!(
        at_press.nu[0] > 0.3,
        "coasting forward at {} m/s",
        at_press.nu[0]
    );
    let target = out.target().unwrap();
    let later = out.truth.iter().find(|t| t.t >= t_engaged + 3.0).unwrap();
    let (away, _) = holdfast::lockstep::metrics::error(later, &target);
    assert!(away > 0.5, "the boat coasted past the target ({away:.2} m)");
    let m = out.hold_metrics(90.0, (0.5, 5.0)).unwrap();
    eprintln!("{m:?}");
    let settle = m.settled_at.expect("inside the tolerance at the end") - t_press;
    assert!(settle <= 90.0, "settled only after {settle:.1} s");
    assert!(m.max_position_m < 0.5 && m.max_heading_deg < 5.0, "{m:?}");
    // Coasting past the target puts z2_inf beyond z2_tol2: the MCC must have run (Figure 4),
    // and the controller stepped at 10 Hz.
    assert!(out.saw_text("MCC on"), "no 'MCC on' STATUSTEXT");
    let held = out.truth.last().unwrap().t - t_engaged;
    assert!(
        out.status.steps as f64 > 9.0 * held,
        "{} steps in {held:.0} s",
        out.status.steps
    );
    for n in ["z2_inf", "pos_err", "hdg_err"] {
        assert!(
            out.named.iter().any(|(k, c)| k == n && *c > 10),
            "{n}: {:?}",
            out.named
        );
    }
}

#[test]
fn hold_pressed_while_coasting_returns_to_the_captured_pose() {
    hold_while_coasting(Scenario::hold_while_coasting(1));
}

/// The same with the SITL's shipped sensor noise (GPS 0.2 m and 0.05 m/s, compass 1 deg), on
/// three seeds.
#[test]
fn hold_while_coasting_with_gps_and_compass_noise() {
    for seed in 1..=3 {
        hold_while_coasting(Scenario::hold_while_coasting(seed).with_noise());
    }
}

/// DO_REPOSITION (COMMAND_INT) to holdfast's component, 10 m away with the heading 90 deg from
/// the boat's, the boat armed in HOLD: within 0.5 m and 5 deg inside 90 s, and it stays.
#[test]
fn reposition_10m_away_and_90_degrees_round() {
    let mut s = Scenario::quiet(1);
    s.sitl.autopilot.initial_mode = holdfast_mav::RoverMode::Hold.number();
    s.script = vec![
        (1.0, Op::Arm),
        (
            4.0,
            Op::RepositionBy {
                north: 6.0,
                east: 8.0,
                yaw_deg: 90.0,
            },
        ),
    ];
    s.duration = 4.0 + 120.0;
    let out = s.run().unwrap();
    assert!(
        !out.saw_text("pressed"),
        "HOLD from the start is not a press"
    );
    assert!(out.saw_text("going to target"), "{:?}", out.texts);
    let (t0, target) = out.targets[0];
    assert!(t0 - 4.0 < 0.5);
    let start = out.truth.iter().find(|t| t.t >= 4.0).unwrap();
    let (d, h) = holdfast::lockstep::metrics::error(start, &target);
    assert!(
        (d - 10.0).abs() < 0.1 && (h - 90.0).abs() < 1.0,
        "{d} m {h} deg"
    );
    let m = holdfast::lockstep::hold_metrics(
        &out.truth,
        &target,
        t0 + 90.0,
        s.duration,
        t0,
        (0.5, 5.0),
    );
    eprintln!("{m:?}");
    let settle = m.settled_at.expect("inside the tolerance at the end") - t0;
    assert!(settle <= 90.0, "settled only after {settle:.1} s");
    assert!(m.max_position_m < 0.5 && m.max_heading_deg < 5.0, "{m:?}");
}

/// The same scenario twice gives the same truth log, bit for bit (noise, gusts and all).
#[test]
fn a_scenario_is_deterministic_for_its_seed() {
    let s = Scenario::hold_while_coasting(7)
        .with_noise()
        .with_wind(3.0, 45.0, 0.5)
        .with_duration(40.0);
    let a = s.run().unwrap();
    let b = s.run().unwrap();
    assert_eq!(a.truth.len(), b.truth.len());
    assert!(a.truth.len() > 390);
    assert!(a.truth == b.truth, "truth logs differ");
    assert_eq!(a.texts, b.texts);
    let c = Scenario::hold_while_coasting(8)
        .with_noise()
        .with_wind(3.0, 45.0, 0.5)
        .with_duration(40.0);
    assert!(
        c.run().unwrap().truth != a.truth,
        "another seed, another run"
    );
}
