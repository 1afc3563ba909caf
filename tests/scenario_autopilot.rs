//! holdfast against the autopilot's own safety paths (holdfast-sitl's imitation of Rover's
//! failsafes, a boat without an RC receiver, the MANUAL output chain), on the lock-step
//! harness. The autopilot's failsafe actions must stand; holdfast must not fight them, and
//! takes over the GCS failsafe its own traffic keeps the autopilot from raising.

use holdfast::companion::PhaseKind;
use holdfast::lockstep::{Op, Scenario, Session};
use holdfast_mav::RoverMode;

const MANUAL: u32 = RoverMode::Manual.number();
const HOLD: u32 = RoverMode::Hold.number();

fn overriding(s: &Session) -> bool {
    s.h.companion.status().pwm.is_some()
}

/// Armed, driven a little, HOLD pressed at 5 s and holdfast engaged for 3 s.
fn engaged(s: Scenario) -> Session {
    s.start_engaged().unwrap()
}

/// The receiver fails (SIM_RC_FAIL 1) while the boat sits in MANUAL: Rover's radio failsafe
/// puts it in HOLD (CRITICAL, "Radio Failsafe"). That HOLD is not a press.
#[test]
fn a_radio_failsafe_hold_is_not_a_press() {
    let mut sc = Scenario::quiet(1);
    sc.script = vec![
        (1.0, Op::Arm),
        (1.2, Op::Mode(RoverMode::Manual)),
        (6.0, Op::SetVehicleParam("SIM_RC_FAIL", 1.0)),
    ];
    sc.duration = 15.0;
    let out = sc.run().unwrap();
    assert!(
        out.texts.iter().any(|t| t.2.contains("Radio Failsafe")),
        "{:?}",
        out.texts
    );
    assert_eq!(out.last_mode(), Some(HOLD));
    assert!(
        out.saw_text("by autopilot failsafe, not holding"),
        "{:?}",
        out.texts
    );
    assert_eq!(out.status.phase, PhaseKind::Idle);
    assert!(out.status.pwm.is_none());
}

/// While holdfast drives, its overrides are valid RC input to Rover (`Rover::read_radio`), so
/// a failed receiver raises no radio failsafe: holdfast goes on holding, as ArduPilot would.
#[test]
fn a_failed_receiver_during_a_hold_is_no_failsafe_while_holdfast_overrides() {
    let mut s = engaged(Scenario::quiet(1));
    let t0 = s.t();
    s.op(Op::SetVehicleParam("SIM_RC_FAIL", 1.0));
    s.run_until(t0 + 10.0);
    let o = s.outcome();
    assert!(
        !o.texts.iter().any(|t| t.2.contains("Failsafe")),
        "{:?}",
        o.texts
    );
    assert_eq!(o.status.phase, PhaseKind::Engaged);
}

/// An EKF failsafe during a hold (the GPS velocity goes wild: the EKF's velocity test ratio over
/// FS_EKF_THRESH, with a position still there): in MANUAL Rover only flags CRITICAL and takes no
/// action. holdfast lets go at once and commands nothing: the autopilot's (non-)action stands.
#[test]
fn an_ekf_failsafe_during_a_hold_releases_and_commands_nothing() {
    let mut s = engaged(Scenario::quiet(1));
    let t0 = s.t();
    s.op(Op::SetVehicleParam("SIM_GPS_VNOISE", 3.0));
    let t_critical = s
        .run_until_cond(t0 + 10.0, |s| s.h.vehicle.autopilot.failsafe.critical())
        .expect("the EKF failsafe");
    assert!(
        s.h.vehicle.autopilot.failsafe.ekf(),
        "the EKF failsafe is what fired"
    );
    let t = s
        .run_until_cond(t0 + 10.0, |s| !overriding(s))
        .expect("released");
    // The CRITICAL HEARTBEAT comes at 10 Hz on holdfast's link: released within a period of it
    // and a control step.
    assert!(
        t - t_critical <= 0.2 + 0.02,
        "released {:.2} s after CRITICAL",
        t - t_critical
    );
    s.run_until(t + 3.0);
    let o = s.outcome();
    assert!(o.saw_text("autopilot failsafe, released"), "{:?}", o.texts);
    assert_eq!(
        o.last_mode(),
        Some(MANUAL),
        "no HOLD commanded over the failsafe"
    );
    assert_eq!(o.status.phase, PhaseKind::Idle);
}

/// The operator's ground station goes silent during a hold with FS_GCS_ENABLE = 1: Rover's GCS
/// failsafe cannot fire (holdfast's HEARTBEATs come from the GCS sysid), so holdfast takes the
/// duty: released and HOLD within FS_GCS_TIMEOUT (5 s) + 1 s.
#[test]
fn a_silent_ground_station_with_fs_gcs_enable_releases_and_holds() {
    let mut sc = Scenario::quiet(1);
    sc.sitl.autopilot.fs_gcs_enable = 1;
    let mut s = engaged(sc);
    let t0 = s.t();
    s.op(Op::GcsSilent(true));
    let t = s
        .run_until_cond(t0 + 10.0, |s| !overriding(s))
        .expect("released");
    assert!(
        t - t0 <= 5.0 + 1.0,
        "released {:.2} s after the last GCS HEARTBEAT",
        t - t0
    );
    assert!(t - t0 >= 4.0, "released early, {:.2} s", t - t0);
    s.run_until(t + 2.0);
    let o = s.outcome();
    assert!(o.saw_text("ground station lost"), "{:?}", o.texts);
    assert_eq!(o.last_mode(), Some(HOLD));
    // Without FS_GCS_ENABLE, a silent ground station changes nothing.
    let mut s = engaged(Scenario::quiet(1));
    let t0 = s.t();
    s.op(Op::GcsSilent(true));
    s.run_until(t0 + 10.0);
    assert_eq!(s.h.companion.status().phase, PhaseKind::Engaged);
}

