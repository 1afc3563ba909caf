//! Reporting: STATUSTEXT for the operator (and the log), NAMED_VALUE_FLOAT of the control
//! quantities at `log.named_value_hz`, and the CSV flight log, one row per control step.

use holdfast_core::control::{Fallback, HeadingChange};
use holdfast_core::model::frames::{psi_to_yaw_ned, wrap_2pi, wrap_pi, Pose};
use holdfast_mav::dialect::{MavMessage, MavSeverity};
use holdfast_mav::msg;
use nalgebra::Vector2;
use tracing::{error, info, warn};

use super::control::StepOut;
use super::flightlog::{FlightLog, Row};

pub struct Reporter {
    /// NAMED_VALUE_FLOAT period (s, autopilot time); 0 = every step.
    named_period: f64,
    last_named_t: f64,
    statustext_id: u16,
    fallback: bool,
    mcc_on: bool,
    mcc_switch_ons: u32,
    log: Option<FlightLog>,
    rows: u64,
}

/// How far the boat is from the target: distance (m) and heading error (rad, wrapped).
pub fn errors(pose: &Pose, target: &Pose) -> (f64, f64) {
    (
        (pose.x - target.x).hypot(pose.y - target.y),
        wrap_pi(pose.psi - target.psi),
    )
}

/// The compass direction (deg NED, 0..360) a force `(east, north)` comes from.
pub fn from_deg(f: &Vector2<f64>) -> f64 {
    // It comes from the heading opposite to where it pushes.
    let psi_from = (-f[1]).atan2(-f[0]);
    wrap_2pi(psi_to_yaw_ned(psi_from)).to_degrees() % 360.0
}

/// "wind 5.1 N from 047".
pub fn wind_text(f: &Vector2<f64>) -> String {
    format!(
        "wind {:.1} N from {:03.0}",
        f.norm(),
        from_deg(f).round() % 360.0
    )
}

impl Reporter {
    pub fn new(named_value_hz: f64, log: Option<FlightLog>) -> Self {
        Reporter {
            named_period: if named_value_hz > 0.0 {
                1.0 / named_value_hz
            } else {
                0.0
            },
            last_named_t: f64::NEG_INFINITY,
            statustext_id: 0,
            fallback: false,
            mcc_on: false,
            mcc_switch_ons: 0,
            log,
            rows: 0,
        }
    }

    pub fn mcc_on(&self) -> bool {
        self.mcc_on
    }

    /// Times the MCC switched on in this control run.
    pub fn mcc_switch_ons(&self) -> u32 {
        self.mcc_switch_ons
    }

    /// A new control run: the MCC and fallback state start over.
    pub fn start(&mut self) {
        self.fallback = false;
        self.mcc_on = false;
        self.mcc_switch_ons = 0;
    }

    /// STATUSTEXT (chunked beyond 50 characters), also logged at a level from its severity.
    pub fn text(&mut self, severity: MavSeverity, text: &str, out: &mut Vec<MavMessage>) {
        match severity {
            MavSeverity::MAV_SEVERITY_EMERGENCY
            | MavSeverity::MAV_SEVERITY_ALERT
            | MavSeverity::MAV_SEVERITY_CRITICAL
            | MavSeverity::MAV_SEVERITY_ERROR
            | MavSeverity::MAV_SEVERITY_WARNING => warn!("{text}"),
            _ => info!("{text}"),
        }
        self.statustext_id = self.statustext_id.wrapping_add(1).max(1);
        out.extend(msg::statustext(severity, text, self.statustext_id));
    }

    /// Report one control step: MCC and region-of-convergence changes as STATUSTEXT, the
    /// named values when due, and a flight-log row.
    pub fn step(
        &mut self,
        s: &StepOut,
        target: &Pose,
        mode: Option<u32>,
        phase: &str,
        out: &mut Vec<MavMessage>,
    ) {
        let fallback = matches!(s.step.fallback, Some(Fallback::NotConverging(_)));
        if fallback != self.fallback {
            self.fallback = fallback;
            if fallback {
                self.text(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    "holdfast: outside region of convergence, SF only",
                    out,
                );
            } else {
                self.text(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "holdfast: back inside region of convergence",
                    out,
                );
            }
        }
        if s.step.mcc_on != self.mcc_on {
            self.mcc_on = s.step.mcc_on;
            self.mcc_switch_ons += u32::from(s.step.mcc_on);
            let text = if s.step.mcc_on {
                "holdfast: MCC on"
            } else {
                "holdfast: MCC off"
            };
            self.text(MavSeverity::MAV_SEVERITY_INFO, text, out);
        }
        if let Some(c) = s.env.change {
            let f = s.env.force;
            let text = match c {
                HeadingChange::Weathervaning(m) => format!("{}, weathervaning", wind_text(&m)),
                HeadingChange::Holding => format!(
                    "{}, holding heading",
                    wind_text(&Vector2::new(f.force_east, f.force_north))
                ),
            };
            self.text(MavSeverity::MAV_SEVERITY_INFO, &text, out);
        }
        let (err, hdg) = errors(&s.pose, target);
        let t = s.t;
        if t - self.last_named_t >= self.named_period * 0.99 || t < self.last_named_t {
            self.last_named_t = t;
            let ms = (t * 1e3).round() as u32;
            if let Some(z) = s.step.z2_inf.filter(|z| z.is_finite()) {
                out.push(msg::named_value(ms, "z2_inf", z));
            }
            if let Some(v) = s.step.lyapunov_v.filter(|v| v.is_finite()) {
                out.push(msg::named_value(ms, "lyap_V", v));
            }
            if s.env.converged {
                let f = Vector2::new(s.env.force.force_east, s.env.force.force_north);
                out.push(msg::named_value(ms, "wind_n", f.norm()));
                out.push(msg::named_value(ms, "wind_from", from_deg(&f)));
            }
            out.push(msg::named_value(ms, "pos_err", err));
            out.push(msg::named_value(ms, "hdg_err", hdg.to_degrees()));
        }
        if let Some(log) = &mut self.log {
            let row = Row {
                t,
                mode,
                phase,
                target,
                pose: &s.pose,
                x: &s.x,
                step: &s.step,
                pwm: s.pwm,
                env: &s.env,
            };
            self.rows += 1;
            if let Err(e) = log.write(&row) {
                error!("flight log: {e}; logging stops");
                self.log = None;
            }
        }
    }

    /// Write out the flight log (at every release, so that a hold is on disk once it ends).
    pub fn flush(&mut self) {
        if let Some(log) = &mut self.log {
            if let Err(e) = log.flush() {
                error!("flight log: {e}; logging stops");
                self.log = None;
            }
        }
    }
}
