//! Fuzzing on stable Rust: random and mutated frames, and messages with extreme field values,
//! thrown at the frame reader, at the sans-IO companion while it holds (from the autopilot's
//! address and from strangers, joystick overrides included) and at the SITL vehicle. Asserted: no panic, the companion's
//! outbox stays bounded, and every RC override it sends is within the actuator's PWM range on
//! its channels, 0 (release) or 65535 (leave alone).
//!
//! A fixed-seed short run here (proptest's default seed handling; `PROPTEST_CASES` to change
//! the count); `PROPTEST_CASES=20000 cargo test --release --test fuzz` is the long run.

use holdfast::lockstep::{Scenario, Session};
use holdfast_mav::dialect::*;
use holdfast_mav::{frames, msg, Address};
use mavlink::MavHeader;
use proptest::prelude::*;

fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(f32::MAX),
        Just(-f32::MAX),
        Just(0.0f32),
        -1e6f32..1e6f32,
        any::<f32>(),
    ]
}

/// Messages of the kinds the companion reads, with any field values.
fn any_message() -> impl Strategy<Value = MavMessage> {
    prop_oneof![
        (
            any::<u32>(),
            any::<i32>(),
            any::<i32>(),
            any::<i16>(),
            any::<i16>(),
            any::<u16>()
        )
            .prop_map(|(t, lat, lon, vx, vy, hdg)| {
                MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: t,
                    lat,
                    lon,
                    vx,
                    vy,
                    hdg,
                    ..Default::default()
                })
            }),
        (any::<u32>(), any_f32(), any_f32()).prop_map(|(t, yaw, r)| {
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: t,
                yaw,
                yawspeed: r,
                ..Default::default()
            })
        }),
        (any::<u32>(), any::<u8>(), any::<u8>()).prop_map(|(mode, base, status)| {
            MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: mode,
                mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
                autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                base_mode: MavModeFlag::from_bits_truncate(base),
                system_status: if status % 4 == 0 {
                    MavState::MAV_STATE_CRITICAL
                } else {
                    MavState::MAV_STATE_ACTIVE
                },
                mavlink_version: 3,
            })
        }),
        (any::<u32>(), any::<[u16; 8]>(), any::<u8>()).prop_map(|(t, ch, n)| {
            MavMessage::RC_CHANNELS(RC_CHANNELS_DATA {
                time_boot_ms: t,
                chancount: n,
                chan1_raw: ch[0],
                chan2_raw: ch[1],
                chan3_raw: ch[2],
                chan4_raw: ch[3],
                ..Default::default()
            })
        }),
        (
            any::<u8>(),
            [
                any_f32(),
                any_f32(),
                any_f32(),
                any_f32(),
                any_f32(),
                any_f32(),
                any_f32()
            ]
        )
            .prop_map(|(which, p)| {
                let cmd = [
                    MavCmd::MAV_CMD_DO_REPOSITION,
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    MavCmd::MAV_CMD_DO_SET_MODE,
                ][which as usize % 3];
                msg::command_long(Address::new(1, 191), cmd, p)
            }),
        (any::<i32>(), any::<i32>(), any_f32()).prop_map(|(x, y, yaw)| {
            msg::command_int(
                Address::new(1, 191),
                MavCmd::MAV_CMD_DO_REPOSITION,
                [-1.0, 0.0, 0.0, yaw],
                x,
                y,
                0.0,
            )
        }),
        (0usize..17, any_f32()).prop_map(|(i, v)| {
            let name = holdfast::companion::params::TABLE.defs()[i].name;
            msg::param_set(Address::new(1, 191), name, v)
        }),
        (any::<u8>(), any::<u16>()).prop_map(|(fix, flags)| {
            if fix % 2 == 0 {
                MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                    fix_type: [
                        GpsFixType::GPS_FIX_TYPE_NO_FIX,
                        GpsFixType::GPS_FIX_TYPE_3D_FIX,
                        GpsFixType::GPS_FIX_TYPE_RTK_FIXED,
                    ][fix as usize % 3],
                    ..Default::default()
                })
            } else {
                MavMessage::EKF_STATUS_REPORT(EKF_STATUS_REPORT_DATA {
                    flags: EkfStatusFlags::from_bits_truncate(flags),
                    ..Default::default()
                })
            }
        }),
        (any::<u8>(), any::<u8>(), any::<[u16; 8]>()).prop_map(|(sys, comp, ch)| {
            MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
                target_system: sys % 3,
                target_component: comp % 2,
                chan1_raw: ch[0],
                chan2_raw: ch[1],
                chan3_raw: ch[2],
                chan4_raw: ch[3],
                chan5_raw: ch[4],
                chan6_raw: ch[5],
                chan7_raw: ch[6],
                chan8_raw: ch[7],
                ..Default::default()
            })
        }),
        (any::<u8>(), any::<[i16; 4]>()).prop_map(|(t, a)| {
            MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
                target: t % 3,
                x: a[0],
                y: a[1],
                z: a[2],
                r: a[3],
                ..Default::default()
            })
        }),
        "[ -~]{0,60}".prop_map(|t| {
            MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: MavSeverity::MAV_SEVERITY_WARNING,
                text: t.as_str().into(),
                id: 0,
                chunk_seq: 0,
            })
        }),
    ]
}

