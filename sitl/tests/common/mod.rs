//! Helpers for the SITL's integration tests; the ground station is holdfast-mav's [`Gcs`].
#![allow(dead_code, unused_imports)]

use std::time::Duration;

pub use holdfast_mav::gcs::Gcs;
pub use holdfast_mav::msg::{self, RcOverride};
pub use holdfast_mav::{frames, Address, RoverMode};
use holdfast_sitl::{Sitl, SitlConfig, SitlHandle};
use mavlink::dialects::ardupilotmega::{MavMessage, MavResult, SERVO_OUTPUT_RAW_DATA};
pub use mavlink::MessageData;

/// North/east metres from fix `a` to fix `b` (holdfast-core's WGS84 local frame at `a`).
pub fn ne_between(
    a: &mavlink::dialects::ardupilotmega::GLOBAL_POSITION_INT_DATA,
    b: &mavlink::dialects::ardupilotmega::GLOBAL_POSITION_INT_DATA,
) -> (f64, f64) {
    use holdfast_core::model::frames::{GeoPoint, LocalFrame};
    let frame = LocalFrame::new(GeoPoint::from_e7(a.lat, a.lon, a.alt));
    let ned = frame.to_ned(&GeoPoint::from_e7(b.lat, b.lon, a.alt));
    (ned[0], ned[1])
}

/// Wall-clock bound of a wait outside the [`Gcs`]: generous for a loaded 2-core CI machine.
pub const WALL_TIMEOUT: Duration = Duration::from_secs(60);

/// A quiet config (no sensor noise, no disturbance) on loopback port 0, sped up.
pub fn quiet_config(speedup: f64) -> SitlConfig {
    let mut c = SitlConfig::for_tests();
    c.sim.speedup = speedup;
    c.sensors.gps_noise_m = 0.0;
    c.sensors.gps_vel_noise_m_s = 0.0;
    c.sensors.compass_noise_deg = 0.0;
    c
}

pub async fn spawn(c: SitlConfig) -> SitlHandle {
    Sitl::spawn(c).await.expect("SITL starts")
}

/// RC_CHANNELS_OVERRIDE of steering (ch1) and throttle (ch3) to the autopilot.
pub fn rc(steering: u16, throttle: u16) -> MavMessage {
    RcOverride::new(Address::AUTOPILOT)
        .set(1, steering)
        .set(3, throttle)
        .build()
}

/// A peer as `(sysid, compid)` on the SITL's TCP server (nothing awaited).
pub async fn tcp_as(sitl: &SitlHandle, sysid: u8, compid: u8) -> Gcs {
    let addr = sitl.tcp_addr().expect("TCP server");
    Gcs::tcp(addr, Address::new(sysid, compid))
        .await
        .expect("TCP peer connects")
}

/// A peer as `(sysid, compid)` on the SITL's UDP port (nothing awaited).
pub async fn udp_as(sitl: &SitlHandle, sysid: u8, compid: u8) -> Gcs {
    let addr = sitl.udp_addr().expect("UDP port");
    Gcs::udp(addr, Address::new(sysid, compid))
        .await
        .expect("UDP peer binds")
}

/// A ground station (sysid 255, compid 190) on the SITL's TCP server that has seen the
/// autopilot's HEARTBEAT.
pub async fn gcs(sitl: &SitlHandle) -> Gcs {
    let mut g = tcp_as(sitl, 255, 190).await;
    g.wait_heartbeat().await.expect("autopilot HEARTBEAT");
    g
}

/// Assert a COMMAND_ACK result is ACCEPTED (the failure names the caller's line).
#[track_caller]
pub fn accepted(r: MavResult) {
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
}

/// The next SERVO_OUTPUT_RAW for which `f` holds (`what` names it in a timeout).
pub async fn servo_until(
    g: &mut Gcs,
    what: &str,
    f: impl Fn(&SERVO_OUTPUT_RAW_DATA) -> bool,
) -> SERVO_OUTPUT_RAW_DATA {
    g.next_of(what, |_, m| match m {
        MavMessage::SERVO_OUTPUT_RAW(s) if f(s) => Some(s.clone()),
        _ => None,
    })
    .await
    .unwrap_or_else(|e| panic!("{what}: {e}"))
}

/// Ask for message `id` at `hz` and assert the request is ACCEPTED.
pub async fn rate_ok(g: &mut Gcs, id: u32, hz: f64) {
    let r = g.set_rate(id, hz).await.expect("COMMAND_ACK");
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "message {id} at {hz} Hz");
}

/// How many messages of id `id` follow the next one within `span_ms` of its simulated time
/// (`time_boot_ms`): a stream's rate.
pub async fn count_in(g: &mut Gcs, id: u32, span_ms: u32) -> usize {
    use mavlink::Message;
    let mut next = async || {
        let m = g
            .recv_match("a timed message", |_, m| m.message_id() == id)
            .await;
        holdfast_mav::gcs::sim_ms_of(&m.expect("the stream")).expect("a message with time_boot_ms")
    };
    let first = next().await;
    let mut n = 0;
    while next().await <= first + span_ms {
        n += 1;
    }
    n
}

/// The SITL on [`quiet_config`] at `speedup` and a [`gcs`] on it.
pub async fn quiet_with_gcs(speedup: f64) -> (SitlHandle, Gcs) {
    let sitl = spawn(quiet_config(speedup)).await;
    let g = gcs(&sitl).await;
    (sitl, g)
}