/// A boat with no RC receiver keeps the last override it got, and with FS_THR_ENABLE = 0
/// nothing else stops it. holdfast's release (trim, then 0) leaves its thruster at neutral.
#[test]
fn without_a_receiver_a_release_leaves_the_thruster_at_neutral() {
    let mut sc = Scenario::quiet(1);
    sc.sitl.autopilot.rc_receiver = false;
    sc.sitl.autopilot.fs_thr_enable = 0;
    let mut s = engaged(sc);
    let t0 = s.t();
    assert!(
        (s.h.truth().throttle_pwm - 1500.0).abs() > 5.0,
        "driving before the release"
    );
    s.op(Op::Mode(RoverMode::Loiter));
    s.run_until(t0 + 0.5);
    // The operator takes MANUAL back: with no receiver, the last override is what drives.
    s.op(Op::Mode(RoverMode::Manual));
    s.run_until(t0 + 8.0);
    assert_eq!(s.outcome().last_mode(), Some(MANUAL));
    assert!(!overriding(&s));
    assert_eq!(s.h.truth().throttle_pwm, 1500.0, "thruster at neutral");
}

/// kill -9 of holdfast mid-hold on a boat with no receiver and FS_THR_ENABLE = 1: the last
/// override stays until Rover's radio failsafe (RC_FS_TIMEOUT + FS_TIMEOUT after it) puts the
/// boat in HOLD with the thruster stopped; a restarted holdfast does not take that HOLD as a
/// press.
#[test]
fn kill_9_without_a_receiver_ends_in_hold_and_a_restart_does_not_press() {
    let mut sc = Scenario::quiet(1);
    sc.sitl.autopilot.rc_receiver = false;
    let mut s = engaged(sc);
    let t0 = s.t();
    s.op(Op::KillCompanion);
    let t_hold = s
        .run_until_cond(t0 + 10.0, |s| {
            s.h.vehicle.autopilot.mode() == RoverMode::Hold
        })
        .unwrap_or_else(|| {
            panic!(
                "no radio failsafe: {:?} {:?}",
                s.outcome().texts,
                s.outcome().modes
            )
        });
    assert!(
        t_hold - t0 <= 3.0,
        "HOLD {:.2} s after the kill",
        t_hold - t0
    );
    s.run_until(t_hold + 1.5);
    assert_eq!(s.h.truth().throttle_pwm, 1500.0, "thruster stopped");
    s.op(Op::RestartCompanion);
    s.run_until(t_hold + 8.0);
    let o = s.outcome();
    assert_eq!(o.status.phase, PhaseKind::Idle, "{:?}", o.texts);
    assert!(o.status.pwm.is_none());
    assert_eq!(o.last_mode(), Some(HOLD));
}

/// The MANUAL chain with MOT_THR_MIN 10 %, RC3_DZ 30 us and MOT_SLEWRATE 100 %/s (the latter
/// two Rover's defaults): holdfast reads them in its audit, inverts the chain and holds within
/// the same bounds as on a pass-through autopilot.
#[test]
fn holds_through_an_output_chain_with_thr_min_dead_zone_and_slew() {
    let mut sc = Scenario::hold_while_coasting(1).with_noise();
    sc.sitl.output.mot_thr_min = 10.0;
    sc.sitl.output.rc3_dz = 30;
    sc.sitl.output.mot_slewrate = 100.0;
    let out = sc.run().unwrap();
    let m = out.hold_metrics(90.0, (0.5, 5.0)).unwrap();
    eprintln!("{m:?}");
    assert_eq!(out.status.phase, PhaseKind::Engaged);
    assert!(m.max_position_m < 0.5 && m.max_heading_deg < 5.0, "{m:?}");
    assert!(m.settled_at.unwrap() - out.t_press.unwrap() <= 90.0);
}

/// The GPS is lost while the boat sits in LOITER: after the EKF's 7 s of dead reckoning and
/// `ekf_check`'s second, Rover's EKF failsafe puts it in HOLD (CRITICAL, "EKF failsafe"). That
/// HOLD is not a press (nor could it be: no fix).
#[test]
fn an_ekf_failsafe_hold_is_not_a_press() {
    let mut sc = Scenario::quiet(1);
    sc.script = vec![
        (1.0, Op::Arm),
        (1.2, Op::Mode(RoverMode::Loiter)),
        (5.0, Op::SetVehicleParam("SIM_GPS_DISABLE", 1.0)),
    ];
    sc.duration = 20.0;
    let out = sc.run().unwrap();
    assert!(
        out.texts.iter().any(|t| t.2.contains("EKF failsafe")),
        "{:?}",
        out.texts
    );
    assert_eq!(out.last_mode(), Some(HOLD));
    assert!(
        out.saw_text("by autopilot failsafe, not holding") || out.saw_text("but GPS fix lost"),
        "{:?}",
        out.texts
    );
    assert_eq!(out.status.phase, PhaseKind::Idle);
    assert!(out.status.pwm.is_none());
}
