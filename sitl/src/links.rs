//! MAVLink links: a TCP server with any number of clients and a UDP server that answers every
//! peer that has sent to it, over mavlink's frame decoder, plus ArduPilot-style routing
//! between them (libraries/GCS_MAVLink/MAVLink_routing.cpp: learn which link each sysid/compid
//! is on; broadcast messages go to every other link, addressed ones only where the target
//! has been seen).
//!
//! Link tasks only move bytes, over the one frame loop of [`holdfast_mav::frames`] (with its
//! one triage of errors): every received frame goes to the runtime as an [`Event`], and every
//! peer has a writer task fed with [`Packet`]s (delivered at their due time, so latency can
//! be injected).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use holdfast_mav::frames::{self, Datagrams, StreamSink, UdpSink};
pub use holdfast_mav::frames::{Frame, Packet};
use holdfast_mav::Address;
use mavlink::{AsyncMavlinkReader, MavHeader};
use tokio::net::{TcpListener, UdpSocket};
use tokio::sync::mpsc;
use tokio::task::JoinSet;

/// Identifies one remote endpoint (a TCP client or a UDP peer address).
pub type PeerId = u64;

/// The transport of a peer (fault settings are per transport).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkKind {
    Tcp,
    Udp,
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

/// Accept TCP clients forever; each gets a reader task and a writer task (the frame loops of
/// [`holdfast_mav::frames`]).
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
        tasks.spawn(async move {
            if let Err(e) = frames::write_loop(StreamSink(wr), rx).await {
                tracing::debug!(%e, id, "tcp write failed");
            }
        });
        let ev = events.clone();
        tasks.spawn(async move {
            let end = frames::read_loop(AsyncMavlinkReader::new(rd), &ev, |f| Event::Frame {
                id,
                frame: Box::new(f),
            })
            .await;
            tracing::info!(id, %end, "tcp client gone");
            let _ = ev.send(Event::Down { id }).await;
        });
        // Reap finished tasks so the set does not grow with reconnects.
        while tasks.try_join_next().is_some() {}
    }
}

/// Serve UDP: every new source address becomes a peer that gets replies and telemetry.
pub async fn udp_server(socket: UdpSocket, events: mpsc::Sender<Event>, ids: Arc<AtomicU64>) {
    let socket = Arc::new(socket);
    let (ftx, mut frx) = mpsc::channel::<(SocketAddr, Frame)>(PEER_QUEUE);
    let reader = tokio::spawn({
        let src = Datagrams::new(socket.clone());
        async move {
            let end = frames::read_loop(src, &ftx, |x| x).await;
            tracing::warn!(%end, "udp server stopped reading");
        }
    });
    let mut peers: HashMap<SocketAddr, PeerId> = HashMap::new();
    let mut tasks = JoinSet::new();
    while let Some((addr, frame)) = frx.recv().await {
        let id = match peers.get(&addr) {
            Some(id) => *id,
            None => {
                let id = ids.fetch_add(1, Ordering::Relaxed);
                tracing::info!(%addr, id, "udp peer");
                let (tx, rx) = mpsc::channel::<Packet>(PEER_QUEUE);
                let sink = UdpSink {
                    socket: socket.clone(),
                    to: Some(addr),
                };
                tasks.spawn(async move {
                    if let Err(e) = frames::write_loop(sink, rx).await {
                        tracing::debug!(%e, id, "udp send failed");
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
                    break;
                }
                peers.insert(addr, id);
                id
            }
        };
        let frame = Box::new(frame);
        if events.send(Event::Frame { id, frame }).await.is_err() {
            break;
        }
    }
    reader.abort();
}

/// ArduPilot-style routing table: which peers each (sysid, compid) has been heard on.
#[derive(Debug, Default)]
pub struct Router {
    routes: BTreeMap<Address, BTreeSet<PeerId>>,
}

impl Router {
    /// Learn the sender's route.
    pub fn learn(&mut self, from: PeerId, h: &MavHeader) {
        self.routes
            .entry(Address::of_sender(h))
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
        target: Address,
        ours: Address,
        all: impl Iterator<Item = PeerId>,
    ) -> (Vec<PeerId>, bool) {
        if target.system == 0 {
            // Broadcast: every other link, and us.
            return (all.filter(|p| *p != from).collect(), true);
        }
        let local = ours.accepts(target.system, target.component);
        let mut out = BTreeSet::new();
        for (a, peers) in &self.routes {
            // Routes to `target` (all its components for 0), never to ourselves.
            if a.system == target.system
                && (target.component == 0 || a.component == target.component)
                && *a != ours
            {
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
        let ours = Address::AUTOPILOT;
        // Broadcast (heartbeat): everyone else, and us.
        assert_eq!(
            r.route(2, Address::new(0, 0), ours, all()),
            (vec![1, 3], true)
        );
        // Addressed to us: not forwarded.
        assert_eq!(r.route(1, Address::new(1, 1), ours, all()), (vec![], true));
        // Addressed to the companion (our sysid, its compid): forwarded, not ours.
        assert_eq!(
            r.route(1, Address::new(1, 191), ours, all()),
            (vec![2], false)
        );
        // Addressed to all components of our system: us and the companion.
        assert_eq!(r.route(1, Address::new(1, 0), ours, all()), (vec![2], true));
        // Addressed to the GCS from the companion.
        assert_eq!(
            r.route(2, Address::new(255, 0), ours, all()),
            (vec![1], false)
        );
        // Unknown system: nowhere.
        assert_eq!(
            r.route(2, Address::new(42, 0), ours, all()),
            (vec![], false)
        );
    }
}
