//! The SITL as a running service: binds the servers, owns the [`Vehicle`], paces simulated
//! time (real time, a speed-up, or as fast as possible), routes frames and injects faults.
//! Runs on the caller's tokio runtime: [`Sitl::spawn`] returns a [`SitlHandle`] with the
//! bound addresses.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::atomic::AtomicU64;
use std::sync::Arc;
use std::time::Duration;

use holdfast_core::ConfigError;
use holdfast_mav::signing::{self, Signer, SigningCounts, SigningError, SigningKey};
use holdfast_mav::{frames, msg, Address};
use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavResult, COMMAND_ACK_DATA};
use mavlink::{MavHeader, Message, MessageData};
use thiserror::Error;
use tokio::net::{TcpListener, UdpSocket};
use tokio::sync::{mpsc, oneshot, watch};
use tokio::task::JoinHandle;
use tokio::time::Instant;

use crate::config::SitlConfig;
use crate::links::{self, Event, LinkKind, Packet, PeerId, Router};
use crate::physics::{Truth, TruthLog};
use crate::rng::Rng;
use crate::vehicle::{Dest, Outgoing, Vehicle};

/// Why the SITL could not start or stopped.
#[derive(Debug, Error)]
pub enum SitlError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("cannot bind {what} on {addr}: {source}")]
    Bind {
        what: &'static str,
        addr: String,
        source: std::io::Error,
    },
    #[error(transparent)]
    Signing(#[from] SigningError),
    #[error("truth log {path}: {source}")]
    TruthLog {
        path: String,
        source: std::io::Error,
    },
    #[error("DataFlash log {path}: {source}")]
    Dataflash {
        path: String,
        source: std::io::Error,
    },
}

/// Bytes of DataFlash records buffered before they go to the file in one write.
const DATAFLASH_CHUNK: usize = 64 * 1024;

/// Entry point of the in-process SITL.
pub struct Sitl;

impl Sitl {
    /// Validate `config`, bind the servers (port 0 picks a free port) and start simulating on
    /// the current tokio runtime.
    pub async fn spawn(config: SitlConfig) -> Result<SitlHandle, SitlError> {
        config.validate()?;
        let (ev_tx, ev_rx) = mpsc::channel(4096);
        let ids = Arc::new(AtomicU64::new(1));
        let mut servers = Vec::new();
        let mut tcp_addr = None;
        let mut udp_addr = None;
        if !config.links.tcp.is_empty() {
            let l = TcpListener::bind(&config.links.tcp)
                .await
                .map_err(|source| SitlError::Bind {
                    what: "tcp",
                    addr: config.links.tcp.clone(),
                    source,
                })?;
            tcp_addr = l.local_addr().ok();
            servers.push(tokio::spawn(links::tcp_server(
                l,
                ev_tx.clone(),
                ids.clone(),
            )));
        }
        if !config.links.udp.is_empty() {
            let s = UdpSocket::bind(&config.links.udp)
                .await
                .map_err(|source| SitlError::Bind {
                    what: "udp",
                    addr: config.links.udp.clone(),
                    source,
                })?;
            udp_addr = s.local_addr().ok();
            let limits = links::UdpLimits {
                max_peers: config.links.udp_max_peers,
                idle_timeout: (config.links.udp_peer_timeout_s > 0.0)
                    .then(|| Duration::from_secs_f64(config.links.udp_peer_timeout_s)),
            };
            servers.push(tokio::spawn(links::udp_server(
                s,
                ev_tx.clone(),
                ids.clone(),
                limits,
            )));
        }
        drop(ev_tx);
        let log = if config.sim.truth_log.is_empty() {
            None
        } else {
            let path = config.sim.truth_log.clone();
            let f = std::fs::File::create(&path).map_err(|source| SitlError::TruthLog {
                path: path.clone(),
                source,
            })?;
            Some(
                TruthLog::new(std::io::BufWriter::new(f))
                    .map_err(|source| SitlError::TruthLog { path, source })?,
            )
        };
        let signing = if config.links.signing_key_file.is_empty() {
            None
        } else {
            Some(Signer::from_key_file(
                std::path::Path::new(&config.links.signing_key_file),
                0,
            )?)
        };
        let mut vehicle = Vehicle::new(&config);
        let dataflash = if config.sim.dataflash_log.is_empty() {
            None
        } else {
            let path = config.sim.dataflash_log.clone();
            let f = std::fs::File::create(&path)
                .map_err(|source| SitlError::Dataflash { path, source })?;
            vehicle.start_dataflash();
            Some(f)
        };
        let (truth_tx, truth_rx) = watch::channel(vehicle.truth());
        let (stop_tx, stop_rx) = oneshot::channel();
        let (speed_tx, speed_rx) = watch::channel(config.sim.speedup);
        let (stats_tx, stats_rx) = watch::channel(LinkStats::default());
        tracing::info!(
            ?tcp_addr,
            ?udp_addr,
            speedup = config.sim.speedup,
            "SITL started"
        );
        let runner = Runner {
            vehicle,
            peers: BTreeMap::new(),
            router: Router::new(config.links.max_routes),
            stats_tx,
            rng: Rng::stream(config.sim.seed, 3),
            out: Vec::new(),
            seq: 0,
            truth_tx,
            log,
            dataflash,
            log_every: (config.sim.rate_hz / config.sim.truth_log_hz)
                .round()
                .max(1.0) as u64,
            steps: 0,
            delayed: BTreeMap::new(),
            delayed_seq: 0,
            signing,
        };
        let task = tokio::spawn(runner.run(ev_rx, stop_rx, speed_rx, servers));
        Ok(SitlHandle {
            tcp_addr,
            udp_addr,
            stop: Some(stop_tx),
            task: Some(task),
            truth: truth_rx,
            speed: speed_tx,
            stats: stats_rx,
        })
    }
}

