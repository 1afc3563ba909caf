//! A guided identification run in progress (`holdfast identify --run`, MAV_CMD_USER_2): the
//! [`Excitation`] it drives and the [`DriveLog`] it records from the raw telemetry (not the
//! controller's smoothed estimate: the fit wants the measurements) and the servo PWM sent.

use std::collections::BTreeMap;

use holdfast_core::actuator::ActuatorParams;
use holdfast_core::model::frames::{wrap_pi, yaw_ned_to_psi, GeoPoint, LocalFrame, Pose};
use holdfast_mav::dialect::{MavCmd, ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA};

use super::excitation::{Excitation, IdentifyConfig};
use crate::identify::log::{DriveLog, DriveSample, LogKind};

/// The command that starts (param1 = 1) or stops (param1 = 0) a guided run, addressed to
/// holdfast's component: MAV_CMD_USER_2 (31011), from the user range, since MAVLink has no
/// "identify the hull" command.
pub const IDENTIFY_COMMAND: MavCmd = MavCmd::MAV_CMD_USER_2;

/// Positions waiting for the attitude after them (more: the attitude stream stopped).
const MAX_PENDING: usize = 8;

/// How a guided run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunEnd {
    /// The whole manoeuvre was driven.
    Complete,
    /// Something let go first (the release's STATUSTEXT, e.g. "pilot stick input").
    Aborted(String),
}

/// A guided run that ended, with what it recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    pub end: RunEnd,
    pub log: DriveLog,
    /// Autopilot time (s) of the log's first sample, and its position in holdfast's local
    /// frame (north, east): the log's times and positions are relative to them.
    pub origin: (f64, f64, f64),
}

#[derive(Debug, Clone)]
pub struct GuidedRun {
    pub exc: Excitation,
    samples: Vec<DriveSample>,
    attitude: Option<(f64, f64, f64)>,
    pending: Vec<GLOBAL_POSITION_INT_DATA>,
    pwm: Option<(u16, u16)>,
    /// Autopilot time of the next progress report.
    pub next_progress: f64,
    /// Autopilot time of the last excitation step.
    pub last_step_t: f64,
}

impl GuidedRun {
    pub fn new(cfg: &IdentifyConfig, actuator: &ActuatorParams, t0: f64, start: &Pose) -> Self {
        GuidedRun {
            exc: Excitation::new(cfg, actuator, t0, start),
            samples: Vec::new(),
            attitude: None,
            pending: Vec::new(),
            pwm: None,
            next_progress: t0 + cfg.progress_s,
            last_step_t: f64::NEG_INFINITY,
        }
    }

    /// The servo PWM the override now sent ends as through the autopilot's MANUAL chain
    /// (recorded with the following samples).
    pub fn sent(&mut self, pwm: (u16, u16)) {
        self.pwm = Some(pwm);
    }

    pub fn on_attitude(&mut self, frame: Option<&LocalFrame>, a: &ATTITUDE_DATA) {
        let (yaw, rate) = (a.yaw as f64, a.yawspeed as f64);
        if !(yaw.is_finite() && rate.is_finite()) {
            return;
        }
        let new = (a.time_boot_ms as f64 * 1e-3, yaw, rate);
        if let Some(prev) = self.attitude.filter(|p| p.0 < new.0) {
            for p in std::mem::take(&mut self.pending) {
                let t = p.time_boot_ms as f64 * 1e-3;
                if t >= prev.0 && t <= new.0 {
                    let w = (t - prev.0) / (new.0 - prev.0);
                    let yaw = prev.1 + w * wrap_pi(new.1 - prev.1);
                    let rate = prev.2 + w * (new.2 - prev.2);
                    self.push(frame, &p, yaw, rate);
                } else if t > new.0 {
                    self.pending.push(p);
                }
            }
        }
        self.attitude = Some(new);
    }

    /// A position becomes a log sample with the attitude of its instant: at once if the
    /// attitude of that very time is in, else interpolated once the next attitude arrives
    /// (autopilots schedule their streams apart; pairing with the previous attitude would put
    /// the yaw rate up to a telemetry period late).
    pub fn on_position(&mut self, frame: Option<&LocalFrame>, p: &GLOBAL_POSITION_INT_DATA) {
        let t = p.time_boot_ms as f64 * 1e-3;
        match self.attitude {
            Some((ta, yaw, rate)) if (t - ta).abs() < 1e-6 => self.push(frame, p, yaw, rate),
            _ if self.pending.len() < MAX_PENDING => self.pending.push(p.clone()),
            _ => {}
        }
    }

