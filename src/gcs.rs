//! A scripted ground station (sysid 255, compid 190) over its own TCP connection: what an
//! operator at MAVProxy or QGroundControl does, for `holdfast demo`, the benchmarks and the
//! end-to-end tests. Every wait is bounded by a wall-clock timeout and returns an error.

use std::net::SocketAddr;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use mavlink::dialects::ardupilotmega::*;
use mavlink::{AsyncMavlinkReader, MavHeader, MavlinkVersion};
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;
use tokio::sync::mpsc;

pub const MANUAL: u32 = 0;
pub const HOLD: u32 = 4;
pub const LOITER: u32 = 5;
/// The autopilot's ids.
pub const AUTOPILOT: (u8, u8) = (1, 1);
/// holdfast's component id (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const HOLDFAST_COMPID: u8 = 191;

/// A ground station connection.
pub struct Gcs {
    wr: tokio::net::tcp::OwnedWriteHalf,
    rx: mpsc::UnboundedReceiver<(MavHeader, MavMessage)>,
    seq: u8,
    pub sysid: u8,
    pub compid: u8,
    pub timeout: Duration,
    /// Every STATUSTEXT seen: (sysid, compid, text).
    pub statustexts: Vec<(u8, u8, String)>,
    /// Every NAMED_VALUE_FLOAT seen: (name, value).
    pub named: Vec<(String, f32)>,
    pub last_heartbeat: Option<HEARTBEAT_DATA>,
}

impl Gcs {
    /// Connect to a MAVLink TCP server and announce a GCS HEARTBEAT.
    pub async fn connect(addr: SocketAddr) -> Result<Gcs> {
        let s = TcpStream::connect(addr)
            .await
            .with_context(|| format!("GCS cannot connect to {addr}"))?;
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
            timeout: Duration::from_secs(120),
            statustexts: Vec::new(),
            named: Vec::new(),
            last_heartbeat: None,
        };
        g.heartbeat().await?;
        Ok(g)
    }

    pub async fn heartbeat(&mut self) -> Result<()> {
        self.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }))
        .await
    }

    pub async fn send(&mut self, msg: &MavMessage) -> Result<()> {
        let h = MavHeader {
            system_id: self.sysid as u32,
            component_id: self.compid,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let mut buf = Vec::new();
        mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, h, msg)
            .map_err(|e| anyhow!("encode: {e:?}"))?;
        self.wr.write_all(&buf).await.context("GCS link closed")?;
        Ok(())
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
            MavMessage::HEARTBEAT(hb) if (h.system_id as u8, h.component_id) == AUTOPILOT => {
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
        let deadline = tokio::time::Instant::now() + self.timeout;
        loop {
            let (h, m) = match tokio::time::timeout_at(deadline, self.rx.recv()).await {
                Ok(Some(x)) => x,
                Ok(None) => bail!("link closed while waiting for {what}"),
                Err(_) => bail!("timed out waiting for {what}"),
            };
            self.note(&h, &m);
            if f(&h, &m) {
                return Ok(m);
            }
        }
    }

    /// Note everything already received.
    pub fn drain(&mut self) {
        while let Ok((h, m)) = self.rx.try_recv() {
            self.note(&h, &m);
        }
    }

    /// Whether holdfast sent a STATUSTEXT containing `needle`.
    pub fn saw_text(&mut self, needle: &str) -> bool {
        self.drain();
        self.statustexts
            .iter()
            .any(|(_, c, t)| *c == HOLDFAST_COMPID && t.contains(needle))
    }

    /// COMMAND_LONG to `target`; waits for its COMMAND_ACK.
    pub async fn command_to(
        &mut self,
        target: (u8, u8),
        command: MavCmd,
        p: [f32; 7],
    ) -> Result<MavResult> {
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
        .await?;
        self.ack_from(target, command).await
    }

    /// Wait for the COMMAND_ACK of `command` from `from`, addressed to us.
    pub async fn ack_from(&mut self, from: (u8, u8), command: MavCmd) -> Result<MavResult> {
        let me = (self.sysid, self.compid);
        match self
            .recv_match(&format!("COMMAND_ACK of {command:?}"), |h, m| {
                matches!(m, MavMessage::COMMAND_ACK(a) if a.command == command
                    && (a.target_system, a.target_component) == me
                    && (h.system_id as u8, h.component_id) == from)
            })
            .await?
        {
            MavMessage::COMMAND_ACK(a) => Ok(a.result),
            _ => unreachable!("matched a COMMAND_ACK"),
        }
    }

    /// MAV_CMD_DO_SET_MODE with the custom-mode flag, as MAVProxy's `mode` command sends it.
    pub async fn set_mode(&mut self, mode: u32) -> Result<MavResult> {
        self.command_to(
            AUTOPILOT,
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, mode as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
    }

    pub async fn arm(&mut self) -> Result<()> {
        let r = self
            .command_to(
                AUTOPILOT,
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
            .await?;
        if r != MavResult::MAV_RESULT_ACCEPTED {
            bail!("arming refused: {r:?}");
        }
        Ok(())
    }

    /// RC_CHANNELS_OVERRIDE of steering (ch1) and throttle (ch3); 65535 elsewhere.
    pub async fn rc_override(&mut self, steering: u16, throttle: u16) -> Result<()> {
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
                target_system: AUTOPILOT.0,
                target_component: AUTOPILOT.1,
                ..Default::default()
            },
        ))
        .await
    }

    /// Wait for an autopilot HEARTBEAT, in `mode` if given.
    pub async fn wait_mode(&mut self, mode: Option<u32>) -> Result<HEARTBEAT_DATA> {
        let what = match mode {
            Some(m) => format!("autopilot HEARTBEAT in mode {m}"),
            None => "autopilot HEARTBEAT".to_string(),
        };
        match self
            .recv_match(&what, |h, m| {
                matches!(m, MavMessage::HEARTBEAT(hb) if (h.system_id as u8, h.component_id) == AUTOPILOT
                    && mode.is_none_or(|md| hb.custom_mode == md))
            })
            .await?
        {
            MavMessage::HEARTBEAT(hb) => Ok(hb),
            _ => unreachable!("matched a HEARTBEAT"),
        }
    }

    /// Wait for a STATUSTEXT from holdfast containing `needle`.
    pub async fn wait_text(&mut self, needle: &str) -> Result<String> {
        if let Some((_, _, t)) = self
            .statustexts
            .iter()
            .find(|(_, c, t)| *c == HOLDFAST_COMPID && t.contains(needle))
        {
            return Ok(t.clone());
        }
        match self
            .recv_match(&format!("STATUSTEXT '{needle}' from holdfast"), |h, m| {
                matches!(m, MavMessage::STATUSTEXT(s) if h.component_id == HOLDFAST_COMPID
                    && s.text.to_str().unwrap_or("").contains(needle))
            })
            .await?
        {
            MavMessage::STATUSTEXT(s) => Ok(s.text.to_str().unwrap_or("").to_string()),
            _ => unreachable!("matched a STATUSTEXT"),
        }
    }
}