/// A running SITL. Dropping it stops the simulation.
pub struct SitlHandle {
    tcp_addr: Option<SocketAddr>,
    udp_addr: Option<SocketAddr>,
    stop: Option<oneshot::Sender<()>>,
    task: Option<JoinHandle<()>>,
    truth: watch::Receiver<Truth>,
    speed: watch::Sender<f64>,
    stats: watch::Receiver<LinkStats>,
}

/// Sizes of the link structures, to check they stay bounded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Peers connected (TCP clients and live UDP peers).
    pub peers: usize,
    /// Routing table entries.
    pub routes: usize,
    /// Telemetry channels.
    pub channels: usize,
    /// Whether a signing key is set (from `links.signing_key_file` or SETUP_SIGNING).
    pub signing: bool,
    /// Frames refused since the key was set (unsigned, bad signature, replayed).
    pub refused: SigningCounts,
}

impl SitlHandle {
    /// Current sizes of the peer list, routing table and channel list.
    pub fn link_stats(&self) -> LinkStats {
        *self.stats.borrow()
    }

    /// Bound TCP server address, if enabled.
    pub fn tcp_addr(&self) -> Option<SocketAddr> {
        self.tcp_addr
    }
    /// Bound UDP server address, if enabled.
    pub fn udp_addr(&self) -> Option<SocketAddr> {
        self.udp_addr
    }
    pub fn tcp_port(&self) -> Option<u16> {
        self.tcp_addr.map(|a| a.port())
    }
    pub fn udp_port(&self) -> Option<u16> {
        self.udp_addr.map(|a| a.port())
    }
    /// Latest truth state (updated every few steps).
    pub fn truth(&self) -> Truth {
        *self.truth.borrow()
    }
    /// A receiver of the truth state, to await changes.
    pub fn truth_watch(&self) -> watch::Receiver<Truth> {
        self.truth.clone()
    }
    /// Change the speed-up at run time (0 = as fast as possible).
    pub fn set_speedup(&self, speedup: f64) {
        if speedup.is_finite() && speedup >= 0.0 {
            let _ = self.speed.send(speedup);
        }
    }
    /// Stop and wait for the simulation task to end (flushes the truth log).
    pub async fn shutdown(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.task.take() {
            let _ = t.await;
        }
    }
}

impl Drop for SitlHandle {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
    }
}

struct PeerLink {
    kind: LinkKind,
    tx: mpsc::Sender<Packet>,
}

/// A frame held for the link latency: the peer and the bytes.
type Delayed = (PeerId, Arc<Vec<u8>>);

