//! Who may command holdfast, on the lock-step harness: a node with system id 42 on the
//! ground station's link is refused everything (hold here, DO_REPOSITION, disengage,
//! PARAM_SET) and the boat does not move; the configured ground station (255) is obeyed.

use holdfast::companion::PhaseKind;
use holdfast::lockstep::{Op, Scenario};
use holdfast_mav::dialect::{MavCmd, MavResult};
use holdfast_mav::{msg, Address, RoverMode};

const STRANGER: Address = Address::new(42, 190);

#[test]
fn a_stranger_is_refused_and_the_boat_does_not_move() {
    let me = Address::new(1, 191);
    let mut sc = Scenario::quiet(1);
    sc.sitl.autopilot.initial_mode = RoverMode::Hold.number();
    sc.script = vec![(1.0, Op::Arm)];
    let mut s = sc.start().unwrap();
    s.run_until(5.0);
    let start = s.h.truth().eta;
    let arm = msg::command_long(
        me,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    s.op(Op::SendAs(STRANGER, Box::new(arm.clone())));
    s.run_until(6.0);
    let t = s.h.truth();
    let (lat, lon, _) = s.h.geo_at(t.north() + 10.0, t.east()).to_e7();
    let repo = msg::command_int(
        me,
        MavCmd::MAV_CMD_DO_REPOSITION,
        [-1.0, 0.0, 0.0, 0.0],
        lat,
        lon,
        0.0,
    );
    s.op(Op::SendAs(STRANGER, Box::new(repo)));
    s.run_until(7.0);
    s.op(Op::SendAs(
        STRANGER,
        Box::new(msg::param_set(me, "HF_T_V", 9.0)),
    ));
    s.run_until(20.0);
    let o = s.outcome();
    assert_eq!(o.status.phase, PhaseKind::Idle, "{:?}", o.texts);
    let moved = (s.h.truth().eta - start).fixed_rows::<2>(0).norm();
    assert!(moved < 0.05, "the boat moved {moved:.2} m");
    assert_eq!(o.last_mode(), Some(RoverMode::Hold.number()));
    let refusals = o
        .texts
        .iter()
        .filter(|t| t.2.contains("from 42/190 refused"))
        .count();
    assert_eq!(refusals, 3, "{:?}", o.texts);
    let shipped = holdfast::companion::CompanionConfig::shipped().unwrap();
    assert_eq!(
        s.h.companion.controller().config().mcc.t_v,
        shipped.controller.mcc.t_v,
        "HF_T_V unchanged"
    );
    // The configured ground station is obeyed.
    s.op(Op::send(arm));
    s.run_until(22.0);
    assert_eq!(
        s.outcome().ack(me, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_ne!(s.h.companion.status().phase, PhaseKind::Idle);
}

#[test]
fn a_stranger_cannot_disengage_or_retune_a_hold() {
    let mut s = Scenario::quiet(1).start_engaged().unwrap();
    let me = s.h.companion.address();
    let t0 = s.t();
    let off = msg::command_long(me, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]);
    s.op(Op::SendAs(STRANGER, Box::new(off)));
    s.op(Op::SendAs(
        STRANGER,
        Box::new(msg::param_set(me, "HF_STALE_S", 10.0)),
    ));
    s.run_until(t0 + 3.0);
    assert_eq!(s.h.companion.status().phase, PhaseKind::Engaged);
    assert!(s.overriding());
    let o = s.outcome();
    assert!(o.saw_text("PARAM_SET from 42/190 refused"), "{:?}", o.texts);
    let shipped = holdfast::companion::CompanionConfig::shipped().unwrap();
    assert_eq!(
        s.h.companion.tunables().stale_limit_s,
        shipped.engage.stale_limit_s,
        "HF_STALE_S kept"
    );
}
