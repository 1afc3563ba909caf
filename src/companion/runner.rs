//! The companion's loop: link, telemetry, engage state machine, controller, parameters.
//!
//! [`Companion`] holds everything that survives a reconnect and handles one message or timer
//! at a time without awaiting, collecting what to send in an outbox; [`run_until`] owns the
//! link, the timers and the reconnects. Controller steps are taken when telemetry arrives,
//! spaced by the autopilot's `time_boot_ms`, so the behaviour does not depend on how fast the
//! autopilot's clock runs against the wall clock.

use std::collections::VecDeque;
use std::future::Future;
use std::time::{Duration, Instant};

use holdfast_core::control::{DpController, DpStep, Fallback};
use holdfast_core::model::frames::{wrap_pi, GeoPoint, Pose};
use holdfast_core::model::vessel::{State, Tau};
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavSeverity, MavType,
    COMMAND_INT_DATA, COMMAND_LONG_DATA, RC_CHANNELS_DATA,
};
use mavlink::MavHeader;
use tokio::sync::{oneshot, watch};
use tracing::{debug, error, info, warn};

use super::clock::ApClock;
use super::config::{rover_mode, CompanionConfig};
use super::engage::{Action, Context, EngageMachine, EngageParams, Event, Phase};
use super::flightlog::{FlightLog, Row};
use super::link::Link;
use super::messages as msg;
use super::params::{self, Tunables, PARAMS};
use super::telemetry::{Smoothing, Telemetry};

/// Message ids holdfast asks the autopilot to stream.
const MSG_GLOBAL_POSITION_INT: u32 = 33;
const MSG_ATTITUDE: u32 = 30;
const MSG_RC_CHANNELS: u32 = 65;
const MSG_HEARTBEAT: u32 = 0;
/// Wall-clock period of the housekeeping tick.
const TICK: Duration = Duration::from_millis(20);
/// Override values remembered per channel for telling the pilot's sticks from holdfast's own
/// overrides echoed in RC_CHANNELS.
const OVERRIDE_HISTORY: usize = 20;

/// What the companion is doing, for tests, the demo and logs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CompanionStatus {
    /// A link is open and the autopilot's HEARTBEAT is being heard.
    pub connected: bool,
    /// The autopilot's system and component id.
    pub autopilot: Option<(u8, u8)>,
    /// `idle`, `engaging`, `engaged` or `stopped`.
    pub phase: &'static str,
    /// The autopilot's mode and arming state.
    pub mode: Option<u32>,
    pub armed: bool,
    /// The target in the local frame and as WGS84.
    pub target: Option<Pose>,
    pub target_geo: Option<GeoPoint>,
    /// Autopilot time (s) of the last controller step, and the step count since start.
    pub last_step_t: Option<f64>,
    pub steps: u64,
    /// Distance (m) and heading error (rad) to the target at the last step.
    pub position_error: Option<f64>,
    pub heading_error: Option<f64>,
    pub z2_inf: Option<f64>,
    pub mcc_on: bool,
    /// The last override sent (steering, throttle), `None` when not overriding.
    pub pwm: Option<(u16, u16)>,
    /// Reconnections after the first connection.
    pub reconnects: u32,
}

#[derive(Debug, Clone, Copy)]
struct IntervalRequest {
    id: u32,
    hz: f64,
    sent: Option<Instant>,
    attempts: u32,
    done: bool,
}

/// The state of the companion across reconnects.
pub struct Companion {
    cfg: CompanionConfig,
    tunables: Tunables,
    ctl: DpController,
    sm: EngageMachine,
    tel: Telemetry,
    clock: ApClock,
    autopilot: Option<(u8, u8)>,
    last_heartbeat: Option<Instant>,
    link_up: bool,
    intervals: Vec<IntervalRequest>,
    last_step_t: f64,
    last_pwm: Option<(u16, u16)>,
    sent_history: VecDeque<(u16, u16)>,
    /// Forward/reverse branch of the thruster for the last command (with hysteresis).
    reverse_thrust: bool,
    fallback: bool,
    mcc_on: bool,
    last_named_t: f64,
    statustext_id: u16,
    log: Option<FlightLog>,
    status: CompanionStatus,
    status_tx: watch::Sender<CompanionStatus>,
    outbox: Vec<MavMessage>,
}

