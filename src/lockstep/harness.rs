//! The lock-step harness: the SITL's [`Vehicle`] (autopilot + physics) and the companion's
//! [`Companion`] wired in-process with a scripted ground station, one simulated clock for all,
//! no sockets, no tokio, no wall clock. Each physics step: frames due are delivered, the
//! vehicle steps, its output is routed (ArduPilot-style, `holdfast_sitl::links::Router`), the
//! companion handles what reached it and ticks, and its outbox goes back through the router.
//! The companion's [`WallTime`] is the simulated time, as on a boat where the companion's
//! clock and the autopilot's run at the same rate.
//!
//! Link faults between the companion and the vehicle are injectable: loss (seeded), latency,
//! and the link going silent for a while; the vehicle's own faults (SIM_TLM_STALL,
//! SIM_GPS_DISABLE) are set through its parameters, as an operator would.

use std::collections::VecDeque;

use holdfast_core::model::frames::{GeoPoint, Pose};
use holdfast_mav::addr::COMPID_GCS;
use holdfast_mav::dialect::MavMessage;
use holdfast_mav::{msg, Address};
use holdfast_sitl::links::PeerId;
use holdfast_sitl::links::Router;
use holdfast_sitl::physics::Truth;
use holdfast_sitl::rng::Rng;
use holdfast_sitl::vehicle::{Dest, Outgoing};
use holdfast_sitl::{SitlConfig, Vehicle};
use mavlink::{MavHeader, Message};

use crate::companion::{Companion, CompanionConfig, WallTime};

/// The vehicle's peer id of the companion's link, and of the ground station's.
pub const COMPANION_PEER: PeerId = 1;
pub const GCS_PEER: PeerId = 2;
/// Housekeeping tick of the companion, as the async shell's.
const TICK_S: f64 = 0.02;

/// Faults on the companion's link to the vehicle (both directions).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkFaults {
    /// Probability that a frame is lost.
    pub loss: f64,
    /// One-way delay (s).
    pub latency_s: f64,
    /// Nothing passes before this simulated time (a cable pulled, a radio out of range).
    pub down_until: f64,
}

/// A man in the middle on the companion's link that corrupts what the autopilot says from the
/// moment [`Harness::tamper`] is called: its `time_boot_ms` frozen there or shifted (a reboot
/// looks like a shift back), its position shifted by `jump_m` (north, east).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tamper {
    pub freeze_clock: bool,
    pub clock_shift_s: f64,
    pub jump_m: (f64, f64),
}

/// A [`Tamper`] and the simulated time (s) it started.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tampering {
    tamper: Tamper,
    from: f64,
}

impl Tampering {
    fn time(&self, ms: u32) -> u32 {
        let Tampering { tamper, from } = self;
        let ms = if tamper.freeze_clock {
            ms.min((from * 1e3) as u32)
        } else {
            ms
        };
        (ms as f64 + tamper.clock_shift_s * 1e3).clamp(0.0, u32::MAX as f64) as u32
    }

    fn apply(&self, frame: &holdfast_core::model::frames::LocalFrame, m: &mut MavMessage) {
        let jump_m = self.tamper.jump_m;
        match m {
            MavMessage::GLOBAL_POSITION_INT(p) => {
                p.time_boot_ms = self.time(p.time_boot_ms);
                if jump_m != (0.0, 0.0) {
                    let geo = GeoPoint::from_e7(p.lat, p.lon, p.alt);
                    let mut ned = frame.to_ned(&geo);
                    ned[0] += jump_m.0;
                    ned[1] += jump_m.1;
                    let (lat, lon, _) = frame.from_ned(&ned).to_e7();
                    (p.lat, p.lon) = (lat, lon);
                }
            }
            MavMessage::ATTITUDE(a) => a.time_boot_ms = self.time(a.time_boot_ms),
            MavMessage::RC_CHANNELS(r) => r.time_boot_ms = self.time(r.time_boot_ms),
            MavMessage::SYSTEM_TIME(t) => t.time_boot_ms = self.time(t.time_boot_ms),
            _ => {}
        }
    }
}

type Frame = (MavHeader, MavMessage);