struct Runner {
    vehicle: Vehicle,
    peers: BTreeMap<PeerId, PeerLink>,
    router: Router,
    stats_tx: watch::Sender<LinkStats>,
    rng: Rng,
    out: Vec<Outgoing>,
    seq: u8,
    truth_tx: watch::Sender<Truth>,
    log: Option<TruthLog<std::io::BufWriter<std::fs::File>>>,
    /// The DataFlash file; the vehicle buffers its records, drained here in large chunks.
    dataflash: Option<std::fs::File>,
    log_every: u64,
    steps: u64,
    /// Frames held for the link latency: (simulated due time in us, order) -> frame.
    delayed: BTreeMap<(u64, u64), Delayed>,
    delayed_seq: u64,
    /// MAVLink 2 signing, once a key is set: what we send is signed (link id = the peer id's
    /// low byte), and frames are admitted as ArduPilot's `accept_unsigned_callback` does.
    signing: Option<Signer>,
}

impl Runner {
    async fn run(
        mut self,
        mut events: mpsc::Receiver<Event>,
        mut stop: oneshot::Receiver<()>,
        mut speed: watch::Receiver<f64>,
        servers: Vec<JoinHandle<()>>,
    ) {
        let dt = self.vehicle.physics.dt();
        // Pacing origin: simulated time `sim0` at wall instant `wall0`.
        let mut speedup = *speed.borrow();
        let mut wall0 = Instant::now();
        let mut sim0 = self.vehicle.physics.time();
        loop {
            while let Ok(ev) = events.try_recv() {
                self.on_event(ev);
            }
            if speed.has_changed().unwrap_or(false) {
                speedup = *speed.borrow_and_update();
                wall0 = Instant::now();
                sim0 = self.vehicle.physics.time();
            }
            if speedup <= 0.0 {
                // As fast as possible: a batch of steps, then let the links run.
                for _ in 0..50 {
                    self.step();
                }
                tokio::task::yield_now().await;
                if stop_requested(&mut stop) {
                    break;
                }
                continue;
            }
            let target = sim0 + wall0.elapsed().as_secs_f64() * speedup;
            let mut n = 0;
            while self.vehicle.physics.time() + dt <= target + 1e-9 && n < 2000 {
                self.step();
                n += 1;
            }
            let next_sim = self.vehicle.physics.time() + dt;
            let wake = wall0 + Duration::from_secs_f64(((next_sim - sim0) / speedup).max(0.0));
            let wake = wake.max(Instant::now() + Duration::from_micros(500));
            tokio::select! {
                ev = events.recv() => if let Some(ev) = ev { self.on_event(ev) },
                _ = tokio::time::sleep_until(wake) => {}
                _ = &mut stop => break,
            }
        }
        for s in servers {
            s.abort();
        }
        if let Some(l) = self.log.as_mut() {
            let _ = l.flush();
        }
        self.drain_dataflash(0);
        if let Some(s) = &self.signing {
            if let Err(e) = s.save() {
                tracing::warn!(%e, "signing timestamp not saved");
            }
        }
        tracing::info!(t = self.vehicle.physics.time(), "SITL stopped");
    }

    fn step(&mut self) {
        let mut out = std::mem::take(&mut self.out);
        self.vehicle.step(&mut out);
        self.steps += 1;
        self.send_all(&mut out);
        self.release_due();
        self.out = out;
        self.drain_dataflash(DATAFLASH_CHUNK);
        if self.steps % self.log_every == 0 {
            let truth = self.vehicle.truth();
            let _ = self.truth_tx.send(truth);
            if let Some(l) = self.log.as_mut() {
                if let Err(e) = l.write(&truth) {
                    tracing::error!(%e, "truth log write failed; logging stopped");
                    self.log = None;
                }
            }
        }
    }

    /// Write the vehicle's DataFlash records to the file once `at_least` bytes are buffered;
    /// on an error (disk full, file gone) log it and stop logging, never the simulation.
    fn drain_dataflash(&mut self, at_least: usize) {
        let Some(f) = self.dataflash.as_mut() else {
            return;
        };
        let Some(df) = self.vehicle.dataflash() else {
            return;
        };
        if df.pending() < at_least.max(1) {
            return;
        }
        if let Err(e) = df.drain_into(f) {
            tracing::error!(%e, "DataFlash log write failed; logging stopped");
            self.vehicle.stop_dataflash();
            self.dataflash = None;
        }
    }

