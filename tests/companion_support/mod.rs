//! Shared pieces of the companion's end-to-end tests: an in-process SITL on loopback (port 0),
//! a scripted ground station (sysid 255, compid 190) over its own TCP connection, and waits on
//! simulated time.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::time::Duration;

use holdfast::companion::CompanionConfig;
use holdfast_core::model::frames::{wrap_pi, GeoPoint, LocalFrame};
use holdfast_sitl::{Sitl, SitlConfig, SitlHandle};
use mavlink::dialects::ardupilotmega::*;
use mavlink::{AsyncMavlinkReader, MavHeader, MavlinkVersion};
use nalgebra::Vector3;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;
use tokio::sync::mpsc;

/// Wall-clock bound of any single wait: generous for a loaded 2-core machine.
pub const WALL_TIMEOUT: Duration = Duration::from_secs(120);

pub const HOLD: u32 = 4;
pub const MANUAL: u32 = 0;
pub const LOITER: u32 = 5;

/// The SITL with exact sensors, no wind, sped up (`HOLDFAST_TEST_NOISY=1`: the SITL's default
/// GPS and compass noise).
pub fn sitl_config(speedup: f64) -> SitlConfig {
    let mut c = SitlConfig::for_tests();
    c.sim.speedup = speedup;
    c.links.udp = String::new();
    if let Ok(seed) = std::env::var("HOLDFAST_TEST_SEED") {
        c.sim.seed = seed.parse().expect("HOLDFAST_TEST_SEED");
    }
    if std::env::var("HOLDFAST_TEST_NOISY").is_err() {
        c.sensors.gps_noise_m = 0.0;
        c.sensors.gps_vel_noise_m_s = 0.0;
        c.sensors.compass_noise_deg = 0.0;
    }
    c
}

pub async fn spawn_sitl(c: SitlConfig) -> SitlHandle {
    Sitl::spawn(c).await.expect("SITL starts")
}

/// The shipped `config/holdfast.toml` (or `HOLDFAST_TEST_TOML`) pointed at the SITL.
pub fn holdfast_config(sitl: &SitlHandle) -> CompanionConfig {
    let mut c = match std::env::var("HOLDFAST_TEST_TOML") {
        Ok(p) => CompanionConfig::load(std::path::Path::new(&p)).expect("HOLDFAST_TEST_TOML"),
        Err(_) => CompanionConfig::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/holdfast.toml"
        )))
        .expect("config/holdfast.toml"),
    };
    c.link.address = format!("tcpout:{}", sitl.tcp_addr().unwrap());
    c.link.reconnect_s = 0.2;
    if let Ok(p) = std::env::var("HOLDFAST_TEST_CSV") {
        c.log.csv = Some(p.into());
    }
    c
}

/// The SITL's truth position in its local NED frame, and NED yaw.
pub fn truth_ne(sitl: &SitlHandle) -> (f64, f64, f64, f64) {
    let t = sitl.truth();
    (t.t, t.north(), t.east(), t.yaw())
}

/// Distance (m) and absolute heading error (deg) of the truth from a WGS84 target and NED yaw.
pub fn error_to(sitl: &SitlHandle, home: GeoPoint, target: GeoPoint, yaw: f64) -> (f64, f64) {
    let f = LocalFrame::new(home);
    let p = f.to_ned(&GeoPoint::new(target.lat_deg, target.lon_deg, home.alt_m));
    let (_, n, e, y) = truth_ne(sitl);
    (
        (n - p[0]).hypot(e - p[1]),
        wrap_pi(y - yaw).abs().to_degrees(),
    )
}

/// WGS84 of a point of the SITL's local frame.
pub fn geo_at(home: GeoPoint, north: f64, east: f64) -> GeoPoint {
    LocalFrame::new(home).from_ned(&Vector3::new(north, east, 0.0))
}

/// Wait until simulated time reaches `t` (s).
pub async fn until_sim(sitl: &SitlHandle, t: f64) {
    let mut w = sitl.truth_watch();
    let deadline = tokio::time::Instant::now() + WALL_TIMEOUT;
    loop {
        if w.borrow_and_update().t >= t {
            return;
        }
        match tokio::time::timeout_at(deadline, w.changed()).await {
            Ok(Ok(())) => {}
            Ok(Err(_)) => panic!("SITL stopped before t = {t}"),
            Err(_) => panic!("timed out waiting for simulated t = {t}"),
        }
    }
}

