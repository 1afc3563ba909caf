//! A scripted ground station: what an operator at MAVProxy or QGroundControl does, for
//! `holdfast demo`, the benchmarks and the end-to-end and SITL tests. Over TCP or UDP and
//! the one frame loop ([`crate::frames`]). Every wait is bounded by [`Gcs::timeout`] (wall
//! clock) and returns an error.
//!
//! Everything received on the way is noted: STATUSTEXTs, NAMED_VALUE_FLOATs, the latest
//! autopilot HEARTBEAT and the latest simulated time seen in a timestamped message.

use std::net::SocketAddr;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA,
    SERVO_OUTPUT_RAW_DATA,
};
use mavlink::error::MessageWriteError;
use mavlink::{AsyncMavlinkReader, MavHeader, MavlinkVersion};
use tokio::net::{TcpStream, UdpSocket};
use tokio::sync::mpsc;

use crate::addr::{Address, COMPID_COMPANION};
use crate::frames::{self, Datagrams, Forward, Frame, Packet, StreamSink, UdpSink};
use crate::mode::RoverMode;
use crate::msg::{self, RcOverride};

/// Why a ground-station step failed.
#[derive(Debug, thiserror::Error)]
pub enum GcsError {
    #[error("GCS cannot connect to {addr}")]
    Connect {
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error("link closed while waiting for {0}")]
    Closed(String),
    #[error("timed out waiting for {0}")]
    Timeout(String),
    #[error("GCS link closed")]
    SendClosed,
    #[error("cannot encode {what}")]
    Encode {
        what: String,
        #[source]
        source: MessageWriteError,
    },
    #[error("{what} refused: {result:?}")]
    Refused { what: String, result: MavResult },
}

pub type Result<T, E = GcsError> = std::result::Result<T, E>;

/// Default bound of a single wait: generous for a loaded 2-core CI machine.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(120);
/// A command without an ACK this long (wall time) is sent again ([`Gcs::command_to`]) by
/// default.
pub const COMMAND_RETRY: Duration = Duration::from_secs(3);
/// How many times [`Gcs::command_to`] sends a command at most.
pub const COMMAND_SENDS: u8 = 5;

/// A ground station connection.
pub struct Gcs {
    tx: mpsc::Sender<Packet>,
    rx: mpsc::UnboundedReceiver<(MavHeader, MavMessage)>,
    seq: u8,
    /// Who we send as (255/190 by default, MAVProxy's ids).
    pub me: Address,
    /// The vehicle's autopilot (1/1 by default): where commands go by default.
    pub autopilot: Address,
    /// MAVLink version of what we send.
    pub version: MavlinkVersion,
    pub timeout: Duration,
    /// A command without an ACK this long is sent again ([`Gcs::command_to`]).
    pub command_retry: Duration,
    /// Every STATUSTEXT seen: (sender, text).
    pub statustexts: Vec<(Address, String)>,
    /// Every NAMED_VALUE_FLOAT seen: (name, value).
    pub named: Vec<(String, f32)>,
    pub last_heartbeat: Option<HEARTBEAT_DATA>,
    /// Latest simulated time seen in a timestamped message (ms since boot).
    pub sim_ms: u32,
}

/// The boot time of a timestamped telemetry message (ms).
pub fn sim_ms_of(m: &MavMessage) -> Option<u32> {
    match m {
        MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
        MavMessage::GLOBAL_POSITION_INT(g) => Some(g.time_boot_ms),
        MavMessage::LOCAL_POSITION_NED(l) => Some(l.time_boot_ms),
        MavMessage::RC_CHANNELS(r) => Some(r.time_boot_ms),
        MavMessage::SERVO_OUTPUT_RAW(s) => Some(s.time_usec / 1000),
        _ => None,
    }
}

const SEND_QUEUE: usize = 1024;

impl Gcs {
    fn new(
        tx: mpsc::Sender<Packet>,
        rx: mpsc::UnboundedReceiver<(MavHeader, MavMessage)>,
        me: Address,
    ) -> Gcs {
        Gcs {
            tx,
            rx,
            seq: 0,
            me,
            autopilot: Address::AUTOPILOT,
            version: MavlinkVersion::V2,
            timeout: DEFAULT_TIMEOUT,
            command_retry: COMMAND_RETRY,
            statustexts: Vec::new(),
            named: Vec::new(),
            last_heartbeat: None,
            sim_ms: 0,
        }
    }

