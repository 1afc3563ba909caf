//! The link: holdfast over UDP (udpout) to the SITL's UDP server, and a lost link (the
//! autopilot goes away and comes back on the same port): holdfast lets go, reconnects, and puts
//! the boat it finds in MANUAL into HOLD.

mod companion_support;

use companion_support::*;
use holdfast::companion::spawn;
use holdfast_mav::RoverMode;
use mavlink::dialects::ardupilotmega::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn engages_over_udpout() {
    let mut c = sitl_config(5.0);
    c.links.udp = "127.0.0.1:0".into();
    let sitl = spawn_sitl(c).await;
    let mut cfg = holdfast_config(&sitl);
    cfg.link.address = format!("udpout:{}", sitl.udp_addr().unwrap());
    let holdfast = spawn(cfg).unwrap();
    let mut g = Gcs::connect(sitl.tcp_addr().unwrap()).await.unwrap();
    arm_and_drive(&mut g, &sitl, 1500, 1700, 3.0).await;
    wait_for(&sitl, "holdfast hears the autopilot", 10.0, || {
        holdfast.status().connected
    })
    .await;
    assert_eq!(
        g.set_mode(RoverMode::Hold).await.unwrap(),
        MavResult::MAV_RESULT_ACCEPTED
    );
    g.wait_mode(Some(RoverMode::Manual)).await.unwrap();
    g.wait_text("engaged").await.unwrap();
    until_sim(&sitl, sitl.truth().t + 3.0).await;
    assert!(holdfast.status().steps > 10);
    holdfast.stop().await.unwrap();
    g.wait_mode(Some(RoverMode::Hold)).await.unwrap();
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lost_link_lets_go_reconnects_and_commands_hold() {
    let sitl = spawn_sitl(sitl_config(5.0)).await;
    let addr = sitl.tcp_addr().unwrap();
    let holdfast = spawn(holdfast_config(&sitl)).unwrap();
    let mut g = Gcs::connect(addr).await.unwrap();
    arm_and_drive(&mut g, &sitl, 1500, 1700, 3.0).await;
    assert_eq!(
        g.set_mode(RoverMode::Hold).await.unwrap(),
        MavResult::MAV_RESULT_ACCEPTED
    );
    g.wait_text("engaged").await.unwrap();
    drop(g);
    sitl.shutdown().await;
    let mut w = holdfast.watch();
    tokio::time::timeout(
        WALL_TIMEOUT,
        w.wait_for(|s| !s.connected && s.phase == holdfast::companion::PhaseKind::Idle),
    )
    .await
    .expect("holdfast notices the lost link")
    .unwrap();
    assert!(holdfast.status().pwm.is_none());
    // The autopilot comes back on the same port (rebooted: disarmed, MANUAL).
    let mut c = sitl_config(5.0);
    c.links.tcp = addr.to_string();
    let sitl = spawn_sitl(c).await;
    let mut g = Gcs::connect(addr).await.unwrap();
    tokio::time::timeout(
        WALL_TIMEOUT,
        w.wait_for(|s| s.connected && s.reconnects >= 1),
    )
    .await
    .expect("holdfast reconnects")
    .unwrap();
    // holdfast let go with the boat in MANUAL: it puts it in HOLD, and does not engage on it.
    g.wait_mode(Some(RoverMode::Hold)).await.unwrap();
    until_sim(&sitl, sitl.truth().t + 2.0).await;
    assert_eq!(
        holdfast.status().phase,
        holdfast::companion::PhaseKind::Idle
    );
    holdfast.stop().await.unwrap();
    sitl.shutdown().await;
}

/// A hand-made autopilot on a TCP port that speaks MAVLink 1 and sends garbage between frames:
/// holdfast hears it, keeps reading after the garbage, and answers in MAVLink 2.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn accepts_mavlink1_and_garbage_sends_mavlink2() {
    use mavlink::{MavHeader, MavlinkVersion};
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let mut cfg = holdfast::companion::CompanionConfig::default();
    cfg.link.address = format!("tcpout:{addr}");
    let holdfast = spawn(cfg).unwrap();
    let (mut sock, _) = tokio::time::timeout(WALL_TIMEOUT, listener.accept())
        .await
        .unwrap()
        .unwrap();
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 4,
        mavtype: MavType::MAV_TYPE_SURFACE_BOAT,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    });
    let mut out = Vec::new();
    out.extend_from_slice(&[0xFE, 0x09, 0x00, 0xFD, 0x13, 0x37, 0xFF, 0x00]);
    mavlink::write_versioned_msg(&mut out, MavlinkVersion::V1, h, &hb).unwrap();
    sock.write_all(&out).await.unwrap();
    let mut w = holdfast.watch();
    tokio::time::timeout(
        WALL_TIMEOUT,
        w.wait_for(|s| s.connected && s.mode == Some(4)),
    )
    .await
    .expect("holdfast hears a MAVLink 1 HEARTBEAT after garbage")
    .unwrap();
    // holdfast's frames (its HEARTBEAT, the SET_MESSAGE_INTERVAL requests) are MAVLink 2.
    let mut buf = vec![0u8; 4096];
    let n = tokio::time::timeout(WALL_TIMEOUT, sock.read(&mut buf))
        .await
        .unwrap()
        .unwrap();
    assert!(n > 0 && buf[0] == 0xFD, "first byte {:#x}", buf[0]);
    let mut r = mavlink::MavlinkReader::new(&buf[..n]);
    let (hh, _) = r.read_any_message::<MavMessage>().expect("a frame");
    assert_eq!((hh.system_id, hh.component_id), (255, 191));
    holdfast.stop().await.unwrap();
}
