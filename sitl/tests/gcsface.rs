//! The ground-station face: rates per channel (and the shared channel), what a ground station
//! asks at connect (AUTOPILOT_VERSION, missions, TIMESYNC), bounded link structures, and
//! SIGTERM on the binary.

#![allow(deprecated)]

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use mavlink::dialects::ardupilotmega::*;

fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        ..Default::default()
    })
}

async fn count(g: &mut Gcs, kind: MavMissionType) -> u16 {
    g.send(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: kind,
        },
    ))
    .await
    .unwrap();
    match g
        .recv_match("MISSION_COUNT", |_, m| {
            matches!(m, MavMessage::MISSION_COUNT(_))
        })
        .await
        .unwrap()
    {
        MavMessage::MISSION_COUNT(c) => c.count,
        _ => unreachable!(),
    }
}

fn rds(hz: u16) -> MavMessage {
    MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
        req_message_rate: hz,
        target_system: 1,
        target_component: 1,
        req_stream_id: MavDataStream::MAV_DATA_STREAM_POSITION,
        start_stop: 1,
    })
}

/// Acceptance: on a shared channel a second client's REQUEST_DATA_STREAM changes the
/// GLOBAL_POSITION_INT rate the first one asked for; on separate channels it does not.
#[tokio::test]
async fn shared_channel_rates_are_the_channels() {
    for shared in [true, false] {
        let mut c = quiet_config(20.0);
        c.links.shared_channel = shared;
        let sitl = spawn(c).await;
        let addr = sitl.tcp_addr().unwrap();
        let mut a = Gcs::tcp(addr, Address::new(1, 191)).await.unwrap();
        let mut b = Gcs::tcp(addr, Address::new(255, 190)).await.unwrap();
        a.wait_heartbeat().await.unwrap();
        b.wait_heartbeat().await.unwrap();
        accepted(
            a.set_rate(GLOBAL_POSITION_INT_DATA::ID, 10.0)
                .await
                .unwrap(),
        );
        a.drain();
        let n = count_in(&mut a, GLOBAL_POSITION_INT_DATA::ID, 2000).await;
        assert!((18..=21).contains(&n), "10 Hz asked: {n} in 2 s");
        b.send(&rds(2)).await.unwrap();
        // Let the request land, then count.
        let _ = a.position().await.unwrap();
        let _ = a.position().await.unwrap();
        let n = count_in(&mut a, GLOBAL_POSITION_INT_DATA::ID, 4000).await;
        if shared {
            assert!(
                (7..=9).contains(&n),
                "shared: B's 2 Hz applies to A: {n} in 4 s"
            );
            assert_eq!(sitl.link_stats().channels, 1);
        } else {
            assert!(
                (38..=41).contains(&n),
                "own channel keeps 10 Hz: {n} in 4 s"
            );
            assert_eq!(sitl.link_stats().channels, 2);
        }
        sitl.shutdown().await;
    }
}

/// The connect sequence of a ground station, answered as ArduPilot answers it.
#[tokio::test]
async fn connect_sequence_version_missions_timesync() {
    let (sitl, mut g) = quiet_with_gcs(20.0).await;
    let mut p = [0.0; 7];
    p[0] = AUTOPILOT_VERSION_DATA::ID as f32;
    accepted(g.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, p).await.unwrap());
    let MavMessage::AUTOPILOT_VERSION(v) = g
        .recv_match("AUTOPILOT_VERSION", |_, m| {
            matches!(m, MavMessage::AUTOPILOT_VERSION(_))
        })
        .await
        .unwrap()
    else {
        unreachable!()
    };
    assert_eq!(v.flight_sw_version >> 8, 0x04_05_07);
    assert!(v
        .capabilities
        .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT));
    let mut p = [0.0; 7];
    p[0] = 1.0;
    accepted(
        g.command(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, p)
            .await
            .unwrap(),
    );

    // TIMESYNC: tc1 = our time (ns), ts1 echoed.
    g.send(&MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1: 123_456,
        target_system: 1,
        target_component: 1,
    }))
    .await
    .unwrap();
    let MavMessage::TIMESYNC(t) = g
        .recv_match("TIMESYNC", |_, m| matches!(m, MavMessage::TIMESYNC(_)))
        .await
        .unwrap()
    else {
        unreachable!()
    };
    assert_eq!(t.ts1, 123_456);
    assert!(t.tc1 > 0);

    // Empty mission: home at seq 0.
    assert_eq!(
        count(&mut g, MavMissionType::MAV_MISSION_TYPE_MISSION).await,
        1
    );
    assert_eq!(
        count(&mut g, MavMissionType::MAV_MISSION_TYPE_FENCE).await,
        0
    );

    // Upload 3 fence vertices, then download them.
    let kind = MavMissionType::MAV_MISSION_TYPE_FENCE;
    g.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 3,
        target_system: 1,
        target_component: 1,
        mission_type: kind,
        opaque_id: 0,
    }))
    .await
    .unwrap();
    loop {
        let m = g
            .recv_match("MISSION_REQUEST_INT or ACK", |_, m| {
                matches!(
                    m,
                    MavMessage::MISSION_REQUEST_INT(_) | MavMessage::MISSION_ACK(_)
                )
            })
            .await
            .unwrap();
        match m {
            MavMessage::MISSION_REQUEST_INT(r) => g
                .send(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                    seq: r.seq,
                    target_system: 1,
                    target_component: 1,
                    x: 423_555_000 + r.seq as i32 * 100,
                    y: -710_880_000,
                    param1: 3.0,
                    command: MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                    frame: MavFrame::MAV_FRAME_GLOBAL,
                    mission_type: kind,
                    ..Default::default()
                }))
                .await
                .unwrap(),
            MavMessage::MISSION_ACK(a) => {
                assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
                break;
            }
            _ => unreachable!(),
        }
    }
    assert_eq!(count(&mut g, kind).await, 3);
    g.send(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq: 2,
        target_system: 1,
        target_component: 1,
        mission_type: kind,
    }))
    .await
    .unwrap();
    let MavMessage::MISSION_ITEM_INT(it) = g
        .recv_match("MISSION_ITEM_INT", |_, m| {
            matches!(m, MavMessage::MISSION_ITEM_INT(_))
        })
        .await
        .unwrap()
    else {
        unreachable!()
    };
    assert_eq!((it.seq, it.x), (2, 423_555_200));
    g.send(&MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: kind,
    }))
    .await
    .unwrap();
    assert_eq!(count(&mut g, kind).await, 0);
    sitl.shutdown().await;
}

