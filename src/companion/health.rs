//! Can the autopilot's position be trusted, and is an autopilot failsafe in force?
//!
//! ArduPilot keeps sending GLOBAL_POSITION_INT after a GPS loss (the EKF's output, frozen or
//! dead-reckoned: `GCS_MAVLINK::send_global_position_int`), so freshness of that message says
//! nothing about the fix. What does: GPS_RAW_INT `fix_type` (3D or better required) and, where
//! the autopilot streams it, EKF_STATUS_REPORT (horizontal position valid, not in constant
//! position mode, no GPS glitch; `NavEKF3::getFilterStatus`). A failsafe shows as HEARTBEAT
//! `system_status` MAV_STATE_CRITICAL (Rover's `GCS_MAVLINK_Rover::vehicle_system_status`) and
//! is announced by a STATUSTEXT ("Failsafe ...", `Rover::failsafe_trigger`, `ekf_check`).

use holdfast_mav::dialect::{
    EkfStatusFlags, GpsFixType, MavState, EKF_STATUS_REPORT_DATA, GPS_RAW_INT_DATA,
};

use super::time::WallTime;

/// A GPS_RAW_INT older than this (autopilot s) is no report. A fix loss is seen in the next
/// report (5 Hz); this is for the reports stopping, long enough that 30 % frame loss on the
/// link does not look like it (0.3^15 at 5 Hz).
const GPS_REPORT_MAX_AGE_S: f64 = 3.0;
/// An EKF_STATUS_REPORT older than this, once the autopilot has sent one, is no report.
const EKF_REPORT_MAX_AGE_S: f64 = 3.0;
/// A failsafe STATUSTEXT counts for this long (the HEARTBEAT may say CRITICAL later).
const ANNOUNCED_S: f64 = 3.0;

#[derive(Debug, Clone, Default)]
pub struct Health {
    gps: Option<(WallTime, GpsFixType)>,
    ekf: Option<(WallTime, EkfStatusFlags)>,
    critical: bool,
    announced: Option<WallTime>,
}

impl Health {
    pub fn on_gps_raw(&mut self, now: WallTime, m: &GPS_RAW_INT_DATA) {
        self.gps = Some((now, m.fix_type));
    }

    pub fn on_ekf_status(&mut self, now: WallTime, m: &EKF_STATUS_REPORT_DATA) {
        self.ekf = Some((now, m.flags));
    }

    pub fn on_system_status(&mut self, s: MavState) {
        self.critical = s == MavState::MAV_STATE_CRITICAL;
    }

    /// A STATUSTEXT from the autopilot: a failsafe announced, or cleared.
    pub fn on_autopilot_text(&mut self, now: WallTime, text: &str) {
        let t = text.to_ascii_lowercase();
        if t.contains("failsafe") {
            if t.contains("clear") || t.contains(" off") {
                self.announced = None;
            } else {
                self.announced = Some(now);
            }
        }
    }

    /// A new link: what was heard on the old one no longer counts.
    pub fn clear(&mut self) {
        *self = Health::default();
    }

    /// An autopilot failsafe is in force at `now`.
    pub fn failsafe(&self, now: WallTime, rate: f64) -> bool {
        self.critical
            || self
                .announced
                .is_some_and(|t| now.since(t) * rate < ANNOUNCED_S)
    }

    /// Why the position cannot be trusted at `now`, if it cannot; `rate` is the autopilot
    /// clock's rate against the wall clock (ages are in autopilot seconds).
    pub fn problem(&self, now: WallTime, rate: f64) -> Option<&'static str> {
        let Some((t, fix)) = self.gps else {
            return Some("no GPS_RAW_INT");
        };
        if now.since(t) * rate > GPS_REPORT_MAX_AGE_S {
            return Some("GPS report stale");
        }
        if (fix as u32) < GpsFixType::GPS_FIX_TYPE_3D_FIX as u32 {
            return Some("GPS fix lost");
        }
        if let Some((t, flags)) = self.ekf {
            if now.since(t) * rate > EKF_REPORT_MAX_AGE_S {
                return Some("EKF report stale");
            }
            let pos = EkfStatusFlags::EKF_POS_HORIZ_ABS;
            let bad = EkfStatusFlags::EKF_CONST_POS_MODE
                | EkfStatusFlags::EKF_GPS_GLITCHING
                | EkfStatusFlags::EKF_UNINITIALIZED;
            if !flags.contains(pos) || flags.intersects(bad) {
                return Some("EKF position unhealthy");
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gps(fix: GpsFixType) -> GPS_RAW_INT_DATA {
        GPS_RAW_INT_DATA {
            fix_type: fix,
            ..Default::default()
        }
    }

    fn ekf(flags: EkfStatusFlags) -> EKF_STATUS_REPORT_DATA {
        EKF_STATUS_REPORT_DATA {
            flags,
            ..Default::default()
        }
    }

    #[test]
    fn fix_and_ekf_decide() {
        let mut h = Health::default();
        let t = WallTime(10.0);
        assert_eq!(h.problem(t, 1.0), Some("no GPS_RAW_INT"));
        h.on_gps_raw(t, &gps(GpsFixType::GPS_FIX_TYPE_3D_FIX));
        assert_eq!(
            h.problem(t + 2.5, 1.0),
            None,
            "no EKF report: the fix decides"
        );
        assert_eq!(h.problem(t + 3.5, 1.0), Some("GPS report stale"));
        assert_eq!(
            h.problem(t + 0.35, 10.0),
            Some("GPS report stale"),
            "at 10x"
        );
        h.on_gps_raw(t, &gps(GpsFixType::GPS_FIX_TYPE_NO_FIX));
        assert_eq!(h.problem(t, 1.0), Some("GPS fix lost"));
        h.on_gps_raw(t, &gps(GpsFixType::GPS_FIX_TYPE_RTK_FIXED));
        let good = EkfStatusFlags::EKF_ATTITUDE
            | EkfStatusFlags::EKF_VELOCITY_HORIZ
            | EkfStatusFlags::EKF_POS_HORIZ_REL
            | EkfStatusFlags::EKF_POS_HORIZ_ABS;
        h.on_ekf_status(t, &ekf(good));
        assert_eq!(h.problem(t, 1.0), None);
        h.on_ekf_status(t, &ekf(good | EkfStatusFlags::EKF_CONST_POS_MODE));
        assert_eq!(h.problem(t, 1.0), Some("EKF position unhealthy"));
        h.on_ekf_status(t, &ekf(EkfStatusFlags::EKF_ATTITUDE));
        assert_eq!(h.problem(t, 1.0), Some("EKF position unhealthy"));
    }

    #[test]
    fn failsafe_from_heartbeat_or_text() {
        let mut h = Health::default();
        let t = WallTime(0.0);
        assert!(!h.failsafe(t, 1.0));
        h.on_system_status(MavState::MAV_STATE_CRITICAL);
        assert!(h.failsafe(t, 1.0));
        h.on_system_status(MavState::MAV_STATE_ACTIVE);
        h.on_autopilot_text(t, "Failsafe: Radio");
        assert!(h.failsafe(t + 1.0, 1.0));
        assert!(!h.failsafe(t + 4.0, 1.0), "an announcement alone lapses");
        h.on_autopilot_text(t + 4.0, "EKF failsafe");
        h.on_autopilot_text(t + 4.5, "Failsafe Cleared");
        assert!(!h.failsafe(t + 4.6, 1.0));
        h.on_autopilot_text(t, "PreArm: Hardware safety switch");
        assert!(!h.failsafe(t, 1.0));
    }
}