/// Everything in one process, in lock step.
pub struct Harness {
    pub vehicle: Vehicle,
    pub companion: Companion,
    router: Router,
    rng: Rng,
    pub faults: LinkFaults,
    /// Corruption of what reaches the companion; `None` = none.
    tampering: Option<Tampering>,
    /// The ground station sends its 1 Hz HEARTBEAT (false: the operator's laptop is gone).
    pub gcs_heartbeats: bool,
    /// The companion runs (false: killed, as by kill -9: nothing more from it).
    pub companion_alive: bool,
    gcs: Address,
    /// Frames in flight to the companion and to the vehicle, with their delivery time.
    to_companion: VecDeque<(f64, Frame)>,
    to_vehicle: VecDeque<(f64, Frame)>,
    /// The ground station's frames, delivered at the next step.
    from_gcs: Vec<Frame>,
    /// What reached the ground station, not yet taken.
    gcs_inbox: Vec<Frame>,
    next_tick: f64,
    next_heartbeat: f64,
    out: Vec<Outgoing>,
    outbox: Vec<(Address, MavMessage)>,
}

impl Harness {
    /// A vehicle from `sitl` (its links section is ignored) and a companion from `companion`
    /// (its link address is ignored), both linked; the ground station is 255/190.
    pub fn new(sitl: &SitlConfig, companion: CompanionConfig) -> anyhow::Result<Harness> {
        sitl.validate()?;
        let companion = Companion::new(companion)?;
        let mut vehicle = Vehicle::new(sitl);
        let mut out = Vec::new();
        vehicle.add_peer(COMPANION_PEER, &mut out);
        vehicle.add_peer(GCS_PEER, &mut out);
        let mut h = Harness {
            vehicle,
            companion,
            router: Router::default(),
            rng: Rng::stream(sitl.sim.seed, 17),
            faults: LinkFaults::default(),
            tampering: None,
            gcs_heartbeats: true,
            companion_alive: true,
            gcs: Address::new(255, COMPID_GCS),
            to_companion: VecDeque::new(),
            to_vehicle: VecDeque::new(),
            from_gcs: Vec::new(),
            gcs_inbox: Vec::new(),
            next_tick: 0.0,
            next_heartbeat: 0.0,
            out: Vec::new(),
            outbox: Vec::new(),
        };
        h.route_vehicle(&mut out);
        Ok(h)
    }

    /// Simulated time (s).
    pub fn t(&self) -> f64 {
        self.vehicle.physics.time()
    }

    /// Corrupt what reaches the companion from now on (replacing any earlier [`Tamper`]).
    pub fn tamper(&mut self, tamper: Tamper) {
        self.tampering = Some(Tampering {
            tamper,
            from: self.t(),
        });
    }

    pub fn truth(&self) -> Truth {
        self.vehicle.truth()
    }

    /// The ground station's address.
    pub fn gcs(&self) -> Address {
        self.gcs
    }

    /// A point of the vehicle's local frame (m north, m east of home) as WGS84.
    pub fn geo_at(&self, north: f64, east: f64) -> GeoPoint {
        self.vehicle
            .frame()
            .from_ned(&nalgebra::Vector3::new(north, east, 0.0))
    }

    /// The companion's target in the simulator's paper frame (X east, Y north, psi).
    pub fn target(&self) -> Option<Pose> {
        let s = self.companion.status();
        let (geo, t) = (s.target_geo?, s.target?);
        let ned = self.vehicle.frame().to_ned(&geo);
        Some(Pose::new(ned[1], ned[0], t.psi))
    }

    /// The ground station sends `m` (as 255/190) on its own link to the vehicle.
    pub fn gcs_send(&mut self, m: MavMessage) {
        self.from_gcs.push((self.gcs.header(0), m));
    }

    /// Another node on the ground station's link sends `m` as `from` (a stranger, say).
    pub fn send_as(&mut self, from: Address, m: MavMessage) {
        self.from_gcs.push((from.header(0), m));
    }

    /// Frames that reached the ground station since the last call.
    pub fn gcs_take(&mut self) -> Vec<Frame> {
        std::mem::take(&mut self.gcs_inbox)
    }

    /// When a frame put on the companion's link at `t` arrives; `None`: lost or link down.
    fn link_delivery(&mut self, t: f64) -> Option<f64> {
        let passes = t >= self.faults.down_until && !self.rng.chance(self.faults.loss);
        passes.then_some(t + self.faults.latency_s)
    }

    /// Route the vehicle's output: to the companion's link (through the faults) and the
    /// ground station's.
    fn route_vehicle(&mut self, out: &mut Vec<Outgoing>) {
        let t = self.t();
        let ap = Address::new(self.vehicle.sysid(), self.vehicle.compid()).header(0);
        for o in out.drain(..) {
            let to_comp = matches!(o.dest, Dest::All | Dest::Peer(COMPANION_PEER));
            let to_gcs = matches!(o.dest, Dest::All | Dest::Peer(GCS_PEER));
            if to_gcs {
                self.gcs_inbox.push((ap, o.msg.clone()));
            }
            if let Some(at) = to_comp.then(|| self.link_delivery(t)).flatten() {
                self.to_companion.push_back((at, (ap, o.msg)));
            }
        }
    }

