//! A model-based state estimator: an extended Kalman filter on the vessel model of eq (1)-(2)
//! with the applied command `tau`, plus a constant external force (wind, current) estimated as
//! a random walk: the "adaptation to learn steady environmental forces" the paper's
//! conclusions propose. GPS position noise of a few decimetres would otherwise reach the
//! controller, and through `z2_inf` and its gradient the MCC (eq 24), unfiltered.
//!
//! State `s = [X, Y, psi, u, v, r, F_east, F_north]` in the paper's global frame (m, rad, m/s,
//! rad/s, N). Measurements: GPS position (X, Y), GPS ground velocity (east, north), heading
//! `psi`, yaw rate `r`, each with its own variance; an innovation beyond a chi-square gate is
//! refused (and after a run of refusals the filter restarts on the measurements). Pure: the
//! caller passes the autopilot's times.

use nalgebra::{SMatrix, SVector, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::{positive, ConfigError};
use crate::model::frames::{wrap_pi, Pose};
use crate::model::vessel::{eta_dot, Disturbance, Tau, VesselParams};

const N: usize = 8;
type S = SVector<f64, N>;
type P = SMatrix<f64, N, N>;
/// Largest propagation sub-step, s.
const MAX_DT: f64 = 0.05;
/// A gap in measurements longer than this (s) restarts the filter.
const MAX_GAP: f64 = 2.0;
/// Consecutive refused measurements before the filter restarts on the measurements.
const MAX_REJECTS: u32 = 10;

/// Noise figures of the estimator (`[estimator]`), as standard deviations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorParams {
    /// Filter the telemetry (otherwise the controller sees the raw samples).
    pub enabled: bool,
    /// Give the learnt force to the predictor as its known disturbance.
    pub feed_disturbance: bool,
    /// GPS horizontal position noise per axis, m.
    pub gps_pos_m: f64,
    /// GPS velocity noise per axis, m/s.
    pub gps_vel_m_s: f64,
    /// Compass heading noise, deg.
    pub heading_deg: f64,
    /// Yaw-rate noise, deg/s.
    pub yaw_rate_deg_s: f64,
    /// Unmodelled surge/sway acceleration, m/s^2 per sqrt(s).
    pub accel_m_s2: f64,
    /// Unmodelled yaw acceleration, deg/s^2 per sqrt(s).
    pub yaw_accel_deg_s2: f64,
    /// Random walk of the external force, N per sqrt(s); 0 fixes it at zero.
    pub force_walk_n: f64,
    /// Chi-square gate on each measurement's innovation.
    pub gate: f64,
}

impl Default for EstimatorParams {
    fn default() -> Self {
        EstimatorParams {
            enabled: true,
            feed_disturbance: true,
            gps_pos_m: 0.3,
            gps_vel_m_s: 0.1,
            heading_deg: 2.0,
            yaw_rate_deg_s: 1.0,
            accel_m_s2: 0.05,
            yaw_accel_deg_s2: 2.0,
            force_walk_n: 0.5,
            gate: 25.0,
        }
    }
}

impl EstimatorParams {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        for (k, v) in [
            ("gps_pos_m", self.gps_pos_m),
            ("gps_vel_m_s", self.gps_vel_m_s),
            ("heading_deg", self.heading_deg),
            ("yaw_rate_deg_s", self.yaw_rate_deg_s),
            ("accel_m_s2", self.accel_m_s2),
            ("yaw_accel_deg_s2", self.yaw_accel_deg_s2),
            ("gate", self.gate),
        ] {
            positive(&format!("{section}.{k}"), v)?;
        }
        crate::config::non_negative(&format!("{section}.force_walk_n"), self.force_walk_n)?;
        Ok(())
    }
}

/// Why a measurement was not used.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Refused {
    #[error("measurement is not finite")]
    NotFinite,
    #[error("innovation beyond the gate (d^2 = {0:.1})")]
    Gated(f64),
    #[error("older than the filter's time")]
    Old,
}

/// The extended Kalman filter.
#[derive(Debug, Clone)]
pub struct Estimator {
    vessel: VesselParams,
    params: EstimatorParams,
    s: S,
    p: P,
    t: Option<f64>,
    has_heading: bool,
    has_position: bool,
    rejects: u32,
}

impl Estimator {
    pub fn new(vessel: VesselParams, params: EstimatorParams) -> Self {
        Estimator {
            vessel,
            params,
            s: S::zeros(),
            p: P::zeros(),
            t: None,
            has_heading: false,
            has_position: false,
            rejects: 0,
        }
    }

    /// Forget everything (a new link, an autopilot reboot).
    pub fn reset(&mut self) {
        *self = Estimator::new(self.vessel, self.params);
    }

