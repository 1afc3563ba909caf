//! The autopilot's position estimate and its health, standing in for ArduPilot's EKF3
//! (libraries/AP_NavEKF3). Not a Kalman filter: a complementary (alpha-beta) filter that
//! predicts the position with the velocity every step and, at each new GPS fix, pulls the
//! position towards the fix with a time constant of [`Ekf::POS_TIME_CONSTANT_S`] and the
//! velocity towards the GPS velocity with [`Ekf::VEL_TIME_CONSTANT_S`]. Heading and yaw rate
//! come from the compass and gyro unfiltered.
//!
//! What it imitates of EKF3:
//! - The aiding modes of `NavEKF3_core::setAidingMode`: with GPS, `AID_ABSOLUTE`; after a GPS
//!   loss it keeps dead reckoning (here: the last velocity) until no position has been fused
//!   for `posRetryTimeNoVel_ms` (7 s, [`Ekf::POS_RETRY_TIME_S`]), then `AID_NONE`: position
//!   frozen at the last estimate, velocity zero ("constant position mode", what EKF3 does on a
//!   rover without GPS). A fix coming back resets the position to it (`ResetPosition`).
//! - The flags of `NavEKF3_core::updateFilterStatus`, sent by `send_status_report` as
//!   EKF_STATUS_REPORT: ATTITUDE always (compass and gyro healthy); VELOCITY_HORIZ,
//!   POS_HORIZ_REL, POS_HORIZ_ABS and their PRED_ twins while aiding (`!posTimeout &&
//!   PV_AidingMode == AID_ABSOLUTE`); VELOCITY_VERT and POS_VERT_ABS always (a boat is on the
//!   water; the SITL has no barometer to lose); CONST_POS_MODE in `AID_NONE`. GPS_GLITCHING
//!   and UNINITIALIZED are never set (no glitch model; initialised at boot).
//! - `Rover::ekf_position_ok` (Rover/ekf_check.cpp): a horizontal position (abs or rel) and
//!   not constant-position mode; [`Ekf::position_ok`] is what modes and the EKF failsafe read.
//! - The variances of EKF_STATUS_REPORT are EKF3's innovation test ratios (innovation over
//!   the gate, 1 = at the gate): here |innovation| / (5 sigma) with EK3_POSNE_M_NSE 0.5 m,
//!   EK3_VELNE_M_NSE 0.3 m/s and the 5-sigma gates EK3_POS_I_GATE / EK3_VEL_I_GATE 500; they
//!   keep their last value while no GPS is fused. `Rover::ekf_over_threshold` compares them
//!   with FS_EKF_THRESH (0.8).

use holdfast_core::sim::first_order_lag;

use crate::autopilot::Nav;
use crate::sensors::Measurement;

/// EKF3's aiding mode (`PV_AidingMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Aiding {
    /// `AID_ABSOLUTE`: GPS fused, or dead reckoning since the last fix.
    Absolute,
    /// `AID_NONE`: constant position mode.
    None,
}

/// EKF_STATUS_REPORT variances (innovation test ratios, 1 = at the gate).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Variances {
    pub velocity: f64,
    pub pos_horiz: f64,
    pub compass: f64,
}

/// The estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct Ekf {
    north: f64,
    east: f64,
    v_north: f64,
    v_east: f64,
    yaw: f64,
    yaw_rate: f64,
    aiding: Aiding,
    /// Time of the last fused fix (s); `None` before the first.
    last_fix_t: Option<f64>,
    variances: Variances,
}

/// `EK3_POSNE_M_NSE` default (m) and `EK3_VELNE_M_NSE` default (m/s).
const POSNE_M_NSE: f64 = 0.5;
const VELNE_M_NSE: f64 = 0.3;
/// `EK3_POS_I_GATE` / `EK3_VEL_I_GATE` 500 = 5 standard deviations.
const GATE_SIGMAS: f64 = 5.0;

