//! The vehicle: physics + autopilot + the MAVLink behaviour of ArduPilot (commands,
//! parameters, telemetry streams), without sockets or clock. Messages come in through
//! [`Vehicle::handle`] with the id of the peer that sent them; everything to send goes into
//! an output list of [`Outgoing`], addressed to one peer or to all.

use holdfast_core::model::frames::LocalFrame;
use holdfast_mav::param::ParamRequest;
use holdfast_mav::{msg, Address};
use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, Message, MessageData};

use crate::autopilot::{Autopilot, ModeRefusal, Nav};
use crate::channels::Channels;
use crate::config::SitlConfig;
use crate::dataflash::Dataflash;
use crate::ekf::Ekf;
pub use crate::links::PeerId;
use crate::mission::Missions;
use crate::params::{self, Faults, Settings, TABLE};
use crate::physics::{Physics, Truth};
use crate::telemetry::{self, Snapshot, Stream};
use crate::version;

/// Where an outgoing message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    Peer(PeerId),
    All,
}

/// A message the vehicle sends (with its own sysid/compid).
#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing {
    pub dest: Dest,
    pub msg: MavMessage,
}

/// The simulated boat with its autopilot.
pub struct Vehicle {
    pub physics: Physics,
    pub autopilot: Autopilot,
    pub faults: Faults,
    pub(crate) stall_until: f64,
    frame: LocalFrame,
    ekf: Ekf,
    nav: Nav,
    /// Stream rates per channel (`channels.rs`).
    channels: Channels,
    /// Missions, fence and rally points (`mission.rs`).
    missions: Missions,
    due: Vec<(crate::channels::ChannelId, Stream)>,
    /// The DataFlash log being written, once started (`crate::dataflash`).
    dataflash: Option<Dataflash>,
}

fn finite_f32(x: f32) -> Option<f64> {
    x.is_finite().then_some(x as f64)
}

impl Vehicle {
    pub fn new(c: &SitlConfig) -> Self {
        let physics = Physics::new(c);
        let ekf = Ekf::new(&physics.measurement());
        let nav = ekf.nav();
        Vehicle {
            physics,
            autopilot: Autopilot::new(c.autopilot.clone()).with_output(c.output.clone()),
            faults: Faults::from(&c.links),
            stall_until: 0.0,
            frame: LocalFrame::new(c.home()),
            ekf,
            nav,
            channels: Channels::new(c.links.shared_channel, c.links.default_stream_hz),
            missions: Missions::default(),
            due: Vec::new(),
            dataflash: None,
        }
    }

    /// Start a DataFlash log: the FMT records and every parameter (PARM), as AP_Logger does
    /// when a log opens; from then on each step adds its records.
    pub fn start_dataflash(&mut self) {
        let mut df = Dataflash::new();
        df.params(self.time_us(), &self.settings());
        self.dataflash = Some(df);
    }

    /// The DataFlash log, if started (drain it with [`Dataflash::drain_into`] or `take`).
    pub fn dataflash(&mut self) -> Option<&mut Dataflash> {
        self.dataflash.as_mut()
    }

    /// Stop logging and hand back what is buffered.
    pub fn stop_dataflash(&mut self) -> Option<Dataflash> {
        self.dataflash.take()
    }