/// Acceptance for the bounds: 3,000 UDP source ports and 20,000 distinct sender ids leave at
/// most `udp_max_peers` peers and `max_routes` routes; once they stop, idle peers expire and
/// no telemetry is built for them any more.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn udp_peers_and_routes_stay_bounded_and_expire() {
    let mut c = quiet_config(20.0);
    c.links.udp_peer_timeout_s = 0.5;
    let sitl = spawn(c.clone()).await;
    let udp = sitl.udp_addr().unwrap();
    let mut seq = 0u8;
    let mut frame = |sys: u8, comp: u8| {
        seq = seq.wrapping_add(1);
        frames::encode(Address::new(sys, comp).header(seq), &gcs_heartbeat()).unwrap()
    };
    let mut max_peers = 0;
    for batch in 0..30 {
        let mut socks = Vec::new();
        for i in 0..100 {
            let s = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
            s.send_to(&frame(200, (batch * 100 + i) as u8), udp)
                .await
                .unwrap();
            socks.push(s);
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
        max_peers = max_peers.max(sitl.link_stats().peers);
    }
    // 20,000 distinct sender ids from one port.
    let s = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    for i in 0..20_000u32 {
        s.send_to(&frame((i % 250 + 1) as u8, (i / 250) as u8), udp)
            .await
            .unwrap();
        if i % 500 == 0 {
            tokio::task::yield_now().await;
            let st = sitl.link_stats();
            max_peers = max_peers.max(st.peers);
            assert!(st.routes <= c.links.max_routes, "{st:?}");
        }
    }
    assert!(max_peers <= c.links.udp_max_peers, "{max_peers} peers");
    let st = sitl.link_stats();
    assert!(st.routes <= c.links.max_routes, "{st:?}");
    // Silence: every UDP peer expires.
    let deadline = Instant::now() + WALL_TIMEOUT;
    while sitl.link_stats().peers > 0 {
        assert!(Instant::now() < deadline, "{:?}", sitl.link_stats());
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let st = sitl.link_stats();
    assert_eq!((st.peers, st.channels, st.routes), (0, 0, 0), "{st:?}");
    sitl.shutdown().await;
}

/// SIGTERM stops the binary cleanly: exit status 0 and the truth log complete to its last
/// row, which is within one log period of the simulated time the SITL stopped at.
#[test]
fn sigterm_stops_cleanly_with_the_truth_log_flushed() {
    let dir = holdfast_testkit::scratch_dir("sigterm");
    let log = dir.join("truth.csv");
    for signal in ["-TERM", "-INT"] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_holdfast-sitl"))
            .args(["--tcp", "127.0.0.1:0", "--udp", "", "--speedup", "20"])
            .arg("--truth-log")
            .arg(&log)
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start holdfast-sitl");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        assert!(line.starts_with("holdfast-sitl ready"), "{line:?}");
        std::thread::sleep(Duration::from_millis(700));
        let ok = Command::new("kill")
            .arg(signal)
            .arg(child.id().to_string())
            .status()
            .unwrap()
            .success();
        assert!(ok);
        let out = child.wait_with_output().unwrap();
        // Strip ANSI colour codes from the log.
        let mut stderr = String::new();
        let mut esc = false;
        for ch in String::from_utf8_lossy(&out.stderr).chars() {
            match (esc, ch) {
                (false, '\x1b') => esc = true,
                (true, 'm') => esc = false,
                (true, _) => {}
                (false, c) => stderr.push(c),
            }
        }
        assert!(out.status.success(), "{signal}: {:?}\n{stderr}", out.status);
        // "SITL stopped t=..." is the simulated time at the stop.
        let t_stop: f64 = stderr
            .lines()
            .find(|l| l.contains("SITL stopped"))
            .and_then(|l| l.split("t=").nth(1))
            .and_then(|s| s.split_whitespace().next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("no stop line in:\n{stderr}"));
        let text = std::fs::read_to_string(&log).unwrap();
        assert!(text.ends_with('\n'), "last row cut short");
        let last = text.lines().last().unwrap();
        let t_last: f64 = last.split(',').next().unwrap().parse().unwrap();
        assert!(t_stop > 1.0, "{t_stop}");
        assert!(
            (t_stop - t_last).abs() <= 0.1 + 1e-6,
            "{signal}: last row t={t_last}, stopped at t={t_stop}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
