//! When holdfast takes control and when it gives it back: a pure state machine. Events in
//! (with the autopilot time and the current pose if the telemetry is fresh), actions out.
//!
//! - **Engage**: the autopilot enters the trigger mode (HOLD) from another mode, armed, with a
//!   fresh fix: the current pose is the target, holdfast starts the controller and commands
//!   the takeover mode (MANUAL, where RC overrides drive the thruster), confirmed by the
//!   COMMAND_ACK and then a HEARTBEAT in that mode. A DO_REPOSITION (or a component ARM)
//!   addressed to holdfast engages at its pose from any mode.
//! - **Disengage** releases the overrides at once. After a failsafe (stale telemetry, lost
//!   link), a disengage command or a shutdown, the boat would be left in MANUAL with nobody at
//!   the sticks, so holdfast also commands the trigger mode, and does not take that HOLD as a
//!   new press. An operator's mode change, pilot stick input or a disarm leave the mode alone.

use holdfast_core::model::frames::Pose;
use mavlink::dialects::ardupilotmega::MavSeverity;

use holdfast_mav::{mode, Address, RoverMode};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngageParams {
    pub takeover_mode: u32,
    pub trigger_mode: u32,
    /// Autopilot seconds to wait for a mode change before sending it again.
    pub mode_timeout: f64,
    /// Mode commands sent before giving up.
    pub max_attempts: u32,
}

impl Default for EngageParams {
    fn default() -> Self {
        EngageParams {
            takeover_mode: RoverMode::Manual.number(),
            trigger_mode: RoverMode::Hold.number(),
            mode_timeout: 1.5,
            max_attempts: 3,
        }
    }
}

/// What the machine knows of the world besides the event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Context {
    /// Autopilot time (s).
    pub now: f64,
    /// The current pose, if position and attitude are fresh and the autopilot's position is
    /// healthy.
    pub fix: Option<Pose>,
    /// Why there is no fix, when the telemetry is fresh but the position is not trusted
    /// (`GPS fix lost`, `EKF position unhealthy`, ...).
    pub fix_problem: Option<&'static str>,
    /// An autopilot failsafe is in force (HEARTBEAT `system_status` CRITICAL, or a failsafe
    /// STATUSTEXT just now): a HOLD now is the failsafe's, not a press, and holdfast must not
    /// fight the failsafe's action.
    pub failsafe: bool,
}

