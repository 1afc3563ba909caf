//! MAVLink links: a TCP server with any number of clients and a UDP server that answers every
//! peer that has sent to it, over mavlink's frame decoder, plus ArduPilot-style routing
//! between them (libraries/GCS_MAVLink/MAVLink_routing.cpp: learn which link each sysid/compid
//! is on; broadcast messages go to every other link, addressed ones only where the target
//! has been seen).
//!
//! Link tasks only move bytes: every received frame goes to the runtime as an [`Event`], and
//! every peer has a writer task fed with [`Packet`]s (delivered at their due time, so latency
//! can be injected).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{AsyncMavlinkReader, MAVLinkMessageRaw, MavHeader, MavlinkReader, Message};
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, UdpSocket};
use tokio::sync::mpsc;
use tokio::task::JoinSet;
use tokio::time::Instant;

use crate::vehicle::PeerId;

/// The transport of a peer (fault settings are per transport).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkKind {
    Tcp,
    Udp,
}

/// Bytes to write to a peer at (or after) `at`.
#[derive(Debug, Clone)]
pub struct Packet {
    pub bytes: Arc<Vec<u8>>,
    pub at: Instant,
}

/// A decoded frame: the raw bytes (for forwarding) and the parsed message, if the dialect
/// could parse it (a CRC-valid frame with, say, an unknown enum value is still forwarded).
#[derive(Debug)]
pub struct Frame {
    pub raw: Arc<Vec<u8>>,
    pub header: MavHeader,
    pub msg: Option<MavMessage>,
    pub target: (u8, u8),
    /// A COMMAND_LONG / COMMAND_INT whose command id the dialect does not know: its id, so
    /// it can still be answered UNSUPPORTED as ArduPilot does.
    pub unknown_command: Option<u16>,
}

/// What link tasks tell the runtime.
#[derive(Debug)]
pub enum Event {
    Up {
        id: PeerId,
        kind: LinkKind,
        tx: mpsc::Sender<Packet>,
        addr: SocketAddr,
    },
    Down {
        id: PeerId,
    },
    Frame {
        id: PeerId,
        frame: Box<Frame>,
    },
}

const PEER_QUEUE: usize = 4096;

fn decode(raw: &MAVLinkMessageRaw) -> Frame {
    let header = MavHeader {
        system_id: raw.system_id(),
        component_id: raw.component_id(),
        sequence: raw.sequence(),
    };
    let msg = MavMessage::parse(raw.version(), raw.message_id(), raw.payload()).ok();
    let mut target = msg
        .as_ref()
        .map(|m| {
            (
                m.target_system_id().unwrap_or(0),
                m.target_component_id().unwrap_or(0),
            )
        })
        .unwrap_or((0, 0));
    let mut unknown_command = None;
    if msg.is_none() && matches!(raw.message_id(), 75 | 76) {
        // COMMAND_INT and COMMAND_LONG both carry command (u16) at 28 and the targets at 30,
        // 31; MAVLink 2 trims trailing zeros, so read past the end as zero.
        let p = raw.payload();
        let b = |i: usize| p.get(i).copied().unwrap_or(0);
        unknown_command = Some(u16::from_le_bytes([b(28), b(29)]));
        target = (b(30), b(31));
    }
    Frame {
        raw: Arc::new(match raw {
            MAVLinkMessageRaw::V1(m) => m.raw_bytes().to_vec(),
            MAVLinkMessageRaw::V2(m) => m.raw_bytes().to_vec(),
        }),
        header,
        msg,
        target,
        unknown_command,
    }
}

async fn writer<W: tokio::io::AsyncWrite + Unpin>(mut w: W, mut rx: mpsc::Receiver<Packet>) {
    while let Some(p) = rx.recv().await {
        tokio::time::sleep_until(p.at).await;
        if w.write_all(&p.bytes).await.is_err() {
            break;
        }
    }
}

/// Accept TCP clients forever; each gets a reader task and a writer task.
pub async fn tcp_server(listener: TcpListener, events: mpsc::Sender<Event>, ids: Arc<AtomicU64>) {
    let mut tasks = JoinSet::new();
    loop {
        let (stream, addr) = match listener.accept().await {
            Ok(x) => x,
            Err(e) => {
                tracing::warn!(%e, "tcp accept failed");
                tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                continue;
            }
        };
        let _ = stream.set_nodelay(true);
        let id = ids.fetch_add(1, Ordering::Relaxed);
        tracing::info!(%addr, id, "tcp client connected");
        let (rd, wr) = stream.into_split();
        let (tx, rx) = mpsc::channel(PEER_QUEUE);
        if events
            .send(Event::Up {
                id,
                kind: LinkKind::Tcp,
                tx,
                addr,
            })
            .await
            .is_err()
        {
            return;
        }
        tasks.spawn(writer(wr, rx));
        let ev = events.clone();
        tasks.spawn(async move {
            let mut reader = AsyncMavlinkReader::new(rd);
            loop {
                match reader.read_any_raw_message::<MavMessage>().await {
                    Ok(raw) => {
                        let frame = Box::new(decode(&raw));
                        if ev.send(Event::Frame { id, frame }).await.is_err() {
                            return;
                        }
                    }
                    Err(MessageReadError::Io(_)) => break,
                    Err(_) => continue,
                }
            }
            tracing::info!(id, "tcp client gone");
            let _ = ev.send(Event::Down { id }).await;
        });
        // Reap finished tasks so the set does not grow with reconnects.
        while tasks.try_join_next().is_some() {}
    }
}