impl Companion {
    pub fn new(cfg: CompanionConfig) -> anyhow::Result<(Self, watch::Receiver<CompanionStatus>)> {
        cfg.validate()?;
        let ctl = DpController::new(&cfg.controller)
            .map_err(|e| anyhow::anyhow!("controller configuration: {e}"))?;
        let log =
            match &cfg.log.csv {
                Some(p) => Some(FlightLog::create(p).map_err(|e| {
                    anyhow::anyhow!("cannot create flight log {}: {e}", p.display())
                })?),
                None => None,
            };
        let sm = EngageMachine::new(EngageParams {
            takeover_mode: cfg.engage.takeover_mode,
            trigger_mode: cfg.engage.trigger_mode,
            mode_timeout: cfg.engage.mode_timeout_s,
            max_attempts: 3,
        });
        let tunables = Tunables {
            controller: cfg.controller,
            stale_limit_s: cfg.engage.stale_limit_s,
            rc_deadband_pwm: cfg.rc.deadband_pwm as f64,
        };
        let status = CompanionStatus {
            phase: "idle",
            ..Default::default()
        };
        let (status_tx, status_rx) = watch::channel(status.clone());
        Ok((
            Companion {
                tunables,
                ctl,
                sm,
                tel: Telemetry::with_smoothing(Smoothing {
                    position: cfg.estimator.position_gain,
                    velocity: cfg.estimator.velocity_gain,
                    yaw: cfg.estimator.yaw_gain,
                }),
                clock: ApClock::new(),
                autopilot: None,
                last_heartbeat: None,
                link_up: false,
                intervals: Vec::new(),
                last_step_t: f64::NEG_INFINITY,
                last_pwm: None,
                sent_history: VecDeque::new(),
                reverse_thrust: false,
                fallback: false,
                mcc_on: false,
                last_named_t: f64::NEG_INFINITY,
                statustext_id: 0,
                log,
                status,
                status_tx,
                outbox: Vec::new(),
                cfg,
            },
            status_rx,
        ))
    }

    fn me(&self) -> (u8, u8) {
        (self.cfg.link.sysid, self.cfg.link.compid)
    }

    fn stale_limit(&self) -> f64 {
        self.tunables.stale_limit_s
    }

    /// Autopilot time now (s); 0 before any timestamped message.
    fn now(&self, wall: Instant) -> f64 {
        self.clock.now(wall).unwrap_or(0.0)
    }

    fn context(&self, wall: Instant) -> Context {
        let now = self.now(wall);
        let fix = if self.tel.fresh(now, self.stale_limit()) {
            self.tel.estimate().map(|e| e.pose)
        } else {
            None
        };
        Context { now, fix }
    }

    fn take_outbox(&mut self) -> Vec<MavMessage> {
        std::mem::take(&mut self.outbox)
    }

    fn status_text(&mut self, severity: MavSeverity, text: &str) {
        match severity {
            MavSeverity::MAV_SEVERITY_EMERGENCY
            | MavSeverity::MAV_SEVERITY_ALERT
            | MavSeverity::MAV_SEVERITY_CRITICAL
            | MavSeverity::MAV_SEVERITY_ERROR
            | MavSeverity::MAV_SEVERITY_WARNING => warn!("{text}"),
            _ => info!("{text}"),
        }
        self.statustext_id = self.statustext_id.wrapping_add(1).max(1);
        let frames = msg::statustext(severity, text, self.statustext_id);
        self.outbox.extend(frames);
    }

    fn publish(&mut self) {
        self.status.connected = self.link_up;
        self.status.autopilot = self.autopilot;
        self.status.phase = match self.sm.phase() {
            Phase::Idle => "idle",
            Phase::Engaging { .. } => "engaging",
            Phase::Engaged { .. } => "engaged",
            Phase::Stopped => "stopped",
        };
        self.status.mode = self.sm.mode();
        self.status.armed = self.sm.armed();
        self.status.target = self.sm.controlling();
        self.status.target_geo = self.status.target.and_then(|t| self.tel.geo_of(&t));
        self.status.pwm = self.last_pwm;
        self.status.mcc_on = self.mcc_on;
        self.status_tx.send_if_modified(|s| {
            if *s != self.status {
                *s = self.status.clone();
                true
            } else {
                false
            }
        });
    }

    /// Apply the engage machine's actions. `command` is the COMMAND_LONG/INT being handled (its
    /// sender and id), for Accept/Refuse.
    fn apply(&mut self, actions: Vec<Action>, command: Option<((u8, u8), MavCmd)>) {
        for a in actions {
            match a {
                Action::Control { target } => {
                    self.ctl.reset();
                    self.ctl.set_goal_heading(target.psi);
                    self.last_step_t = f64::NEG_INFINITY;
                    self.fallback = false;
                    self.mcc_on = false;
                    if let Some(g) = self.tel.geo_of(&target) {
                        info!(
                            "target lat {:.7} lon {:.7} yaw {:.1} deg",
                            g.lat_deg,
                            g.lon_deg,
                            target.to_ned().2.to_degrees()
                        );
                    }
                }
                Action::Release => self.release(),
                Action::SetMode(m) => {
                    if let Some(ap) = self.autopilot {
                        info!("commanding {}", rover_mode::name(m));
                        self.outbox.push(msg::set_mode(ap, m));
                    }
                }
                Action::Status(sev, text) => self.status_text(sev, &text),
                Action::Accept => {
                    if let Some((to, cmd)) = command {
                        self.outbox
                            .push(msg::command_ack(to, cmd, MavResult::MAV_RESULT_ACCEPTED));
                    }
                }
                Action::Refuse(why) => {
                    if let Some((to, cmd)) = command {
                        self.outbox
                            .push(msg::command_ack(to, cmd, MavResult::MAV_RESULT_DENIED));
                    }
                    self.status_text(MavSeverity::MAV_SEVERITY_WARNING, &why);
                }
            }
        }
        // Control may have started: take the first step now rather than at the next sample.
        self.maybe_step();
        self.publish();
    }

