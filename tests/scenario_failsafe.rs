//! Giving control back, on the lock-step harness: an operator's mode change, stale telemetry,
//! a silent link, the disengage command and shutdown, pilot stick input. Times are simulated.

use holdfast::companion::PhaseKind;
use holdfast::lockstep::{LinkFaults, Op, Outcome, Scenario, Session, Tamper};
use holdfast_mav::dialect::{MavCmd, MavResult};
use holdfast_mav::{msg, Address, RoverMode};

const PERIOD: f64 = 0.1;
/// The shipped `engage.stale_limit_s`.
fn stale() -> f64 {
    holdfast::companion::CompanionConfig::shipped()
        .unwrap()
        .engage
        .stale_limit_s
}

/// Armed, driven a little, HOLD pressed at 5 s and holdfast engaged for 3 s.
fn engaged(s: Scenario) -> Session {
    s.start_engaged().unwrap()
}

fn overriding(s: &Session) -> bool {
    s.overriding()
}

/// Run until holdfast stops overriding, at most `within` s after `t0`; the time it did.
fn released(s: &mut Session, t0: f64, within: f64) -> f64 {
    s.run_until_cond(t0 + within, |s| !overriding(s))
        .expect("released")
}

/// Run to `t`: holdfast has let go (idle, not overriding) and the last mode commanded is
/// `mode` (its own HOLD is not taken as a press).
fn let_go_in(s: &mut Session, t: f64, mode: RoverMode) -> Outcome {
    s.run_until(t);
    let o = s.outcome();
    assert_eq!(o.last_mode(), Some(mode.number()), "left in {mode}");
    assert_eq!(o.status.phase, PhaseKind::Idle, "{:?}", o.texts);
    assert!(!overriding(s));
    o
}

/// An operator's mode change: holdfast releases its overrides within one control step of
/// seeing the new mode (HEARTBEAT at 10 Hz on its link), takes no step after it and commands
/// no mode itself.
#[test]
fn operator_mode_change_releases_overrides_within_one_step() {
    let mut s = engaged(Scenario::quiet(1));
    let t_change = s.t();
    s.op(Op::Mode(RoverMode::Loiter));
    let t_released = released(&mut s, t_change, 2.0);
    assert!(
        t_released - t_change <= PERIOD + 0.02,
        "released {:.3} s after the change",
        t_released - t_change
    );
    let st = s.h.companion.status().clone();
    assert_eq!(st.phase, PhaseKind::Idle);
    assert!(
        st.last_step_t.unwrap() <= t_change + PERIOD + 0.02,
        "a step after the change"
    );
    // holdfast commanded nothing: the last mode is the operator's.
    let o = let_go_in(&mut s, t_change + 3.0, RoverMode::Loiter);
    assert!(o.saw_text("operator chose LOITER"), "{:?}", o.texts);
}

/// Telemetry stalled by the SITL's fault injection (SIM_TLM_STALL): holdfast stops overriding
/// within the stale limit of the last sample, says so and puts the boat in HOLD, which it does
/// not take as a new press when telemetry resumes.
#[test]
fn telemetry_stall_stops_overriding_within_the_stale_limit() {
    let mut s = engaged(Scenario::quiet(1));
    let t_stall = s.t();
    s.op(Op::SetVehicleParam("SIM_TLM_STALL", 5.0));
    let t_released = released(&mut s, t_stall, 3.0);
    let last_step = s.h.companion.status().last_step_t.unwrap();
    eprintln!(
        "stall: last step {:.3} s, released {:.3} s after the stall was asked for",
        last_step - t_stall,
        t_released - t_stall
    );
    assert!(
        t_released - last_step >= stale() - 0.02,
        "released before the data was stale"
    );
    assert!(
        t_released - last_step <= stale() + 0.03,
        "released {:.3} s after the last sample",
        t_released - last_step
    );
    assert!(t_released - t_stall <= stale() + PERIOD + 0.05);
    let o = let_go_in(&mut s, t_stall + 8.0, RoverMode::Hold);
    assert!(o.saw_text("telemetry stale"), "{:?}", o.texts);
}