    /// Connect to a MAVLink TCP server as 255/190 and announce a GCS HEARTBEAT.
    pub async fn connect(addr: SocketAddr) -> Result<Gcs> {
        let mut g = Gcs::tcp(addr, Address::GCS).await?;
        g.send_heartbeat().await?;
        Ok(g)
    }

    /// A TCP connection sending as `me`; nothing is sent yet.
    pub async fn tcp(addr: SocketAddr, me: Address) -> Result<Gcs> {
        let s = TcpStream::connect(addr)
            .await
            .map_err(|source| GcsError::Connect { addr, source })?;
        let _ = s.set_nodelay(true);
        let (rd, wr) = s.into_split();
        let (tx, rx) = mpsc::unbounded_channel();
        tokio::spawn(async move {
            let end = frames::read_loop(AsyncMavlinkReader::new(rd), &Parsed(tx), |f| f).await;
            tracing::debug!(%end, "GCS reader ended");
        });
        let (out_tx, out_rx) = mpsc::channel(SEND_QUEUE);
        tokio::spawn(frames::write_loop(StreamSink(wr), out_rx));
        Ok(Gcs::new(out_tx, rx, me))
    }

    /// A UDP "connection" (a socket connected to `addr`) sending as `me`.
    pub async fn udp(addr: SocketAddr, me: Address) -> Result<Gcs> {
        let connect = |source| GcsError::Connect { addr, source };
        let bind = match addr {
            SocketAddr::V4(a) if a.ip().is_loopback() => "127.0.0.1:0",
            SocketAddr::V4(_) => "0.0.0.0:0",
            SocketAddr::V6(_) => "[::]:0",
        };
        let s = UdpSocket::bind(bind).await.map_err(connect)?;
        s.connect(addr).await.map_err(connect)?;
        let s = std::sync::Arc::new(s);
        let (tx, rx) = mpsc::unbounded_channel();
        let src = Datagrams::new(s.clone());
        tokio::spawn(async move {
            let end = frames::read_loop(src, &Parsed(tx), |(_, f)| f).await;
            tracing::debug!(%end, "GCS reader ended");
        });
        let (out_tx, out_rx) = mpsc::channel(SEND_QUEUE);
        tokio::spawn(frames::write_loop(
            UdpSink {
                socket: s,
                to: None,
            },
            out_rx,
        ));
        Ok(Gcs::new(out_tx, rx, me))
    }

    /// Encode `msg` as a frame from us (next sequence number, [`Gcs::version`]).
    pub fn encode(&mut self, msg: &MavMessage) -> Result<Vec<u8>> {
        let h = self.me.header(self.seq);
        self.seq = self.seq.wrapping_add(1);
        frames::encode_versioned(self.version, h, msg).map_err(|source| GcsError::Encode {
            what: format!("{msg:?}"),
            source,
        })
    }

    /// Send bytes as they are (fuzzing, hand-made frames).
    pub async fn send_raw(&mut self, bytes: &[u8]) -> Result<()> {
        self.tx
            .send(Packet::now(bytes.to_vec()))
            .await
            .map_err(|_| GcsError::SendClosed)
    }

    pub async fn send(&mut self, msg: &MavMessage) -> Result<()> {
        let b = self.encode(msg)?;
        self.send_raw(&b).await
    }

    /// A GCS HEARTBEAT (MAV_TYPE_GCS), as MAVProxy sends at 1 Hz.
    pub async fn send_heartbeat(&mut self) -> Result<()> {
        self.send(&msg::gcs_heartbeat()).await
    }

    fn note(&mut self, h: &MavHeader, m: &MavMessage) {
        if let Some(ms) = sim_ms_of(m) {
            self.sim_ms = self.sim_ms.max(ms);
        }
        let from = Address::of_sender(h);
        match m {
            MavMessage::STATUSTEXT(s) => self.statustexts.push((from, msg::text(&s.text))),
            MavMessage::NAMED_VALUE_FLOAT(n) => self.named.push((msg::text(&n.name), n.value)),
            MavMessage::HEARTBEAT(hb) if from == self.autopilot => {
                self.last_heartbeat = Some(hb.clone())
            }
            _ => {}
        }
    }

