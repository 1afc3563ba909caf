//! The SITL over real loopback sockets, in-process: a ground station (sysid 255) checks the
//! ArduPilot behaviour. Assertions are on simulated time (time_boot_ms), never wall time.

#![allow(deprecated)] // SET_MODE and REQUEST_DATA_STREAM are tested on purpose.

mod common;

use common::*;
use holdfast_mav::RoverMode;
use mavlink::dialects::ardupilotmega::*;
use mavlink::MavlinkVersion;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heartbeat_is_rover_boat_and_arming_sets_the_flag() {
    let sitl = spawn(quiet_config(20.0)).await;
    let mut g = tcp_as(&sitl, 255, 190).await;
    let hb = g.wait_heartbeat().await.unwrap();
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_SURFACE_BOAT);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
    assert_eq!(hb.custom_mode, 0, "boots in MANUAL");
    assert_eq!(
        hb.base_mode.bits(),
        1 | 64,
        "custom + manual input, disarmed"
    );
    assert_eq!(hb.system_status, MavState::MAV_STATE_ACTIVE);
    g.arm_accepted().await.unwrap();
    g.drain();
    let hb = g.wait_heartbeat().await.unwrap();
    let hb = if hb.base_mode.bits() & 128 == 0 {
        g.wait_heartbeat().await.unwrap()
    } else {
        hb
    };
    assert_eq!(hb.base_mode.bits(), 1 | 64 | 128);
    accepted(g.set_mode(RoverMode::Hold).await.unwrap());
    g.drain();
    let mut hb = g.wait_heartbeat().await.unwrap();
    if hb.custom_mode != 4 {
        hb = g.wait_heartbeat().await.unwrap();
    }
    assert_eq!((hb.custom_mode, hb.base_mode.bits()), (4, 1 | 128));
    assert_eq!(hb.system_status, MavState::MAV_STATE_STANDBY);
    accepted(g.arm(false).await.unwrap());
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mode_refusals_and_unsupported_commands() {
    let (sitl, mut g) = quiet_with_gcs(20.0).await;
    assert_eq!(
        g.set_mode(RoverMode::Auto).await.unwrap(),
        MavResult::MAV_RESULT_FAILED,
        "AUTO not implemented"
    );
    assert_eq!(
        g.set_mode(RoverMode::Steering).await.unwrap(),
        MavResult::MAV_RESULT_FAILED,
        "STEERING not implemented"
    );
    let r = g
        .command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [0.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
        .unwrap();
    assert_eq!(r, MavResult::MAV_RESULT_DENIED, "no custom-mode flag");
    for m in [
        RoverMode::Manual,
        RoverMode::Hold,
        RoverMode::Loiter,
        RoverMode::Guided,
    ] {
        assert_eq!(
            g.set_mode(m).await.unwrap(),
            MavResult::MAV_RESULT_ACCEPTED,
            "mode {m}"
        );
    }
    let r = g
        .command(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7])
        .await
        .unwrap();
    assert_eq!(r, MavResult::MAV_RESULT_UNSUPPORTED);
    // COMMAND_INT is acknowledged too.
    g.send(&MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: 1.0,
        param2: 4.0,
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }))
    .await
    .unwrap();
    accepted(g.ack(MavCmd::MAV_CMD_DO_SET_MODE).await.unwrap());
    // Deprecated SET_MODE still works (no ACK).
    g.send(&MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: 0,
        target_system: 1,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    }))
    .await
    .unwrap();
    g.recv_match(
        "HEARTBEAT in MANUAL",
        |_, m| matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == 0),
    )
    .await
    .unwrap();
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn manual_override_moves_the_boat_and_hold_stops_it() {
    let mut c = quiet_config(20.0);
    // Never lapse here, so a slow test client cannot make the override drop out.
    c.autopilot.rc_override_time = -1.0;
    let sitl = spawn(c).await;
    let mut g = gcs(&sitl).await;
    rate_ok(&mut g, GLOBAL_POSITION_INT_DATA::ID, 10.0).await;
    rate_ok(&mut g, SERVO_OUTPUT_RAW_DATA::ID, 10.0).await;
    g.arm_accepted().await.unwrap();
    accepted(g.set_mode(RoverMode::Manual).await.unwrap());
    let p0 = g.position().await.unwrap();
    g.send(&rc(1500, 1900)).await.unwrap();
    let s = servo_until(&mut g, "servo3 at 1900", |s| s.servo3_raw == 1900).await;
    assert_eq!(s.servo1_raw, 1500);
    // Drive north (initial heading) until 5 m away.
    let p1 = loop {
        let p = g.position().await.unwrap();
        if ne_between(&p0, &p).0 > 5.0 {
            break p;
        }
        assert!(
            p.time_boot_ms < p0.time_boot_ms + 60_000,
            "boat did not move"
        );
    };
    let (_, de) = ne_between(&p0, &p1);
    assert!(de.abs() < 0.5, "straight north: {de}");
    assert!(p1.vx > 50, "moving north at {} cm/s", p1.vx);
    // HOLD: thrust stops and overrides are ignored.
    accepted(g.set_mode(RoverMode::Hold).await.unwrap());
    g.send(&rc(1900, 1900)).await.unwrap();
    let t_hold = g.sim_ms;
    loop {
        let s = g.servo().await.unwrap();
        g.send(&rc(1900, 1900)).await.unwrap();
        // MOT_SLEWRATE 100 %/s: full throttle ramps to zero in 1 s, in HOLD as in any mode.
        if s.time_usec / 1000 > t_hold + 1100 {
            assert_eq!(
                (s.servo1_raw, s.servo3_raw),
                (1500, 1500),
                "HOLD ignores overrides"
            );
        }
        if s.time_usec / 1000 > t_hold + 3000 {
            break;
        }
    }
    // Coasting to a stop: speed decays (measured from a sample taken with the thrust already
    // off: the boat still accelerated between p1 and the HOLD, by a wall-clock-dependent time).
    let pa = g.position().await.unwrap();
    let pb = loop {
        let p = g.position().await.unwrap();
        if p.time_boot_ms >= pa.time_boot_ms + 2000 {
            break p;
        }
    };
    assert!(pa.vx > 20, "still coasting at {} cm/s", pa.vx);
    assert!(
        (pb.vx as f64) < pa.vx as f64 * 0.9,
        "{} vs {}",
        pb.vx,
        pa.vx
    );
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn overrides_lapse_after_rc_override_time_and_respect_sysid() {
    // The override rules, seen through a pass-through output chain (no RC dead zone, no
    // throttle slew): the chain itself is tested in vehicle.rs and output.rs.
    let mut c = quiet_config(20.0);
    c.output.rc1_dz = 0;
    c.output.rc3_dz = 0;
    c.output.mot_slewrate = 0.0;
    let sitl = spawn(c).await;
    let mut g = gcs(&sitl).await;
    rate_ok(&mut g, SERVO_OUTPUT_RAW_DATA::ID, 20.0).await;
    g.arm_accepted().await.unwrap();
    // A companion with another sysid is not the GCS: ignored.
    let mut other = tcp_as(&sitl, 42, 191).await;
    other.send(&rc(1500, 1700)).await.unwrap();
    // The GCS sends one override and stops.
    g.send(&rc(1600, 1800)).await.unwrap();
    let s = servo_until(&mut g, "servo3 1800", |s| s.servo3_raw == 1800).await;
    let t_on = s.time_usec / 1000;
    assert_eq!(s.servo1_raw, 1600);
    let s = servo_until(&mut g, "servo3 back to 1500", |s| s.servo3_raw == 1500).await;
    let t_off = s.time_usec / 1000;
    // Sent at or before t_on; lapses 3 s after it was received (20 Hz samples: +-50 ms).
    let lapse = t_off - t_on;
    assert!(
        (2900..=3200).contains(&lapse),
        "override lapsed after {lapse} ms"
    );
    assert_eq!(s.servo1_raw, 1500);
    // Never the other sysid's 1700.
    g.drain();
    for _ in 0..10 {
        assert_eq!(g.servo().await.unwrap().servo3_raw, 1500);
    }
    // MANUAL_CONTROL works likewise (z = 500 -> 1700).
    g.send(&MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        x: 0,
        y: 0,
        z: 500,
        r: 0,
        target: 1,
        ..Default::default()
    }))
    .await
    .unwrap();
    g.recv_match(
        "servo3 1700 from MANUAL_CONTROL",
        |_, m| matches!(m, MavMessage::SERVO_OUTPUT_RAW(s) if s.servo3_raw == 1700),
    )
    .await
    .unwrap();
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_rates_change_on_request() {
    let sitl = spawn(quiet_config(20.0)).await;
    let mut g = udp_as(&sitl, 255, 190).await;
    // A UDP server answers once a peer has spoken.
    g.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        ..Default::default()
    }))
    .await
    .unwrap();
    g.wait_heartbeat().await.unwrap();
    rate_ok(&mut g, ATTITUDE_DATA::ID, 10.0).await;
    g.drain();
    let n = count_in(&mut g, ATTITUDE_DATA::ID, 3000).await;
    assert!((29..=31).contains(&n), "10 Hz for 3 s gave {n}");
    // REQUEST_DATA_STREAM EXTRA1 (ATTITUDE) at 2 Hz.
    g.send(&MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
        req_message_rate: 2,
        target_system: 1,
        target_component: 1,
        req_stream_id: MavDataStream::MAV_DATA_STREAM_EXTRA1,
        start_stop: 1,
    }))
    .await
    .unwrap();
    // Let the change take effect, then count.
    g.attitude().await.unwrap();
    g.attitude().await.unwrap();
    let n = count_in(&mut g, ATTITUDE_DATA::ID, 5000).await;
    assert!((9..=11).contains(&n), "2 Hz for 5 s gave {n}");
    // Stop it; REQUEST_MESSAGE still answers once.
    accepted(
        g.command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [30.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
        .unwrap(),
    );
    accepted(
        g.command(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
        .unwrap(),
    );
    g.recv_match("HOME_POSITION", |_, m| {
        matches!(m, MavMessage::HOME_POSITION(_))
    })
    .await
    .unwrap();
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [9999.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        )
        .await
        .unwrap(),
        MavResult::MAV_RESULT_FAILED
    );
    g.drain();
    let mut att = 0;
    let mut hb = 0;
    while hb < 4 {
        match g.recv_match("messages", |_, _| true).await.unwrap() {
            MavMessage::ATTITUDE(_) => att += 1,
            MavMessage::HEARTBEAT(_) => hb += 1,
            _ => {}
        }
    }
    assert!(att <= 1, "ATTITUDE stopped, got {att}");
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn parameters_list_read_and_set() {
    let (sitl, mut g) = quiet_with_gcs(20.0).await;
    g.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    }))
    .await
    .unwrap();
    let mut seen = std::collections::BTreeMap::new();
    let mut total = usize::MAX;
    while seen.len() < total {
        if let MavMessage::PARAM_VALUE(p) = g
            .recv_match("PARAM_VALUE", |_, m| {
                matches!(m, MavMessage::PARAM_VALUE(_))
            })
            .await
            .unwrap()
        {
            total = p.param_count as usize;
            seen.insert(
                p.param_index,
                (p.param_id.to_str().unwrap().to_string(), p.param_value),
            );
        }
    }
    let names: Vec<&str> = seen.values().map(|(n, _)| n.as_str()).collect();
    for n in [
        "RC_OVERRIDE_TIME",
        "SYSID_MYGCS",
        "LOIT_RADIUS",
        "LOIT_TYPE",
        "WP_SPEED",
        "SIM_TLM_STALL",
    ] {
        assert!(names.contains(&n), "{n} missing from {names:?}");
    }
    let set = |g: &mut Gcs, name: &str, v: f32| {
        let m = MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        g.encode(&m).unwrap()
    };
    let b = set(&mut g, "LOIT_RADIUS", 3.5);
    g.send_raw(&b).await.unwrap();
    g.recv_match("LOIT_RADIUS = 3.5", |_, m| {
        matches!(m, MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("LOIT_RADIUS") && p.param_value == 3.5)
    })
    .await.unwrap();
    // Out of range and NaN are refused: the current value comes back.
    let b = set(&mut g, "LOIT_TYPE", 7.0);
    g.send_raw(&b).await.unwrap();
    g.recv_match("LOIT_TYPE unchanged", |_, m| {
        matches!(m, MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("LOIT_TYPE") && p.param_value == 0.0)
    })
    .await.unwrap();
    let b = set(&mut g, "WP_SPEED", f32::NAN);
    g.send_raw(&b).await.unwrap();
    g.recv_match("WP_SPEED unchanged", |_, m| {
        matches!(m, MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("WP_SPEED") && p.param_value == 2.0)
    })
    .await.unwrap();
    g.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 1,
        param_id: "SYSID_MYGCS".into(),
    }))
    .await
    .unwrap();
    g.recv_match("SYSID_MYGCS", |_, m| {
        matches!(m, MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("SYSID_MYGCS") && p.param_value == 255.0)
    })
    .await.unwrap();
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_packets_neither_crash_nor_move_the_boat() {
    let (sitl, mut g) = quiet_with_gcs(20.0).await;
    rate_ok(&mut g, GLOBAL_POSITION_INT_DATA::ID, 10.0).await;
    g.arm_accepted().await.unwrap();
    let p0 = g.position().await.unwrap();
    // Random bytes, including stray start markers, on TCP and UDP.
    let mut x: u64 = 0x1234_5678;
    let mut junk = Vec::new();
    for i in 0..20_000 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        junk.push(if i % 97 == 0 {
            0xFD
        } else if i % 89 == 0 {
            0xFE
        } else {
            x as u8
        });
    }
    g.send_raw(&junk).await.unwrap();
    // A stray start marker near the end may open a frame that swallows what follows until
    // its length is reached and its CRC fails; fill it, as a GCS's retries would.
    g.send_raw(&[0u8; 600]).await.unwrap();
    let mut u = udp_as(&sitl, 255, 190).await;
    for chunk in junk.chunks(300) {
        u.send_raw(chunk).await.unwrap();
    }
    // NaN and nonsense in commands.
    let nan = [f32::NAN; 7];
    assert_eq!(
        g.command(MavCmd::MAV_CMD_DO_SET_MODE, nan).await.unwrap(),
        MavResult::MAV_RESULT_DENIED
    );
    assert_eq!(
        g.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, nan)
            .await
            .unwrap(),
        MavResult::MAV_RESULT_UNSUPPORTED
    );
    assert_eq!(
        g.command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, nan)
            .await
            .unwrap(),
        MavResult::MAV_RESULT_FAILED
    );
    assert_eq!(
        g.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, nan)
            .await
            .unwrap(),
        MavResult::MAV_RESULT_FAILED
    );
    let inf = [f32::INFINITY, -1e30, 1e30, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(
        g.command(MavCmd::MAV_CMD_DO_SET_MODE, inf).await.unwrap(),
        MavResult::MAV_RESULT_DENIED
    );
    assert_eq!(
        g.set_mode_number(1_000_000).await.unwrap(),
        MavResult::MAV_RESULT_FAILED
    );
    // Wrong target: ignored (no ACK, no effect).
    let mut m = msg::command_long(
        Address::AUTOPILOT,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    if let MavMessage::COMMAND_LONG(c) = &mut m {
        c.target_system = 7;
    }
    g.send(&m).await.unwrap();
    // Out-of-range overrides in MANUAL are clamped, and with throttle at trim nothing moves:
    // steering 3000 alone must not move the boat.
    let mut o = rc(3000, u16::MAX);
    if let MavMessage::RC_CHANNELS_OVERRIDE(r) = &mut o {
        r.target_system = 1;
    }
    g.send(&o).await.unwrap();
    let hb = g.wait_heartbeat().await.unwrap();
    assert_eq!(
        hb.custom_mode, 0,
        "still MANUAL: the wrong-target command was ignored"
    );
    assert!(hb.base_mode.bits() & 128 != 0, "still armed");
    // Several seconds later the boat is where it was.
    let t0 = g.sim_ms;
    let p = loop {
        let p = g.position().await.unwrap();
        if p.time_boot_ms > t0 + 5000 {
            break p;
        }
    };
    let (dn, de) = ne_between(&p0, &p);
    assert!(dn.hypot(de) < 0.05, "boat moved {dn} {de}");
    // And the SITL still answers.
    accepted(g.set_mode(RoverMode::Hold).await.unwrap());
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn routes_between_links_and_accepts_mavlink1() {
    let sitl = spawn(quiet_config(20.0)).await;
    let addr = sitl.tcp_addr().unwrap();
    let mut gcs = Gcs::tcp(addr, Address::new(255, 190)).await.unwrap();
    let mut companion = Gcs::tcp(addr, Address::new(1, 191)).await.unwrap();
    let mut udp_gcs = udp_as(&sitl, 254, 190).await;
    udp_gcs.version = MavlinkVersion::V1;
    gcs.wait_heartbeat().await.unwrap();
    companion.wait_heartbeat().await.unwrap();
    // MAVLink 1 from the UDP GCS is understood (and registers the peer).
    accepted(udp_gcs.set_rate(ATTITUDE_DATA::ID, 5.0).await.unwrap());
    // The companion's HEARTBEAT and STATUSTEXT reach both ground stations.
    for _ in 0..3 {
        companion
            .send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                ..Default::default()
            }))
            .await
            .unwrap();
        companion
            .send(&MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: MavSeverity::MAV_SEVERITY_INFO,
                text: "holdfast: ready".into(),
                ..Default::default()
            }))
            .await
            .unwrap();
    }
    for g in [&mut gcs, &mut udp_gcs] {
        g.recv_match("companion HEARTBEAT", |h, m| {
            h.system_id == 1 && h.component_id == 191 && matches!(m, MavMessage::HEARTBEAT(_))
        })
        .await
        .unwrap();
        g.recv_match("companion STATUSTEXT", |h, m| {
            h.component_id == 191 && matches!(m, MavMessage::STATUSTEXT(_))
        })
        .await
        .unwrap();
    }
    // A command from the GCS to the companion's component is forwarded, not executed here.
    let mut m = msg::command_long(
        Address::AUTOPILOT,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    if let MavMessage::COMMAND_LONG(c) = &mut m {
        c.target_component = 191;
    }
    gcs.send(&m).await.unwrap();
    companion
        .recv_match("forwarded COMMAND_LONG", |h, m| {
            h.system_id == 255 && matches!(m, MavMessage::COMMAND_LONG(_))
        })
        .await
        .unwrap();
    gcs.drain();
    let hb = gcs.wait_heartbeat().await.unwrap();
    assert_eq!(hb.custom_mode, 0, "not executed by the autopilot");
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn loiter_holds_near_the_stopping_point_against_a_current() {
    let mut c = quiet_config(50.0);
    c.environment.force_n = 8.0;
    c.environment.from_deg = 90.0; // pushes west
    let sitl = spawn(c).await;
    let mut g = gcs(&sitl).await;
    rate_ok(&mut g, GLOBAL_POSITION_INT_DATA::ID, 5.0).await;
    g.arm_accepted().await.unwrap();
    let p0 = g.position().await.unwrap();
    accepted(g.set_mode(RoverMode::Loiter).await.unwrap());
    // After 120 s of simulated time the boat is within a few metres of where it started.
    let mut worst_late = 0.0f64;
    loop {
        let p = g.position().await.unwrap();
        let (dn, de) = ne_between(&p0, &p);
        if p.time_boot_ms > p0.time_boot_ms + 60_000 {
            worst_late = worst_late.max(dn.hypot(de));
        }
        if p.time_boot_ms > p0.time_boot_ms + 120_000 {
            break;
        }
    }
    assert!(worst_late < 6.0, "loiter drifted {worst_late} m");
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_command_id_is_answered_unsupported() {
    use mavlink::Message;
    let sitl = spawn(quiet_config(20.0)).await;
    let s = tokio::net::TcpStream::connect(sitl.tcp_addr().unwrap())
        .await
        .unwrap();
    let (rd, mut wr) = s.into_split();
    // A COMMAND_LONG with command id 65000, which MavCmd cannot represent.
    let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    let mut b = frames::encode(Address::GCS.header(0), &msg).unwrap();
    let len = b[1] as usize;
    b[10 + 28..10 + 30].copy_from_slice(&65000u16.to_le_bytes());
    let crc = mavlink::calculate_crc(
        &b[1..10 + len],
        MavMessage::extra_crc(COMMAND_LONG_DATA::ID),
    );
    b[10 + len..12 + len].copy_from_slice(&crc.to_le_bytes());
    tokio::io::AsyncWriteExt::write_all(&mut wr, &b)
        .await
        .unwrap();
    let mut r = mavlink::AsyncMavlinkReader::new(rd);
    let found = tokio::time::timeout(WALL_TIMEOUT, async {
        loop {
            let raw = r.read_any_raw_message::<MavMessage>().await.unwrap();
            if raw.message_id() == COMMAND_ACK_DATA::ID {
                let p = raw.payload();
                let g = |i: usize| p.get(i).copied().unwrap_or(0);
                break (u16::from_le_bytes([g(0), g(1)]), g(2), g(8), g(9));
            }
        }
    })
    .await
    .expect("COMMAND_ACK for the unknown command");
    assert_eq!(
        found,
        (65000, MavResult::MAV_RESULT_UNSUPPORTED as u8, 255, 190)
    );
    sitl.shutdown().await;
}

/// CRC-valid frames with random payloads for every message id of the dialect: whatever they
/// decode to, the SITL keeps serving a well-behaved client.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn random_crc_valid_frames_do_not_crash() {
    use mavlink::Message;
    let sitl = spawn(quiet_config(20.0)).await;
    let mut clean = gcs(&sitl).await;
    let mut fuzz = tcp_as(&sitl, 77, 1).await;
    let mut udp = udp_as(&sitl, 78, 1).await;
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut rnd = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut seq = 0u8;
    for round in 0..4 {
        let mut bytes = Vec::new();
        for id in 0u32..400 {
            // A CRC-valid SETUP_SIGNING sets a random key, as it would on ArduPilot, and
            // locks the clean ground station out: not fuzzed here (see docs/sitl.md, Signing).
            if MavMessage::default_message_from_id(id).is_none()
                || id == mavlink::dialects::ardupilotmega::SETUP_SIGNING_DATA::ID
            {
                continue;
            }
            let len = (rnd() % 256) as usize;
            let mut f = vec![
                0xFD,
                len as u8,
                0,
                0,
                seq,
                77,
                1,
                id as u8,
                (id >> 8) as u8,
                (id >> 16) as u8,
            ];
            seq = seq.wrapping_add(1);
            f.extend((0..len).map(|_| rnd() as u8));
            // Point most of them at us.
            if len > 1 && round % 2 == 0 {
                f[10] = 1;
            }
            let crc = mavlink::calculate_crc(&f[1..], MavMessage::extra_crc(id));
            f.extend_from_slice(&crc.to_le_bytes());
            bytes.extend_from_slice(&f);
            if round == 3 {
                udp.send_raw(&f).await.unwrap();
            }
        }
        fuzz.send_raw(&bytes).await.unwrap();
    }
    // Still alive and answering the clean ground station.
    clean.drain();
    clean.wait_heartbeat().await.unwrap();
    accepted(clean.set_mode(RoverMode::Hold).await.unwrap());
    accepted(clean.set_mode(RoverMode::Manual).await.unwrap());
    sitl.shutdown().await;
}
