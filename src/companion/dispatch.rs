//! [`Companion`]: holdfast's sans-IO core. Messages and timer ticks go in with the caller's
//! [`WallTime`]; what to send collects in an outbox. It dispatches to the named parts:
//! [`Liveness`] (which node is the autopilot, link timeout), [`Streams`] (message intervals),
//! [`params`] (parameter server), [`commands`] (command server), [`StickWatch`] (pilot input),
//! [`ControlLoop`] (the control step), [`Reporter`] (STATUSTEXT, NAMED_VALUE_FLOAT, flight
//! log), [`staleness`], with the engage state machine deciding when holdfast drives.
//! Controller steps are taken when telemetry arrives, spaced by the autopilot's
//! `time_boot_ms`, so the behaviour does not depend on how fast the autopilot's clock runs.

use std::fmt;

use holdfast_core::control::DpController;
use holdfast_core::model::frames::{GeoPoint, Pose};
use holdfast_mav::dialect::{MavCmd, MavMessage, MavModeFlag, MavResult, MavSeverity, MavType};
use holdfast_mav::msg::{self, RcOverride};
use holdfast_mav::{mode, Address};
use mavlink::{MavHeader, Message};
use tracing::{debug, info, warn};

use super::audit::Audit;
use super::chain::ManualChain;
use super::commanders::Commanders;
use super::commands::{self, Command};
use super::config::CompanionConfig;
use super::control::ControlLoop;
use super::engage::{Action, Context, EngageMachine, EngageParams, Event, Phase};
use super::flightlog::FlightLog;
use super::health::Health;
use super::liveness::{Heard, Liveness};
use super::params::{self, Tunables};
use super::report::{errors, Reporter};
use super::staleness;
use super::sticks::StickWatch;
use super::streams::{Rates, Streams};
use super::telemetry::{Smoothing, Telemetry};
use super::time::{ApClock, WallTime};

/// Messages arriving for this long (autopilot s) with a `time_boot_ms` that does not advance:
/// the autopilot's clock is frozen and nothing it says can be placed in time.
const FROZEN_CLOCK_S: f64 = 0.5;

/// Where the engage machine is, without its data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PhaseKind {
    #[default]
    Idle,
    Engaging,
    Engaged,
    Stopped,
}

impl PhaseKind {
    pub fn of(p: &Phase) -> PhaseKind {
        match p {
            Phase::Idle => PhaseKind::Idle,
            Phase::Engaging { .. } => PhaseKind::Engaging,
            Phase::Engaged { .. } => PhaseKind::Engaged,
            Phase::Stopped => PhaseKind::Stopped,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            PhaseKind::Idle => "idle",
            PhaseKind::Engaging => "engaging",
            PhaseKind::Engaged => "engaged",
            PhaseKind::Stopped => "stopped",
        }
    }
}