    fn event(&mut self, wall: Instant, ev: Event) {
        let ctx = self.context(wall);
        let actions = self.sm.handle(&ctx, ev);
        self.apply(actions, None);
    }

    fn release(&mut self) {
        let Some(ap) = self.autopilot else { return };
        let ch = [
            (self.cfg.rc.steering_channel, msg::RC_RELEASE),
            (self.cfg.rc.throttle_channel, msg::RC_RELEASE),
        ];
        // Twice: over UDP a single lost datagram would leave the last command for
        // RC_OVERRIDE_TIME.
        self.outbox.push(msg::rc_override(ap, &ch));
        self.outbox.push(msg::rc_override(ap, &ch));
        self.last_pwm = None;
        self.reverse_thrust = false;
        self.sent_history.clear();
        if let Some(log) = &mut self.log {
            let _ = log.flush();
        }
    }

    /// Handle one frame from the link.
    pub fn on_message(&mut self, wall: Instant, h: MavHeader, m: MavMessage) {
        let sender = sender(&h);
        let from_ap = self.autopilot == Some(sender);
        match &m {
            MavMessage::HEARTBEAT(hb) => {
                if !from_ap {
                    let is_autopilot = hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                        && !matches!(
                            hb.mavtype,
                            MavType::MAV_TYPE_GCS | MavType::MAV_TYPE_ONBOARD_CONTROLLER
                        )
                        && h.component_id == self.cfg.link.target_compid
                        && (self.cfg.link.target_sysid == 0
                            || self.cfg.link.target_sysid == sender.0);
                    if !is_autopilot || self.autopilot.is_some() {
                        return;
                    }
                    info!(
                        "autopilot {}/{} ({:?}) found",
                        h.system_id, h.component_id, hb.mavtype
                    );
                    self.autopilot = Some(sender);
                }
                if !self.link_up {
                    self.link_up = true;
                    self.request_telemetry();
                }
                self.last_heartbeat = Some(wall);
                let armed = hb
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                self.event(
                    wall,
                    Event::Heartbeat {
                        mode: hb.custom_mode,
                        armed,
                    },
                );
            }
            MavMessage::GLOBAL_POSITION_INT(p) if from_ap => {
                self.clock.observe(wall, p.time_boot_ms as f64 * 1e-3);
                if let Err(e) = self.tel.on_global_position(p) {
                    debug!("GLOBAL_POSITION_INT refused: {e}");
                }
                self.maybe_step();
            }
            MavMessage::ATTITUDE(a) if from_ap => {
                self.clock.observe(wall, a.time_boot_ms as f64 * 1e-3);
                if let Err(e) = self.tel.on_attitude(a) {
                    debug!("ATTITUDE refused: {e}");
                }
                self.maybe_step();
            }
            MavMessage::SYSTEM_TIME(t) if from_ap && t.time_boot_ms > 0 => {
                self.clock.observe(wall, t.time_boot_ms as f64 * 1e-3);
            }
            MavMessage::RC_CHANNELS(rc) if from_ap => {
                self.clock.observe(wall, rc.time_boot_ms as f64 * 1e-3);
                if self.sm.controlling().is_some() && self.pilot_moved_sticks(rc) {
                    self.event(wall, Event::StickInput);
                }
            }
            MavMessage::COMMAND_ACK(ack) if from_ap => {
                let for_me = (ack.target_system == 0 && ack.target_component == 0)
                    || (ack.target_system, ack.target_component) == self.me();
                if for_me {
                    self.on_ack(wall, ack.command, ack.result);
                }
            }
            MavMessage::COMMAND_LONG(c) if self.addressed(c.target_system, c.target_component) => {
                self.on_command_long(wall, &h, c);
            }
            MavMessage::COMMAND_INT(c) if self.addressed(c.target_system, c.target_component) => {
                self.on_command_int(wall, &h, c);
            }
            MavMessage::PARAM_REQUEST_LIST(r)
                if self.addressed(r.target_system, r.target_component) =>
            {
                for (i, p) in PARAMS.iter().enumerate() {
                    self.outbox.push(msg::param_value(
                        p.name,
                        (p.get)(&self.tunables),
                        i,
                        PARAMS.len(),
                    ));
                }
            }
            MavMessage::PARAM_REQUEST_READ(r)
                if self.addressed(r.target_system, r.target_component) =>
            {
                let name = msg::char_array_str(&r.param_id);
                let i = if r.param_index >= 0 {
                    Some(r.param_index as usize).filter(|i| *i < PARAMS.len())
                } else {
                    params::index_of(&name)
                };
                if let Some(i) = i {
                    self.send_param(i);
                }
            }
            MavMessage::PARAM_SET(s) if self.addressed(s.target_system, s.target_component) => {
                let name = msg::char_array_str(&s.param_id);
                self.on_param_set(&name, s.param_value as f64);
            }
            _ => {}
        }
    }