    pub fn sysid(&self) -> u8 {
        self.autopilot.params.sysid
    }
    pub fn compid(&self) -> u8 {
        self.autopilot.params.compid
    }
    /// Our (system, component) address.
    pub fn address(&self) -> Address {
        Address::new(self.sysid(), self.compid())
    }
    pub fn time_us(&self) -> u64 {
        self.physics.time_us()
    }
    pub fn truth(&self) -> Truth {
        self.physics.truth()
    }
    pub fn nav(&self) -> &Nav {
        &self.nav
    }
    /// The position estimate and its health (what the EKF failsafe reads).
    pub fn ekf(&self) -> &Ekf {
        &self.ekf
    }
    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }

    /// Seconds left of a SIM_TLM_STALL.
    pub fn stall_remaining(&self) -> f64 {
        (self.stall_until - self.physics.time()).max(0.0)
    }

    /// A new peer: it joins its channel (its own stream schedule, or the shared one;
    /// HEARTBEAT at the next step), and gets HOME_POSITION and GPS_GLOBAL_ORIGIN at once.
    pub fn add_peer(&mut self, id: PeerId, out: &mut Vec<Outgoing>) {
        let now = self.time_us();
        self.channels.add_peer(id, now);
        for s in [
            Stream::Heartbeat,
            Stream::HomePosition,
            Stream::GpsGlobalOrigin,
        ] {
            out.push(Outgoing {
                dest: Dest::Peer(id),
                msg: self.build(s),
            });
        }
    }

    pub fn remove_peer(&mut self, id: PeerId) {
        self.channels.remove_peer(id);
        self.missions.remove_peer(id);
    }

    /// Number of telemetry channels (one per peer, or one shared).
    pub fn channel_count(&self) -> usize {
        self.channels.len()
    }

    fn build(&self, s: Stream) -> MavMessage {
        let snap = Snapshot {
            time_us: self.time_us(),
            autopilot: &self.autopilot,
            nav: &self.nav,
            ekf: &self.ekf,
            gps: self.physics.measurement().gps,
            frame: &self.frame,
        };
        telemetry::build(s, &snap)
    }

    /// One physics + autopilot step, then the telemetry that has fallen due.
    pub fn step(&mut self, out: &mut Vec<Outgoing>) {
        let t = self.physics.time();
        let dt = self.physics.dt();
        // The estimate (GLOBAL_POSITION_INT's source): after a GPS loss it dead-reckons,
        // then holds the last position, as EKF3 does (crate::ekf).
        self.ekf.update(&self.physics.measurement(), t, dt);
        self.nav = self.ekf.nav();
        // ekf_check reads the EKF's health: Ekf::position_ok (in nav) and its test ratios.
        debug_assert_eq!(self.nav.position_ok, self.ekf.position_ok());
        let o = self
            .autopilot
            .update_with_variances(t, dt, &self.nav, self.ekf.variances());
        self.physics.set_pwm(o.steering as f64, o.throttle as f64);
        self.physics.step();
        // Failsafe STATUSTEXTs (crate::failsafe) go to every link, like gcs().send_text.
        let texts = self.autopilot.failsafe.take_texts();
        if let Some(df) = self.dataflash.as_mut() {
            df.texts(self.physics.time_us(), &texts);
            df.step(&Snapshot {
                time_us: self.physics.time_us(),
                autopilot: &self.autopilot,
                nav: &self.nav,
                ekf: &self.ekf,
                gps: self.physics.measurement().gps,
                frame: &self.frame,
            });
        }
        for (severity, text) in texts {
            for m in msg::statustext(severity, &text, 0) {
                out.push(Outgoing {
                    dest: Dest::All,
                    msg: m,
                });
            }
        }
        if self.channels.is_empty() {
            return;
        }
        let now = self.time_us();
        let stalled = self.physics.time() < self.stall_until;
        let mut due = std::mem::take(&mut self.due);
        due.clear();
        self.channels.due(now, stalled, &mut due);
        for (ch, s) in due.iter() {
            let msg = self.build(*s);
            for id in self.channels.members(*ch) {
                out.push(Outgoing {
                    dest: Dest::Peer(id),
                    msg: msg.clone(),
                });
            }
        }
        self.due = due;
    }

    /// Whether a message addressed by `msg`'s target fields is for us (0 = broadcast).
    pub fn is_for_us(&self, msg: &MavMessage) -> bool {
        self.address().accepts(
            msg.target_system_id().unwrap_or(0),
            msg.target_component_id().unwrap_or(0),
        )
    }

    /// What the parameter table reads and writes, gathered from the parts that own it.
    pub fn settings(&self) -> Settings {
        Settings {
            autopilot: self.autopilot.params.clone(),
            environment: self.physics.environment.clone(),
            sensors: self.physics.sensors.clone(),
            faults: self.faults,
            tlm_stall_s: self.stall_remaining(),
            output: self.autopilot.output.params.clone(),
            loop_rate_hz: 1.0 / self.physics.dt(),
        }
    }

    /// Write `s` back to the parts that own it.
    pub fn apply_settings(&mut self, s: Settings) {
        self.autopilot.params = s.autopilot;
        self.physics.environment = s.environment;
        self.physics.sensors = s.sensors;
        self.faults = s.faults;
        self.stall_until = self.physics.time() + s.tlm_stall_s;
        self.autopilot.output.params = s.output;
    }

    /// Handle one message from `peer`.
    pub fn handle(
        &mut self,
        peer: PeerId,
        h: &MavHeader,
        msg: &MavMessage,
        out: &mut Vec<Outgoing>,
    ) {
        if !self.is_for_us(msg) {
            return;
        }
        if let Some(req) = TABLE.request(self.address(), true, msg) {
            self.param_request(peer, req, out);
            return;
        }
        let t = self.physics.time();
        let sender = Address::of_sender(h);
        match msg {
            MavMessage::COMMAND_LONG(c) => {
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ];
                // ArduPilot acknowledges first, then sends what was asked for.
                let mut extra = Vec::new();
                let r = self.command(peer, c.command, p, &mut extra);
                self.ack(peer, h, c.command, r, out);
                out.append(&mut extra);
            }
            MavMessage::COMMAND_INT(c) => {
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
                ];
                // ArduPilot acknowledges first, then sends what was asked for.
                let mut extra = Vec::new();
                let r = self.command(peer, c.command, p, &mut extra);
                self.ack(peer, h, c.command, r, out);
                out.append(&mut extra);
            }
            MavMessage::SET_MODE(m) => {
                // Deprecated; newer ArduPilot handles it but sends no COMMAND_ACK.
                let _ =
                    self.autopilot
                        .set_mode(m.base_mode.bits() as u32, m.custom_mode, &self.nav);
            }
            MavMessage::RC_CHANNELS_OVERRIDE(r) => {
                let ch = msg::override_channels(r);
                self.autopilot.rc_override(sender.system, ch, t);
            }
            MavMessage::HEARTBEAT(_) => self.autopilot.heartbeat_from(sender.system, t),
            MavMessage::MANUAL_CONTROL(m) => {
                self.autopilot
                    .manual_control(sender.system, m.target, m.y, m.z, t);
            }
            MavMessage::REQUEST_DATA_STREAM(r) => {
                let now = self.time_us();
                if let Some(s) = self.channels.schedule_mut(peer) {
                    s.request_data_stream(r, now);
                }
            }
            MavMessage::TIMESYNC(ts) => {
                if let Some(m) = version::timesync_reply(ts, self.time_us(), sender) {
                    out.push(Outgoing {
                        dest: Dest::Peer(peer),
                        msg: m,
                    });
                }
            }
            MavMessage::AUTOPILOT_VERSION_REQUEST(_) => out.push(Outgoing {
                dest: Dest::Peer(peer),
                msg: version::autopilot_version(self.sysid() as u64),
            }),
            _ => {
                let mut replies = Vec::new();
                let home = self.frame.home();
                if self.missions.handle(peer, sender, msg, &home, &mut replies) {
                    out.extend(replies.into_iter().map(|(p, msg)| Outgoing {
                        dest: Dest::Peer(p),
                        msg,
                    }));
                }
            }
        }
    }

    /// The parameter protocol (GCS_Param.cpp): a list or a read answers the asking peer; a
    /// set that passes the table's checks is announced to every peer, a refused one answers
    /// the asking peer with the unchanged value.
    fn param_request(&mut self, peer: PeerId, req: ParamRequest, out: &mut Vec<Outgoing>) {
        let to_peer = |msg| Outgoing {
            dest: Dest::Peer(peer),
            msg,
        };
        match req {
            ParamRequest::List => {
                let s = self.settings();
                out.extend(TABLE.all_msgs(&s).into_iter().map(to_peer));
            }
            ParamRequest::Read(i) => out.extend(TABLE.value_msg(&self.settings(), i).map(to_peer)),
            ParamRequest::Set { index, value } => {
                let name = TABLE.defs()[index].name;
                let mut s = self.settings();
                let dest = match params::set(&mut s, name, value) {
                    Ok(_) => {
                        tracing::info!(%name, value, "parameter set");
                        if let Some(df) = self.dataflash.as_mut() {
                            df.param_changed(self.physics.time_us(), index, &s);
                        }
                        self.apply_settings(s);
                        Dest::All
                    }
                    Err(e) => {
                        tracing::info!(%e, "parameter set refused");
                        Dest::Peer(peer)
                    }
                };
                if let Some(msg) = TABLE.value_msg(&self.settings(), index) {
                    out.push(Outgoing { dest, msg });
                }
            }
        }
    }

    fn ack(
        &self,
        peer: PeerId,
        h: &MavHeader,
        command: MavCmd,
        result: MavResult,
        out: &mut Vec<Outgoing>,
    ) {
        out.push(Outgoing {
            dest: Dest::Peer(peer),
            msg: msg::command_ack(Address::of_sender(h), command, result),
        });
    }

    fn command(
        &mut self,
        peer: PeerId,
        cmd: MavCmd,
        p: [f32; 7],
        out: &mut Vec<Outgoing>,
    ) -> MavResult {
        use MavResult::*;
        let now = self.time_us();
        match cmd {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let (Some(base), Some(mode)) = (finite_f32(p[0]), finite_f32(p[1])) else {
                    return MAV_RESULT_DENIED;
                };
                if base < 0.0 || mode < 0.0 || base > u32::MAX as f64 || mode > u32::MAX as f64 {
                    return MAV_RESULT_DENIED;
                }
                match self.autopilot.set_mode(base as u32, mode as u32, &self.nav) {
                    Ok(()) => MAV_RESULT_ACCEPTED,
                    Err(ModeRefusal::NotCustom) => MAV_RESULT_DENIED,
                    Err(ModeRefusal::Failed) => MAV_RESULT_FAILED,
                }
            }
            // handle_command_component_arm_disarm: exactly 1 arms, exactly 0 disarms.
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                if p[0] == 1.0 || p[0] == 0.0 {
                    self.autopilot.set_armed(p[0] == 1.0);
                    MAV_RESULT_ACCEPTED
                } else {
                    MAV_RESULT_UNSUPPORTED
                }
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => match self.channels.schedule_mut(peer) {
                Some(s) => s.set_message_interval(p[0], p[1], now),
                None => MAV_RESULT_FAILED,
            },
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                if !version::capabilities_request_ok(p[0]) {
                    return MAV_RESULT_FAILED;
                }
                out.push(Outgoing {
                    dest: Dest::Peer(peer),
                    msg: version::autopilot_version(self.sysid() as u64),
                });
                MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE if p[0] == AUTOPILOT_VERSION_DATA::ID as f32 => {
                out.push(Outgoing {
                    dest: Dest::Peer(peer),
                    msg: version::autopilot_version(self.sysid() as u64),
                });
                MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                let Some(id) = finite_f32(p[0]).filter(|x| *x >= 0.0) else {
                    return MAV_RESULT_FAILED;
                };
                let Some(s) = Stream::from_id(id as u32) else {
                    return MAV_RESULT_FAILED;
                };
                out.push(Outgoing {
                    dest: Dest::Peer(peer),
                    msg: self.build(s),
                });
                MAV_RESULT_ACCEPTED
            }
            _ => MAV_RESULT_UNSUPPORTED,
        }
    }
}