impl fmt::Display for PhaseKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What the companion is doing, for tests, the demo and logs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CompanionStatus {
    /// A link is open and the autopilot's HEARTBEAT is being heard.
    pub connected: bool,
    pub autopilot: Option<Address>,
    pub phase: PhaseKind,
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

/// The state of the companion across reconnects.
pub struct Companion {
    cfg: CompanionConfig,
    me: Address,
    tunables: Tunables,
    control: ControlLoop,
    sm: EngageMachine,
    tel: Telemetry,
    clock: ApClock,
    live: Liveness,
    commanders: Commanders,
    health: Health,
    audit: Audit,
    /// The last operator ground-station HEARTBEAT.
    gcs_heard: Option<WallTime>,
    streams: Streams,
    sticks: StickWatch,
    report: Reporter,
    /// The caller's time at the current input.
    now: WallTime,
    /// Releasing: trim is held on holdfast's channels until then, then 0 is sent.
    neutral_until: Option<WallTime>,
    neutral_sent: WallTime,
    status: CompanionStatus,
    outbox: Vec<MavMessage>,
}

impl Companion {
    /// A companion for a validated configuration; creates the flight log if one is asked for.
    pub fn new(cfg: CompanionConfig) -> anyhow::Result<Self> {
        use anyhow::Context as _;
        let ctl = DpController::new(&cfg.controller).context("controller configuration")?;
        let log = match &cfg.log.csv {
            Some(p) => Some(
                FlightLog::create(p)
                    .with_context(|| format!("cannot create flight log {}", p.display()))?,
            ),
            None => None,
        };
        Ok(Companion {
            me: Address::new(cfg.link.sysid, cfg.link.compid),
            tunables: Tunables {
                controller: cfg.controller,
                stale_limit_s: cfg.engage.stale_limit_s,
                rc_deadband_pwm: cfg.rc.deadband_pwm as f64,
                reach: params::Reach::of(&cfg.actuator),
            },
            control: ControlLoop::new(ctl, cfg.control_period()),
            sm: EngageMachine::new(EngageParams {
                takeover_mode: cfg.engage.takeover_mode,
                trigger_mode: cfg.engage.trigger_mode,
                mode_timeout: cfg.engage.mode_timeout_s,
                max_attempts: 3,
            }),
            tel: Telemetry::with_smoothing(Smoothing {
                position: cfg.estimator.position_gain,
                velocity: cfg.estimator.velocity_gain,
                yaw: cfg.estimator.yaw_gain,
            }),
            clock: ApClock::new(),
            live: Liveness::new(
                cfg.link.target_sysid,
                cfg.link.target_compid,
                cfg.link.timeout_s,
            ),
            commanders: Commanders::new(&[], cfg.link.sysid),
            health: Health::default(),
            audit: Audit::new(
                cfg.link.sysid,
                cfg.rc.steering_channel,
                cfg.rc.throttle_channel,
            ),
            gcs_heard: None,
            streams: Streams::default(),
            sticks: StickWatch::new(
                cfg.rc.watch_channels.clone(),
                cfg.rc.steering_channel,
                cfg.rc.throttle_channel,
                cfg.actuator.pwm_trim,
            ),
            report: Reporter::new(cfg.log.named_value_hz, log),
            now: WallTime::default(),
            neutral_until: None,
            neutral_sent: WallTime::default(),
            status: CompanionStatus::default(),
            outbox: Vec::new(),
            cfg,
        })
    }

    pub fn config(&self) -> &CompanionConfig {
        &self.cfg
    }

    /// holdfast's address as a component of the vehicle: the autopilot's system id (once
    /// heard) with `link.compid`, so ground stations, which show only the vehicle's system,
    /// show its HEARTBEAT, STATUSTEXT, NAMED_VALUE_FLOAT and parameters.
    pub fn address(&self) -> Address {
        match self.live.autopilot() {
            Some(ap) => Address::new(ap.system, self.me.component),
            None => self.me,
        }
    }

    /// The address holdfast sends `m` as: RC_CHANNELS_OVERRIDE as the ground-station sysid
    /// (`link.sysid`), the only one ArduPilot takes overrides from
    /// (`GCS_MAVLINK::handle_rc_channels_override`), everything else as [`Self::address`].
    pub fn sender_of(&self, m: &MavMessage) -> Address {
        match m {
            MavMessage::RC_CHANNELS_OVERRIDE(_) => self.me,
            _ => self.address(),
        }
    }

    /// The address a message to holdfast is addressed to: the vehicle's system or the
    /// ground-station id holdfast overrides with, component `link.compid`.
    fn addressed_as(&self, m: &MavMessage) -> Address {
        let ours = self.address();
        match m.target_system_id() {
            Some(sys) if sys == ours.system => ours,
            _ => self.me,
        }
    }

    pub fn status(&self) -> &CompanionStatus {
        &self.status
    }

    /// The pre-flight audit of the autopilot's parameters.
    pub fn audit(&self) -> &Audit {
        &self.audit
    }