    /// A message for holdfast: its component exactly (not a broadcast, which is the
    /// autopilot's business), and its system or any.
    fn addressed(&self, sys: u8, comp: u8) -> bool {
        comp == self.cfg.link.compid && (sys == 0 || sys == self.cfg.link.sysid)
    }

    fn send_param(&mut self, i: usize) {
        let p = &PARAMS[i];
        self.outbox.push(msg::param_value(
            p.name,
            (p.get)(&self.tunables),
            i,
            PARAMS.len(),
        ));
    }

    fn on_param_set(&mut self, name: &str, value: f64) {
        let Some(i) = params::index_of(name) else {
            debug!("PARAM_SET of unknown {name}");
            return;
        };
        match params::with_value(&self.tunables, name, value) {
            Ok(next) => match self.ctl.reconfigure(&next.controller) {
                Ok(()) => {
                    self.tunables = next;
                    info!("{name} = {value}");
                    self.status_text(
                        MavSeverity::MAV_SEVERITY_INFO,
                        &format!("holdfast: {name} set"),
                    );
                }
                Err(e) => {
                    self.status_text(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        &format!("holdfast: {name} refused: {e}"),
                    );
                }
            },
            Err(e) => {
                self.status_text(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("holdfast: refused {e}"),
                );
            }
        }
        self.send_param(i);
    }