/// Wait (in simulated time, at most `sim_timeout` s) until `f` holds, checking at each truth
/// update; returns the simulated time it first held.
pub async fn wait_for(
    sitl: &SitlHandle,
    what: &str,
    sim_timeout: f64,
    mut f: impl FnMut() -> bool,
) -> f64 {
    let t0 = sitl.truth().t;
    let mut w = sitl.truth_watch();
    let deadline = tokio::time::Instant::now() + WALL_TIMEOUT;
    loop {
        let t = w.borrow_and_update().t;
        if f() {
            return t;
        }
        if t > t0 + sim_timeout {
            panic!("{what}: not within {sim_timeout} simulated s");
        }
        match tokio::time::timeout_at(deadline, w.changed()).await {
            Ok(Ok(())) => {}
            Ok(Err(_)) => panic!("SITL stopped while waiting for {what}"),
            Err(_) => panic!("{what}: wall-clock timeout"),
        }
    }
}

/// Sample the error to a target at every truth update until simulated time `t_end`:
/// `(t, distance m, heading error deg)`.
pub async fn track(
    sitl: &SitlHandle,
    home: GeoPoint,
    target: GeoPoint,
    yaw: f64,
    t_end: f64,
) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    wait_for(sitl, "tracking", t_end - sitl.truth().t + 5.0, || {
        let (d, h) = error_to(sitl, home, target, yaw);
        let t = sitl.truth().t;
        out.push((t, d, h));
        t >= t_end
    })
    .await;
    out
}

/// The simulated time after which every sample is within `d_max` m and `h_max` deg (`None`
/// if the last sample is not), and the worst error over `[from, end]`.
pub fn settled(
    trace: &[(f64, f64, f64)],
    d_max: f64,
    h_max: f64,
    from: f64,
) -> (Option<f64>, (f64, f64)) {
    let last_out = trace
        .iter()
        .rev()
        .find(|(_, d, h)| *d >= d_max || *h >= h_max);
    let settle = match last_out {
        None => trace.first().map(|s| s.0),
        Some(s) if s.0 >= trace.last().map(|l| l.0).unwrap_or(0.0) => None,
        Some(s) => Some(s.0),
    };
    let worst = trace
        .iter()
        .filter(|s| s.0 >= from)
        .fold((0.0f64, 0.0f64), |w, s| (w.0.max(s.1), w.1.max(s.2)));
    (settle, worst)
}

/// A ground station over its own TCP connection.
pub struct Gcs {
    wr: tokio::net::tcp::OwnedWriteHalf,
    rx: mpsc::UnboundedReceiver<(MavHeader, MavMessage)>,
    seq: u8,
    pub sysid: u8,
    pub compid: u8,
    /// Every STATUSTEXT seen, with its sender.
    pub statustexts: Vec<(u8, u8, String)>,
    /// Every NAMED_VALUE_FLOAT seen (name, value).
    pub named: Vec<(String, f32)>,
    /// Latest autopilot HEARTBEAT.
    pub last_heartbeat: Option<HEARTBEAT_DATA>,
}

