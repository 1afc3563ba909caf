//! A minimal ground station over loopback for the SITL's integration tests.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::time::Duration;

use holdfast_sitl::{Sitl, SitlConfig, SitlHandle};
use mavlink::dialects::ardupilotmega::*;
use mavlink::{AsyncMavlinkReader, MavHeader, MavlinkReader, MavlinkVersion};
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpStream, UdpSocket};
use tokio::sync::mpsc;

/// Wall-clock bound of any single wait: generous for a loaded 2-core CI machine.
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

enum Tx {
    Tcp(tokio::net::tcp::OwnedWriteHalf),
    Udp(std::sync::Arc<UdpSocket>),
}

pub struct Gcs {
    tx: Tx,
    rx: mpsc::UnboundedReceiver<(MavHeader, MavMessage)>,
    pub sysid: u8,
    pub compid: u8,
    pub version: MavlinkVersion,
    seq: u8,
    /// Latest simulated time seen in a message (ms since boot).
    pub sim_ms: u32,
}

fn sim_ms_of(m: &MavMessage) -> Option<u32> {
    match m {
        MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
        MavMessage::GLOBAL_POSITION_INT(g) => Some(g.time_boot_ms),
        MavMessage::LOCAL_POSITION_NED(l) => Some(l.time_boot_ms),
        MavMessage::RC_CHANNELS(r) => Some(r.time_boot_ms),
        MavMessage::SERVO_OUTPUT_RAW(s) => Some(s.time_usec / 1000),
        _ => None,
    }
}

impl Gcs {
    pub async fn tcp(addr: SocketAddr, sysid: u8, compid: u8) -> Gcs {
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
        Gcs {
            tx: Tx::Tcp(wr),
            rx,
            sysid,
            compid,
            version: MavlinkVersion::V2,
            seq: 0,
            sim_ms: 0,
        }
    }

    pub async fn udp(addr: SocketAddr, sysid: u8, compid: u8) -> Gcs {
        let s = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        s.connect(addr).await.unwrap();
        let s = std::sync::Arc::new(s);
        let (tx, rx) = mpsc::unbounded_channel();
        let rs = s.clone();
        tokio::spawn(async move {
            let mut buf = vec![0u8; 65536];
            loop {
                let Ok(n) = rs.recv(&mut buf).await else {
                    return;
                };
                let mut r = MavlinkReader::new(&buf[..n]);
                while let Ok(x) = r.read_any_message::<MavMessage>() {
                    if tx.send(x).is_err() {
                        return;
                    }
                }
            }
        });
        Gcs {
            tx: Tx::Udp(s),
            rx,
            sysid,
            compid,
            version: MavlinkVersion::V2,
            seq: 0,
            sim_ms: 0,
        }
    }

    pub async fn send_raw(&mut self, bytes: &[u8]) {
        match &mut self.tx {
            Tx::Tcp(w) => w.write_all(bytes).await.expect("tcp write"),
            Tx::Udp(s) => {
                s.send(bytes).await.expect("udp send");
            }
        }
    }