    /// The next message matching `f`; everything read on the way is noted.
    pub async fn recv_match(
        &mut self,
        what: &str,
        mut f: impl FnMut(&MavHeader, &MavMessage) -> bool,
    ) -> Result<MavMessage> {
        self.next_of(what, |h, m| f(h, m).then(|| m.clone())).await
    }

    /// What `pick` takes from the next message it takes anything from (`what` names it in a
    /// timeout); everything read on the way is noted.
    pub async fn next_of<T>(
        &mut self,
        what: &str,
        pick: impl FnMut(&MavHeader, &MavMessage) -> Option<T>,
    ) -> Result<T> {
        let deadline = tokio::time::Instant::now() + self.timeout;
        self.next_of_until(deadline, what, pick).await
    }

    /// [`Gcs::next_of`] until `deadline` (wall time).
    async fn next_of_until<T>(
        &mut self,
        deadline: tokio::time::Instant,
        what: &str,
        mut pick: impl FnMut(&MavHeader, &MavMessage) -> Option<T>,
    ) -> Result<T> {
        loop {
            let (h, m) = match tokio::time::timeout_at(deadline, self.rx.recv()).await {
                Ok(Some(x)) => x,
                Ok(None) => return Err(GcsError::Closed(what.to_string())),
                Err(_) => return Err(GcsError::Timeout(what.to_string())),
            };
            self.note(&h, &m);
            if let Some(t) = pick(&h, &m) {
                return Ok(t);
            }
        }
    }

    /// Note everything already received.
    pub fn drain(&mut self) {
        while let Ok((h, m)) = self.rx.try_recv() {
            self.note(&h, &m);
        }
    }

    /// Wait `wait` (wall time), then note and count what arrived meanwhile (and before).
    pub async fn drain_count(&mut self, wait: Duration) -> usize {
        tokio::time::sleep(wait).await;
        let mut n = 0;
        while let Ok((h, m)) = self.rx.try_recv() {
            self.note(&h, &m);
            n += 1;
        }
        n
    }

    /// Whether holdfast (compid 191) sent a STATUSTEXT containing `needle`.
    pub fn saw_text(&mut self, needle: &str) -> bool {
        self.drain();
        self.statustexts
            .iter()
            .any(|(a, t)| a.component == COMPID_COMPANION && t.contains(needle))
    }

    /// Wait for a STATUSTEXT from holdfast (compid 191) containing `needle`.
    pub async fn wait_text(&mut self, needle: &str) -> Result<String> {
        if let Some((_, t)) = self
            .statustexts
            .iter()
            .find(|(a, t)| a.component == COMPID_COMPANION && t.contains(needle))
        {
            return Ok(t.clone());
        }
        self.next_of(
            &format!("STATUSTEXT '{needle}' from holdfast"),
            |h, m| match m {
                MavMessage::STATUSTEXT(s) if h.component_id == COMPID_COMPANION => {
                    Some(msg::text(&s.text)).filter(|t| t.contains(needle))
                }
                _ => None,
            },
        )
        .await
    }

    /// COMMAND_LONG to `target`; waits for its COMMAND_ACK from `target`, addressed to us.
    /// Without an ACK within `command_retry` ([`COMMAND_RETRY`]) the command is sent again
    /// with its `confirmation` counted up, [`COMMAND_SENDS`] times in all, as the MAVLink
    /// command protocol has a ground station do (MAVProxy, QGroundControl): a saturated link
    /// drops frames. The whole wait is bounded by `timeout`. As for any ground station, an
    /// ACK slower than `command_retry` can be answered twice; the second ACK is then left for
    /// the next wait on the same command.
    pub async fn command_to(
        &mut self,
        target: Address,
        command: MavCmd,
        p: [f32; 7],
    ) -> Result<MavResult> {
        let deadline = tokio::time::Instant::now() + self.timeout;
        let what = format!("COMMAND_ACK of {command:?}");
        let mut sent = 0u8;
        loop {
            let mut m = msg::command_long(target, command, p);
            if let MavMessage::COMMAND_LONG(c) = &mut m {
                c.confirmation = sent;
            }
            self.send(&m).await?;
            sent += 1;
            let until = if sent < COMMAND_SENDS {
                deadline.min(tokio::time::Instant::now() + self.command_retry)
            } else {
                deadline
            };
            match self.ack_until(until, Some(target), command, &what).await {
                Err(GcsError::Timeout(_)) if until < deadline => continue,
                r => return r,
            }
        }
    }

