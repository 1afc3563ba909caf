//! A second source of RC overrides fighting holdfast, on the lock-step harness: a
//! ground-station joystick sending as the ground-station sysid (255) with its own component,
//! at 10 Hz, while holdfast holds. holdfast lets go with a STATUSTEXT, leaves the boat in HOLD
//! and does not take it again by itself, whether it hears the joystick (the autopilot forwards
//! MANUAL_CONTROL, and RC_CHANNELS_OVERRIDE for component 0, to every component of the
//! vehicle) or only sees its values in RC_CHANNELS (an override for the autopilot alone is not
//! forwarded).

use holdfast::companion::PhaseKind;
use holdfast::lockstep::{LinkFaults, Op, Scenario, Session};
use holdfast_mav::dialect::{MavMessage, MANUAL_CONTROL_DATA};
use holdfast_mav::{msg, Address, RoverMode};

const JOYSTICK: Address = Address::new(255, 190);

/// Engaged at 8 s, then the joystick sends `m` every 0.1 s from `8 + phase` s for 10 s and
/// stops; run to 25 s. Returns the session and the time the joystick started.
fn fight(m: MavMessage, from: Address, phase: f64) -> (Session, f64) {
    let mut s = Scenario::quiet(3).start_engaged().unwrap();
    let t0 = s.t() + phase;
    for k in 0..100 {
        s.run_until(t0 + k as f64 * 0.1);
        s.op(Op::SendAs(from, Box::new(m.clone())));
    }
    s.run_until(25.0);
    (s, t0)
}

/// What every fight must end in: released with the text, in HOLD, never engaged again.
fn check_let_go(s: &Session, t0: f64, within: f64, who: &str, what: &str) {
    let o = s.outcome();
    let t = o
        .text_time("other RC source")
        .unwrap_or_else(|| panic!("{what}: no release; texts {:?}", o.texts));
    assert!(
        t >= t0 && t - t0 <= within,
        "{what}: released {:.2} s after the joystick started",
        t - t0
    );
    assert!(
        o.saw_text(&format!("other RC source {who}, released, HOLD")),
        "{what}: {:?}",
        o.texts
    );
    assert_eq!(o.status.phase, PhaseKind::Idle, "{what}");
    assert!(!s.overriding(), "{what}");
    assert_eq!(o.last_mode(), Some(RoverMode::Hold.number()), "{what}");
    let releases = o.texts.iter().filter(|x| x.2.contains("released")).count();
    let engages = o.targets.iter().filter(|(tt, _)| *tt > t0).count();
    assert_eq!(
        (releases, engages),
        (1, 0),
        "{what}: one release, no new target"
    );
}

/// The joystick's RC_CHANNELS_OVERRIDE is for the autopilot (1/1): holdfast never hears it
/// and tells from RC_CHANNELS (5 Hz), which shows the override in force when sampled. Ten
/// phases of the joystick against holdfast's 10 Hz steps, on a link with 10 ms latency (a
/// 57600 baud serial link takes about that for a frame; with none, this SITL samples
/// RC_CHANNELS in the very step holdfast's override lands and shows only holdfast's value).
/// Wherever holdfast holds on, the joystick's value was what the autopilot used less than half
/// the time (measured here: holdfast's override replaces it before RC_CHANNELS is sampled);
/// everywhere else holdfast lets go within 1.5 s, at five phases of ten at least. A pushed
/// stick (beyond the deadband) and centred sticks (trim, which the pilot-stick check ignores).
#[test]
fn a_joystick_seen_only_in_rc_channels_is_let_go_of() {
    for (st, th) in [(1650, 1650), (1500, 1500)] {
        fight_in_rc_channels(st, th);
    }
}

fn fight_in_rc_channels(st: u16, th: u16) {
    let m = msg::RcOverride::new(Address::AUTOPILOT)
        .set(1, st)
        .set(3, th)
        .build();
    let mut released = Vec::new();
    for p in 0..10 {
        let phase = p as f64 * 0.01;
        let mut s = Scenario::quiet(3).start_engaged().unwrap();
        s.op(Op::Link(LinkFaults {
            latency_s: 0.01,
            ..Default::default()
        }));
        s.run_until(s.t() + 1.0);
        let t0 = s.t() + phase;
        let (mut joystick_steps, mut steps) = (0, 0);
        for k in 0..100 {
            let next = t0 + k as f64 * 0.1;
            while s.t() + 0.005 < next {
                s.step();
                let (t, a) = (s.t(), &s.h.vehicle.autopilot);
                if t > t0 && s.overriding() {
                    steps += 1;
                    joystick_steps += usize::from((a.rc_input(0, t), a.rc_input(2, t)) == (st, th));
                }
            }
            s.op(Op::SendAs(JOYSTICK, Box::new(m.clone())));
        }
        s.run_until(t0 + 12.0);
        let share = joystick_steps as f64 / steps.max(1) as f64;
        let what = format!(
            "sticks {st}/{th}, phase {phase:.2} (joystick in force {:.0} %)",
            share * 100.0
        );
        if s.outcome().saw_text("other RC source") || share >= 0.5 {
            check_let_go(&s, t0, 1.5, "unknown", &what);
            released.push(phase);
        }
    }
    assert!(released.len() >= 5, "let go at phases {released:?} only");
}

/// MANUAL_CONTROL (QGroundControl's joystick) and an RC_CHANNELS_OVERRIDE for component 0
/// (MAVProxy's): the autopilot forwards both to holdfast, which names the sender at once.
#[test]
fn a_joystick_heard_on_the_link_is_named_and_let_go_of() {
    let manual = MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        target: Address::AUTOPILOT.system,
        y: 0,
        z: 0,
        ..Default::default()
    });
    let rc_any = msg::RcOverride::new(Address::new(1, 0))
        .set(1, 1500)
        .set(3, 1500)
        .build();
    let mavproxy = Address::new(255, 0);
    for (m, from) in [(manual, JOYSTICK), (rc_any, mavproxy)] {
        let (s, t0) = fight(m.clone(), from, 0.05);
        let what = format!("{m:?} from {from}");
        check_let_go(&s, t0, 0.15, &from.to_string(), &what);
    }
}

/// Frames that do not fight holdfast leave it engaged: the joystick releasing (0 and
/// INT16_MAX), another boat's MANUAL_CONTROL, a sysid the autopilot does not obey.
#[test]
fn frames_that_do_not_drive_holdfasts_channels_are_no_rival() {
    let release = msg::RcOverride::new(Address::new(1, 0))
        .release(1)
        .release(3)
        .build();
    let idle = MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        target: 1,
        x: 0,
        y: i16::MAX,
        z: i16::MAX,
        r: 0,
        ..Default::default()
    });
    let other_boat = MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        target: 7,
        ..Default::default()
    });
    let stranger = msg::RcOverride::new(Address::new(1, 0))
        .set(1, 1900)
        .set(3, 1900)
        .build();
    for (m, from) in [
        (release, JOYSTICK),
        (idle, JOYSTICK),
        (other_boat, JOYSTICK),
        (stranger, Address::new(42, 190)),
    ] {
        let (s, _) = fight(m.clone(), from, 0.05);
        let o = s.outcome();
        assert_eq!(o.status.phase, PhaseKind::Engaged, "{m:?}: {:?}", o.texts);
        assert!(!o.saw_text("released"), "{m:?}: {:?}", o.texts);
    }
}