    pub fn encode(&mut self, msg: &MavMessage) -> Vec<u8> {
        let h = MavHeader {
            system_id: self.sysid as u32,
            component_id: self.compid,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let mut buf = Vec::new();
        mavlink::write_versioned_msg(&mut buf, self.version, h, msg).unwrap();
        buf
    }

    pub async fn send(&mut self, msg: &MavMessage) {
        let b = self.encode(msg);
        self.send_raw(&b).await;
    }

    /// Next message matching `f`, panicking after [`WALL_TIMEOUT`].
    pub async fn recv_match(
        &mut self,
        what: &str,
        mut f: impl FnMut(&MavHeader, &MavMessage) -> bool,
    ) -> MavMessage {
        let deadline = tokio::time::Instant::now() + WALL_TIMEOUT;
        loop {
            let r = tokio::time::timeout_at(deadline, self.rx.recv()).await;
            let (h, m) = match r {
                Ok(Some(x)) => x,
                Ok(None) => panic!("link closed while waiting for {what}"),
                Err(_) => panic!("timed out waiting for {what}"),
            };
            if let Some(ms) = sim_ms_of(&m) {
                self.sim_ms = self.sim_ms.max(ms);
            }
            if f(&h, &m) {
                return m;
            }
        }
    }

    /// Wait a little (wall time) and count what arrived.
    pub async fn drain_count(&mut self) -> usize {
        tokio::time::sleep(std::time::Duration::from_millis(300)).await;
        let mut n = 0;
        while self.rx.try_recv().is_ok() {
            n += 1;
        }
        n
    }

    /// Discard queued messages.
    pub fn drain(&mut self) {
        while let Ok((_, m)) = self.rx.try_recv() {
            if let Some(ms) = sim_ms_of(&m) {
                self.sim_ms = self.sim_ms.max(ms);
            }
        }
    }

    pub async fn heartbeat(&mut self) -> HEARTBEAT_DATA {
        match self
            .recv_match("HEARTBEAT from the autopilot", |h, m| {
                matches!(m, MavMessage::HEARTBEAT(_)) && h.system_id == 1 && h.component_id == 1
            })
            .await
        {
            MavMessage::HEARTBEAT(hb) => hb,
            _ => unreachable!(),
        }
    }

    pub fn command_long_msg(&self, command: MavCmd, p: [f32; 7]) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        })
    }

    /// Send a COMMAND_LONG to sysid 1 and wait for its COMMAND_ACK.
    pub async fn command(&mut self, command: MavCmd, p: [f32; 7]) -> MavResult {
        let m = self.command_long_msg(command, p);
        self.send(&m).await;
        self.ack(command).await
    }

    pub async fn ack(&mut self, command: MavCmd) -> MavResult {
        let (sys, comp) = (self.sysid, self.compid);
        match self
            .recv_match("COMMAND_ACK", |_, m| {
                matches!(m, MavMessage::COMMAND_ACK(a) if a.command == command
                    && a.target_system == sys && a.target_component == comp)
            })
            .await
        {
            MavMessage::COMMAND_ACK(a) => a.result,
            _ => unreachable!(),
        }
    }

    pub async fn set_mode(&mut self, mode: u32) -> MavResult {
        self.command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, mode as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
    }

    pub async fn arm(&mut self, arm: bool) -> MavResult {
        let a = if arm { 1.0 } else { 0.0 };
        self.command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [a, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
    }

    /// Stream `msg_id` at `hz` (simulated time).
    pub async fn set_rate(&mut self, msg_id: u32, hz: f32) -> MavResult {
        self.command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [msg_id as f32, 1e6 / hz, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
    }

    pub fn rc_override_msg(steering: u16, throttle: u16) -> MavMessage {
        MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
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
        })
    }

    pub async fn servo(&mut self) -> SERVO_OUTPUT_RAW_DATA {
        match self
            .recv_match("SERVO_OUTPUT_RAW", |_, m| {
                matches!(m, MavMessage::SERVO_OUTPUT_RAW(_))
            })
            .await
        {
            MavMessage::SERVO_OUTPUT_RAW(s) => s,
            _ => unreachable!(),
        }
    }

    pub async fn position(&mut self) -> GLOBAL_POSITION_INT_DATA {
        match self
            .recv_match("GLOBAL_POSITION_INT", |_, m| {
                matches!(m, MavMessage::GLOBAL_POSITION_INT(_))
            })
            .await
        {
            MavMessage::GLOBAL_POSITION_INT(g) => g,
            _ => unreachable!(),
        }
    }
}

/// North/east metres between two GLOBAL_POSITION_INT fixes (flat earth, fine at test scale).
pub fn ne_between(a: &GLOBAL_POSITION_INT_DATA, b: &GLOBAL_POSITION_INT_DATA) -> (f64, f64) {
    let dn = (b.lat - a.lat) as f64 * 1e-7 * 111_132.0;
    let de = (b.lon - a.lon) as f64 * 1e-7 * 111_320.0 * (a.lat as f64 * 1e-7).to_radians().cos();
    (dn, de)
}