    pub fn controller(&self) -> &DpController {
        self.control.controller()
    }

    /// Everything to send since the last call, in order.
    /// Everything to send since the last call, in order, each with the address to send it as
    /// ([`Self::sender_of`]).
    pub fn take_outbox(&mut self) -> Vec<(Address, MavMessage)> {
        let mut out = Vec::new();
        self.drain_outbox(&mut out);
        out
    }

    /// Append the outbox to `out` (no allocation in a lock-step loop).
    pub fn drain_outbox(&mut self, out: &mut Vec<(Address, MavMessage)>) {
        let msgs = std::mem::take(&mut self.outbox);
        out.extend(msgs.into_iter().map(|m| (self.sender_of(&m), m)));
    }

    fn stale_limit(&self) -> f64 {
        self.tunables.stale_limit_s
    }

    fn context(&self, now: WallTime) -> Context {
        let ap_now = self.clock.now(now).unwrap_or(0.0);
        let rate = self.clock.rate();
        let fix_problem = self.audit.refusal().or(self.health.problem(now, rate));
        let fix = if self.tel.fresh(ap_now, self.stale_limit()) && fix_problem.is_none() {
            self.tel.estimate().map(|e| e.pose)
        } else {
            None
        };
        Context {
            now: ap_now,
            fix,
            fix_problem,
            failsafe: self.health.failsafe(now, rate),
        }
    }

    fn text(&mut self, severity: MavSeverity, text: &str) {
        self.report.text(severity, text, &mut self.outbox);
    }

    fn publish(&mut self) {
        let s = &mut self.status;
        s.connected = self.live.is_up();
        s.autopilot = self.live.autopilot();
        s.phase = PhaseKind::of(&self.sm.phase());
        s.mode = self.sm.mode();
        s.armed = self.sm.armed();
        s.target = self.sm.controlling();
        s.target_geo = s.target.and_then(|t| self.tel.geo_of(&t));
        s.mcc_on = self.report.mcc_on();
    }

    fn event(&mut self, now: WallTime, ev: Event, command: Option<(Address, MavCmd)>) {
        let ctx = self.context(now);
        let actions = self.sm.handle(&ctx, ev);
        self.apply(actions, command);
    }

    /// Carry out the engage machine's actions; `command` is the command being answered.
    fn apply(&mut self, actions: Vec<Action>, command: Option<(Address, MavCmd)>) {
        for a in actions {
            match a {
                Action::Control { target } => {
                    self.neutral_until = None;
                    self.control.start(&target);
                    self.report.start();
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
                    if let Some(ap) = self.live.autopilot() {
                        info!("commanding {}", mode::name_of(m));
                        self.outbox.push(set_mode(ap, m));
                    }
                }
                Action::Status(sev, text) => self.text(sev, &text),
                Action::Accept => self.ack(command, MavResult::MAV_RESULT_ACCEPTED),
                Action::Refuse(why) => {
                    self.ack(command, MavResult::MAV_RESULT_DENIED);
                    self.text(MavSeverity::MAV_SEVERITY_WARNING, &why);
                }
            }
        }
        // Control may have started: take the first step now rather than at the next sample.
        self.maybe_step();
        self.publish();
    }

    fn ack(&mut self, command: Option<(Address, MavCmd)>, result: MavResult) {
        if let Some((to, cmd)) = command {
            self.outbox.push(msg::command_ack(to, cmd, result));
        }
    }

    /// Let go: trim on holdfast's channels at once and for `engage.release_neutral_s`, then
    /// 0 ([`Companion::finish_release`]), so that a boat without an RC receiver, which keeps
    /// the last override it got (`RC_Channel::update`), is left at neutral.
    fn release(&mut self) {
        self.status.pwm = None;
        self.control.stop();
        self.sticks.clear();
        self.report.flush();
        let Some(ap) = self.live.autopilot() else {
            return;
        };
        self.outbox.push(self.neutral(ap));
        self.neutral_sent = self.now;
        let hold = self.clock.wall_duration(self.cfg.engage.release_neutral_s);
        self.neutral_until = Some(self.now + hold);
    }