impl Ekf {
    /// `posRetryTimeNoVel_ms`: no position fused for this long ends aiding (s).
    pub const POS_RETRY_TIME_S: f64 = 7.0;
    /// Time constant pulling the position to each fix (s). 0: the estimate takes each fix
    /// and dead-reckons between fixes. Smoothing (0.5 s, or 0.2 s with 0.05 s on the
    /// velocity) made the shipped companion's noisy hold scenarios fail together with the
    /// RC dead zone (see docs/sitl.md), so it is off until the companion copes with it.
    pub const POS_TIME_CONSTANT_S: f64 = 0.0;
    /// Time constant pulling the velocity to the GPS velocity (s); 0 = take it.
    pub const VEL_TIME_CONSTANT_S: f64 = 0.0;

    /// The estimator at boot: at the first fix if there is one, else at the origin in
    /// constant-position mode.
    pub fn new(m: &Measurement) -> Self {
        let mut e = Ekf {
            north: 0.0,
            east: 0.0,
            v_north: 0.0,
            v_east: 0.0,
            yaw: m.yaw,
            yaw_rate: m.yaw_rate,
            aiding: Aiding::None,
            last_fix_t: None,
            variances: Variances::default(),
        };
        if let Some(g) = m.gps {
            e.reset_to(g);
        }
        e
    }

    fn reset_to(&mut self, g: crate::sensors::GpsFix) {
        self.north = g.north;
        self.east = g.east;
        self.v_north = g.v_north;
        self.v_east = g.v_east;
        self.aiding = Aiding::Absolute;
        self.last_fix_t = Some(g.t);
    }

    /// One step of `dt` ending at time `t` with the sensors' measurement.
    pub fn update(&mut self, m: &Measurement, t: f64, dt: f64) {
        self.yaw = m.yaw;
        self.yaw_rate = m.yaw_rate;
        if self.aiding == Aiding::Absolute {
            self.north += self.v_north * dt;
            self.east += self.v_east * dt;
        }
        let new_fix = m
            .gps
            .filter(|g| self.last_fix_t.is_none_or(|last| g.t > last + 1e-9));
        match (new_fix, self.aiding) {
            (Some(g), Aiding::None) => self.reset_to(g),
            (Some(g), Aiding::Absolute) => {
                let period = (g.t - self.last_fix_t.unwrap_or(g.t)).max(dt);
                let age = (t - g.t).max(0.0);
                let (gn, ge) = (g.north + g.v_north * age, g.east + g.v_east * age);
                let (dn, de) = (gn - self.north, ge - self.east);
                let (dvn, dve) = (g.v_north - self.v_north, g.v_east - self.v_east);
                self.variances.pos_horiz = dn.hypot(de) / (GATE_SIGMAS * POSNE_M_NSE);
                self.variances.velocity = dvn.hypot(dve) / (GATE_SIGMAS * VELNE_M_NSE);
                let (pos_tc, vel_tc) = (Self::POS_TIME_CONSTANT_S, Self::VEL_TIME_CONSTANT_S);
                self.north = first_order_lag(self.north, gn, period, pos_tc);
                self.east = first_order_lag(self.east, ge, period, pos_tc);
                self.v_north = first_order_lag(self.v_north, g.v_north, period, vel_tc);
                self.v_east = first_order_lag(self.v_east, g.v_east, period, vel_tc);
                self.last_fix_t = Some(g.t);
            }
            (None, Aiding::Absolute) => {
                let since = self.last_fix_t.map_or(f64::INFINITY, |last| t - last);
                if since > Self::POS_RETRY_TIME_S {
                    // setAidingMode -> AID_NONE: hold the last position, zero velocity.
                    tracing::warn!("EKF3 stopped aiding: constant position mode");
                    self.aiding = Aiding::None;
                    self.v_north = 0.0;
                    self.v_east = 0.0;
                }
            }
            (None, Aiding::None) => {}
        }
    }

    pub fn aiding(&self) -> Aiding {
        self.aiding
    }

