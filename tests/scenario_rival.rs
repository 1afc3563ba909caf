//! A second source of RC overrides fighting holdfast, on the lock-step harness: a
//! ground-station joystick sending as the ground-station sysid (255) with its own component,
//! at 10 Hz, while holdfast holds. holdfast lets go with a STATUSTEXT, leaves the boat in HOLD
//! and does not take it again by itself. Here holdfast hears the joystick: the autopilot
//! forwards MANUAL_CONTROL, and RC_CHANNELS_OVERRIDE for component 0, to every component of
//! the vehicle. (An override for the autopilot alone is not forwarded; holdfast can then only
//! see it in RC_CHANNELS, `companion::rival`'s unit tests. In this SITL the RC_CHANNELS
//! sample is taken in the step holdfast's override lands, so it always shows holdfast's
//! value: a joystick addressed to 1/1 is not seen there.)

use holdfast::companion::PhaseKind;
use holdfast::lockstep::{Op, Scenario, Session};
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