impl Context {
    /// Fresh and healthy at `now`, no failsafe.
    pub fn new(now: f64, fix: Option<Pose>) -> Self {
        Context {
            now,
            fix,
            fix_problem: None,
            failsafe: false,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// The autopilot's HEARTBEAT.
    Heartbeat { mode: u32, armed: bool },
    /// COMMAND_ACK of holdfast's last DO_SET_MODE.
    ModeAck { accepted: bool },
    /// DO_REPOSITION addressed to holdfast: hold this pose.
    Reposition(Pose),
    /// Component ARM addressed to holdfast: hold the current pose.
    EngageHere,
    /// Component DISARM addressed to holdfast: let go and leave the boat in HOLD.
    Disengage,
    /// RC_CHANNELS shows the pilot moving a stick.
    StickInput,
    /// Another source of RC overrides on holdfast's channels (a ground-station joystick),
    /// the sender if it was seen: let go rather than fight it, leave the boat in HOLD.
    OtherSource(Option<Address>),
    /// Position or attitude older than the stale limit.
    Stale,
    /// The autopilot announced a failsafe (STATUSTEXT): let go, leave its action alone.
    Failsafe,
    /// The autopilot's `time_boot_ms` went back (a reboot): let go, and forget its mode, so
    /// that the mode it boots into is no press.
    ClockReset,
    /// The position cannot be trusted (fix lost, EKF unhealthy, an implausible jump, the
    /// autopilot's clock frozen or reset): let go and leave the boat in HOLD.
    Untrusted(&'static str),
    /// The link to the autopilot is gone (disconnect or no HEARTBEAT).
    LinkLost,
    /// Ctrl-C, SIGTERM or the library's stop.
    Shutdown,
    /// A guided identification run drove its whole manoeuvre: let go and leave the boat in
    /// HOLD.
    Finished,
    /// Time passes (mode-change timeouts).
    Tick,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// (Re)start the controller about `target` and send overrides every step from now on.
    Control {
        target: Pose,
    },
    /// Send 0 on holdfast's channels now and stop overriding.
    Release,
    /// COMMAND_LONG DO_SET_MODE to the autopilot.
    SetMode(u32),
    Status(MavSeverity, String),
    /// Reply ACCEPTED to the command being handled.
    Accept,
    /// Reply DENIED to the command being handled, with the reason.
    Refuse(String),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    Idle,
    /// Controller running, takeover mode commanded, not yet confirmed.
    Engaging {
        target: Pose,
        /// The mode the boat was in when holdfast commanded the takeover.
        from_mode: Option<u32>,
        sent_at: f64,
        attempts: u32,
        acked: bool,
    },
    Engaged {
        target: Pose,
    },
    Stopped,
}

#[derive(Debug, Clone)]
pub struct EngageMachine {
    p: EngageParams,
    phase: Phase,
    mode: Option<u32>,
    armed: bool,
    /// holdfast commanded the trigger mode and wants to see it; that HOLD is not a press.
    hold_pending: Option<f64>,
}

fn mode_name(m: u32) -> String {
    mode::name_of(m)
}

impl EngageMachine {
    pub fn new(p: EngageParams) -> Self {
        EngageMachine {
            p,
            phase: Phase::Idle,
            mode: None,
            armed: false,
            hold_pending: None,
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn mode(&self) -> Option<u32> {
        self.mode
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    /// The target while holdfast drives the thruster.
    pub fn controlling(&self) -> Option<Pose> {
        match self.phase {
            Phase::Engaging { target, .. } | Phase::Engaged { target } => Some(target),
            _ => None,
        }
    }

    pub fn engaged(&self) -> bool {
        matches!(self.phase, Phase::Engaged { .. })
    }

    pub fn handle(&mut self, ctx: &Context, ev: Event) -> Vec<Action> {
        let mut out = Vec::new();
        if self.phase == Phase::Stopped {
            if matches!(
                ev,
                Event::Reposition(_) | Event::EngageHere | Event::Disengage
            ) {
                out.push(Action::Refuse("holdfast is shutting down".into()));
            }
            return out;
        }
        match ev {
            Event::Heartbeat { mode, armed } => self.on_heartbeat(ctx, mode, armed, &mut out),
            Event::ModeAck { accepted } => self.on_ack(ctx, accepted, &mut out),
            Event::Reposition(target) => self.on_target(ctx, Some(target), &mut out),
            Event::EngageHere => self.on_target(ctx, None, &mut out),
            Event::Disengage => {
                if self.controlling().is_some() {
                    self.let_go(ctx, true, "holdfast: disengaged by command, HOLD", &mut out);
                }
                out.push(Action::Accept);
            }
            Event::StickInput => {
                if self.controlling().is_some() {
                    self.let_go(
                        ctx,
                        false,
                        "holdfast: pilot stick input, released",
                        &mut out,
                    );
                }
            }
            Event::OtherSource(who) => {
                if self.controlling().is_some() {
                    let who = who.map_or("unknown".into(), |a| a.to_string());
                    let text = format!("holdfast: other RC source {who}, released, HOLD");
                    self.let_go(ctx, true, &text, &mut out);
                }
            }
            Event::Stale => {
                if self.controlling().is_some() {
                    self.let_go(
                        ctx,
                        true,
                        "holdfast: telemetry stale, released, HOLD",
                        &mut out,
                    );
                }
            }
            Event::Failsafe => {
                if self.controlling().is_some() {
                    self.let_go(
                        ctx,
                        false,
                        "holdfast: autopilot failsafe, released",
                        &mut out,
                    );
                }
            }
            Event::ClockReset => {
                if self.controlling().is_some() {
                    self.let_go(
                        ctx,
                        true,
                        "holdfast: autopilot clock went back, released, HOLD",
                        &mut out,
                    );
                }
                self.mode = None;
            }
            Event::Untrusted(why) => {
                if self.controlling().is_some() {
                    let text = format!("holdfast: {why}, released, HOLD");
                    self.let_go(ctx, true, &text, &mut out);
                }
            }
            Event::LinkLost => {
                if self.controlling().is_some() {
                    self.let_go(ctx, true, "holdfast: link lost, released, HOLD", &mut out);
                }
                self.mode = None;
            }
            Event::Shutdown => {
                if self.controlling().is_some() {
                    self.let_go(
                        ctx,
                        true,
                        "holdfast: shutting down, released, HOLD",
                        &mut out,
                    );
                    // Asked for, not a failsafe: a notice.
                    for a in out.iter_mut() {
                        if let Action::Status(sev, _) = a {
                            *sev = MavSeverity::MAV_SEVERITY_NOTICE;
                        }
                    }
                } else {
                    out.push(Action::Status(
                        MavSeverity::MAV_SEVERITY_INFO,
                        "holdfast: shutting down".into(),
                    ));
                }
                self.phase = Phase::Stopped;
            }
            Event::Finished => {
                if self.controlling().is_some() {
                    self.let_go(ctx, true, "holdfast: identify run complete, HOLD", &mut out);
                    for a in out.iter_mut() {
                        if let Action::Status(sev, _) = a {
                            *sev = MavSeverity::MAV_SEVERITY_NOTICE;
                        }
                    }
                }
            }
            Event::Tick => self.on_tick(ctx, &mut out),
        }
        out
    }

    /// Release; with `hold`, command the trigger mode and do not take it as a press.
    fn let_go(&mut self, ctx: &Context, hold: bool, why: &str, out: &mut Vec<Action>) {
        self.phase = Phase::Idle;
        out.push(Action::Release);
        let sev = if hold {
            MavSeverity::MAV_SEVERITY_WARNING
        } else {
            MavSeverity::MAV_SEVERITY_NOTICE
        };
        out.push(Action::Status(sev, why.into()));
        if hold {
            // Even when the last HEARTBEAT said HOLD: a takeover command may be in flight.
            out.push(Action::SetMode(self.p.trigger_mode));
            self.hold_pending = Some(ctx.now);
        }
    }

    fn on_heartbeat(&mut self, ctx: &Context, mode: u32, armed: bool, out: &mut Vec<Action>) {
        let prev = self.mode;
        self.mode = Some(mode);
        self.armed = armed;
        if ctx.failsafe && self.controlling().is_some() {
            // The autopilot's failsafe action stands: no HOLD command, no re-engage on it.
            self.let_go(ctx, false, "holdfast: autopilot failsafe, released", out);
            return;
        }
        match self.phase {
            Phase::Engaging {
                from_mode, target, ..
            } => {
                if !armed {
                    self.let_go(ctx, false, "holdfast: disarmed, released", out);
                } else if mode == self.p.takeover_mode {
                    self.phase = Phase::Engaged { target };
                    out.push(Action::Status(
                        MavSeverity::MAV_SEVERITY_INFO,
                        format!("holdfast: engaged in {}", mode_name(mode)),
                    ));
                } else if Some(mode) != from_mode {
                    self.let_go(
                        ctx,
                        false,
                        &format!("holdfast: operator chose {}, released", mode_name(mode)),
                        out,
                    );
                    self.idle_heartbeat(ctx, from_mode, mode, armed, out);
                }
            }
            Phase::Engaged { .. } => {
                if !armed {
                    self.let_go(ctx, false, "holdfast: disarmed, released", out);
                } else if mode != self.p.takeover_mode {
                    self.let_go(
                        ctx,
                        false,
                        &format!("holdfast: operator chose {}, released", mode_name(mode)),
                        out,
                    );
                    self.idle_heartbeat(ctx, prev, mode, armed, out);
                }
            }
            Phase::Idle => self.idle_heartbeat(ctx, prev, mode, armed, out),
            Phase::Stopped => {}
        }
    }

    fn idle_heartbeat(
        &mut self,
        ctx: &Context,
        prev: Option<u32>,
        mode: u32,
        armed: bool,
        out: &mut Vec<Action>,
    ) {
        if let Some(sent) = self.hold_pending {
            if mode == self.p.trigger_mode {
                // The HOLD holdfast asked for: not a press.
                self.hold_pending = None;
                return;
            } else if mode == self.p.takeover_mode {
                if ctx.now - sent >= self.p.mode_timeout {
                    out.push(Action::SetMode(self.p.trigger_mode));
                    self.hold_pending = Some(ctx.now);
                }
                return;
            } else {
                // The operator picked another mode meanwhile.
                self.hold_pending = None;
            }
        }
        let entered_trigger =
            mode == self.p.trigger_mode && prev.is_some_and(|p| p != self.p.trigger_mode);
        if !entered_trigger {
            return;
        }
        if !armed {
            return;
        }
        if ctx.failsafe {
            out.push(Action::Status(
                MavSeverity::MAV_SEVERITY_WARNING,
                format!(
                    "holdfast: {} by autopilot failsafe, not holding",
                    mode_name(mode)
                ),
            ));
            return;
        }
        match ctx.fix {
            Some(pose) => {
                out.push(Action::Control { target: pose });
                out.push(Action::SetMode(self.p.takeover_mode));
                out.push(Action::Status(
                    MavSeverity::MAV_SEVERITY_INFO,
                    format!("holdfast: {} pressed, holding here", mode_name(mode)),
                ));
                self.phase = Phase::Engaging {
                    target: pose,
                    from_mode: Some(mode),
                    sent_at: ctx.now,
                    attempts: 1,
                    acked: false,
                };
            }
            None => out.push(Action::Status(
                MavSeverity::MAV_SEVERITY_WARNING,
                format!(
                    "holdfast: {} but {}, not holding",
                    mode_name(mode),
                    ctx.fix_problem.unwrap_or("no fresh fix")
                ),
            )),
        }
    }

    fn on_ack(&mut self, ctx: &Context, accepted: bool, out: &mut Vec<Action>) {
        match &mut self.phase {
            Phase::Engaging { acked, .. } => {
                if accepted {
                    *acked = true;
                } else {
                    let why = format!(
                        "holdfast: autopilot refused {}, not holding",
                        mode_name(self.p.takeover_mode)
                    );
                    self.phase = Phase::Idle;
                    out.push(Action::Release);
                    out.push(Action::Status(MavSeverity::MAV_SEVERITY_ERROR, why));
                }
            }
            _ => {
                if !accepted && self.hold_pending.is_some() {
                    self.hold_pending = None;
                    out.push(Action::Status(
                        MavSeverity::MAV_SEVERITY_ERROR,
                        format!(
                            "holdfast: autopilot refused {}",
                            mode_name(self.p.trigger_mode)
                        ),
                    ));
                }
                let _ = ctx;
            }
        }
    }

    fn on_target(&mut self, ctx: &Context, target: Option<Pose>, out: &mut Vec<Action>) {
        if !self.armed {
            out.push(Action::Refuse("holdfast: not armed".into()));
            return;
        }
        if ctx.failsafe {
            out.push(Action::Refuse("holdfast: autopilot failsafe".into()));
            return;
        }
        let Some(fix) = ctx.fix else {
            let why = ctx.fix_problem.unwrap_or("no fresh fix");
            out.push(Action::Refuse(format!("holdfast: {why}")));
            return;
        };
        let target = target.unwrap_or(fix);
        out.push(Action::Accept);
        out.push(Action::Control { target });
        match &mut self.phase {
            Phase::Engaging { target: t, .. } => *t = target,
            Phase::Engaged { target: t } => {
                *t = target;
                out.push(Action::Status(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "holdfast: new target".into(),
                ));
            }
            Phase::Idle => {
                self.hold_pending = None;
                if self.mode == Some(self.p.takeover_mode) {
                    self.phase = Phase::Engaged { target };
                    out.push(Action::Status(
                        MavSeverity::MAV_SEVERITY_INFO,
                        "holdfast: holding target".into(),
                    ));
                } else {
                    out.push(Action::SetMode(self.p.takeover_mode));
                    out.push(Action::Status(
                        MavSeverity::MAV_SEVERITY_INFO,
                        "holdfast: going to target".into(),
                    ));
                    self.phase = Phase::Engaging {
                        target,
                        from_mode: self.mode,
                        sent_at: ctx.now,
                        attempts: 1,
                        acked: false,
                    };
                }
            }
            Phase::Stopped => unreachable!("handled in handle()"),
        }
    }

    fn on_tick(&mut self, ctx: &Context, out: &mut Vec<Action>) {
        if let Phase::Engaging {
            sent_at,
            attempts,
            acked,
            ..
        } = &mut self.phase
        {
            if ctx.now - *sent_at < self.p.mode_timeout {
                return;
            }
            if *attempts < self.p.max_attempts {
                *attempts += 1;
                *sent_at = ctx.now;
                out.push(Action::SetMode(self.p.takeover_mode));
            } else {
                let acked = *acked;
                let why = format!(
                    "holdfast: {} not confirmed, not holding",
                    mode_name(self.p.takeover_mode)
                );
                // If the switch may have happened, the boat must not be left in MANUAL.
                self.let_go(ctx, acked, &why, out);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    const HOLD: u32 = RoverMode::Hold.number();
    const LOITER: u32 = RoverMode::Loiter.number();
    const MANUAL: u32 = RoverMode::Manual.number();

    const HERE: Pose = Pose {
        x: 3.0,
        y: -2.0,
        psi: 0.4,
    };
    const THERE: Pose = Pose {
        x: 10.0,
        y: 0.0,
        psi: 1.9,
    };

    fn ctx(now: f64) -> Context {
        Context::new(now, Some(HERE))
    }

    fn no_fix(now: f64) -> Context {
        Context::new(now, None)
    }

    fn hb(mode: u32) -> Event {
        Event::Heartbeat { mode, armed: true }
    }

    fn has(actions: &[Action], a: &Action) -> bool {
        actions.contains(a)
    }

    fn status(actions: &[Action]) -> String {
        actions
            .iter()
            .filter_map(|a| match a {
                Action::Status(_, s) => Some(s.clone()),
                _ => None,
            })
            .collect::<Vec<_>>()
            .join("|")
    }

    /// Armed in MANUAL, then the operator presses HOLD.
    fn engaging() -> EngageMachine {
        let mut m = EngageMachine::new(EngageParams::default());
        assert!(m.handle(&ctx(0.0), hb(MANUAL)).is_empty());
        let a = m.handle(&ctx(1.0), hb(HOLD));
        assert!(has(&a, &Action::Control { target: HERE }), "{a:?}");
        assert!(has(&a, &Action::SetMode(MANUAL)));
        assert!(matches!(m.phase(), Phase::Engaging { .. }));
        m
    }

    fn engaged() -> EngageMachine {
        let mut m = engaging();
        assert!(m
            .handle(&ctx(1.1), Event::ModeAck { accepted: true })
            .is_empty());
        let a = m.handle(&ctx(1.5), hb(MANUAL));
        assert!(status(&a).contains("engaged"));
        assert_eq!(m.phase(), Phase::Engaged { target: HERE });
        m
    }

    #[test]
    fn hold_press_engages_at_the_current_pose() {
        let m = engaged();
        assert_eq!(m.controlling(), Some(HERE));
    }

    #[test]
    fn hold_already_active_at_start_is_not_a_press() {
        let mut m = EngageMachine::new(EngageParams::default());
        assert!(m.handle(&ctx(0.0), hb(HOLD)).is_empty());
        assert!(m.handle(&ctx(1.0), hb(HOLD)).is_empty());
        assert_eq!(m.phase(), Phase::Idle);
    }

    #[test]
    fn hold_press_while_disarmed_or_without_fix_does_nothing() {
        let mut m = EngageMachine::new(EngageParams::default());
        m.handle(
            &ctx(0.0),
            Event::Heartbeat {
                mode: MANUAL,
                armed: false,
            },
        );
        let a = m.handle(
            &ctx(1.0),
            Event::Heartbeat {
                mode: HOLD,
                armed: false,
            },
        );
        assert!(a.is_empty());
        let mut m = EngageMachine::new(EngageParams::default());
        m.handle(&ctx(0.0), hb(LOITER));
        let a = m.handle(&no_fix(1.0), hb(HOLD));
        assert!(status(&a).contains("fresh fix"), "{a:?}");
        assert_eq!(m.phase(), Phase::Idle);
    }

    #[test]
    fn heartbeat_in_takeover_mode_confirms_even_without_ack() {
        let mut m = engaging();
        m.handle(&ctx(1.2), hb(MANUAL));
        assert!(m.engaged());
    }

    #[test]
    fn engaging_still_in_hold_waits() {
        let mut m = engaging();
        assert!(m.handle(&ctx(1.2), hb(HOLD)).is_empty());
        assert!(matches!(m.phase(), Phase::Engaging { .. }));
    }

    #[test]
    fn refused_takeover_releases() {
        let mut m = engaging();
        let a = m.handle(&ctx(1.1), Event::ModeAck { accepted: false });
        assert!(has(&a, &Action::Release));
        assert!(status(&a).contains("refused"));
        assert_eq!(m.phase(), Phase::Idle);
    }

    #[test]
    fn takeover_timeout_retries_then_gives_up() {
        let mut m = engaging();
        assert!(m.handle(&ctx(2.0), Event::Tick).is_empty());
        assert_eq!(
            m.handle(&ctx(2.6), Event::Tick),
            vec![Action::SetMode(MANUAL)]
        );
        assert_eq!(
            m.handle(&ctx(4.2), Event::Tick),
            vec![Action::SetMode(MANUAL)]
        );
        let a = m.handle(&ctx(5.8), Event::Tick);
        assert!(
            has(&a, &Action::Release) && status(&a).contains("not confirmed"),
            "{a:?}"
        );
        // Never acked: the boat is still in HOLD, no mode command.
        assert!(!a.iter().any(|x| matches!(x, Action::SetMode(_))));
        assert_eq!(m.phase(), Phase::Idle);
    }

    #[test]
    fn takeover_timeout_after_ack_puts_back_hold() {
        let mut m = engaging();
        m.handle(&ctx(1.1), Event::ModeAck { accepted: true });
        m.handle(&ctx(2.6), Event::Tick);
        m.handle(&ctx(4.2), Event::Tick);
        let a = m.handle(&ctx(5.8), Event::Tick);
        assert!(has(&a, &Action::SetMode(HOLD)), "{a:?}");
    }

    #[test]
    fn operator_mode_change_while_engaging_releases() {
        let mut m = engaging();
        let a = m.handle(&ctx(1.2), hb(LOITER));
        assert!(has(&a, &Action::Release));
        assert!(!a.iter().any(|x| matches!(x, Action::SetMode(_))));
        assert_eq!(m.phase(), Phase::Idle);
    }

    #[test]
    fn operator_mode_change_releases_without_mode_command() {
        let mut m = engaged();
        let a = m.handle(&ctx(2.0), hb(LOITER));
        assert_eq!(a[0], Action::Release);
        assert!(status(&a).contains("LOITER"));
        assert!(!a.iter().any(|x| matches!(x, Action::SetMode(_))));
        assert_eq!(m.phase(), Phase::Idle);
    }

    #[test]
    fn pressing_hold_again_recaptures() {
        let mut m = engaged();
        let c = Context::new(5.0, Some(THERE));
        let a = m.handle(&c, hb(HOLD));
        assert_eq!(a[0], Action::Release);
        assert!(has(&a, &Action::Control { target: THERE }), "{a:?}");
        assert!(has(&a, &Action::SetMode(MANUAL)));
        assert!(matches!(m.phase(), Phase::Engaging { target, .. } if target == THERE));
    }

    #[test]
    fn disarm_releases() {
        let mut m = engaged();
        let a = m.handle(
            &ctx(2.0),
            Event::Heartbeat {
                mode: MANUAL,
                armed: false,
            },
        );
        assert!(has(&a, &Action::Release) && status(&a).contains("disarmed"));
        let mut m = engaging();
        let a = m.handle(
            &ctx(2.0),
            Event::Heartbeat {
                mode: HOLD,
                armed: false,
            },
        );
        assert!(has(&a, &Action::Release));
    }

    #[test]
    fn stick_input_releases_and_leaves_manual() {
        let mut m = engaged();
        let a = m.handle(&ctx(2.0), Event::StickInput);
        assert!(has(&a, &Action::Release));
        assert!(!a.iter().any(|x| matches!(x, Action::SetMode(_))));
        assert_eq!(m.phase(), Phase::Idle);
        // Idle: stick input is the pilot driving, nothing to do.
        assert!(m.handle(&ctx(2.1), Event::StickInput).is_empty());
    }

    #[test]
    fn stale_releases_commands_hold_and_does_not_reengage_on_it() {
        let mut m = engaged();
        let a = m.handle(&ctx(2.0), Event::Stale);
        assert_eq!(a[0], Action::Release);
        assert!(has(&a, &Action::SetMode(HOLD)));
        assert!(status(&a).contains("stale"));
        // Still MANUAL for a moment, then our HOLD: not a press.
        assert!(m.handle(&ctx(2.1), hb(MANUAL)).is_empty());
        assert!(m.handle(&ctx(2.2), hb(HOLD)).is_empty());
        assert_eq!(m.phase(), Phase::Idle);
        // A later real press engages again.
        m.handle(&ctx(3.0), hb(LOITER));
        let a = m.handle(&ctx(4.0), hb(HOLD));
        assert!(has(&a, &Action::SetMode(MANUAL)));
    }

    #[test]
    fn hold_command_is_repeated_while_the_boat_stays_in_manual() {
        let mut m = engaged();
        m.handle(&ctx(2.0), Event::Stale);
        assert!(m.handle(&ctx(3.0), hb(MANUAL)).is_empty());
        assert_eq!(m.handle(&ctx(3.6), hb(MANUAL)), vec![Action::SetMode(HOLD)]);
    }

    #[test]
    fn refused_hold_is_reported() {
        let mut m = engaged();
        m.handle(&ctx(2.0), Event::Stale);
        let a = m.handle(&ctx(2.1), Event::ModeAck { accepted: false });
        assert!(status(&a).contains("refused HOLD"), "{a:?}");
    }

    #[test]
    fn link_lost_releases_commands_hold_and_forgets_the_mode() {
        let mut m = engaged();
        let a = m.handle(&ctx(2.0), Event::LinkLost);
        assert!(has(&a, &Action::Release) && has(&a, &Action::SetMode(HOLD)));
        assert_eq!(m.mode(), None);
        // After reconnecting the boat is still in MANUAL (the HOLD was not delivered): again.
        assert_eq!(m.handle(&ctx(9.0), hb(MANUAL)), vec![Action::SetMode(HOLD)]);
        assert!(m.handle(&ctx(9.5), hb(HOLD)).is_empty());
        assert_eq!(m.phase(), Phase::Idle);
    }

    #[test]
    fn failsafes_while_idle_do_nothing() {
        let mut m = EngageMachine::new(EngageParams::default());
        m.handle(&ctx(0.0), hb(MANUAL));
        assert!(m.handle(&ctx(1.0), Event::Stale).is_empty());
        assert!(m.handle(&ctx(1.0), Event::LinkLost).is_empty());
        assert!(m.handle(&ctx(1.0), Event::Tick).is_empty());
    }

    #[test]
    fn reposition_engages_from_any_mode() {
        let mut m = EngageMachine::new(EngageParams::default());
        m.handle(&ctx(0.0), hb(LOITER));
        let a = m.handle(&ctx(1.0), Event::Reposition(THERE));
        assert_eq!(a[0], Action::Accept);
        assert!(has(&a, &Action::Control { target: THERE }));
        assert!(has(&a, &Action::SetMode(MANUAL)));
        // Confirmation, then an operator change back to the original mode releases.
        m.handle(&ctx(1.2), hb(MANUAL));
        assert!(m.engaged());
    }

    #[test]
    fn reposition_in_manual_engages_at_once() {
        let mut m = EngageMachine::new(EngageParams::default());
        m.handle(&ctx(0.0), hb(MANUAL));
        let a = m.handle(&ctx(1.0), Event::Reposition(THERE));
        assert!(!a.iter().any(|x| matches!(x, Action::SetMode(_))));
        assert_eq!(m.phase(), Phase::Engaged { target: THERE });
    }

    #[test]
    fn reposition_while_engaged_retargets() {
        let mut m = engaged();
        let a = m.handle(&ctx(3.0), Event::Reposition(THERE));
        assert!(has(&a, &Action::Accept) && has(&a, &Action::Control { target: THERE }));
        assert_eq!(m.phase(), Phase::Engaged { target: THERE });
        let mut m = engaging();
        m.handle(&ctx(1.1), Event::Reposition(THERE));
        assert_eq!(m.controlling(), Some(THERE));
    }

    #[test]
    fn reposition_refused_when_disarmed_or_without_fix() {
        let mut m = EngageMachine::new(EngageParams::default());
        m.handle(
            &ctx(0.0),
            Event::Heartbeat {
                mode: HOLD,
                armed: false,
            },
        );
        let a = m.handle(&ctx(1.0), Event::Reposition(THERE));
        assert!(matches!(&a[0], Action::Refuse(r) if r.contains("armed")));
        m.handle(&ctx(1.0), hb(HOLD));
        let a = m.handle(&no_fix(1.0), Event::Reposition(THERE));
        assert!(matches!(&a[0], Action::Refuse(r) if r.contains("fix")));
        assert_eq!(m.phase(), Phase::Idle);
    }

    #[test]
    fn engage_here_holds_the_current_pose() {
        let mut m = EngageMachine::new(EngageParams::default());
        m.handle(&ctx(0.0), hb(HOLD));
        let a = m.handle(&ctx(1.0), Event::EngageHere);
        assert!(has(&a, &Action::Control { target: HERE }));
    }

    #[test]
    fn disengage_command_releases_and_commands_hold() {
        let mut m = engaged();
        let a = m.handle(&ctx(3.0), Event::Disengage);
        assert!(has(&a, &Action::Release) && has(&a, &Action::SetMode(HOLD)));
        assert!(has(&a, &Action::Accept));
        assert!(m.handle(&ctx(3.2), hb(HOLD)).is_empty());
        // Disengage while idle is accepted and does nothing else.
        assert_eq!(m.handle(&ctx(4.0), Event::Disengage), vec![Action::Accept]);
    }

    #[test]
    fn shutdown_releases_commands_hold_and_stops() {
        let mut m = engaged();
        let a = m.handle(&ctx(3.0), Event::Shutdown);
        assert!(has(&a, &Action::Release) && has(&a, &Action::SetMode(HOLD)));
        assert_eq!(m.phase(), Phase::Stopped);
        assert!(m.handle(&ctx(3.5), hb(LOITER)).is_empty());
        assert!(m.handle(&ctx(4.0), hb(HOLD)).is_empty());
        assert!(matches!(
            &m.handle(&ctx(4.0), Event::EngageHere)[0],
            Action::Refuse(_)
        ));
        let mut idle = EngageMachine::new(EngageParams::default());
        let a = idle.handle(&ctx(0.0), Event::Shutdown);
        assert!(!has(&a, &Action::Release));
    }

    #[test]
    fn stale_while_engaging_commands_hold_over_the_takeover_in_flight() {
        let mut m = engaging();
        let a = m.handle(&ctx(1.2), Event::Stale);
        assert!(
            has(&a, &Action::Release) && has(&a, &Action::SetMode(HOLD)),
            "{a:?}"
        );
        // The takeover landed after all: HOLD again; then HOLD shows and is not a press.
        assert!(m.handle(&ctx(1.3), hb(MANUAL)).is_empty());
        assert_eq!(m.handle(&ctx(2.8), hb(MANUAL)), vec![Action::SetMode(HOLD)]);
        assert!(m.handle(&ctx(3.0), hb(HOLD)).is_empty());
        assert_eq!(m.phase(), Phase::Idle);
    }

    fn failsafe(now: f64) -> Context {
        Context {
            failsafe: true,
            ..ctx(now)
        }
    }

    #[test]
    fn a_hold_by_an_autopilot_failsafe_is_not_a_press() {
        let mut m = EngageMachine::new(EngageParams::default());
        m.handle(&ctx(0.0), hb(MANUAL));
        let a = m.handle(&failsafe(1.0), hb(HOLD));
        assert!(
            !a.iter()
                .any(|x| matches!(x, Action::Control { .. } | Action::SetMode(_))),
            "{a:?}"
        );
        assert!(status(&a).contains("failsafe"), "{a:?}");
        assert_eq!(m.phase(), Phase::Idle);
        // Nor a command while it lasts.
        let a = m.handle(&failsafe(2.0), Event::EngageHere);
        assert!(
            matches!(&a[..], [Action::Refuse(w)] if w.contains("failsafe")),
            "{a:?}"
        );
    }

    #[test]
    fn a_failsafe_during_a_hold_releases_and_leaves_its_action_alone() {
        for mut m in [engaging(), engaged()] {
            let a = m.handle(&failsafe(3.0), hb(HOLD));
            assert_eq!(a[0], Action::Release, "{a:?}");
            assert!(
                !a.iter()
                    .any(|x| matches!(x, Action::SetMode(_) | Action::Control { .. })),
                "{a:?}"
            );
            assert_eq!(m.phase(), Phase::Idle);
            // The failsafe clears while in HOLD: still no press.
            assert!(m.handle(&ctx(9.0), hb(HOLD)).is_empty());
            assert_eq!(m.phase(), Phase::Idle);
        }
    }

    #[test]
    fn untrusted_position_releases_with_hold_and_needs_a_new_press() {
        let mut m = engaged();
        let a = m.handle(&ctx(3.0), Event::Untrusted("GPS fix lost"));
        assert_eq!(a[0], Action::Release);
        assert!(has(&a, &Action::SetMode(HOLD)));
        assert!(status(&a).contains("GPS fix lost"), "{a:?}");
        // Its own HOLD is no press; the fix back is no press either.
        assert!(m.handle(&ctx(3.2), hb(HOLD)).is_empty());
        assert!(m.handle(&ctx(9.0), hb(HOLD)).is_empty());
        assert_eq!(m.phase(), Phase::Idle);
        // Without a trusted fix, a press says why.
        m.handle(&ctx(10.0), hb(MANUAL));
        let bad = Context {
            fix_problem: Some("GPS fix lost"),
            ..no_fix(11.0)
        };
        let a = m.handle(&bad, hb(HOLD));
        assert!(status(&a).contains("but GPS fix lost"), "{a:?}");
    }

    #[test]
    fn an_autopilot_reboot_releases_and_its_boot_mode_is_no_press() {
        let mut m = engaged();
        let a = m.handle(&ctx(3.0), Event::ClockReset);
        assert_eq!(a[0], Action::Release);
        assert!(status(&a).contains("clock went back"));
        // It boots into HOLD (INITIAL_MODE 4): the first HEARTBEAT is no press.
        assert!(m.handle(&ctx(0.2), hb(HOLD)).is_empty());
        assert_eq!(m.phase(), Phase::Idle);
    }
}
