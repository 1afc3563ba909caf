//! What comes in from the link: the autopilot's telemetry and answers, and the commands and
//! parameter requests addressed to holdfast (from its commanders only).

use holdfast_core::model::frames::Pose;
use holdfast_mav::dialect::{
    MavCmd, MavMessage, MavModeFlag, MavResult, MavSeverity, MavType, RC_CHANNELS_DATA,
};
use holdfast_mav::{msg, Address};
use mavlink::{MavHeader, Message};
use tracing::{debug, warn};

use super::Companion;
use crate::companion::commands::{self, Command};
use crate::companion::engage::Event;
use crate::companion::liveness::Heard;
use crate::companion::params;
use crate::companion::streams::Rates;
use crate::companion::time::WallTime;

impl Companion {
    /// Handle one frame from the link.
    pub fn on_message(&mut self, now: WallTime, h: &MavHeader, m: &MavMessage) {
        self.now = now;
        let from = Address::of_sender(h);
        let from_ap = self.live.is_autopilot(from);
        if from_ap {
            self.streams.on_received(m.message_id());
        }
        if let Some(ap) = self
            .live
            .autopilot()
            .filter(|_| self.sm.controlling().is_some())
        {
            if self.rival.on_frame(from, self.me, ap.system, m) {
                self.event(now, Event::OtherSource(Some(from)), None);
            }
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
                match self.tel.on_global_position(p) {
                    Ok(()) => {
                        // The run's log takes what the plausibility gate accepted.
                        self.guided.on_position(self.tel.frame(), p);
                        if let Some(s) = self.tel.position().copied() {
                            self.control.station_mut().on_position(&s);
                        }
                    }
                    Err(e) => debug!("GLOBAL_POSITION_INT refused: {e}"),
                }
                self.check_jump(now);
                self.maybe_step();
            }
            MavMessage::ATTITUDE(a) if from_ap => {
                self.observe_clock(now, a.time_boot_ms);
                match self.tel.on_attitude(a) {
                    Ok(()) => {
                        self.guided.on_attitude(self.tel.frame(), a);
                        if let Some(s) = self.tel.attitude().copied() {
                            self.control.station_mut().on_attitude(&s);
                        }
                    }
                    Err(e) => debug!("ATTITUDE refused: {e}"),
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
                if self.sm.controlling().is_some() {
                    self.on_rc_channels(now, rc);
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
                } else if let Some(a) = params::serve(
                    me,
                    trusted,
                    m,
                    &mut self.tunables,
                    self.control.controller_mut(),
                ) {
                    self.outbox.extend(a.values);
                    let heading = self.tunables.heading;
                    self.control.station_mut().set_heading_params(heading);
                    if let Some((sev, text)) = a.text {
                        self.text(sev, &text);
                    }
                    if a.refused_set {
                        self.refuse_stranger(from, "PARAM_SET");
                    }
                }
            }
        }
    }

    /// RC_CHANNELS while controlling. A watched channel holdfast does not drive, moved, is the
    /// pilot at the receiver; holdfast's own channels show the override in force
    /// (`RC_Channel::get_radio_in`), so values there that holdfast did not send are another
    /// source of overrides ([`crate::companion::rival`]). The echo window is the configured
    /// autopilot seconds, and at least as many wall seconds (the link's lag is wall time).
    fn on_rc_channels(&mut self, now: WallTime, rc: &RC_CHANNELS_DATA) {
        let w = self.cfg.rc.echo_window_s;
        let window = self.clock.wall_duration(w).max(w);
        let rival = self.rival.on_rc_channels(now, window, rc);
        let ev = if self.sticks.pilot_moved(rc, self.tunables.rc_deadband_pwm) {
            Event::StickInput
        } else if rival {
            Event::OtherSource(self.rival.heard())
        } else {
            return;
        };
        self.event(now, ev, None);
    }

    /// Something from a sender not in `[security] commanders`: said to the operator, counted.
    pub(super) fn refuse_stranger(&mut self, from: Address, what: &str) {
        self.commanders.refused += 1;
        warn!(
            "{what} from {from} refused ({} refused so far)",
            self.commanders.refused
        );
        let text = format!("holdfast: {what} from {from} refused");
        self.text(MavSeverity::MAV_SEVERITY_WARNING, &text);
    }

    /// A `time_boot_ms` heard: a reboot (the clock went back) lets go at once.
    pub(super) fn observe_clock(&mut self, now: WallTime, time_boot_ms: u32) {
        self.clock.observe(now, time_boot_ms as f64 * 1e-3);
        if self.clock.take_reset() {
            warn!("the autopilot's clock went back: a reboot?");
            self.event(now, Event::ClockReset, None);
        }
    }

    /// A run of implausible jumps ended with the new position or heading taken: let go.
    pub(super) fn check_jump(&mut self, now: WallTime) {
        if let Some(what) = self.tel.take_jump() {
            let why = if what == "position" {
                "position jumped"
            } else {
                "heading jumped"
            };
            self.event(now, Event::Untrusted(why), None);
        }
    }

    pub(super) fn on_ack(&mut self, now: WallTime, command: MavCmd, result: MavResult) {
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

    pub(super) fn on_command(&mut self, now: WallTime, req: commands::Request) {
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
                // A commanded heading is held whatever the heading policy.
                self.hold_heading = yaw_deg.is_finite();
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
            Command::Identify { start: true } => return self.start_identify(now, answer),
            Command::Identify { start: false } => return self.stop_identify(now, answer),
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
        self.hold_heading = false;
    }
}