    fn loss(&self, kind: LinkKind) -> f64 {
        match kind {
            LinkKind::Tcp => self.vehicle.faults.tcp_loss,
            LinkKind::Udp => self.vehicle.faults.udp_loss,
        }
    }

    /// The link's latency in whole microseconds of simulated time.
    fn latency_us(&self, kind: LinkKind) -> u64 {
        let ms = match kind {
            LinkKind::Tcp => self.vehicle.faults.tcp_latency_ms,
            LinkKind::Udp => self.vehicle.faults.udp_latency_ms,
        };
        (ms.max(0.0) * 1000.0).round() as u64
    }

    /// Queue `bytes` for peer `id`: at once without latency, else held until the simulation
    /// has run the latency on ([`Runner::release_due`]), so the delay is simulated time
    /// whatever the speed-up and however far the simulation falls behind the wall clock.
    fn push(&mut self, id: PeerId, bytes: &Arc<Vec<u8>>) {
        let Some(p) = self.peers.get(&id) else { return };
        let kind = p.kind;
        if self.rng.chance(self.loss(kind)) {
            return;
        }
        let latency = self.latency_us(kind);
        if latency > 0 {
            let due = self.vehicle.physics.time_us().saturating_add(latency);
            self.delayed_seq += 1;
            self.delayed
                .insert((due, self.delayed_seq), (id, bytes.clone()));
        } else {
            self.deliver(id, bytes.clone());
        }
    }

    fn deliver(&self, id: PeerId, bytes: Arc<Vec<u8>>) {
        if let Some(p) = self.peers.get(&id) {
            // A full queue is a saturated link: drop, as a serial port would.
            let _ = p.tx.try_send(Packet {
                bytes,
                at: Instant::now(),
            });
        }
    }

    /// Hand the delayed frames whose simulated delivery time has come to their links.
    fn release_due(&mut self) {
        let now = self.vehicle.physics.time_us();
        while let Some(e) = self.delayed.first_entry() {
            if e.key().0 > now {
                break;
            }
            let (id, bytes) = e.remove();
            self.deliver(id, bytes);
        }
    }

    fn encode(&mut self, msg: &MavMessage) -> Arc<Vec<u8>> {
        let header = self.vehicle.address().header(self.seq);
        self.seq = self.seq.wrapping_add(1);
        match frames::encode(header, msg) {
            Ok(buf) => Arc::new(buf),
            Err(e) => {
                tracing::error!(%e, "encode failed");
                Arc::new(Vec::new())
            }
        }
    }

    /// COMMAND_ACK UNSUPPORTED for a command id the dialect's `MavCmd` cannot represent:
    /// encode with a placeholder command, patch the id in and recompute the CRC.
    fn unsupported_ack(&mut self, command: u16, to: &MavHeader) -> Arc<Vec<u8>> {
        let msg = msg::command_ack(
            Address::of_sender(to),
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            MavResult::MAV_RESULT_UNSUPPORTED,
        );
        let bytes = self.encode(&msg);
        let mut b = (*bytes).clone();
        // MAVLink 2: 10 header bytes, payload (command first), 2 CRC bytes.
        let len = b[1] as usize;
        if b.len() >= 12 + len && len >= 2 {
            b[10..12].copy_from_slice(&command.to_le_bytes());
            let crc = mavlink::calculate_crc(
                &b[1..10 + len],
                MavMessage::extra_crc(COMMAND_ACK_DATA::ID),
            );
            b[10 + len..12 + len].copy_from_slice(&crc.to_le_bytes());
        }
        Arc::new(b)
    }

    /// Push one of our own frames: signed for that peer's link once a key is set.
    fn push_own(&mut self, id: PeerId, bytes: &Arc<Vec<u8>>) {
        match &self.signing {
            Some(s) => {
                let signed = Arc::new(s.sign_with(bytes, id as u8));
                self.push(id, &signed);
            }
            None => self.push(id, bytes),
        }
    }

    fn send_all(&mut self, out: &mut Vec<Outgoing>) {
        for o in out.drain(..) {
            let bytes = self.encode(&o.msg);
            match o.dest {
                Dest::Peer(id) => self.push_own(id, &bytes),
                Dest::All => {
                    let ids: Vec<PeerId> = self.peers.keys().copied().collect();
                    for id in ids {
                        self.push_own(id, &bytes);
                    }
                }
            }
        }
    }