    /// COMMAND_LONG to the autopilot; waits for its COMMAND_ACK.
    pub async fn command(&mut self, command: MavCmd, p: [f32; 7]) -> Result<MavResult> {
        self.command_to(self.autopilot, command, p).await
    }

    /// Wait for the COMMAND_ACK of `command` from `from`, addressed to us.
    pub async fn ack_from(&mut self, from: Address, command: MavCmd) -> Result<MavResult> {
        self.wait_ack(Some(from), command).await
    }

    /// Wait for the COMMAND_ACK of `command` from anyone, addressed to us.
    pub async fn ack(&mut self, command: MavCmd) -> Result<MavResult> {
        self.wait_ack(None, command).await
    }

    async fn wait_ack(&mut self, from: Option<Address>, command: MavCmd) -> Result<MavResult> {
        let deadline = tokio::time::Instant::now() + self.timeout;
        let what = format!("COMMAND_ACK of {command:?}");
        self.ack_until(deadline, from, command, &what).await
    }

    async fn ack_until(
        &mut self,
        deadline: tokio::time::Instant,
        from: Option<Address>,
        command: MavCmd,
        what: &str,
    ) -> Result<MavResult> {
        let me = self.me;
        self.next_of_until(deadline, what, |h, m| match m {
            MavMessage::COMMAND_ACK(a)
                if a.command == command
                    && Address::new(a.target_system, a.target_component) == me
                    && from.is_none_or(|f| Address::of_sender(h) == f) =>
            {
                Some(a.result)
            }
            _ => None,
        })
        .await
    }

    /// DO_SET_MODE with the custom-mode flag, as MAVProxy's `mode` command sends it.
    pub async fn set_mode(&mut self, mode: RoverMode) -> Result<MavResult> {
        self.set_mode_number(mode.number()).await
    }

    /// DO_SET_MODE of a raw `custom_mode` (for modes Rover does not define).
    pub async fn set_mode_number(&mut self, custom_mode: u32) -> Result<MavResult> {
        let custom =
            mavlink::dialects::ardupilotmega::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits()
                as f32;
        self.command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [custom, custom_mode as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
    }

    /// COMPONENT_ARM_DISARM: the autopilot's answer.
    pub async fn arm(&mut self, arm: bool) -> Result<MavResult> {
        let MavMessage::COMMAND_LONG(c) = msg::arm(self.autopilot, arm) else {
            unreachable!("msg::arm builds a COMMAND_LONG")
        };
        let p = [
            c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
        ];
        self.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p).await
    }

    /// Arm, failing unless the autopilot accepts.
    pub async fn arm_accepted(&mut self) -> Result<()> {
        match self.arm(true).await? {
            MavResult::MAV_RESULT_ACCEPTED => Ok(()),
            result => Err(GcsError::Refused {
                what: "arming".into(),
                result,
            }),
        }
    }

    /// Stream message `id` (`<MSG>_DATA::ID`) at `hz` (simulated time).
    pub async fn set_rate(&mut self, id: u32, hz: f64) -> Result<MavResult> {
        let us = (1e6 / hz) as f32;
        self.command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id as f32, us, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
    }

    /// RC_CHANNELS_OVERRIDE of steering (ch1) and throttle (ch3) to the autopilot.
    pub fn rc_override_msg(&self, steering: u16, throttle: u16) -> MavMessage {
        RcOverride::new(self.autopilot)
            .set(1, steering)
            .set(3, throttle)
            .build()
    }

    /// Send [`Gcs::rc_override_msg`].
    pub async fn rc_override(&mut self, steering: u16, throttle: u16) -> Result<()> {
        let m = self.rc_override_msg(steering, throttle);
        self.send(&m).await
    }

    /// Wait for an autopilot HEARTBEAT, in `mode` if given.
    pub async fn wait_mode(&mut self, mode: Option<RoverMode>) -> Result<HEARTBEAT_DATA> {
        let what = match mode {
            Some(m) => format!("autopilot HEARTBEAT in {m}"),
            None => "autopilot HEARTBEAT".to_string(),
        };
        let ap = self.autopilot;
        self.next_of(&what, |h, m| match m {
            MavMessage::HEARTBEAT(hb)
                if Address::of_sender(h) == ap
                    && mode.is_none_or(|md| hb.custom_mode == md.number()) =>
            {
                Some(hb.clone())
            }
            _ => None,
        })
        .await
    }