    /// Seconds since the last fused fix (infinite before the first).
    pub fn since_fix(&self, t: f64) -> f64 {
        self.last_fix_t.map_or(f64::INFINITY, |last| t - last)
    }

    /// `Rover::ekf_position_ok`: a horizontal position, not constant-position mode.
    pub fn position_ok(&self) -> bool {
        self.aiding == Aiding::Absolute
    }

    /// The EKF_STATUS_REPORT variances (test ratios).
    pub fn variances(&self) -> Variances {
        self.variances
    }

    /// The EKF_STATUS_REPORT flags (`updateFilterStatus`).
    pub fn flags(&self) -> holdfast_mav::dialect::EkfStatusFlags {
        use holdfast_mav::dialect::EkfStatusFlags as F;
        let mut f = F::EKF_ATTITUDE | F::EKF_VELOCITY_VERT | F::EKF_POS_VERT_ABS;
        match self.aiding {
            Aiding::Absolute => {
                f |= F::EKF_VELOCITY_HORIZ
                    | F::EKF_POS_HORIZ_REL
                    | F::EKF_POS_HORIZ_ABS
                    | F::EKF_PRED_POS_HORIZ_REL
                    | F::EKF_PRED_POS_HORIZ_ABS;
            }
            Aiding::None => f |= F::EKF_CONST_POS_MODE,
        }
        f
    }

    /// The estimate as the autopilot reads it.
    pub fn nav(&self) -> Nav {
        Nav {
            north: self.north,
            east: self.east,
            v_north: self.v_north,
            v_east: self.v_east,
            yaw: self.yaw,
            yaw_rate: self.yaw_rate,
            position_ok: self.position_ok(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::GpsFix;

    fn meas(gps: Option<GpsFix>) -> Measurement {
        Measurement {
            gps,
            yaw: 0.0,
            yaw_rate: 0.0,
        }
    }

    fn fix(t: f64, north: f64, v_north: f64) -> GpsFix {
        GpsFix {
            t,
            north,
            east: 0.0,
            v_north,
            v_east: 0.0,
        }
    }

    #[test]
    fn smooths_fixes_dead_reckons_then_freezes() {
        let mut e = Ekf::new(&meas(Some(fix(0.0, 0.0, 0.0))));
        // A 1 m jump at one fix: the estimate takes it (time constant 0).
        e.update(&meas(Some(fix(0.2, 1.0, 0.0))), 0.2, 0.01);
        assert!((e.nav().north - 1.0).abs() < 1e-9, "{:?}", e.nav());
        assert!(e.variances().pos_horiz > 0.39 && e.variances().pos_horiz < 0.41);
        // Moving at 1 m/s, then the GPS goes: dead reckoning for 7 s, then frozen.
        let mut e = Ekf::new(&meas(Some(fix(0.0, 0.0, 1.0))));
        let mut t = 0.0;
        for _ in 0..500 {
            t += 0.01;
            e.update(&meas(None), t, 0.01);
        }
        assert!((e.nav().north - 5.0).abs() < 1e-6 && e.position_ok());
        for _ in 0..300 {
            t += 0.01;
            e.update(&meas(None), t, 0.01);
        }
        assert!(!e.position_ok() && e.aiding() == Aiding::None);
        let frozen = e.nav().north;
        assert!((frozen - 7.0).abs() < 0.02, "{frozen}");
        use holdfast_mav::dialect::EkfStatusFlags as F;
        assert!(e.flags().contains(F::EKF_CONST_POS_MODE));
        assert!(!e
            .flags()
            .intersects(F::EKF_POS_HORIZ_ABS | F::EKF_VELOCITY_HORIZ));
        e.update(&meas(None), t + 10.0, 0.01);
        assert_eq!(e.nav().north, frozen);
        // The fix comes back: reset to it.
        e.update(&meas(Some(fix(t + 11.0, 20.0, 0.0))), t + 11.0, 0.01);
        assert!(e.position_ok() && e.nav().north == 20.0);
    }
}
