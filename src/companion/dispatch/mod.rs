//! [`Companion`]: holdfast's sans-IO core. Messages and timer ticks go in with the caller's
//! [`WallTime`]; what to send collects in an outbox. It dispatches to the named parts of
//! `crate::companion`: liveness (which node is the autopilot, link timeout), streams (message
//! intervals and their watchdog), params (parameter server), commands and commanders (command
//! server, who may command), sticks (pilot input), control (the control step), report
//! (STATUSTEXT, NAMED_VALUE_FLOAT, flight log), staleness, health (fix, EKF, failsafes),
//! audit and chain (the autopilot's parameters), with the engage state machine deciding when
//! holdfast drives. `inbound` handles what comes in, `release` letting go, `status`
//! what is published. Controller steps are taken when telemetry arrives, spaced by the
//! autopilot's `time_boot_ms`, so the behaviour does not depend on how fast its clock runs.

use holdfast_core::control::DpController;
use holdfast_mav::dialect::{MavCmd, MavMessage, MavResult, MavSeverity};
use holdfast_mav::msg::{self, RcOverride};
use holdfast_mav::{Address, RoverMode};
use mavlink::Message;
use tracing::{info, warn};

use super::audit::Audit;
use super::chain::ManualChain;
use super::commanders::Commanders;
use super::config::CompanionConfig;
use super::control::ControlLoop;
use super::engage::{Action, Context, EngageMachine, EngageParams, Event};
use super::flightlog::FlightLog;
use super::health::Health;
use super::liveness::Liveness;
use super::params::{self, Tunables};
use super::report::{errors, Reporter};
use super::rival::RivalWatch;
use super::staleness;
use super::station::Station;
use super::sticks::StickWatch;
use super::streams::Streams;
use super::telemetry::Telemetry;
use super::time::{ApClock, WallTime};

mod guided;
mod inbound;
mod release;
mod status;

pub use status::{CompanionStatus, PhaseKind};

/// Messages arriving for this long (autopilot s) with a `time_boot_ms` that does not advance:
/// the autopilot's clock is frozen and nothing it says can be placed in time.
const FROZEN_CLOCK_S: f64 = 0.5;

