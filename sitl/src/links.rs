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

use std::collections::{BTreeSet, HashMap};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use holdfast_mav::frames::{self, Datagrams, StreamSink, UdpSink};
pub use holdfast_mav::frames::{Frame, Packet};
use holdfast_mav::Address;
use mavlink::{AsyncMavlinkReader, MavHeader};
use tokio::net::{TcpListener, UdpSocket};
use tokio::sync::mpsc;
use tokio::task::JoinSet;
use tokio::time::Instant;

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

/// Bounds of the UDP peer list.
#[derive(Debug, Clone, Copy)]
pub struct UdpLimits {
    /// Peers served at once; a new source address evicts the longest idle one.
    pub max_peers: usize,
    /// A peer silent this long is dropped (`None` = never).
    pub idle_timeout: Option<Duration>,
}

struct UdpPeer {
    id: PeerId,
    last_heard: Instant,
}

/// Serve UDP: every new source address becomes a peer that gets replies and telemetry, until
/// it has been silent for `limits.idle_timeout` or a new address needs its place.
pub async fn udp_server(
    socket: UdpSocket,
    events: mpsc::Sender<Event>,
    ids: Arc<AtomicU64>,
    limits: UdpLimits,
) {
    let socket = Arc::new(socket);
    let (ftx, mut frx) = mpsc::channel::<(SocketAddr, Frame)>(PEER_QUEUE);
    let reader = tokio::spawn({
        let src = Datagrams::new(socket.clone());
        async move {
            let end = frames::read_loop(src, &ftx, |x| x).await;
            tracing::warn!(%end, "udp server stopped reading");
        }
    });
    let mut peers: HashMap<SocketAddr, UdpPeer> = HashMap::new();
    let mut tasks = JoinSet::new();
    let tick = limits
        .idle_timeout
        .map(|t| (t / 4).max(Duration::from_millis(20)))
        .unwrap_or(Duration::from_secs(3600));
    let mut sweep = tokio::time::interval(tick);
    sweep.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let (addr, frame) = tokio::select! {
            f = frx.recv() => match f {
                Some(f) => f,
                None => break,
            },
            _ = sweep.tick() => {
                if let Some(t) = limits.idle_timeout {
                    let now = Instant::now();
                    let idle: Vec<SocketAddr> = peers
                        .iter()
                        .filter(|(_, p)| now.duration_since(p.last_heard) >= t)
                        .map(|(a, _)| *a)
                        .collect();
                    for a in idle {
                        if let Some(p) = peers.remove(&a) {
                            tracing::info!(%a, id = p.id, "udp peer idle, dropped");
                            if events.send(Event::Down { id: p.id }).await.is_err() {
                                reader.abort();
                                return;
                            }
                        }
                    }
                }
                while tasks.try_join_next().is_some() {}
                continue;
            }
        };
        let id = match peers.get_mut(&addr) {
            Some(p) => {
                p.last_heard = Instant::now();
                p.id
            }
            None => {
                if peers.len() >= limits.max_peers.max(1) {
                    let oldest = peers
                        .iter()
                        .min_by_key(|(_, p)| p.last_heard)
                        .map(|(a, _)| *a);
                    if let Some(p) = oldest.and_then(|a| peers.remove(&a)) {
                        tracing::info!(id = p.id, "udp peer list full, longest idle dropped");
                        if events.send(Event::Down { id: p.id }).await.is_err() {
                            break;
                        }
                    }
                }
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
                peers.insert(
                    addr,
                    UdpPeer {
                        id,
                        last_heard: Instant::now(),
                    },
                );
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

/// Routes ArduPilot keeps by default (MAVLink_routing.h `MAVLINK_MAX_ROUTES`).
pub const MAVLINK_MAX_ROUTES: usize = 20;

#[derive(Debug, Clone, Copy)]
struct Route {
    addr: Address,
    peer: PeerId,
    /// Learn counter when last heard (for eviction).
    heard: u64,
}

/// ArduPilot-style routing table (`MAVLink_routing::learn_route`): one entry per
/// (sysid, compid, link), at most `max` of them. ArduPilot stops learning when its table is
/// full; here the least recently heard entry makes room, so a flood of made-up sender ids
/// can neither grow the table nor lock a real ground station out for good.
#[derive(Debug)]
pub struct Router {
    routes: Vec<Route>,
    max: usize,
    heard: u64,
}

impl Default for Router {
    fn default() -> Self {
        Router::new(MAVLINK_MAX_ROUTES)
    }
}

impl Router {
    /// A table of at most `max` (at least 1) routes.
    pub fn new(max: usize) -> Self {
        let max = max.max(1);
        Router {
            routes: Vec::with_capacity(max.min(1024)),
            max,
            heard: 0,
        }
    }

    /// Number of routes held.
    pub fn len(&self) -> usize {
        self.routes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.routes.is_empty()
    }

    /// Learn the sender's route.
    pub fn learn(&mut self, from: PeerId, h: &MavHeader) {
        let addr = Address::of_sender(h);
        self.heard += 1;
        let heard = self.heard;
        if let Some(r) = self
            .routes
            .iter_mut()
            .find(|r| r.addr == addr && r.peer == from)
        {
            r.heard = heard;
            return;
        }
        let route = Route {
            addr,
            peer: from,
            heard,
        };
        if self.routes.len() < self.max {
            self.routes.push(route);
        } else if let Some(oldest) = self.routes.iter_mut().min_by_key(|r| r.heard) {
            *oldest = route;
        }
    }

    pub fn forget(&mut self, peer: PeerId) {
        self.routes.retain(|r| r.peer != peer);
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
        for r in &self.routes {
            let a = r.addr;
            // Routes to `target` (all its components for 0), never to ourselves.
            if a.system == target.system
                && (target.component == 0 || a.component == target.component)
                && a != ours
                && r.peer != from
            {
                out.insert(r.peer);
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

    /// A flood of distinct senders (200,000 (sysid, compid, link) triples; MAVLink has only
    /// 65,536 (sysid, compid) pairs) keeps the table at its cap, about 24 bytes a route, and
    /// a real peer heard again afterwards is routed to.
    #[test]
    fn routing_table_is_bounded() {
        let mut r = Router::default();
        for i in 0..200_000u64 {
            r.learn(100 + i % 7, &h((i % 254 + 1) as u32, (i / 254 % 256) as u8));
        }
        assert_eq!(r.len(), MAVLINK_MAX_ROUTES);
        assert!(r.routes.capacity() <= 1024);
        let bytes = r.routes.capacity() * std::mem::size_of::<Route>();
        assert!(bytes < 64 * 1024, "{bytes} bytes");
        r.learn(1, &h(255, 190));
        assert_eq!(r.len(), MAVLINK_MAX_ROUTES);
        let all = [1u64, 2].into_iter();
        assert_eq!(
            r.route(2, Address::new(255, 0), Address::AUTOPILOT, all).0,
            vec![1]
        );
    }
}