/// Serve UDP: every new source address becomes a peer that gets replies and telemetry.
pub async fn udp_server(socket: UdpSocket, events: mpsc::Sender<Event>, ids: Arc<AtomicU64>) {
    let socket = Arc::new(socket);
    let mut peers: HashMap<SocketAddr, PeerId> = HashMap::new();
    let mut tasks = JoinSet::new();
    let mut buf = vec![0u8; 65_536];
    loop {
        let (n, addr) = match socket.recv_from(&mut buf).await {
            Ok(x) => x,
            // ICMP port unreachable and the like: keep serving.
            Err(_) => continue,
        };
        let id = match peers.get(&addr) {
            Some(id) => *id,
            None => {
                let id = ids.fetch_add(1, Ordering::Relaxed);
                tracing::info!(%addr, id, "udp peer");
                let (tx, mut rx) = mpsc::channel::<Packet>(PEER_QUEUE);
                let s = socket.clone();
                tasks.spawn(async move {
                    while let Some(p) = rx.recv().await {
                        tokio::time::sleep_until(p.at).await;
                        let _ = s.send_to(&p.bytes, addr).await;
                    }
                });
                if events
                    .send(Event::Up {
                        id,
                        kind: LinkKind::Udp,
                        tx,
                        addr,
                    })
                    .await
                    .is_err()
                {
                    return;
                }
                peers.insert(addr, id);
                id
            }
        };
        let mut reader = MavlinkReader::new(&buf[..n]);
        loop {
            match reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) => {
                    let frame = Box::new(decode(&raw));
                    if events.send(Event::Frame { id, frame }).await.is_err() {
                        return;
                    }
                }
                Err(MessageReadError::Io(_)) => break,
                Err(_) => continue,
            }
        }
    }
}

/// ArduPilot-style routing table: which peers each (sysid, compid) has been heard on.
#[derive(Debug, Default)]
pub struct Router {
    routes: BTreeMap<(u32, u8), BTreeSet<PeerId>>,
}

impl Router {
    /// Learn the sender's route.
    pub fn learn(&mut self, from: PeerId, h: &MavHeader) {
        self.routes
            .entry((h.system_id, h.component_id))
            .or_default()
            .insert(from);
    }

    pub fn forget(&mut self, peer: PeerId) {
        for set in self.routes.values_mut() {
            set.remove(&peer);
        }
    }

    /// Peers a frame from `from` with target `(sys, comp)` must be forwarded to, given our
    /// own ids, and whether it is for us to process. `all` lists every peer.
    pub fn route(
        &self,
        from: PeerId,
        target: (u8, u8),
        ours: (u8, u8),
        all: impl Iterator<Item = PeerId>,
    ) -> (Vec<PeerId>, bool) {
        let (ts, tc) = target;
        if ts == 0 {
            // Broadcast: every other link, and us.
            return (all.filter(|p| *p != from).collect(), true);
        }
        let local = ts == ours.0 && (tc == 0 || tc == ours.1);
        let mut out = BTreeSet::new();
        for ((s, c), peers) in &self.routes {
            if *s == ts as u32 && (tc == 0 || *c == tc) && !(ts == ours.0 && *c == ours.1) {
                out.extend(peers.iter().copied().filter(|p| *p != from));
            }
        }
        (out.into_iter().collect(), local)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(s: u32, c: u8) -> MavHeader {
        MavHeader {
            system_id: s,
            component_id: c,
            sequence: 0,
        }
    }

    #[test]
    fn routing_like_ardupilot() {
        let mut r = Router::default();
        r.learn(1, &h(255, 190)); // GCS on peer 1
        r.learn(2, &h(1, 191)); // companion on peer 2
        let all = || [1u64, 2, 3].into_iter();
        // Broadcast (heartbeat): everyone else, and us.
        assert_eq!(r.route(2, (0, 0), (1, 1), all()), (vec![1, 3], true));
        // Addressed to us: not forwarded.
        assert_eq!(r.route(1, (1, 1), (1, 1), all()), (vec![], true));
        // Addressed to the companion (our sysid, its compid): forwarded, not ours.
        assert_eq!(r.route(1, (1, 191), (1, 1), all()), (vec![2], false));
        // Addressed to all components of our system: us and the companion.
        assert_eq!(r.route(1, (1, 0), (1, 1), all()), (vec![2], true));
        // Addressed to the GCS from the companion.
        assert_eq!(r.route(2, (255, 0), (1, 1), all()), (vec![1], false));
        // Unknown system: nowhere.
        assert_eq!(r.route(2, (42, 0), (1, 1), all()), (vec![], false));
    }
}