    /// GCS_MAVLINK::handle_setup_signing: refused while armed (ArduPilot 4.x: "ERROR: Won't
    /// setup signing when armed", to every link as `send_text` does); else the key and
    /// initial timestamp are taken at once, on every link, and an all-zero key with a zero
    /// timestamp turns signing off. Who may send it is the parser's business: any sender
    /// before signing is on, a signed frame after (ArduPilot also takes it unsigned on its
    /// channel 0, USB, which the SITL has no counterpart of).
    fn setup_signing(
        &mut self,
        d: &mavlink::dialects::ardupilotmega::SETUP_SIGNING_DATA,
        out: &mut Vec<Outgoing>,
    ) {
        if self.vehicle.autopilot.armed() {
            tracing::warn!("SETUP_SIGNING refused: armed");
            let sev = mavlink::dialects::ardupilotmega::MavSeverity::MAV_SEVERITY_WARNING;
            for m in msg::statustext(sev, "ERROR: Won't setup signing when armed", 0) {
                out.push(Outgoing {
                    dest: Dest::All,
                    msg: m,
                });
            }
            return;
        }
        let key = SigningKey::from_bytes(d.secret_key);
        if key.is_zero() && d.initial_timestamp == 0 {
            tracing::info!("SETUP_SIGNING: signing off");
            self.signing = None;
        } else {
            tracing::info!("SETUP_SIGNING: signing on");
            self.signing = Some(Signer::new(key, 0, d.initial_timestamp));
        }
    }

    fn publish_stats(&self) {
        let stats = LinkStats {
            peers: self.peers.len(),
            routes: self.router.len(),
            channels: self.vehicle.channel_count(),
            signing: self.signing.is_some(),
            refused: self
                .signing
                .as_ref()
                .map(|s| s.counts())
                .unwrap_or_default(),
        };
        self.stats_tx.send_if_modified(|s| {
            let changed = *s != stats;
            *s = stats;
            changed
        });
    }

    fn on_event(&mut self, ev: Event) {
        let mut out = std::mem::take(&mut self.out);
        match ev {
            Event::Up { id, kind, tx, addr } => {
                tracing::debug!(id, ?kind, %addr, "peer up");
                self.peers.insert(id, PeerLink { kind, tx });
                self.vehicle.add_peer(id, &mut out);
            }
            Event::Down { id } => {
                self.peers.remove(&id);
                self.router.forget(id);
                self.vehicle.remove_peer(id);
            }
            Event::Frame { id, frame } => {
                let Some(kind) = self.peers.get(&id).map(|p| p.kind) else {
                    self.out = out;
                    return;
                };
                if self.rng.chance(self.loss(kind)) {
                    self.out = out;
                    return;
                }
                // Signing on: unsigned, badly signed and replayed frames are dropped before
                // routing, as the C parser does, but RADIO_STATUS / RADIO (there is no USB
                // channel here).
                if let Some(s) = &self.signing {
                    let exempt = signing::message_id(&frame.raw)
                        .is_some_and(signing::ardupilot_accepts_unsigned);
                    if !s.admit(&frame.raw, exempt) {
                        self.out = out;
                        self.publish_stats();
                        return;
                    }
                }
                // Our own sysid/compid arriving from outside is a loop or an impostor.
                if frame.sender() == self.vehicle.address() {
                    self.out = out;
                    return;
                }
                self.router.learn(id, &frame.header);
                let ours = self.vehicle.address();
                let (fwd, local) =
                    self.router
                        .route(id, frame.target, ours, self.peers.keys().copied());
                for p in fwd {
                    self.push(p, &frame.raw);
                }
                if local {
                    if let Some(MavMessage::SETUP_SIGNING(d)) = frame.msg.as_ref() {
                        self.setup_signing(d, &mut out);
                    } else if let Some(msg) = frame.msg.as_ref() {
                        self.vehicle.handle(id, &frame.header, msg, &mut out);
                    } else if let Some(cmd) = frame.unknown_command {
                        let ack = self.unsupported_ack(cmd, &frame.header);
                        self.push_own(id, &ack);
                    }
                }
            }
        }
        self.send_all(&mut out);
        self.out = out;
        self.publish_stats();
    }
}

fn stop_requested(stop: &mut oneshot::Receiver<()>) -> bool {
    !matches!(stop.try_recv(), Err(oneshot::error::TryRecvError::Empty))
}