    fn on_ack(&mut self, wall: Instant, command: MavCmd, result: MavResult) {
        match command {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let accepted = result == MavResult::MAV_RESULT_ACCEPTED;
                if !accepted {
                    warn!("DO_SET_MODE answered {result:?}");
                }
                self.event(wall, Event::ModeAck { accepted });
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                // The ACK does not say which message: it answers the oldest request pending.
                if let Some(r) = self
                    .intervals
                    .iter_mut()
                    .find(|r| !r.done && r.sent.is_some())
                {
                    r.done = true;
                    if result == MavResult::MAV_RESULT_ACCEPTED {
                        debug!("message {} at {} Hz accepted", r.id, r.hz);
                    } else {
                        let text = format!("holdfast: rate of msg {} refused ({result:?})", r.id);
                        self.status_text(MavSeverity::MAV_SEVERITY_WARNING, &text);
                    }
                }
                self.send_next_interval(wall);
            }
            _ => {}
        }
    }

    fn on_command_long(&mut self, wall: Instant, h: &MavHeader, c: &COMMAND_LONG_DATA) {
        let from = sender(h);
        match c.command {
            MavCmd::MAV_CMD_DO_REPOSITION => {
                let lat = c.param5 as f64;
                let lon = c.param6 as f64;
                let geo = (lat.is_finite() && lon.is_finite() && !(lat == 0.0 && lon == 0.0))
                    .then(|| GeoPoint::new(lat, lon, 0.0));
                self.reposition(wall, from, c.command, geo, c.param4 as f64);
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => self.arm_disarm(wall, from, c.param1),
            other => self.outbox.push(msg::command_ack(
                from,
                other,
                MavResult::MAV_RESULT_UNSUPPORTED,
            )),
        }
    }

    fn on_command_int(&mut self, wall: Instant, h: &MavHeader, c: &COMMAND_INT_DATA) {
        let from = sender(h);
        match c.command {
            MavCmd::MAV_CMD_DO_REPOSITION => {
                let geo = (!(c.x == 0 && c.y == 0) && c.x != i32::MAX && c.y != i32::MAX)
                    .then(|| GeoPoint::from_e7(c.x, c.y, 0));
                self.reposition(wall, from, c.command, geo, c.param4 as f64);
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => self.arm_disarm(wall, from, c.param1),
            other => self.outbox.push(msg::command_ack(
                from,
                other,
                MavResult::MAV_RESULT_UNSUPPORTED,
            )),
        }
    }

    /// DO_REPOSITION: `geo` (None = the current position) and `yaw_deg` (NED, NaN = the
    /// current heading).
    fn reposition(
        &mut self,
        wall: Instant,
        from: (u8, u8),
        cmd: MavCmd,
        geo: Option<GeoPoint>,
        yaw_deg: f64,
    ) {
        let ctx = self.context(wall);
        let current = ctx.fix;
        let target = match (geo, current) {
            (_, None) => None,
            (Some(g), Some(cur)) if g.is_valid() => {
                let yaw = if yaw_deg.is_finite() {
                    yaw_deg.to_radians()
                } else {
                    cur.to_ned().2
                };
                self.tel.pose_of(&g, yaw)
            }
            (Some(_), Some(_)) => {
                self.outbox
                    .push(msg::command_ack(from, cmd, MavResult::MAV_RESULT_DENIED));
                self.status_text(MavSeverity::MAV_SEVERITY_WARNING, "holdfast: bad position");
                return;
            }
            (None, Some(cur)) => {
                let mut p = cur;
                if yaw_deg.is_finite() {
                    p = Pose::from_ned(cur.y, cur.x, yaw_deg.to_radians());
                }
                Some(p)
            }
        };
        let ev = match target {
            Some(t) => Event::Reposition(t),
            None => Event::EngageHere,
        };
        let actions = self.sm.handle(&ctx, ev);
        self.apply(actions, Some((from, cmd)));
    }

    /// COMPONENT_ARM_DISARM to holdfast: 1 = hold here, 0 = let go (leaving the boat in HOLD).
    fn arm_disarm(&mut self, wall: Instant, from: (u8, u8), param1: f32) {
        let ev = if param1 == 1.0 {
            Event::EngageHere
        } else if param1 == 0.0 {
            Event::Disengage
        } else {
            self.outbox.push(msg::command_ack(
                from,
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                MavResult::MAV_RESULT_DENIED,
            ));
            return;
        };
        let ctx = self.context(wall);
        let actions = self.sm.handle(&ctx, ev);
        self.apply(actions, Some((from, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)));
    }

    /// A watched channel is pilot input if it is a real value further than the deadband from
    /// both its trim and every override holdfast sent recently (ArduPilot reports overridden
    /// channels with the override value).
    fn pilot_moved_sticks(&self, rc: &RC_CHANNELS_DATA) -> bool {
        let raw = [
            rc.chan1_raw,
            rc.chan2_raw,
            rc.chan3_raw,
            rc.chan4_raw,
            rc.chan5_raw,
            rc.chan6_raw,
            rc.chan7_raw,
            rc.chan8_raw,
            rc.chan9_raw,
            rc.chan10_raw,
            rc.chan11_raw,
            rc.chan12_raw,
            rc.chan13_raw,
            rc.chan14_raw,
            rc.chan15_raw,
            rc.chan16_raw,
            rc.chan17_raw,
            rc.chan18_raw,
        ];
        let db = self.tunables.rc_deadband_pwm;
        let trim = self.cfg.actuator.pwm_trim;
        self.cfg.rc.watch_channels.iter().any(|&ch| {
            if ch as usize > rc.chancount as usize {
                return false;
            }
            let v = raw[ch as usize - 1];
            if v == 0 || v == u16::MAX {
                return false;
            }
            let v = v as f64;
            if (v - trim).abs() <= db {
                return false;
            }
            let own = |(s, t): &(u16, u16)| {
                if ch == self.cfg.rc.steering_channel {
                    Some(*s)
                } else if ch == self.cfg.rc.throttle_channel {
                    Some(*t)
                } else {
                    None
                }
            };
            !self
                .sent_history
                .iter()
                .filter_map(own)
                .any(|o| (v - o as f64).abs() <= db)
        })
    }

    fn request_telemetry(&mut self) {
        let hz = self.cfg.link.telemetry_hz;
        self.intervals = [
            (MSG_GLOBAL_POSITION_INT, hz),
            (MSG_ATTITUDE, hz),
            (MSG_RC_CHANNELS, self.cfg.link.rc_channels_hz),
            (MSG_HEARTBEAT, self.cfg.link.heartbeat_hz),
        ]
        .into_iter()
        .map(|(id, hz)| IntervalRequest {
            id,
            hz,
            sent: None,
            attempts: 0,
            done: false,
        })
        .collect();
        self.send_next_interval(Instant::now());
    }

    /// One SET_MESSAGE_INTERVAL in flight at a time, so each ACK is matched to its request.
    fn send_next_interval(&mut self, wall: Instant) {
        let Some(ap) = self.autopilot else { return };
        if let Some(r) = self.intervals.iter_mut().find(|r| !r.done) {
            let due = r
                .sent
                .is_none_or(|s| wall.duration_since(s) >= Duration::from_secs(1));
            if !due {
                return;
            }
            if r.attempts >= 5 {
                r.done = true;
                let id = r.id;
                self.status_text(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("holdfast: no answer to rate request of msg {id}"),
                );
                return;
            }
            r.attempts += 1;
            r.sent = Some(wall);
            let m = msg::set_message_interval(ap, r.id, r.hz);
            self.outbox.push(m);
        }
    }

    /// Take a controller step if holdfast is controlling and fresh telemetry has advanced by a
    /// control period since the last step.
    fn maybe_step(&mut self) {
        let Some(target) = self.sm.controlling() else {
            return;
        };
        let (Some(p), Some(a)) = (self.tel.position().copied(), self.tel.attitude().copied())
        else {
            return;
        };
        let period = self.cfg.control_period();
        let t = p.t.max(a.t);
        if p.t <= self.last_step_t
            || a.t <= self.last_step_t
            || t - self.last_step_t < 0.75 * period
        {
            return;
        }
        if !self.tel.fresh(t, self.stale_limit()) {
            return;
        }
        let Some(est) = self.tel.estimate() else {
            return;
        };
        self.last_step_t = t;
        let x = est.relative_to(&target);
        let step = self.ctl.step(&x);
        let tau = self.safe_tau(&step);
        let pwm = self
            .cfg
            .actuator
            .tau_to_pwm_with_hysteresis(&tau, &mut self.reverse_thrust);
        if let Some(ap) = self.autopilot {
            self.outbox.push(msg::rc_override(
                ap,
                &[
                    (self.cfg.rc.steering_channel, pwm.0),
                    (self.cfg.rc.throttle_channel, pwm.1),
                ],
            ));
        }
        self.last_pwm = Some(pwm);
        self.sent_history.push_back(pwm);
        while self.sent_history.len() > OVERRIDE_HISTORY {
            self.sent_history.pop_front();
        }
        self.report_step(t, &target, &est.pose, &x, &step, pwm);
    }

    /// The step's command, with NaN replaced by zero and clamped to the limits again.
    fn safe_tau(&self, step: &DpStep) -> Tau {
        let t = step.tau;
        let t = Tau::new(
            if t[0].is_finite() { t[0] } else { 0.0 },
            if t[1].is_finite() { t[1] } else { 0.0 },
        );
        self.ctl.saturate(&t)
    }

    fn report_step(
        &mut self,
        t: f64,
        target: &Pose,
        pose: &Pose,
        x: &State,
        step: &DpStep,
        pwm: (u16, u16),
    ) {
        let fallback = matches!(step.fallback, Some(Fallback::NotConverging(_)));
        if fallback != self.fallback {
            self.fallback = fallback;
            if fallback {
                self.status_text(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    "holdfast: outside region of convergence, SF only",
                );
            } else {
                self.status_text(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "holdfast: back inside region of convergence",
                );
            }
        }
        if step.mcc_on != self.mcc_on {
            self.mcc_on = step.mcc_on;
            let text = if step.mcc_on {
                "holdfast: MCC on"
            } else {
                "holdfast: MCC off"
            };
            self.status_text(MavSeverity::MAV_SEVERITY_INFO, text);
        }
        let err = (pose.x - target.x).hypot(pose.y - target.y);
        let hdg = wrap_pi(pose.psi - target.psi);
        let nv_period = if self.cfg.log.named_value_hz > 0.0 {
            1.0 / self.cfg.log.named_value_hz
        } else {
            0.0
        };
        if t - self.last_named_t >= nv_period * 0.99 || t < self.last_named_t {
            self.last_named_t = t;
            let ms = (t * 1e3).round() as u32;
            if let Some(z) = step.z2_inf.filter(|z| z.is_finite()) {
                self.outbox.push(msg::named_value(ms, "z2_inf", z));
            }
            if let Some(v) = step.lyapunov_v.filter(|v| v.is_finite()) {
                self.outbox.push(msg::named_value(ms, "lyap_V", v));
            }
            self.outbox.push(msg::named_value(ms, "pos_err", err));
            self.outbox
                .push(msg::named_value(ms, "hdg_err", hdg.to_degrees()));
        }
        self.status.last_step_t = Some(t);
        self.status.steps += 1;
        self.status.position_error = Some(err);
        self.status.heading_error = Some(hdg);
        self.status.z2_inf = step.z2_inf;
        let phase = if self.sm.engaged() {
            "engaged"
        } else {
            "engaging"
        };
        let mode = self.sm.mode();
        if let Some(log) = &mut self.log {
            let row = Row {
                t,
                mode,
                phase,
                target,
                pose,
                x,
                step,
                pwm,
            };
            let flush = self.status.steps % 50 == 0;
            if let Err(e) = log
                .write(&row)
                .and_then(|_| if flush { log.flush() } else { Ok(()) })
            {
                error!("flight log: {e}; logging stops");
                self.log = None;
            }
        }
    }

    /// Housekeeping: mode-change timeouts, staleness, link timeout, rate requests.
    pub fn on_tick(&mut self, wall: Instant) {
        self.event(wall, Event::Tick);
        let now = self.now(wall);
        if self.sm.controlling().is_some() && !self.tel.fresh(now, self.stale_limit()) {
            let limit = self.stale_limit();
            let age = self.tel.age(now).unwrap_or(f64::INFINITY);
            // Autopilot time is extrapolated from the wall clock here; a HEARTBEAT heard while
            // the data was already going stale shows that the autopilot is running and
            // sending, but not telemetry. Without one (the autopilot process or holdfast's own
            // reader was not scheduled), wait for it, or for twice the limit.
            let alive = match (self.tel.age(now), self.last_heartbeat) {
                (Some(age), Some(hb)) => self
                    .clock
                    .wall_at(now - age + 0.8 * limit)
                    .is_none_or(|w| hb >= w),
                _ => true,
            };
            if alive || age > 2.0 * limit {
                info!("telemetry age {age:.2} s > {limit:.2} s");
                self.event(wall, Event::Stale);
            }
        }
        if self.link_up {
            let silent = self
                .last_heartbeat
                .map(|t| wall.duration_since(t))
                .unwrap_or_default();
            if silent > self.clock.wall_duration(self.cfg.link.timeout_s) {
                warn!(
                    "no HEARTBEAT from the autopilot for {:.1} s",
                    silent.as_secs_f64()
                );
                self.link_lost(wall);
            }
        }
        self.send_next_interval(wall);
        self.publish();
    }

    /// The wall instant at which the telemetry goes stale while controlling.
    pub fn stale_deadline(&self) -> Option<Instant> {
        self.sm.controlling()?;
        let (p, a) = (self.tel.position()?, self.tel.attitude()?);
        self.clock.wall_at(p.t.min(a.t) + self.stale_limit())
    }

    pub fn link_lost(&mut self, wall: Instant) {
        self.event(wall, Event::LinkLost);
        self.link_up = false;
        self.tel.clear();
        self.publish();
    }

    pub fn shutdown(&mut self, wall: Instant) {
        self.event(wall, Event::Shutdown);
    }

    pub fn heartbeat(&mut self) {
        let active = self.sm.controlling().is_some();
        self.outbox.push(msg::heartbeat(active));
    }
}

/// The sender's (system, component); a MAVLink-2 system id over 255 maps to 0 (nobody).
fn sender(h: &MavHeader) -> (u8, u8) {
    (u8::try_from(h.system_id).unwrap_or(0), h.component_id)
}

/// Send the outbox; an error means the link is gone.
async fn flush(link: &Link, c: &mut Companion) -> Result<(), super::link::LinkError> {
    for m in c.take_outbox() {
        link.send(&m).await?;
    }
    Ok(())
}

/// Run the companion until `stop` resolves: connect, reconnect, and on stop let go (release,
/// HOLD) before returning.
pub async fn run_until(
    cfg: CompanionConfig,
    stop: impl Future<Output = ()>,
    status: Option<watch::Sender<CompanionStatus>>,
) -> anyhow::Result<()> {
    let (mut c, mut rx) = Companion::new(cfg)?;
    if let Some(tx) = status {
        // Forward our status to the caller's channel.
        tokio::spawn(async move {
            while rx.changed().await.is_ok() {
                let s = rx.borrow_and_update().clone();
                if tx.send(s).is_err() {
                    return;
                }
            }
        });
    }
    tokio::pin!(stop);
    let address = c.cfg.link.address.clone();
    let (sysid, compid) = c.me();
    let mut connected_once = false;
    let mut failures = 0u32;
    loop {
        let link = tokio::select! {
            biased;
            _ = &mut stop => {
                c.shutdown(Instant::now());
                return Ok(());
            }
            r = Link::open(&address, sysid, compid) => r,
        };
        let mut link = match link {
            Ok(l) => {
                info!("connected to {address}");
                if connected_once {
                    c.status.reconnects += 1;
                }
                connected_once = true;
                failures = 0;
                l
            }
            Err(e) => {
                failures += 1;
                if failures == 1 || failures % 30 == 0 {
                    warn!("{e} (attempt {failures}); retrying");
                }
                tokio::select! {
                    biased;
                    _ = &mut stop => {
                        c.shutdown(Instant::now());
                        return Ok(());
                    }
                    _ = tokio::time::sleep(Duration::from_secs_f64(c.cfg.link.reconnect_s)) => {}
                }
                continue;
            }
        };
        // Announce ourselves at once: udpout peers learn our address from it.
        c.heartbeat();
        let mut heartbeat = tokio::time::interval(Duration::from_secs(1));
        heartbeat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut tick = tokio::time::interval(TICK);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let lost = loop {
            if let Err(e) = flush(&link, &mut c).await {
                warn!("link: {e}");
                break true;
            }
            let deadline = c
                .stale_deadline()
                .map(tokio::time::Instant::from_std)
                .unwrap_or_else(|| tokio::time::Instant::now() + Duration::from_secs(3600));
            tokio::select! {
                biased;
                _ = &mut stop => {
                    c.shutdown(Instant::now());
                    if let Err(e) = flush(&link, &mut c).await {
                        warn!("could not send the release at shutdown: {e}");
                    }
                    return Ok(());
                }
                m = link.recv() => match m {
                    Some((h, m)) => c.on_message(Instant::now(), h, m),
                    None => {
                        warn!("link to {address} closed");
                        break true;
                    }
                },
                _ = tokio::time::sleep_until(deadline) => c.on_tick(Instant::now()),
                _ = tick.tick() => c.on_tick(Instant::now()),
                _ = heartbeat.tick() => c.heartbeat(),
            }
        };
        if lost {
            c.link_lost(Instant::now());
            c.take_outbox();
            drop(link);
            tokio::select! {
                biased;
                _ = &mut stop => {
                    c.shutdown(Instant::now());
                    return Ok(());
                }
                _ = tokio::time::sleep(Duration::from_secs_f64(c.cfg.link.reconnect_s)) => {}
            }
        }
    }
}

/// A companion running on the current tokio runtime.
pub struct CompanionHandle {
    stop: Option<oneshot::Sender<()>>,
    status: watch::Receiver<CompanionStatus>,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
}

impl CompanionHandle {
    /// The latest status.
    pub fn status(&self) -> CompanionStatus {
        self.status.borrow().clone()
    }

    /// A receiver to wait on status changes.
    pub fn watch(&self) -> watch::Receiver<CompanionStatus> {
        self.status.clone()
    }

    /// Let go (release the overrides, put the boat in HOLD if holdfast was driving) and end.
    pub async fn stop(mut self) -> anyhow::Result<()> {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        (&mut self.task).await?
    }

    /// End without letting go, like a crash (the autopilot's RC_OVERRIDE_TIME takes over).
    pub fn abort(self) {
        self.task.abort();
    }

    pub fn is_finished(&self) -> bool {
        self.task.is_finished()
    }
}

/// Start the companion on the current tokio runtime. The configuration is checked here, so a
/// bad one fails before anything runs.
pub fn spawn(cfg: CompanionConfig) -> anyhow::Result<CompanionHandle> {
    cfg.validate()?;
    DpController::new(&cfg.controller).map_err(|e| anyhow::anyhow!("controller: {e}"))?;
    let (stop_tx, stop_rx) = oneshot::channel::<()>();
    let (status_tx, status_rx) = watch::channel(CompanionStatus {
        phase: "idle",
        ..Default::default()
    });
    let task = tokio::spawn(async move {
        run_until(
            cfg,
            async move {
                let _ = stop_rx.await;
            },
            Some(status_tx),
        )
        .await
    });
    Ok(CompanionHandle {
        stop: Some(stop_tx),
        status: status_rx,
        task,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{MavParamType, PARAM_SET_DATA};

    fn companion() -> Companion {
        Companion::new(CompanionConfig::default()).unwrap().0
    }

    fn rc(ch1: u16, ch3: u16, ch4: u16) -> RC_CHANNELS_DATA {
        RC_CHANNELS_DATA {
            chan1_raw: ch1,
            chan2_raw: 1500,
            chan3_raw: ch3,
            chan4_raw: ch4,
            chancount: 8,
            ..Default::default()
        }
    }

    #[test]
    fn own_overrides_echoed_in_rc_channels_are_not_the_pilot() {
        let mut c = companion();
        c.cfg.rc.watch_channels = vec![1, 3, 4];
        c.sent_history.extend([(1700, 1600), (1750, 1650)]);
        assert!(
            !c.pilot_moved_sticks(&rc(1700, 1600, 1500)),
            "our previous override"
        );
        assert!(
            !c.pilot_moved_sticks(&rc(1740, 1660, 1500)),
            "within the deadband of ours"
        );
        assert!(
            !c.pilot_moved_sticks(&rc(1520, 1480, 1530)),
            "centred sticks"
        );
        assert!(
            c.pilot_moved_sticks(&rc(1500, 1500, 1800)),
            "yaw stick moved"
        );
        assert!(
            c.pilot_moved_sticks(&rc(1200, 1600, 1500)),
            "steering far from ours"
        );
        assert!(
            !c.pilot_moved_sticks(&rc(0, u16::MAX, 1500)),
            "no receiver values"
        );
        let few = RC_CHANNELS_DATA {
            chancount: 2,
            ..rc(1500, 1500, 1900)
        };
        assert!(!c.pilot_moved_sticks(&few), "channel 4 not reported");
    }

    fn param_set(name: &str, v: f32) -> MavMessage {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: 255,
            target_component: 191,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    }

    fn gcs() -> MavHeader {
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        }
    }

    fn param_values(out: &[MavMessage]) -> Vec<(String, f32)> {
        out.iter()
            .filter_map(|m| match m {
                MavMessage::PARAM_VALUE(p) => {
                    Some((msg::char_array_str(&p.param_id), p.param_value))
                }
                _ => None,
            })
            .collect()
    }

    #[test]
    fn param_set_resolves_the_lqr_or_answers_the_old_value() {
        let mut c = companion();
        let k_before = c.ctl.gain().k5;
        c.on_message(Instant::now(), gcs(), param_set("HF_Q_PSI", 20.0));
        assert_eq!(
            param_values(&c.take_outbox()),
            vec![("HF_Q_PSI".into(), 20.0)]
        );
        assert_ne!(c.ctl.gain().k5, k_before, "the LQR was solved again");
        assert_eq!(c.ctl.config().lqr.q[4], 20.0);
        c.on_message(Instant::now(), gcs(), param_set("HF_R_X", -1.0));
        let out = c.take_outbox();
        assert_eq!(param_values(&out), vec![("HF_R_X".into(), 10.0)]);
        assert!(out.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(_))));
        assert_eq!(c.ctl.config().lqr.r[0], 10.0);
        // Not for holdfast's component: ignored.
        let mut other = param_set("HF_T_V", 9.0);
        if let MavMessage::PARAM_SET(p) = &mut other {
            p.target_component = 1;
        }
        c.on_message(Instant::now(), gcs(), other);
        assert!(c.take_outbox().is_empty());
        // The whole list, indexed.
        c.on_message(
            Instant::now(),
            gcs(),
            MavMessage::PARAM_REQUEST_LIST(
                mavlink::dialects::ardupilotmega::PARAM_REQUEST_LIST_DATA {
                    target_system: 255,
                    target_component: 191,
                },
            ),
        );
        assert_eq!(param_values(&c.take_outbox()).len(), PARAMS.len());
    }

    #[test]
    fn commands_to_holdfast_before_any_autopilot_are_refused() {
        let mut c = companion();
        let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            target_system: 255,
            target_component: 191,
            ..Default::default()
        });
        c.on_message(Instant::now(), gcs(), cmd);
        let out = c.take_outbox();
        assert!(out.iter().any(|m| matches!(m, MavMessage::COMMAND_ACK(a)
            if a.result == MavResult::MAV_RESULT_DENIED && a.target_component == 190)));
    }
}