    fn neutral(&self, ap: Address) -> MavMessage {
        let rc = &self.cfg.rc;
        let (st, th) = self.chain().rc_trim();
        RcOverride::new(ap)
            .set(rc.steering_channel, st)
            .set(rc.throttle_channel, th)
            .build()
    }

    /// The autopilot's MANUAL chain as far as the audit has read it.
    fn chain(&self) -> ManualChain {
        let rc = &self.cfg.rc;
        ManualChain::from_audit(&self.audit, rc.steering_channel, rc.throttle_channel)
    }

    /// Whether a release is still holding neutral (the shell waits for it at shutdown).
    pub fn releasing(&self) -> bool {
        self.neutral_until.is_some()
    }

    /// Trim again every 0.1 s while releasing (a datagram may be lost), then 0, twice.
    fn keep_releasing(&mut self, now: WallTime) {
        let (Some(until), Some(ap)) = (self.neutral_until, self.live.autopilot()) else {
            return;
        };
        if now >= until {
            self.finish_release();
        } else if now.since(self.neutral_sent) >= self.clock.wall_duration(0.1) {
            self.outbox.push(self.neutral(ap));
            self.neutral_sent = now;
        }
    }

    /// End a release now: 0 on holdfast's channels (twice: over UDP a single lost datagram
    /// would leave trim in force for RC_OVERRIDE_TIME).
    pub fn finish_release(&mut self) {
        self.neutral_until = None;
        let Some(ap) = self.live.autopilot() else {
            return;
        };
        let rc = &self.cfg.rc;
        let m = RcOverride::new(ap)
            .release(rc.steering_channel)
            .release(rc.throttle_channel)
            .build();
        self.outbox.push(m.clone());
        self.outbox.push(m);
    }