/// The state of the companion across reconnects.
pub struct Companion {
    cfg: CompanionConfig,
    me: Address,
    tunables: Tunables,
    control: ControlLoop,
    sm: EngageMachine,
    tel: Telemetry,
    /// The next engagement keeps its target's heading (a DO_REPOSITION with a heading).
    hold_heading: bool,
    clock: ApClock,
    live: Liveness,
    commanders: Commanders,
    health: Health,
    audit: Audit,
    /// The MANUAL chain as of the audit's stamp.
    chain: (u64, ManualChain),
    /// The audit's stamp when its MOT_SLEWRATE was last given to the station.
    slewrate_stamp: u64,
    /// The last operator ground-station HEARTBEAT.
    gcs_heard: Option<WallTime>,
    streams: Streams,
    sticks: StickWatch,
    rival: RivalWatch,
    report: Reporter,
    /// The caller's time at the current input.
    now: WallTime,
    /// Releasing: trim is held on holdfast's channels until then, then 0 is sent.
    neutral_until: Option<WallTime>,
    neutral_sent: WallTime,
    status: CompanionStatus,
    outbox: Vec<MavMessage>,
    /// The guided identification run: starting (until the engage machine takes control),
    /// running, and the last one's result until taken.
    guided: guided::Guided,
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
                heading: cfg.heading,
            },
            control: ControlLoop::new(
                ctl,
                cfg.control_period(),
                Station::new(
                    cfg.controller.vessel,
                    cfg.actuator,
                    cfg.estimator,
                    cfg.compensation,
                    cfg.heading,
                ),
            ),
            sm: EngageMachine::new(EngageParams {
                takeover_mode: cfg.engage.takeover_mode,
                trigger_mode: cfg.engage.trigger_mode,
                mode_timeout: cfg.engage.mode_timeout_s,
                max_attempts: 3,
            }),
            tel: Telemetry::new(),
            hold_heading: false,
            clock: ApClock::new(),
            live: Liveness::new(
                cfg.link.target_sysid,
                cfg.link.target_compid,
                cfg.link.timeout_s,
            ),
            commanders: Commanders::new(
                &cfg.security.commanders().context("security.commanders")?,
                cfg.link.sysid,
            ),
            health: Health::default(),
            audit: Audit::new(
                cfg.link.sysid,
                cfg.rc.steering_channel,
                cfg.rc.throttle_channel,
            ),
            gcs_heard: None,
            chain: (u64::MAX, ManualChain::default()),
            slewrate_stamp: u64::MAX,
            streams: Streams::default(),
            // holdfast's own channels are the other-source check's (`rival`).
            sticks: StickWatch::new(
                cfg.rc
                    .watch_channels
                    .iter()
                    .copied()
                    .filter(|c| *c != cfg.rc.steering_channel && *c != cfg.rc.throttle_channel)
                    .collect(),
                cfg.actuator.pwm_trim,
            ),
            rival: RivalWatch::new(cfg.rc.steering_channel, cfg.rc.throttle_channel),
            report: Reporter::new(cfg.log.named_value_hz, log),
            now: WallTime::default(),
            neutral_until: None,
            neutral_sent: WallTime::default(),
            status: CompanionStatus::default(),
            outbox: Vec::new(),
            guided: guided::Guided::default(),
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

    /// The values of holdfast's parameters now.
    pub fn tunables(&self) -> &Tunables {
        &self.tunables
    }

    pub fn controller(&self) -> &DpController {
        self.control.controller()
    }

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
            // The filtered pose once the estimator runs (a press captures less noise).
            match self.control.station().estimate() {
                Some((_, pose, _)) => Some(pose),
                None => self.tel.estimate().map(|e| e.pose),
            }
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
        self.watch_guided(&actions);
        self.apply(actions, command);
    }

    /// Carry out the engage machine's actions; `command` is the command being answered.
    fn apply(&mut self, actions: Vec<Action>, command: Option<(Address, MavCmd)>) {
        for a in actions {
            match a {
                Action::Control { target } => {
                    self.neutral_until = None;
                    self.control
                        .start(&target, std::mem::take(&mut self.hold_heading));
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
                // The engage modes are Rover modes (checked by the config's constructor).
                Action::SetMode(m) => {
                    if let (Some(ap), Some(mode)) =
                        (self.live.autopilot(), RoverMode::from_number(m))
                    {
                        info!("commanding {mode}");
                        self.outbox.push(msg::set_mode(ap, mode));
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

    /// Take a controller step if holdfast is controlling and fresh telemetry has advanced by
    /// a control period since the last step.
    fn maybe_step(&mut self) {
        let Some(target) = self.sm.controlling() else {
            return;
        };
        if self.slewrate_stamp != self.audit.stamp() {
            self.slewrate_stamp = self.audit.stamp();
            if let Some(v) = self.audit.value("MOT_SLEWRATE") {
                self.control.station_mut().set_slewrate(v);
            }
        }
        if self.guided.running() {
            self.guided_step();
            return;
        }
        let Some(s) = self.control.step(
            &self.tel,
            &target,
            self.tunables.stale_limit_s,
            &self.cfg.actuator,
        ) else {
            return;
        };
        self.override_servo(s.pwm);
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
        st.mcc_switch_ons = self.report.mcc_switch_ons();
        st.force_en = s
            .env
            .converged
            .then_some((s.env.force.force_east, s.env.force.force_north));
        st.weathervaning = s.env.weathervaning;
    }

    /// Send the RC override that gives servo PWM `pwm` through the autopilot's MANUAL chain;
    /// returns the servo PWM it ends as (the chain's resolution: whole percent of throttle).
    fn override_servo(&mut self, pwm: (u16, u16)) -> (u16, u16) {
        let chain = self.chain();
        let rc_pwm = chain.rc_for_servo(pwm);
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
        self.rival.sent(self.now, rc_pwm);
        chain.servo_for_override(rc_pwm)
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
        self.poll_guided(now);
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
        self.control.station_mut().clear();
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