    /// Whether position and heading have both been measured.
    pub fn ready(&self) -> bool {
        self.has_heading && self.has_position && self.t.is_some()
    }

    pub fn time(&self) -> Option<f64> {
        self.t
    }

    pub fn pose(&self) -> Pose {
        Pose::new(self.s[0], self.s[1], wrap_pi(self.s[2]))
    }

    /// Body velocities `[u, v, r]`.
    pub fn nu(&self) -> Vector3<f64> {
        Vector3::new(self.s[3], self.s[4], self.s[5])
    }

    /// The estimated external force, global frame.
    pub fn disturbance(&self) -> Disturbance {
        Disturbance {
            force_east: self.s[6],
            force_north: self.s[7],
        }
    }

    /// Standard deviation of the position estimate (m, the larger axis).
    pub fn position_std(&self) -> f64 {
        self.p[(0, 0)].max(self.p[(1, 1)]).sqrt()
    }

    fn rhs(&self, s: &S, tau: &Tau) -> S {
        let nu = Vector3::new(s[3], s[4], s[5]);
        let d = Disturbance {
            force_east: s[6],
            force_north: s[7],
        };
        let e = eta_dot(s[2], &nu);
        let a = self.vessel.nu_dot(&nu, tau, &d.body_force(s[2]));
        S::from([e[0], e[1], e[2], a[0], a[1], a[2], 0.0, 0.0])
    }

    fn rk4(&self, s: &S, tau: &Tau, h: f64) -> S {
        let k1 = self.rhs(s, tau);
        let k2 = self.rhs(&(s + k1 * (h / 2.0)), tau);
        let k3 = self.rhs(&(s + k2 * (h / 2.0)), tau);
        let k4 = self.rhs(&(s + k3 * h), tau);
        s + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
    }

    /// Jacobian of the one-step map by central differences.
    fn transition(&self, s: &S, tau: &Tau, h: f64) -> P {
        let mut f = P::zeros();
        for k in 0..N {
            let d = 1e-6 * (1.0 + s[k].abs());
            let mut sp = *s;
            let mut sm = *s;
            sp[k] += d;
            sm[k] -= d;
            f.set_column(
                k,
                &((self.rk4(&sp, tau, h) - self.rk4(&sm, tau, h)) / (2.0 * d)),
            );
        }
        f
    }

    fn process_noise(&self, h: f64) -> P {
        let p = &self.params;
        let mut q = P::zeros();
        q[(0, 0)] = 1e-4 * h;
        q[(1, 1)] = 1e-4 * h;
        q[(2, 2)] = 1e-6 * h;
        q[(3, 3)] = p.accel_m_s2.powi(2) * h;
        q[(4, 4)] = p.accel_m_s2.powi(2) * h;
        q[(5, 5)] = p.yaw_accel_deg_s2.to_radians().powi(2) * h;
        q[(6, 6)] = p.force_walk_n.powi(2) * h;
        q[(7, 7)] = p.force_walk_n.powi(2) * h;
        q
    }

    /// Propagate to autopilot time `t` under the command `tau` applied since the last time.
    pub fn predict_to(&mut self, t: f64, tau: &Tau) -> Result<(), Refused> {
        let tau = if tau.iter().all(|v| v.is_finite()) {
            *tau
        } else {
            Tau::zeros()
        };
        let Some(t0) = self.t else {
            return Ok(());
        };
        if !t.is_finite() {
            return Err(Refused::NotFinite);
        }
        if t < t0 {
            return Err(Refused::Old);
        }
        if t - t0 > MAX_GAP {
            self.reset();
            return Ok(());
        }
        let steps = ((t - t0) / MAX_DT).ceil().max(1.0) as usize;
        let h = (t - t0) / steps as f64;
        if h > 0.0 {
            for _ in 0..steps {
                let f = self.transition(&self.s, &tau, h);
                self.s = self.rk4(&self.s, &tau, h);
                self.p = f * self.p * f.transpose() + self.process_noise(h);
            }
        }
        self.s[2] = wrap_pi(self.s[2]);
        self.t = Some(t);
        Ok(())
    }