    /// Handle one frame from the link.
    pub fn on_message(&mut self, now: WallTime, h: &MavHeader, m: &MavMessage) {
        self.now = now;
        let from = Address::of_sender(h);
        let from_ap = self.live.is_autopilot(from);
        if from_ap {
            self.streams.on_received(m.message_id());
        }
        match m {
            MavMessage::HEARTBEAT(hb) => {
                if hb.mavtype == MavType::MAV_TYPE_GCS && from != self.me && from != self.address()
                {
                    self.gcs_heard = Some(now);
                }
                match self.live.on_heartbeat(now, from, hb) {
                    Heard::Other => return,
                    Heard::LinkUp => {
                        self.audit.restart();
                        let l = &self.cfg.link;
                        self.streams.restart(Rates {
                            telemetry_hz: l.telemetry_hz,
                            rc_channels_hz: l.rc_channels_hz,
                            heartbeat_hz: l.heartbeat_hz,
                            health_hz: l.health_hz,
                        });
                        self.poll_streams(now);
                    }
                    Heard::Autopilot => {}
                }
                self.health.on_system_status(hb.system_status);
                let armed = hb
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                let ev = Event::Heartbeat {
                    mode: hb.custom_mode,
                    armed,
                };
                self.event(now, ev, None);
            }
            MavMessage::GLOBAL_POSITION_INT(p) if from_ap => {
                self.observe_clock(now, p.time_boot_ms);
                if let Err(e) = self.tel.on_global_position(p) {
                    debug!("GLOBAL_POSITION_INT refused: {e}");
                }
                self.check_jump(now);
                self.maybe_step();
            }
            MavMessage::ATTITUDE(a) if from_ap => {
                self.observe_clock(now, a.time_boot_ms);
                if let Err(e) = self.tel.on_attitude(a) {
                    debug!("ATTITUDE refused: {e}");
                }
                self.check_jump(now);
                self.maybe_step();
            }
            MavMessage::GPS_RAW_INT(g) if from_ap => self.health.on_gps_raw(now, g),
            MavMessage::PARAM_VALUE(p) if from_ap => self.audit.on_value(p),
            MavMessage::EKF_STATUS_REPORT(e) if from_ap => self.health.on_ekf_status(now, e),
            MavMessage::STATUSTEXT(t) if from_ap => {
                let rate = self.clock.rate();
                let before = self.health.failsafe(now, rate);
                self.health.on_autopilot_text(now, &msg::text(&t.text));
                if !before && self.health.failsafe(now, rate) {
                    self.event(now, Event::Failsafe, None);
                }
            }
            MavMessage::SYSTEM_TIME(t) if from_ap && t.time_boot_ms > 0 => {
                self.observe_clock(now, t.time_boot_ms);
            }
            MavMessage::RC_CHANNELS(rc) if from_ap => {
                self.observe_clock(now, rc.time_boot_ms);
                if self.sm.controlling().is_some()
                    && self.sticks.pilot_moved(rc, self.tunables.rc_deadband_pwm)
                {
                    self.event(now, Event::StickInput, None);
                }
            }
            MavMessage::COMMAND_ACK(ack) if from_ap => {
                let for_me = (ack.target_system == 0 && ack.target_component == 0)
                    || Address::new(ack.target_system, ack.target_component) == self.me
                    || Address::new(ack.target_system, ack.target_component) == self.address();
                if for_me {
                    self.on_ack(now, ack.command, ack.result);
                }
            }
            _ => {
                let me = self.addressed_as(m);
                let trusted = self.commanders.allows(from, &[self.me, self.address()]);
                if let Some(req) = commands::parse(me, from, m) {
                    if trusted {
                        self.on_command(now, req);
                    } else {
                        self.ack(Some((from, req.command)), MavResult::MAV_RESULT_DENIED);
                        self.refuse_stranger(from, "command");
                    }
                } else if let (MavMessage::PARAM_SET(p), false) = (m, trusted) {
                    // Answered with the value it keeps (if it is holdfast's parameter at all).
                    let name = msg::text(&p.param_id);
                    let ours = (p.target_system == 0 || p.target_system == me.system)
                        && p.target_component == me.component;
                    if let Some(i) = params::TABLE.index_of(&name).filter(|_| ours) {
                        self.outbox
                            .extend(params::TABLE.value_msg(&self.tunables, i));
                        self.refuse_stranger(from, "PARAM_SET");
                    }
                } else if let Some(a) =
                    params::serve(me, m, &mut self.tunables, self.control.controller_mut())
                {
                    self.outbox.extend(a.values);
                    if let Some((sev, text)) = a.text {
                        self.text(sev, &text);
                    }
                }
            }
        }
    }

    /// Something from a sender not in `[security] commanders`: said to the operator, counted.
    fn refuse_stranger(&mut self, from: Address, what: &str) {
        self.commanders.refused += 1;
        warn!(
            "{what} from {from} refused ({} refused so far)",
            self.commanders.refused
        );
        let text = format!("holdfast: {what} from {from} refused");
        self.text(MavSeverity::MAV_SEVERITY_WARNING, &text);
    }

    /// A `time_boot_ms` heard: a reboot (the clock went back) lets go at once.
    fn observe_clock(&mut self, now: WallTime, time_boot_ms: u32) {
        self.clock.observe(now, time_boot_ms as f64 * 1e-3);
        if self.clock.take_reset() {
            warn!("the autopilot's clock went back: a reboot?");
            self.event(now, Event::ClockReset, None);
        }
    }

    /// A run of implausible jumps ended with the new position or heading taken: let go.
    fn check_jump(&mut self, now: WallTime) {
        if let Some(what) = self.tel.take_jump() {
            let why = if what == "position" {
                "position jumped"
            } else {
                "heading jumped"
            };
            self.event(now, Event::Untrusted(why), None);
        }
    }