    /// A frame arriving at the vehicle from `peer`: forwarded where the router says and
    /// handled if it is the vehicle's (as `holdfast_sitl::runtime` does for sockets).
    fn vehicle_receive(
        &mut self,
        peer: PeerId,
        h: MavHeader,
        m: MavMessage,
        out: &mut Vec<Outgoing>,
    ) {
        self.router.learn(peer, &h);
        let target = Address::new(
            m.target_system_id().unwrap_or(0),
            m.target_component_id().unwrap_or(0),
        );
        let ours = Address::new(self.vehicle.sysid(), self.vehicle.compid());
        let (fwd, local) =
            self.router
                .route(peer, target, ours, [COMPANION_PEER, GCS_PEER].into_iter());
        let t = self.t();
        for p in fwd {
            match p {
                GCS_PEER => self.gcs_inbox.push((h, m.clone())),
                COMPANION_PEER => {
                    if let Some(at) = self.link_delivery(t) {
                        self.to_companion.push_back((at, (h, m.clone())));
                    }
                }
                _ => {}
            }
        }
        if local {
            self.vehicle.handle(peer, &h, &m, out);
        }
    }

    /// One physics step of the vehicle, with everything due delivered both ways.
    pub fn step(&mut self) {
        let mut out = std::mem::take(&mut self.out);
        let t = self.t();
        for (h, m) in std::mem::take(&mut self.from_gcs) {
            self.vehicle_receive(GCS_PEER, h, m, &mut out);
        }
        // The latency is the same for every frame, so the queues stay in time order.
        while self.to_vehicle.front().is_some_and(|(at, _)| *at <= t) {
            let (_, (h, m)) = self.to_vehicle.pop_front().expect("checked");
            self.vehicle_receive(COMPANION_PEER, h, m, &mut out);
        }
        self.vehicle.step(&mut out);
        self.route_vehicle(&mut out);
        self.out = out;

        let now = WallTime(self.t());
        let heartbeats_due = now.secs() >= self.next_heartbeat;
        if heartbeats_due {
            self.next_heartbeat += 1.0;
            if self.gcs_heartbeats {
                self.gcs_send(msg::gcs_heartbeat());
            }
        }
        if !self.companion_alive {
            self.to_companion.clear();
            return;
        }
        while self
            .to_companion
            .front()
            .is_some_and(|(at, _)| *at <= now.secs())
        {
            let (_, (h, mut m)) = self.to_companion.pop_front().expect("checked");
            if let Some(tp) = &self.tampering {
                tp.apply(self.vehicle.frame(), &mut m);
            }
            self.companion.on_message(now, &h, &m);
        }
        let tick_due = now.secs() >= self.next_tick;
        if tick_due {
            self.next_tick += TICK_S;
        }
        if tick_due || self.companion.stale_deadline().is_some_and(|d| d <= now) {
            self.companion.on_tick(now);
        }
        if heartbeats_due {
            self.companion.heartbeat();
        }
        self.send_companion_outbox();
    }

    fn send_companion_outbox(&mut self) {
        let mut outbox = std::mem::take(&mut self.outbox);
        self.companion.drain_outbox(&mut outbox);
        let t = self.t();
        for (from, m) in outbox.drain(..) {
            if let Some(at) = self.link_delivery(t) {
                self.to_vehicle.push_back((at, (from.header(0), m)));
            }
        }
        self.outbox = outbox;
    }

    /// Kill the companion as kill -9 does: it sends nothing more, not even a release.
    pub fn kill_companion(&mut self) {
        self.companion_alive = false;
        self.to_vehicle.clear();
    }

    /// A new companion process on the same link (after a crash or a restart).
    pub fn restart_companion(&mut self, cfg: CompanionConfig) -> anyhow::Result<()> {
        self.companion = Companion::new(cfg)?;
        self.companion_alive = true;
        self.to_companion.clear();
        self.next_tick = self.t();
        self.next_heartbeat = self.t();
        Ok(())
    }

    /// The companion lets go as at Ctrl-C; its last frames are delivered.
    pub fn shutdown_companion(&mut self) {
        self.companion.shutdown(WallTime(self.t()));
        self.send_companion_outbox();
    }
}
