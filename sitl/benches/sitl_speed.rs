//! Simulation speed, in simulated seconds per wall second:
//! 1. physics only (RK4 + actuators + disturbances + sensors), no MAVLink;
//! 2. the vehicle (physics + autopilot in LOITER) building and encoding every telemetry
//!    stream at 10 Hz for one peer, no sockets;
//! 3. the whole SITL as fast as possible (`speedup = 0`) with a TCP client receiving every
//!    stream at 10 Hz over loopback.
//!
//! Run: `cargo bench -p holdfast-sitl --bench sitl_speed`. Prints one line per figure.

use std::time::{Duration, Instant};

use holdfast_sitl::physics::Physics;
use holdfast_sitl::telemetry::Stream;
use holdfast_sitl::vehicle::{Outgoing, Vehicle};
use holdfast_sitl::{Sitl, SitlConfig};
use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkVersion};

fn config() -> SitlConfig {
    let mut c = SitlConfig::for_tests();
    c.environment.force_n = 5.0;
    c.environment.gust_std_n = 2.0;
    c
}

fn physics_only() -> f64 {
    let mut p = Physics::new(&config());
    p.set_pwm(1600.0, 1700.0);
    let start = Instant::now();
    let mut steps = 0u64;
    while start.elapsed() < Duration::from_secs(2) {
        p.run(10_000);
        steps += 10_000;
    }
    std::hint::black_box(p.truth());
    steps as f64 * p.dt() / start.elapsed().as_secs_f64()
}

fn cmd(command: MavCmd, p1: f32, p2: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        command,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

fn gcs_header() -> MavHeader {
    MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    }
}

fn setup_msgs() -> Vec<MavMessage> {
    let mut v = vec![
        cmd(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
        cmd(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 5.0),
    ];
    for s in Stream::ALL {
        v.push(cmd(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            s.id() as f32,
            100_000.0,
        ));
    }
    v
}

fn vehicle_with_streams() -> (f64, f64) {
    let mut v = Vehicle::new(&config());
    let mut out: Vec<Outgoing> = Vec::new();
    v.add_peer(1, &mut out);
    for m in setup_msgs() {
        v.handle(1, &gcs_header(), &m, &mut out);
    }
    out.clear();
    let mut buf = Vec::with_capacity(1 << 16);
    let mut msgs = 0u64;
    let start = Instant::now();
    let mut steps = 0u64;
    while start.elapsed() < Duration::from_secs(2) {
        for _ in 0..1000 {
            v.step(&mut out);
            for o in out.drain(..) {
                let h = MavHeader {
                    system_id: 1,
                    component_id: 1,
                    sequence: msgs as u8,
                };
                let _ = mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, h, &o.msg);
                msgs += 1;
            }
            buf.clear();
        }
        steps += 1000;
    }
    let wall = start.elapsed().as_secs_f64();
    let sim = steps as f64 * v.physics.dt();
    (sim / wall, msgs as f64 / wall)
}

async fn full_stack() -> (f64, f64) {
    let mut c = config();
    c.sim.speedup = 0.0;
    let sitl = Sitl::spawn(c).await.unwrap();
    let stream = tokio::net::TcpStream::connect(sitl.tcp_addr().unwrap())
        .await
        .unwrap();
    let (rd, mut wr) = stream.into_split();
    let mut bytes = Vec::new();
    for (i, m) in setup_msgs().iter().enumerate() {
        let h = MavHeader {
            sequence: i as u8,
            ..gcs_header()
        };
        mavlink::write_versioned_msg(&mut bytes, MavlinkVersion::V2, h, m).unwrap();
    }
    tokio::io::AsyncWriteExt::write_all(&mut wr, &bytes)
        .await
        .unwrap();
    let counter = tokio::spawn(async move {
        let mut r = mavlink::AsyncMavlinkReader::new(rd);
        let mut n = 0u64;
        while let Ok(Ok(_)) =
            tokio::time::timeout(Duration::from_secs(1), r.read_any_message::<MavMessage>()).await
        {
            n += 1;
        }
        n
    });
    tokio::time::sleep(Duration::from_millis(300)).await;
    let t0 = sitl.truth().t;
    let start = Instant::now();
    tokio::time::sleep(Duration::from_secs(3)).await;
    let sim = sitl.truth().t - t0;
    let wall = start.elapsed().as_secs_f64();
    sitl.shutdown().await;
    drop(wr);
    let n = counter.await.unwrap_or(0);
    (sim / wall, n as f64 / (wall + 0.3))
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let p = physics_only();
    println!("physics only (no MAVLink):            {p:>12.0} x real time");
    let (v, rate) = vehicle_with_streams();
    println!(
        "vehicle + 11 streams at 10 Hz, no I/O: {v:>12.0} x real time ({rate:.0} msgs/s encoded)"
    );
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let (f, rate) = rt.block_on(full_stack());
    println!(
        "full SITL, TCP client, 10 Hz streams:  {f:>12.0} x real time ({rate:.0} msgs/s received)"
    );
}