    fn on_ack(&mut self, now: WallTime, command: MavCmd, result: MavResult) {
        match command {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let accepted = result == MavResult::MAV_RESULT_ACCEPTED;
                if !accepted {
                    warn!("DO_SET_MODE answered {result:?}");
                }
                self.event(now, Event::ModeAck { accepted }, None);
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                if let Some((sev, text)) = self.streams.on_ack(result) {
                    self.text(sev, &text);
                }
                self.poll_streams(now);
            }
            _ => {}
        }
    }

    fn on_command(&mut self, now: WallTime, req: commands::Request) {
        let answer = Some((req.from, req.command));
        let ev = match req.what {
            Command::Reposition { geo, yaw_deg } => {
                let ctx = self.context(now);
                let Some(cur) = ctx.fix else {
                    // The engage machine refuses without a fix.
                    self.event(now, Event::EngageHere, answer);
                    return;
                };
                let yaw = if yaw_deg.is_finite() {
                    yaw_deg.to_radians()
                } else {
                    cur.to_ned().2
                };
                let target = match geo {
                    Some(g) => self.tel.pose_of(&g, yaw),
                    None => Some(Pose::from_ned(cur.y, cur.x, yaw)),
                };
                let max = self.cfg.engage.max_reposition_m;
                if let Some(d) = target
                    .map(|t| (t.x - cur.x).hypot(t.y - cur.y))
                    .filter(|d| d.is_nan() || *d > max)
                {
                    self.ack(answer, MavResult::MAV_RESULT_DENIED);
                    let text =
                        format!("holdfast: reposition {d:.0} m away refused (max {max:.0} m)");
                    self.text(MavSeverity::MAV_SEVERITY_WARNING, &text);
                    return;
                }
                match target {
                    Some(t) => Event::Reposition(t),
                    None => Event::EngageHere,
                }
            }
            Command::BadPosition => {
                self.ack(answer, MavResult::MAV_RESULT_DENIED);
                self.text(MavSeverity::MAV_SEVERITY_WARNING, "holdfast: bad position");
                return;
            }
            Command::EngageHere => Event::EngageHere,
            Command::Disengage => Event::Disengage,
            Command::BadArm => {
                self.ack(answer, MavResult::MAV_RESULT_DENIED);
                return;
            }
            Command::Unsupported => {
                self.ack(answer, MavResult::MAV_RESULT_UNSUPPORTED);
                return;
            }
        };
        self.event(now, ev, answer);
    }

    /// Take a controller step if holdfast is controlling and fresh telemetry has advanced by
    /// a control period since the last step.
    fn maybe_step(&mut self) {
        let Some(target) = self.sm.controlling() else {
            return;
        };
        let Some(s) = self.control.step(
            &self.tel,
            &target,
            self.tunables.stale_limit_s,
            &self.cfg.actuator,
        ) else {
            return;
        };
        let rc_pwm = self.chain().rc_for_servo(s.pwm);
        if let Some(ap) = self.live.autopilot() {
            let rc = &self.cfg.rc;
            self.outbox.push(
                RcOverride::new(ap)
                    .set(rc.steering_channel, rc_pwm.0)
                    .set(rc.throttle_channel, rc_pwm.1)
                    .build(),
            );
        }
        // RC_CHANNELS echoes the override, not the servo output.
        self.sticks.sent(rc_pwm);
        let phase = PhaseKind::of(&self.sm.phase());
        self.report
            .step(&s, &target, self.sm.mode(), phase.name(), &mut self.outbox);
        let (err, hdg) = errors(&s.pose, &target);
        let st = &mut self.status;
        st.pwm = Some(s.pwm);
        st.last_step_t = Some(s.t);
        st.steps += 1;
        st.position_error = Some(err);
        st.heading_error = Some(hdg);
        st.z2_inf = s.step.z2_inf;
    }