fn any_sender() -> impl Strategy<Value = Address> {
    prop_oneof![
        3 => Just(Address::AUTOPILOT),
        1 => Just(Address::GCS),
        1 => (any::<u8>(), any::<u8>()).prop_map(|(s, c)| Address::new(s, c)),
    ]
}

/// 48 cases per test in CI; `PROPTEST_CASES` for a long run.
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(48)
}

fn engaged() -> Session {
    Scenario::quiet(1).with_noise().start_engaged().unwrap()
}

/// Every override holdfast emits: its channels in the PWM range, 0 or 65535; the others 65535.
fn check_overrides(out: &[(Address, MavMessage)], lo: u16, hi: u16) -> Result<(), TestCaseError> {
    prop_assert!(out.len() < 200, "outbox of {}", out.len());
    for (_, m) in out {
        if let MavMessage::RC_CHANNELS_OVERRIDE(r) = m {
            let ch = msg::override_channels(r);
            for (i, v) in ch.iter().enumerate() {
                let ok = if i == 0 || i == 2 {
                    *v == 0 || *v == u16::MAX || (lo..=hi).contains(v)
                } else {
                    *v == u16::MAX
                };
                prop_assert!(ok, "channel {} = {v} in {ch:?}", i + 1);
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    /// Random bytes and mutated valid frames through the frame reader.
    #[test]
    fn the_frame_reader_takes_any_bytes(
        noise in proptest::collection::vec(any::<u8>(), 0..600),
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..8),
        v1 in any::<bool>(),
    ) {
        let h = Address::AUTOPILOT.header(7);
        let m = msg::statustext(MavSeverity::MAV_SEVERITY_INFO, "x", 0).remove(0);
        let version = if v1 { mavlink::MavlinkVersion::V1 } else { mavlink::MavlinkVersion::V2 };
        let mut bytes = frames::encode_versioned(version, h, &m).unwrap();
        for (i, x) in flips {
            let n = bytes.len();
            bytes[i % n] ^= x;
        }
        bytes.extend(noise);
        let _ = frames::decode_datagram(&bytes);
    }

    /// Messages of any content, from the autopilot or from anyone, at a holding companion.
    #[test]
    fn the_companion_holds_its_limits_whatever_it_hears(
        msgs in proptest::collection::vec((any_sender(), any_message()), 1..40),
    ) {
        let mut s = engaged();
        let (lo, hi) = {
            let a = &s.h.companion.config().actuator;
            (a.pwm_min.round() as u16, a.pwm_max.round() as u16)
        };
        for (from, m) in msgs {
            let now = holdfast::companion::WallTime(s.t());
            let h = MavHeader { system_id: from.system as u32, component_id: from.component, sequence: 0 };
            s.h.companion.on_message(now, &h, &m);
            let out = s.h.companion.take_outbox();
            check_overrides(&out, lo, hi)?;
            for _ in 0..3 {
                s.step();
            }
        }
        prop_assert!(s.h.truth().eta.iter().all(|x| x.is_finite()));
    }

    /// The same messages at the SITL's vehicle, from a ground station's link.
    #[test]
    fn the_vehicle_takes_any_message(
        msgs in proptest::collection::vec((any_sender(), any_message()), 1..40),
    ) {
        let mut s = engaged();
        let mut out = Vec::new();
        for (from, m) in msgs {
            let h = MavHeader { system_id: from.system as u32, component_id: from.component, sequence: 0 };
            s.h.vehicle.handle(holdfast::lockstep::harness::GCS_PEER, &h, &m, &mut out);
            prop_assert!(out.len() < 1000);
            out.clear();
            s.step();
        }
        let t = s.h.truth();
        prop_assert!(t.eta.iter().chain(t.nu.iter()).all(|x| x.is_finite()));
    }
}