/// The link between holdfast and the autopilot goes silent for 5 s (nothing passes either
/// way): holdfast lets go at twice the stale limit (with no HEARTBEAT either, it cannot tell a
/// dead link from its own reader not being scheduled, `staleness::stale_age`); its HOLD cannot get through, so once the link is
/// back it sees MANUAL and commands HOLD again; the boat ends in HOLD with holdfast idle.
#[test]
fn a_silent_link_releases_and_ends_in_hold_once_it_is_back() {
    let mut s = engaged(Scenario::quiet(1));
    let t_down = s.t();
    s.op(Op::Link(LinkFaults {
        down_until: t_down + 5.0,
        ..Default::default()
    }));
    let t_released = released(&mut s, t_down, 3.0);
    assert!(
        t_released - t_down <= 2.0 * stale() + PERIOD + 0.05,
        "{:.3} s",
        t_released - t_down
    );
    s.run_until(t_down + 4.0);
    assert_eq!(
        s.outcome().last_mode(),
        Some(RoverMode::Manual.number()),
        "HOLD cannot pass yet"
    );
    let o = let_go_in(&mut s, t_down + 10.0, RoverMode::Hold);
    // Its STATUSTEXT went out on the dead link: the operator learns it from the mode.
    assert!(!o.saw_text("released"), "{:?}", o.texts);
    // The SITL's overrides lapsed after RC_OVERRIDE_TIME while the link was down.
    assert_eq!(s.h.truth().throttle_pwm, 1500.0, "no thrust in HOLD");
}