    /// The operator's ground station, heard before, has been silent for the autopilot's
    /// FS_GCS_TIMEOUT while its FS_GCS_ENABLE is set (see `engage.gcs_failsafe`).
    fn gcs_lost(&self, now: WallTime) -> bool {
        let Some(timeout) = self.audit.gcs_failsafe_timeout() else {
            return false;
        };
        self.cfg.engage.gcs_failsafe
            && self
                .gcs_heard
                .is_some_and(|t| now.since(t) > self.clock.wall_duration(timeout))
    }

    fn poll_streams(&mut self, now: WallTime) {
        let Some(ap) = self.live.autopilot() else {
            return;
        };
        self.audit.poll(now, ap, &mut self.outbox);
        if let Some((sev, text)) = self.streams.watch(now, self.clock.rate()) {
            self.text(sev, &text);
        }
        if let Some((sev, text)) = self.streams.poll(now, ap, &mut self.outbox) {
            self.text(sev, &text);
            self.streams.poll(now, ap, &mut self.outbox);
        }
    }

    /// Housekeeping: mode-change timeouts, staleness, link timeout, rate requests. The shell
    /// calls it every 20 ms or so and at [`Companion::stale_deadline`].
    pub fn on_tick(&mut self, now: WallTime) {
        self.now = now;
        self.keep_releasing(now);
        self.event(now, Event::Tick, None);
        if self.sm.controlling().is_some() {
            if let Some(why) = self.health.problem(now, self.clock.rate()) {
                self.event(now, Event::Untrusted(why), None);
            }
        }
        if self.sm.controlling().is_some() && self.clock.frozen_for() > FROZEN_CLOCK_S {
            self.event(now, Event::Untrusted("autopilot clock frozen"), None);
        }
        if self.sm.controlling().is_some() && self.gcs_lost(now) {
            self.event(now, Event::Untrusted("ground station lost"), None);
        }
        if self.sm.controlling().is_some() {
            let limit = self.stale_limit();
            let hb = self.live.last_heartbeat();
            if let Some(age) = staleness::stale_age(&self.tel, &self.clock, now, limit, hb) {
                info!("telemetry age {age:.2} s > {limit:.2} s");
                self.event(now, Event::Stale, None);
            }
        }
        if let Some(silent) = self.live.check_timeout(now, &self.clock) {
            warn!("no HEARTBEAT from the autopilot for {silent:.1} s");
            self.link_lost(now);
        }
        self.poll_streams(now);
        self.publish();
    }

    /// The wall time at which the telemetry goes stale while controlling.
    pub fn stale_deadline(&self) -> Option<WallTime> {
        self.sm.controlling()?;
        staleness::deadline(&self.tel, &self.clock, self.stale_limit())
    }

    /// The transport is gone (or the autopilot silent): let go, forget the samples.
    pub fn link_lost(&mut self, now: WallTime) {
        self.now = now;
        self.event(now, Event::LinkLost, None);
        // Nothing reaches the autopilot now; a new link starts clean.
        self.neutral_until = None;
        self.live.lost();
        self.tel.clear();
        self.health.clear();
        self.publish();
    }

    /// A transport to the autopilot was opened again after the first.
    pub fn reconnected(&mut self) {
        self.status.reconnects += 1;
    }

    /// Ctrl-C, SIGTERM or the library's stop: let go and leave the boat in HOLD if driving.
    pub fn shutdown(&mut self, now: WallTime) {
        self.now = now;
        self.event(now, Event::Shutdown, None);
    }

    /// holdfast's HEARTBEAT (1 Hz), ACTIVE while it drives.
    pub fn heartbeat(&mut self) {
        let active = self.sm.controlling().is_some();
        self.outbox.push(msg::companion_heartbeat(active));
    }
}

/// DO_SET_MODE for a mode number (the engage machine's configured modes).
fn set_mode(ap: Address, m: u32) -> MavMessage {
    let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
    msg::command_long(
        ap,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [custom, m as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}