impl Gcs {
    pub async fn connect(addr: SocketAddr) -> Gcs {
        let s = TcpStream::connect(addr).await.expect("connect");
        let (rd, wr) = s.into_split();
        let (tx, rx) = mpsc::unbounded_channel();
        tokio::spawn(async move {
            let mut r = AsyncMavlinkReader::new(rd);
            loop {
                match r.read_any_message::<MavMessage>().await {
                    Ok(x) => {
                        if tx.send(x).is_err() {
                            return;
                        }
                    }
                    Err(mavlink::error::MessageReadError::Io(_)) => return,
                    Err(_) => continue,
                }
            }
        });
        let mut g = Gcs {
            wr,
            rx,
            seq: 0,
            sysid: 255,
            compid: 190,
            statustexts: Vec::new(),
            named: Vec::new(),
            last_heartbeat: None,
        };
        g.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }))
        .await;
        g
    }

    pub async fn send(&mut self, msg: &MavMessage) {
        let h = MavHeader {
            system_id: self.sysid as u32,
            component_id: self.compid,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let mut buf = Vec::new();
        mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, h, msg).unwrap();
        self.wr.write_all(&buf).await.expect("gcs write");
    }

    fn note(&mut self, h: &MavHeader, m: &MavMessage) {
        match m {
            MavMessage::STATUSTEXT(s) => self.statustexts.push((
                h.system_id as u8,
                h.component_id,
                s.text.to_str().unwrap_or("").to_string(),
            )),
            MavMessage::NAMED_VALUE_FLOAT(n) => self
                .named
                .push((n.name.to_str().unwrap_or("").to_string(), n.value)),
            MavMessage::HEARTBEAT(hb) if h.system_id == 1 && h.component_id == 1 => {
                self.last_heartbeat = Some(hb.clone())
            }
            _ => {}
        }
    }

    /// Next message matching `f` (everything read is noted on the way).
    pub async fn recv_match(
        &mut self,
        what: &str,
        mut f: impl FnMut(&MavHeader, &MavMessage) -> bool,
    ) -> MavMessage {
        let deadline = tokio::time::Instant::now() + WALL_TIMEOUT;
        loop {
            let (h, m) = match tokio::time::timeout_at(deadline, self.rx.recv()).await {
                Ok(Some(x)) => x,
                Ok(None) => panic!("link closed while waiting for {what}"),
                Err(_) => panic!("timed out waiting for {what}"),
            };
            self.note(&h, &m);
            if f(&h, &m) {
                return m;
            }
        }
    }

    /// Note everything queued.
    pub fn drain(&mut self) {
        while let Ok((h, m)) = self.rx.try_recv() {
            self.note(&h, &m);
        }
    }

    pub fn saw_text(&mut self, needle: &str) -> bool {
        self.drain();
        self.statustexts
            .iter()
            .any(|(_, c, t)| *c == 191 && t.contains(needle))
    }

    /// COMMAND_LONG to `target`, waiting for its ACK from there.
    pub async fn command_to(
        &mut self,
        target: (u8, u8),
        command: MavCmd,
        p: [f32; 7],
    ) -> MavResult {
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: target.0,
            target_component: target.1,
            confirmation: 0,
        }))
        .await;
        self.ack_from(target, command).await
    }

    pub async fn ack_from(&mut self, from: (u8, u8), command: MavCmd) -> MavResult {
        let me = (self.sysid, self.compid);
        match self
            .recv_match("COMMAND_ACK", |h, m| {
                matches!(m, MavMessage::COMMAND_ACK(a) if a.command == command
                    && (a.target_system, a.target_component) == me
                    && (h.system_id as u8, h.component_id) == from)
            })
            .await
        {
            MavMessage::COMMAND_ACK(a) => a.result,
            _ => unreachable!(),
        }
    }

    pub async fn set_mode(&mut self, mode: u32) -> MavResult {
        self.command_to(
            (1, 1),
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, mode as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
    }

    pub async fn arm(&mut self) {
        let r = self
            .command_to(
                (1, 1),
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
            .await;
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    }

    pub async fn rc_override(&mut self, steering: u16, throttle: u16) {
        self.send(&MavMessage::RC_CHANNELS_OVERRIDE(
            RC_CHANNELS_OVERRIDE_DATA {
                chan1_raw: steering,
                chan2_raw: u16::MAX,
                chan3_raw: throttle,
                chan4_raw: u16::MAX,
                chan5_raw: u16::MAX,
                chan6_raw: u16::MAX,
                chan7_raw: u16::MAX,
                chan8_raw: u16::MAX,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            },
        ))
        .await;
    }

    /// Drive in MANUAL with the given sticks for `secs` simulated seconds, then release them.
    pub async fn drive(&mut self, sitl: &SitlHandle, steering: u16, throttle: u16, secs: f64) {
        let t_end = sitl.truth().t + secs;
        while sitl.truth().t < t_end {
            self.rc_override(steering, throttle).await;
            let next = sitl.truth().t + 0.2;
            until_sim(sitl, next.min(t_end)).await;
            self.drain();
        }
        self.rc_override(0, 0).await;
    }

    /// Wait for an autopilot HEARTBEAT in `mode`.
    pub async fn wait_mode(&mut self, mode: u32) {
        self.recv_match(&format!("HEARTBEAT in mode {mode}"), |h, m| {
            matches!(m, MavMessage::HEARTBEAT(hb) if h.system_id == 1 && h.component_id == 1
                && hb.custom_mode == mode)
        })
        .await;
    }

    /// Wait for a STATUSTEXT from holdfast containing `needle`.
    pub async fn wait_text(&mut self, needle: &str) -> String {
        if let Some((_, _, t)) = self
            .statustexts
            .iter()
            .find(|(_, c, t)| *c == 191 && t.contains(needle))
        {
            return t.clone();
        }
        match self
            .recv_match(&format!("STATUSTEXT '{needle}'"), |h, m| {
                matches!(m, MavMessage::STATUSTEXT(s) if h.component_id == 191
                    && s.text.to_str().unwrap_or("").contains(needle))
            })
            .await
        {
            MavMessage::STATUSTEXT(s) => s.text.to_str().unwrap_or("").to_string(),
            _ => unreachable!(),
        }
    }
}

/// Arm, drive forward for `secs` in MANUAL; the boat is left coasting.
pub async fn arm_and_drive(
    g: &mut Gcs,
    sitl: &SitlHandle,
    steering: u16,
    throttle: u16,
    secs: f64,
) {
    g.recv_match("autopilot HEARTBEAT", |h, m| {
        matches!(m, MavMessage::HEARTBEAT(_)) && h.system_id == 1 && h.component_id == 1
    })
    .await;
    g.arm().await;
    assert_eq!(g.set_mode(MANUAL).await, MavResult::MAV_RESULT_ACCEPTED);
    g.drive(sitl, steering, throttle, secs).await;
}