    /// The next autopilot HEARTBEAT.
    pub async fn wait_heartbeat(&mut self) -> Result<HEARTBEAT_DATA> {
        self.wait_mode(None).await
    }

    /// The next SERVO_OUTPUT_RAW.
    pub async fn servo(&mut self) -> Result<SERVO_OUTPUT_RAW_DATA> {
        self.next_of("SERVO_OUTPUT_RAW", |_, m| match m {
            MavMessage::SERVO_OUTPUT_RAW(s) => Some(s.clone()),
            _ => None,
        })
        .await
    }

    /// The next GLOBAL_POSITION_INT.
    pub async fn position(&mut self) -> Result<GLOBAL_POSITION_INT_DATA> {
        self.next_of("GLOBAL_POSITION_INT", |_, m| match m {
            MavMessage::GLOBAL_POSITION_INT(g) => Some(g.clone()),
            _ => None,
        })
        .await
    }

    /// The next ATTITUDE.
    pub async fn attitude(&mut self) -> Result<ATTITUDE_DATA> {
        self.next_of("ATTITUDE", |_, m| match m {
            MavMessage::ATTITUDE(a) => Some(a.clone()),
            _ => None,
        })
        .await
    }
}

/// Forwards the frames the dialect parsed; a GCS cannot act on the others.
struct Parsed(mpsc::UnboundedSender<(MavHeader, MavMessage)>);

impl Forward<Frame> for Parsed {
    async fn forward(&self, f: Frame) -> bool {
        match f.into_message() {
            Some(x) => self.0.send(x).is_ok(),
            None => true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vehicle on UDP that drops the first `drop` COMMAND_LONGs it gets and ACKs the next,
    /// returning the confirmation fields it saw.
    async fn lossy_vehicle(socket: UdpSocket, drop: usize) -> Vec<u8> {
        let mut seen = Vec::new();
        let mut buf = vec![0u8; 2048];
        loop {
            let (n, from) = socket.recv_from(&mut buf).await.unwrap();
            for f in frames::decode_datagram(&buf[..n]) {
                let Some((h, MavMessage::COMMAND_LONG(c))) = f.into_message() else {
                    continue;
                };
                seen.push(c.confirmation);
                if seen.len() > drop {
                    let ack = msg::command_ack(
                        Address::of_sender(&h),
                        c.command,
                        MavResult::MAV_RESULT_ACCEPTED,
                    );
                    let b = frames::encode(Address::AUTOPILOT.header(0), &ack).unwrap();
                    socket.send_to(&b, from).await.unwrap();
                    return seen;
                }
            }
        }
    }

    async fn gcs_to(drop: usize, retry_ms: u64, timeout_ms: u64) -> (Result<MavResult>, Vec<u8>) {
        let socket = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let addr = socket.local_addr().unwrap();
        let vehicle = tokio::spawn(lossy_vehicle(socket, drop));
        let mut g = Gcs::udp(addr, Address::GCS).await.unwrap();
        g.command_retry = Duration::from_millis(retry_ms);
        g.timeout = Duration::from_millis(timeout_ms);
        let r = g
            .command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0., 0., 0., 0., 0., 0.],
            )
            .await;
        let seen = if r.is_ok() {
            vehicle.await.unwrap()
        } else {
            vehicle.abort();
            Vec::new()
        };
        (r, seen)
    }

    /// A lost command is sent again, its confirmation counted up, until it is answered.
    #[tokio::test]
    async fn a_command_without_an_ack_is_sent_again() {
        let (r, seen) = gcs_to(2, 50, 10_000).await;
        assert_eq!(r.unwrap(), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(seen, [0, 1, 2]);
    }

    /// At most `COMMAND_SENDS` sends, and never beyond the timeout.
    #[tokio::test]
    async fn a_command_never_answered_times_out() {
        let (r, _) = gcs_to(usize::MAX, 20, 500).await;
        assert!(matches!(r, Err(GcsError::Timeout(_))), "{r:?}");
        let (r, _) = gcs_to(COMMAND_SENDS as usize, 20, 500).await;
        assert!(matches!(r, Err(GcsError::Timeout(_))), "{r:?}");
        let (r, seen) = gcs_to(COMMAND_SENDS as usize - 1, 20, 10_000).await;
        assert_eq!(r.unwrap(), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(seen.len(), COMMAND_SENDS as usize);
    }
}