    /// Kalman update with measurement `z`, prediction `h(s)`, Jacobian `hj`, variances `r`.
    fn update<const M: usize>(
        &mut self,
        innovation: SVector<f64, M>,
        hj: SMatrix<f64, M, N>,
        r: SVector<f64, M>,
    ) -> Result<(), Refused> {
        let s_cov = hj * self.p * hj.transpose() + SMatrix::<f64, M, M>::from_diagonal(&r);
        let Some(s_inv) = s_cov.try_inverse() else {
            return Err(Refused::NotFinite);
        };
        let d2 = (innovation.transpose() * s_inv * innovation)[0];
        if !(d2 <= self.params.gate) {
            self.rejects += 1;
            return Err(Refused::Gated(d2));
        }
        self.rejects = 0;
        let k = self.p * hj.transpose() * s_inv;
        self.s += k * innovation;
        self.s[2] = wrap_pi(self.s[2]);
        let i_kh = P::identity() - k * hj;
        // Joseph form keeps P symmetric positive semi-definite.
        self.p = i_kh * self.p * i_kh.transpose()
            + k * SMatrix::<f64, M, M>::from_diagonal(&r) * k.transpose();
        Ok(())
    }

    fn start_if_needed(&mut self, t: f64) {
        if self.t.is_none() {
            let p = &self.params;
            self.t = Some(t);
            self.p = P::from_diagonal(&S::from([
                p.gps_pos_m.powi(2),
                p.gps_pos_m.powi(2),
                p.heading_deg.to_radians().powi(2),
                1.0,
                1.0,
                0.1,
                if p.force_walk_n > 0.0 { 100.0 } else { 0.0 },
                if p.force_walk_n > 0.0 { 100.0 } else { 0.0 },
            ]));
        }
    }

    fn restart_if_lost(&mut self) {
        if self.rejects >= MAX_REJECTS {
            tracing::warn!(
                "estimator: {} measurements refused in a row, restarting",
                self.rejects
            );
            self.reset();
        }
    }

    /// GPS position, east and north (m) in the local frame, at time `t`.
    pub fn update_position(
        &mut self,
        t: f64,
        east: f64,
        north: f64,
        tau: &Tau,
    ) -> Result<(), Refused> {
        if !(east.is_finite() && north.is_finite() && t.is_finite()) {
            return Err(Refused::NotFinite);
        }
        self.predict_to(t, tau)?;
        self.start_if_needed(t);
        if !self.has_position {
            self.s[0] = east;
            self.s[1] = north;
            self.has_position = true;
            return Ok(());
        }
        let mut hj = SMatrix::<f64, 2, N>::zeros();
        hj[(0, 0)] = 1.0;
        hj[(1, 1)] = 1.0;
        let r = Vector2::repeat(self.params.gps_pos_m.powi(2));
        let res = self.update(Vector2::new(east - self.s[0], north - self.s[1]), hj, r);
        self.restart_if_lost();
        res
    }

    /// GPS ground velocity, east and north (m/s), at time `t`.
    pub fn update_velocity(
        &mut self,
        t: f64,
        v_east: f64,
        v_north: f64,
        tau: &Tau,
    ) -> Result<(), Refused> {
        if !(v_east.is_finite() && v_north.is_finite() && t.is_finite()) {
            return Err(Refused::NotFinite);
        }
        self.predict_to(t, tau)?;
        self.start_if_needed(t);
        let (psi, u, v) = (self.s[2], self.s[3], self.s[4]);
        let (sn, cs) = psi.sin_cos();
        let pred = Vector2::new(cs * u - sn * v, sn * u + cs * v);
        let mut hj = SMatrix::<f64, 2, N>::zeros();
        hj[(0, 2)] = -sn * u - cs * v;
        hj[(0, 3)] = cs;
        hj[(0, 4)] = -sn;
        hj[(1, 2)] = cs * u - sn * v;
        hj[(1, 3)] = sn;
        hj[(1, 4)] = cs;
        let r = Vector2::repeat(self.params.gps_vel_m_s.powi(2));
        let res = self.update(Vector2::new(v_east, v_north) - pred, hj, r);
        self.restart_if_lost();
        res
    }

    /// Heading `psi` (paper frame, rad) and yaw rate `r` (counter-clockwise, rad/s).
    pub fn update_heading(&mut self, t: f64, psi: f64, r: f64, tau: &Tau) -> Result<(), Refused> {
        if !(psi.is_finite() && r.is_finite() && t.is_finite()) {
            return Err(Refused::NotFinite);
        }
        self.predict_to(t, tau)?;
        self.start_if_needed(t);
        if !self.has_heading {
            self.s[2] = wrap_pi(psi);
            self.s[5] = r;
            self.has_heading = true;
            return Ok(());
        }
        let mut hj = SMatrix::<f64, 2, N>::zeros();
        hj[(0, 2)] = 1.0;
        hj[(1, 5)] = 1.0;
        let var = Vector2::new(
            self.params.heading_deg.to_radians().powi(2),
            self.params.yaw_rate_deg_s.to_radians().powi(2),
        );
        let res = self.update(
            Vector2::new(wrap_pi(psi - self.s[2]), r - self.s[5]),
            hj,
            var,
        );
        self.restart_if_lost();
        res
    }
}