/// The disengage command (COMPONENT_ARM_DISARM param1 = 0 to holdfast's component) lets go and
/// leaves the boat in HOLD; param1 = 1 engages at the current pose; a shutdown lets go and
/// leaves the boat in HOLD.
#[test]
fn disengage_command_and_shutdown_leave_the_boat_in_hold() {
    let mut s = engaged(Scenario::quiet(1));
    // holdfast is component 191 of the vehicle (system 1).
    let me = Address::new(1, 191);
    let t0 = s.t();
    s.op(Op::send(msg::command_long(
        me,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [0.0; 7],
    )));
    let o = let_go_in(&mut s, t0 + 2.0, RoverMode::Hold);
    assert_eq!(
        o.ack(me, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert!(o.saw_text("disengaged"));
    let arm = msg::command_long(
        me,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    s.op(Op::send(arm));
    s.run_until(t0 + 4.0);
    let o = s.outcome();
    let from_holdfast: Vec<_> = o.acks.iter().filter(|a| a.1 == me).map(|a| a.3).collect();
    assert_eq!(
        from_holdfast,
        [MavResult::MAV_RESULT_ACCEPTED; 2],
        "{:?}",
        o.acks
    );
    assert_eq!(o.last_mode(), Some(RoverMode::Manual.number()));
    assert!(overriding(&s));
    s.h.shutdown_companion();
    s.run_until(t0 + 6.0);
    let o = s.outcome();
    assert!(o.saw_text("shutting down"));
    assert_eq!(o.last_mode(), Some(RoverMode::Hold.number()));
    assert_eq!(o.status.phase, PhaseKind::Stopped);
}

/// Pilot input: a watched RC channel holdfast does not drive (here ch4) moves beyond the
/// deadband in RC_CHANNELS (5 Hz). holdfast releases and leaves the boat in MANUAL.
#[test]
fn stick_input_releases_and_leaves_manual() {
    let mut sc = Scenario::quiet(1);
    sc.companion.rc.watch_channels = vec![1, 3, 4];
    let mut s = engaged(sc);
    let t0 = s.t();
    s.op(Op::send(
        msg::RcOverride::new(Address::AUTOPILOT)
            .set(4, 1800)
            .build(),
    ));
    let t_released = released(&mut s, t0, 2.0);
    assert!(t_released - t0 <= 0.2 + 0.05, "{:.3} s", t_released - t0);
    let o = let_go_in(&mut s, t0 + 2.0, RoverMode::Manual);
    assert!(o.saw_text("pilot stick input"));
}

/// No spurious releases: 100 seeded HOLDs pressed while coasting at full speed, with the
/// SITL's sensor noise, and 10 more with 30 % of the frames lost each way on the companion's
/// link (and 10 with 100 ms latency): holdfast stays engaged to the end every time. (How well
/// they hold is the benchmark's table, `cargo bench --bench scenarios`.)
#[test]
fn no_spurious_releases_over_seeds_with_noise_loss_and_latency() {
    let full_speed = |seed: u64| {
        let mut s = Scenario::hold_while_coasting(seed)
            .with_noise()
            .with_duration(60.0);
        s.script[2].1 = Op::Drive {
            steering: 1500,
            throttle: 1900,
        };
        s
    };
    let mut runs: Vec<(String, Scenario)> = (1..=100)
        .map(|seed| (format!("seed {seed}"), full_speed(seed)))
        .collect();
    for seed in 1..=10 {
        let lossy = LinkFaults {
            loss: 0.3,
            ..Default::default()
        };
        runs.push((
            format!("30 % loss, seed {seed}"),
            full_speed(seed).then(0.0, Op::Link(lossy)),
        ));
        let slow = LinkFaults {
            latency_s: 0.1,
            ..Default::default()
        };
        runs.push((
            format!("100 ms, seed {seed}"),
            full_speed(seed).then(0.0, Op::Link(slow)),
        ));
    }
    let mut bad = Vec::new();
    for (what, s) in runs {
        let out = s.run().unwrap();
        let released: Vec<_> = out
            .texts
            .iter()
            .filter(|t| t.2.contains("released"))
            .collect();
        if out.status.phase != PhaseKind::Engaged || !released.is_empty() {
            bad.push(format!("{what}: {:?} {released:?}", out.status.phase));
        }
    }
    assert!(
        bad.is_empty(),
        "{} spurious releases:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

/// The GPS is lost during a hold (SIM_GPS_DISABLE): holdfast lets go within a second and the
/// boat ends in HOLD, whatever the autopilot keeps sending.
#[test]
fn gps_loss_releases_within_a_second_and_leaves_hold() {
    let mut s = engaged(Scenario::quiet(1));
    let t_loss = s.t();
    s.op(Op::SetVehicleParam("SIM_GPS_DISABLE", 1.0));
    let t_released = released(&mut s, t_loss, 3.0);
    assert!(
        t_released - t_loss <= 1.0,
        "released {:.2} s after the loss",
        t_released - t_loss
    );
    let_go_in(&mut s, t_loss + 5.0, RoverMode::Hold);
}

/// Every release holds trim on holdfast's channels for `engage.release_neutral_s` (0.5 s),
/// then gives them back (0): the autopilot sees neutral first, so a boat without an RC
/// receiver, which keeps the last override, is left with the thruster stopped.
#[test]
fn a_release_holds_neutral_then_gives_the_channels_back() {
    let mut s = engaged(Scenario::quiet(1));
    let t0 = s.t();
    s.op(Op::Mode(RoverMode::Loiter));
    let t_released = released(&mut s, t0, 2.0);
    s.run_until(t_released + 0.05);
    let ap = &s.h.vehicle.autopilot;
    let t = s.t();
    for ch in [0, 2] {
        assert!(
            ap.has_override(ch, t),
            "channel {} overridden while releasing",
            ch + 1
        );
        assert_eq!(ap.rc_input(ch, t), 1500, "channel {} at trim", ch + 1);
    }
    s.run_until(t_released + 0.4);
    assert!(
        s.h.vehicle.autopilot.has_override(2, s.t()),
        "still neutral at 0.4 s"
    );
    s.run_until(t_released + 0.7);
    let t = s.t();
    for ch in [0, 2] {
        assert!(
            !s.h.vehicle.autopilot.has_override(ch, t),
            "channel {} given back",
            ch + 1
        );
    }
}

/// What the autopilot says turns implausible mid-hold: a 1 km position jump, a frozen
/// `time_boot_ms`, a clock that goes back (a reboot). Each time holdfast lets go within 1 s,
/// commands nothing beyond what the state before it called for, and does not resume.
#[test]
fn jumps_and_broken_clocks_release_within_a_second_and_never_resume() {
    let cases = [
        (
            "position jumped",
            Tamper {
                jump_m: (1000.0, 0.0),
                ..Default::default()
            },
        ),
        (
            "clock frozen",
            Tamper {
                freeze_clock: true,
                ..Default::default()
            },
        ),
        (
            "clock went back",
            Tamper {
                clock_shift_s: -6.0,
                ..Default::default()
            },
        ),
    ];
    for (why, tamper) in cases {
        let mut s = engaged(Scenario::quiet(1));
        let t0 = s.t();
        let before = s.h.companion.status().pwm.unwrap();
        s.op(Op::Tamper(tamper));
        let mut worst = 0u16;
        let t_released = s
            .run_until_cond(t0 + 3.0, |s| {
                if let Some((_, thr)) = s.h.companion.status().pwm {
                    worst = worst.max(thr.abs_diff(1500));
                }
                !overriding(s)
            })
            .unwrap_or_else(|| panic!("{why}: not released"));
        assert!(
            t_released - t0 <= 1.0,
            "{why}: released {:.2} s later",
            t_released - t0
        );
        // The commands while it was deciding stayed near the pre-jump command.
        assert!(
            worst <= before.1.abs_diff(1500) + 100,
            "{why}: throttle {worst} us off trim (before: {before:?})"
        );
        s.run_until(t0 + 8.0);
        let o = s.outcome();
        assert!(o.saw_text(why), "{why}: {:?}", o.texts);
        assert_eq!(o.status.phase, PhaseKind::Idle, "{why}: resumed");
        assert!(!overriding(&s));
    }
}

/// A ground station on the same channel as holdfast (behind a router on one port) asks for
/// the POSITION stream at 2 Hz mid-hold, which resets holdfast's 10 Hz GLOBAL_POSITION_INT
/// (ArduPilot keeps rates per channel): holdfast notices within its 2 s watchdog window, asks
/// again, has its rate back within 3 s, and does not let go.
#[test]
#[allow(deprecated)] // REQUEST_DATA_STREAM: deprecated, but what ground stations send.
fn rates_reset_by_a_ground_station_on_a_shared_channel_are_restored() {
    use holdfast_mav::dialect::{MavDataStream, MavMessage, REQUEST_DATA_STREAM_DATA};
    let mut sc = Scenario::quiet(1);
    sc.sitl.links.shared_channel = true;
    let mut s = engaged(sc);
    let t0 = s.t();
    s.op(Op::send(MavMessage::REQUEST_DATA_STREAM(
        REQUEST_DATA_STREAM_DATA {
            req_message_rate: 2,
            target_system: 1,
            target_component: 1,
            req_stream_id: MavDataStream::MAV_DATA_STREAM_POSITION,
            start_stop: 1,
        },
    )));
    let t_warned = s
        .run_until_cond(t0 + 5.0, |s| s.outcome().saw_text("asking again"))
        .expect("the watchdog noticed");
    assert!(t_warned - t0 <= 3.0, "noticed {:.2} s later", t_warned - t0);
    // Back at 10 Hz: count GLOBAL_POSITION_INT steps over a second, from the controller's
    // steps (one per fresh sample pair, 10 Hz).
    s.run_until(t0 + 3.0);
    let steps0 = s.h.companion.status().steps;
    s.run_until(t0 + 4.0);
    let steps = s.h.companion.status().steps - steps0;
    assert!(steps >= 9, "{steps} steps in the second after");
    s.run_until(t0 + 10.0);
    let o = s.outcome();
    assert_eq!(o.status.phase, PhaseKind::Engaged, "{:?}", o.texts);
    assert!(
        !o.texts.iter().any(|t| t.2.contains("released")),
        "{:?}",
        o.texts
    );
}

/// DO_REPOSITION 150 m away is refused (engage.max_reposition_m, 100 m) and the boat stays
/// where it is; 50 m is taken.
#[test]
fn a_reposition_beyond_the_bound_is_denied() {
    let mut s = engaged(Scenario::quiet(1));
    let target0 = s.h.target().unwrap();
    let t0 = s.t();
    s.op(Op::RepositionBy {
        north: 150.0,
        east: 0.0,
        yaw_deg: 0.0,
    });
    s.run_until(t0 + 1.0);
    let o = s.outcome();
    let me = s.h.companion.address();
    assert_eq!(
        o.ack(me, MavCmd::MAV_CMD_DO_REPOSITION),
        Some(MavResult::MAV_RESULT_DENIED)
    );
    assert!(o.saw_text("reposition 150 m away refused"), "{:?}", o.texts);
    assert_eq!(s.h.target().unwrap(), target0, "target unchanged");
    s.op(Op::RepositionBy {
        north: 50.0,
        east: 0.0,
        yaw_deg: 0.0,
    });
    s.run_until(t0 + 2.0);
    let o = s.outcome();
    assert_eq!(
        o.ack(me, MavCmd::MAV_CMD_DO_REPOSITION),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let t = s.h.target().unwrap();
    assert!(
        ((t.y - target0.y) - 50.0).abs() < 2.0,
        "{t:?} vs {target0:?}"
    );
}
