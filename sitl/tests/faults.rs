//! Fault injection over loopback: telemetry stall, GPS dropout, packet loss, and the truth log.

mod common;

use common::*;
use holdfast_mav::RoverMode;
use mavlink::dialects::ardupilotmega::*;

fn param_set(name: &str, v: f32) -> MavMessage {
    msg::param_set(Address::AUTOPILOT, name, v)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn telemetry_stall_stops_streams_but_not_heartbeat() {
    let (sitl, mut g) = quiet_with_gcs(20.0).await;
    rate_ok(&mut g, GLOBAL_POSITION_INT_DATA::ID, 10.0).await;
    g.position().await.unwrap();
    g.send(&param_set("SIM_TLM_STALL", 5.0)).await.unwrap();
    g.recv_match("PARAM_VALUE SIM_TLM_STALL", |_, m| {
        matches!(m, MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("SIM_TLM_STALL"))
    })
    .await.unwrap();
    let t_set = g.sim_ms;
    // Positions resume about 5 s (simulated) later; heartbeats continue meanwhile.
    let mut heartbeats = 0;
    let resumed = loop {
        match g.recv_match("anything", |_, _| true).await.unwrap() {
            MavMessage::HEARTBEAT(_) => heartbeats += 1,
            MavMessage::GLOBAL_POSITION_INT(p) if p.time_boot_ms > t_set + 300 => {
                break p.time_boot_ms
            }
            _ => {}
        }
    };
    let gap = resumed - t_set;
    assert!((4700..=5600).contains(&gap), "stall lasted {gap} ms");
    assert!(heartbeats >= 4, "heartbeats during the stall: {heartbeats}");
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gps_dropout_reports_no_fix_and_refuses_loiter() {
    let (sitl, mut g) = quiet_with_gcs(20.0).await;
    rate_ok(&mut g, GPS_RAW_INT_DATA::ID, 10.0).await;
    g.recv_match("3D fix", |_, m| {
        matches!(m, MavMessage::GPS_RAW_INT(r) if r.fix_type == GpsFixType::GPS_FIX_TYPE_3D_FIX)
    })
    .await.unwrap();
    g.send(&param_set("SIM_GPS_DISABLE", 1.0)).await.unwrap();
    g.recv_match("no fix", |_, m| {
        matches!(m, MavMessage::GPS_RAW_INT(r) if r.fix_type == GpsFixType::GPS_FIX_TYPE_NO_FIX)
    })
    .await.unwrap();
    // Position modes need a position estimate: EKF3 dead-reckons for 7 s
    // (posRetryTimeNoVel_ms), then goes to constant-position mode (crate::ekf).
    let t_lost = g.sim_ms;
    loop {
        let MavMessage::GPS_RAW_INT(r) = g
            .recv_match("GPS_RAW_INT", |_, m| {
                matches!(m, MavMessage::GPS_RAW_INT(_))
            })
            .await
            .unwrap()
        else {
            unreachable!()
        };
        if r.time_usec / 1000 > t_lost as u64 + 7500 {
            break;
        }
    }
    assert_eq!(
        g.set_mode(RoverMode::Loiter).await.unwrap(),
        MavResult::MAV_RESULT_FAILED
    );
    assert_eq!(
        g.set_mode(RoverMode::Guided).await.unwrap(),
        MavResult::MAV_RESULT_FAILED
    );
    accepted(g.set_mode(RoverMode::Hold).await.unwrap());
    g.send(&param_set("SIM_GPS_DISABLE", 0.0)).await.unwrap();
    g.recv_match("fix back", |_, m| {
        matches!(m, MavMessage::GPS_RAW_INT(r) if r.fix_type == GpsFixType::GPS_FIX_TYPE_3D_FIX)
    })
    .await.unwrap();
    accepted(g.set_mode(RoverMode::Loiter).await.unwrap());
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn packet_loss_on_one_link_spares_the_other() {
    let mut c = quiet_config(20.0);
    c.links.udp_loss = 1.0;
    let sitl = spawn(c).await;
    let mut tcp = tcp_as(&sitl, 255, 190).await;
    let mut udp = udp_as(&sitl, 254, 190).await;
    udp.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        base_mode: MavModeFlag::empty(),
        ..Default::default()
    }))
    .await
    .unwrap();
    // TCP works; every UDP packet is lost, in both directions.
    for _ in 0..3 {
        tcp.wait_heartbeat().await.unwrap();
    }
    assert!(
        udp.drain_count(std::time::Duration::from_millis(300)).await == 0,
        "UDP peer got packets despite 100 % loss"
    );
    // Lift the loss through the parameter; the UDP peer must speak again to be heard.
    tcp.send(&param_set("SIM_UDP_LOSS", 0.0)).await.unwrap();
    tcp.recv_match("SIM_UDP_LOSS=0", |_, m| {
        matches!(m, MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("SIM_UDP_LOSS") && p.param_value == 0.0)
    })
    .await.unwrap();
    udp.wait_heartbeat().await.unwrap();
    sitl.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn truth_log_is_written() {
    let dir = holdfast_testkit::scratch_dir("sitl-truth");
    let path = dir.join("truth.csv");
    let mut c = quiet_config(0.0);
    c.links.tcp = String::new();
    c.links.udp = String::new();
    c.sim.truth_log = path.display().to_string();
    let sitl = spawn(c).await;
    let mut w = sitl.truth_watch();
    while w.borrow_and_update().t < 20.0 {
        w.changed().await.unwrap();
    }
    sitl.shutdown().await;
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    assert!(lines.next().unwrap().starts_with("t,north,east,yaw_deg"));
    let rows: Vec<&str> = lines.collect();
    assert!(
        rows.len() >= 200,
        "{} rows for >= 20 s at 10 Hz",
        rows.len()
    );
    assert!(rows[0].starts_with("0.100,"), "{}", rows[0]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn latency_delays_packets_by_simulated_time() {
    let mut c = quiet_config(20.0);
    c.links.tcp_latency_ms = 2000.0;
    let sitl = spawn(c).await;
    let mut g = gcs(&sitl).await;
    for _ in 0..5 {
        let a = g.attitude().await.unwrap();
        // When it arrives, the simulation is at least the latency past the message's time.
        let now_ms = sitl.truth().t * 1000.0;
        let lag = now_ms - a.time_boot_ms as f64;
        assert!(
            lag >= 1900.0,
            "ATTITUDE of {} ms arrived at {now_ms} ms",
            a.time_boot_ms
        );
    }
    sitl.shutdown().await;
}
