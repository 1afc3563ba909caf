//! `holdfast identify --run` on the lock-step harness: the guided manoeuvre started by
//! MAV_CMD_USER_2 from the ground station, against truth hulls that differ from the paper's,
//! with the SITL's sensor noise and GPS wander; the fit judged against the truth; and the
//! abort paths (mode change, sticks, stale telemetry) with the release rules of `holdfast run`.

use holdfast::companion::guided::RunEnd;
use holdfast::companion::PhaseKind;
use holdfast::identify::log::DriveLog;
use holdfast::identify::{identify, parse_log};
use holdfast::lockstep::identify::{
    fit_options, guided, identify_cmd, run_guided, run_to_result, ParamErrors, COMPANION,
};
use holdfast::lockstep::{Op, Scenario};
use holdfast_core::model::vessel::VesselParams;
use holdfast_mav::dialect::{MavCmd, MavResult};
use holdfast_mav::{msg, Address, RoverMode};

/// The four hulls through a 300 s run: each completes, says its progress, ends in HOLD
/// without overrides, and gives its [`Run`].
/// One guided run's logs: (hull name, truth, the truth-side log, the recorded log, the SITL's
/// `.bin`).
type Run = (&'static str, VesselParams, DriveLog, DriveLog, DriveLog);

fn four_runs(exact_sensors: bool) -> Vec<Run> {
    holdfast::lockstep::hulls::identify_hulls()
        .into_iter()
        .enumerate()
        .map(|(i, (name, truth))| {
            let mut s = guided(i as u64 + 1, truth, 300.0);
            if exact_sensors {
                s.sitl.sensors = Scenario::quiet(1).sitl.sensors;
                s.sitl.sensors.gps_rate_hz = 10.0;
            }
            let run = run_guided(&s, 340.0).unwrap().expect("a result");
            let (r, out) = (&run.result, &run.outcome);
            assert_eq!(r.end, RunEnd::Complete, "{name}: {:?}", out.texts);
            assert_eq!(
                out.ack(COMPANION, MavCmd::MAV_CMD_USER_2),
                Some(MavResult::MAV_RESULT_ACCEPTED)
            );
            assert!(out.saw_text("identify: started"), "{:?}", out.texts);
            assert!(
                out.saw_text("identify run complete, HOLD"),
                "{:?}",
                out.texts
            );
            let progress = out
                .texts
                .iter()
                .filter(|(_, _, t)| t.starts_with("identify: ") && t.ends_with(')'))
                .count();
            assert!(progress >= 9, "{progress} progress texts: {:?}", out.texts);
            assert_eq!(
                out.last_mode(),
                Some(RoverMode::Hold.number()),
                "left in HOLD"
            );
            assert!(!run.overriding);
            assert!(r.log.samples.len() > 2900, "{}", r.log.samples.len());
            let slew = r.log.params.get("MOT_SLEWRATE");
            assert_eq!(slew, Some(&100.0), "the chain's parameters go with the log");
            let bin = parse_log(&run.bin).expect("the SITL's .bin reads");
            (name, truth, run.truth_log(), run.result.log, bin)
        })
        .collect()
}

/// Which log of a [`Run`] is fitted.
#[derive(Clone, Copy)]
enum Source {
    TruthSide,
    Recorded,
    Bin,
}

fn fit_all(runs: &[Run], source: Source) -> (f64, f64) {
    let opts = fit_options();
    let mut worst = (0.0f64, 0.0f64);
    for (name, truth, truth_side, rec, bin) in runs {
        let log = match source {
            Source::TruthSide => truth_side,
            Source::Recorded => rec,
            Source::Bin => bin,
        };
        let fit = identify(log, &opts).unwrap();
        let e = ParamErrors::of(truth, &fit.vessel);
        eprintln!(
            "{name}: worst {:.1} %, coupling {:.4}\n truth {truth:?}\n fit   {:?}",
            100.0 * e.worst_rel,
            e.coupling,
            fit.vessel
        );
        worst = (worst.0.max(e.worst_rel), worst.1.max(e.coupling));
    }
    eprintln!(
        "worst over the hulls: {:.1} % and {:.4}",
        100.0 * worst.0,
        worst.1
    );
    worst
}

/// Issue 12's acceptance over [`four_runs`]: the fit of the `source` log gives a11 a22 a33 b1
/// b2 b3 within 10 % and a23 a32 within 0.02 on every hull.
fn four_hulls_within_the_issue(exact_sensors: bool, source: Source) {
    let runs = four_runs(exact_sensors);
    let (rel, abs) = fit_all(&runs, source);
    assert!(rel < 0.10 && abs < 0.02, "{rel} {abs}");
}

/// The manoeuvre excites every parameter of eq (7-8): with noise and GPS wander in the loop
/// (the boat steered back on what holdfast measured), the truth side of each run, fitted,
/// gives a11 a22 a33 b1 b2 b3 within 10 % and a23 a32 within 0.02 on all four hulls.
#[test]
fn a_five_minute_run_excites_every_parameter_of_four_hulls() {
    four_hulls_within_the_issue(false, Source::TruthSide);
}

/// What holdfast records is what the hull did: with exact sensors at 10 Hz the recorded log
/// gives the same model as the truth (the yaw rate paired with the position of the same
/// instant, the throttle ramped under MOT_SLEWRATE so the servo follows the PWM recorded).
/// Measured: worst 1.3 %, coupling 0.0015 with the servo PWM the override ends as and the
/// samples after a command change weighted apart (1.1 %, 0.0103 before, 64 s windows and
/// the outputs weighted by their noise; 2.6 %, 0.0120 with 16 s windows; before the windows
/// followed the instability and the command lead became 0.75 intervals: 5.3 %, 0.0183, the
/// heavy hull's).
#[test]
fn the_recorded_log_is_the_truth_with_exact_sensors() {
    four_hulls_within_the_issue(true, Source::Recorded);
}

/// Issue 12's acceptance on the recorded log with the default noise and 0.3 m GPS wander.
/// On this test's four drives (21 Dec): worst 2.1 % and coupling 0.011 (the heavy hull's
/// `a23`). One drive per hull is a sample: over seeds 1-20 of `examples/identify_sweep.rs` 80
/// of 80 drives are within 10 % and 0.02, seeds 21-40 78 of 80. Before the log carried the
/// servo PWM the override ends as (not the one wanted: 1-3 us off, the chain's whole
/// percent of throttle) and the output error
/// weighted the samples after a command change apart: 71 and 74 of 80, the heavy hull 13
/// and 15 of 20, and on this test's heavy drive `a23` 0.033.
#[test]
fn a_five_minute_run_recovers_four_truth_hulls_from_what_holdfast_recorded() {
    four_hulls_within_the_issue(false, Source::Recorded);
}

/// Issue 12's acceptance on the SITL's DataFlash `.bin` of the same runs (GPS, ATT, RCOU at
/// Rover's 10 Hz logging rate, the session from before the run to 3 s after it). On this
/// test's four drives (22 Dec): worst 2.5 % and coupling 0.0107. Over seeds 1-20 of
/// `examples/identify_sweep.rs --bin` 79 of 80 drives are within 10 % and 0.02, seeds 21-40
/// 79 of 80 (74 and 78 before the output error was kept up to 1.6 times the equation
/// error's held-out score, not 1.1: the light hull's judge preferred an equation error 14-41 %
/// off).
#[test]
fn a_five_minute_run_recovers_four_truth_hulls_from_the_sitls_bin() {
    four_hulls_within_the_issue(false, Source::Bin);
}

/// Each abort path lets go as `holdfast run` does (its STATUSTEXT, neutral then 0), ends
/// the run as aborted with that reason and keeps what was recorded.
fn aborted(op: Op, reason: &str, hold_after: bool) {
    aborted_in(
        guided(7, VesselParams::paper(), 120.0),
        op,
        reason,
        hold_after,
    )
}

fn aborted_in(s: Scenario, op: Op, reason: &str, hold_after: bool) {
    let mut s = s.then(20.0, op);
    s.companion.rc.watch_channels = vec![1, 3, 4];
    let run = run_guided(&s, 40.0).unwrap().expect("a result");
    match &run.result.end {
        RunEnd::Aborted(why) => assert!(why.contains(reason), "{why}"),
        e => panic!("{e:?}"),
    }
    let n = run.result.log.samples.len();
    assert!(n > 100, "{n}");
    let out = &run.outcome;
    assert!(out.saw_text("identify: aborted"), "{:?}", out.texts);
    assert!(!run.overriding);
    assert_ne!(out.status.phase, PhaseKind::Engaged);
    if hold_after {
        assert_eq!(out.last_mode(), Some(RoverMode::Hold.number()));
    }
}

#[test]
fn an_operator_mode_change_aborts_the_run() {
    aborted(Op::Mode(RoverMode::Loiter), "operator chose LOITER", false);
}

/// As in `holdfast run`: a watched channel holdfast does not drive (ch4; on ArduPilot the
/// overridden ones echo the override) moving beyond the deadband is the pilot.
#[test]
fn pilot_sticks_abort_the_run() {
    aborted(
        Op::send(
            msg::RcOverride::new(Address::AUTOPILOT)
                .set(4, 1800)
                .build(),
        ),
        "pilot stick input",
        false,
    );
}

#[test]
fn stale_telemetry_aborts_the_run_and_leaves_hold() {
    aborted(
        Op::SetVehicleParam("SIM_TLM_STALL", 3.0),
        "telemetry stale",
        true,
    );
}

#[test]
fn a_gps_loss_aborts_the_run_and_leaves_hold() {
    aborted(Op::SetVehicleParam("SIM_GPS_DISABLE", 1.0), "GPS", true);
}

/// With FS_GCS_ENABLE set, a silent operator's ground station ends the run as it ends a hold.
#[test]
fn a_silent_ground_station_aborts_the_run_and_leaves_hold() {
    let mut s = guided(8, VesselParams::paper(), 120.0);
    s.sitl.autopilot.fs_gcs_enable = 1;
    aborted_in(s, Op::GcsSilent(true), "ground station lost", true);
}

#[test]
fn the_stop_command_ends_the_run_in_hold_and_strangers_are_refused() {
    let stranger = Address::new(42, 190);
    let s = guided(3, VesselParams::paper(), 120.0)
        .then(10.0, Op::SendAs(stranger, Box::new(identify_cmd(0.0))))
        .then(20.0, Op::send(identify_cmd(0.0)));
    let mut sess = s.start().unwrap();
    sess.run_until(15.0);
    assert!(sess.h.companion.identifying(), "a stranger cannot stop it");
    let r = run_to_result(&mut sess, 40.0).expect("a result");
    assert!(matches!(r.end, RunEnd::Aborted(ref w) if w.contains("disengaged by command")));
    sess.run_until(sess.t() + 3.0);
    assert_eq!(sess.outcome().last_mode(), Some(RoverMode::Hold.number()));
}

/// Consent is not enough: disarmed, the run is refused (DENIED, the reason said) and nothing
/// is driven.
#[test]
fn a_disarmed_boat_refuses_the_run() {
    let mut s = guided(5, VesselParams::paper(), 120.0);
    s.script.retain(|(_, op)| *op != Op::Arm);
    let mut sess = s.start().unwrap();
    sess.run_until(6.0);
    let out = sess.outcome();
    assert_eq!(
        out.ack(COMPANION, MavCmd::MAV_CMD_USER_2),
        Some(MavResult::MAV_RESULT_DENIED)
    );
    assert!(out.saw_text("not armed"), "{:?}", out.texts);
    assert!(!sess.h.companion.identifying() && !sess.overriding());
    assert!(sess.h.companion.take_identify_result().is_none());
}