    fn push(
        &mut self,
        frame: Option<&LocalFrame>,
        p: &GLOBAL_POSITION_INT_DATA,
        yaw: f64,
        rate: f64,
    ) {
        let Some(frame) = frame else {
            return;
        };
        let t = p.time_boot_ms as f64 * 1e-3;
        if self.samples.last().is_some_and(|s| t <= s.t) {
            return;
        }
        let ned = frame.to_ned(&GeoPoint::from_e7(p.lat, p.lon, 0));
        if !(ned[0].is_finite() && ned[1].is_finite()) {
            return;
        }
        self.samples.push(DriveSample {
            t,
            east: ned[1],
            north: ned[0],
            psi: yaw_ned_to_psi(yaw),
            // ATTITUDE's yawspeed is clockwise (NED); the paper's r counter-clockwise.
            yaw_rate: Some(-rate),
            vel_en: Some((p.vy as f64 * 0.01, p.vx as f64 * 0.01)),
            pwm: self.pwm.map(|(s, t)| (s as f64, t as f64)),
            pwm_age: 0.0,
        });
    }

    pub fn samples(&self) -> usize {
        self.samples.len()
    }

    /// The log: times from its first sample, positions from its first fix; `params` are
    /// the autopilot's output-chain parameters as read by the audit.
    pub fn finish(self, end: RunEnd, params: BTreeMap<String, f64>) -> RunResult {
        let mut samples = self.samples;
        let mut origin = (0.0, 0.0, 0.0);
        if let Some(first) = samples.first().copied() {
            origin = (first.t, first.north, first.east);
            for s in samples.iter_mut() {
                s.t -= first.t;
                s.east -= first.east;
                s.north -= first.north;
            }
        }
        RunResult {
            end,
            origin,
            log: DriveLog {
                kind: LogKind::Live,
                samples,
                params,
                servo_track: None,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use holdfast_core::model::frames::GeoPoint;

    fn pos(ms: u32, vx: i16) -> GLOBAL_POSITION_INT_DATA {
        GLOBAL_POSITION_INT_DATA {
            time_boot_ms: ms,
            lat: 423_555_000,
            lon: -710_880_000,
            vx,
            ..Default::default()
        }
    }

    fn att(ms: u32, yaw: f32, rate: f32) -> ATTITUDE_DATA {
        ATTITUDE_DATA {
            time_boot_ms: ms,
            yaw,
            yawspeed: rate,
            ..Default::default()
        }
    }

    #[test]
    fn positions_take_the_attitude_of_their_instant() {
        let frame = LocalFrame::new(GeoPoint::new(42.3555, -71.088, 0.0));
        let f = Some(&frame);
        let cfg = IdentifyConfig::default();
        let mut r = GuidedRun::new(
            &cfg,
            &ActuatorParams::default(),
            0.0,
            &Pose::new(0., 0., 0.),
        );
        // Same instant, attitude first: at once.
        r.on_attitude(f, &att(1000, 0.0, 0.1));
        r.sent((1600, 1700));
        r.on_position(f, &pos(1000, 100));
        // Position between two attitudes (streams scheduled apart): interpolated.
        r.on_position(f, &pos(1130, 100));
        r.on_attitude(f, &att(1200, 0.2, 0.3));
        let out = r.finish(RunEnd::Complete, BTreeMap::new());
        let s = &out.log.samples;
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].t, out.origin.0), (0.0, 1.0));
        // NED yaw 0 (north) is psi = pi/2; clockwise yawspeed 0.1 is r = -0.1.
        assert!((s[0].psi - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert_eq!(s[0].yaw_rate, Some(-0.1_f32 as f64));
        assert_eq!(s[0].pwm, Some((1600.0, 1700.0)));
        // vx is north: 1 m/s.
        assert_eq!(s[0].vel_en, Some((0.0, 1.0)));
        let w = 0.65;
        let yaw = w * 0.2_f32 as f64;
        assert!((s[1].t - 0.13).abs() < 1e-9);
        assert!((s[1].psi - (std::f64::consts::FRAC_PI_2 - yaw)).abs() < 1e-6);
        let rate = 0.1_f32 as f64 + w * (0.3_f32 as f64 - 0.1_f32 as f64);
        assert!((s[1].yaw_rate.unwrap() + rate).abs() < 1e-6);
    }
}
