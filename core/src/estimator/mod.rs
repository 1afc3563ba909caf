//! State and disturbance estimation: an extended Kalman filter on the vessel model of eq (1)-(2),
//! (7)-(8) with a slowly varying external force and yaw moment, driven by the command actually
//! applied and corrected by position, ground velocity, heading and yaw rate.
//!
//! The filter's state, in the paper's global frame (X east, Y north, psi counter-clockwise):
//! `s = [X, Y, psi, u, v, r, F_E, F_N, N]`, with `(F_E, F_N)` the external force in newtons in
//! the earth frame and `N` a yaw moment in N m. The model is eq (2) for the pose and eq (1) for
//! the body velocities, with the force rotated into the body frame and divided by `m11`, `m22`,
//! the moment divided by `m33`; the force and moment are random walks. Whatever the model gets
//! wrong (damping, thrust) along the boat shows up in the force, in yaw in the moment: the
//! estimate is what the hull needs in addition to the model to move as measured.
//!
//! Times are the autopilot's (s). Measurements older than the filter are fused at the filter's
//! time if they are at most [`EstimatorParams::max_lag_s`] old, else refused. Each scalar
//! innovation is gated at [`EstimatorParams::gate_sigma`] standard deviations; after
//! [`REJECTS_TO_RESET`] refusals in a row of one kind the filter starts again from the
//! measurement (an autopilot EKF reset, a new GPS).

mod params;

pub use params::EstimatorParams;

use nalgebra::{SMatrix, SVector, Vector2, Vector3};

use crate::model::frames::wrap_pi;
use crate::model::vessel::{eta_dot, Tau, VesselParams};
use crate::model::Disturbance;

/// Filter state dimension.
pub const N: usize = 9;
pub type Vec9 = SVector<f64, N>;
pub type Mat9 = SMatrix<f64, N, N>;

/// Indices into the filter state.
pub mod sx {
    pub const X: usize = 0;
    pub const Y: usize = 1;
    pub const PSI: usize = 2;
    pub const U: usize = 3;
    pub const V: usize = 4;
    pub const R: usize = 5;
    pub const FE: usize = 6;
    pub const FN: usize = 7;
    pub const NZ: usize = 8;
}

/// Refusals in a row of one measurement kind after which the filter restarts from it.
pub const REJECTS_TO_RESET: u32 = 5;
/// Longest prediction step (s); longer gaps are integrated in steps of this length.
const MAX_STEP_S: f64 = 0.05;
/// A gap longer than this (s) without a measurement: start again.
const MAX_GAP_S: f64 = 2.0;

/// A position fix in the paper's frame (m) with, if the autopilot gave it, the ground velocity
/// (m/s, east and north).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionFix {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub velocity: Option<Vector2<f64>>,
}

/// A heading (paper psi, rad) and yaw rate (paper r, rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingFix {
    pub t: f64,
    pub psi: f64,
    pub r: f64,
}

/// Why a measurement was not fused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    #[error("not finite")]
    NotFinite,
    #[error("older than the filter")]
    Old,
    #[error("innovation beyond the gate")]
    Gated,
}

/// The filter.
#[derive(Debug, Clone)]
pub struct Estimator {
    vessel: VesselParams,
    params: EstimatorParams,
    s: Vec9,
    p: Mat9,
    /// Filter time (s); `None` before it has both a position and a heading.
    t: Option<f64>,
    /// The command applied since the last prediction.
    tau: Tau,
    pending_position: Option<PositionFix>,
    pending_heading: Option<HeadingFix>,
    position_rejects: u32,
    heading_rejects: u32,
}

impl Estimator {
    pub fn new(vessel: VesselParams, params: EstimatorParams) -> Self {
        Estimator {
            vessel,
            params,
            s: Vec9::zeros(),
            p: Mat9::identity(),
            t: None,
            tau: Tau::zeros(),
            pending_position: None,
            pending_heading: None,
            position_rejects: 0,
            heading_rejects: 0,
        }
    }

    /// Forget everything (a reboot, a lost link).
    pub fn reset(&mut self) {
        *self = Estimator::new(self.vessel, self.params);
    }

    /// Forget the force and moment (their covariance back to the prior) but keep the motion:
    /// the boat was driven by someone else and the command is unknown.
    pub fn forget_disturbance(&mut self) {
        for i in [sx::FE, sx::FN, sx::NZ] {
            self.s[i] = 0.0;
            for j in 0..N {
                self.p[(i, j)] = 0.0;
                self.p[(j, i)] = 0.0;
            }
        }
        let f = self.params.force_prior_n.powi(2);
        self.p[(sx::FE, sx::FE)] = f;
        self.p[(sx::FN, sx::FN)] = f;
        self.p[(sx::NZ, sx::NZ)] = self.params.moment_prior_nm.powi(2);
    }

    /// The command (eq 8 units) applied from now on, as the thruster renders it.
    pub fn set_tau(&mut self, tau: Tau) {
        self.tau = if tau.iter().all(|v| v.is_finite()) {
            tau
        } else {
            Tau::zeros()
        };
    }

    pub fn initialised(&self) -> bool {
        self.t.is_some()
    }

    pub fn time(&self) -> Option<f64> {
        self.t
    }

    pub fn state(&self) -> &Vec9 {
        &self.s
    }

    /// `(X, Y, psi)` and `(u, v, r)`.
    pub fn pose_nu(&self) -> (Vector3<f64>, Vector3<f64>) {
        (
            Vector3::new(self.s[sx::X], self.s[sx::Y], self.s[sx::PSI]),
            Vector3::new(self.s[sx::U], self.s[sx::V], self.s[sx::R]),
        )
    }

    /// The estimated external force (earth frame, N).
    pub fn force(&self) -> Disturbance {
        Disturbance {
            force_east: self.s[sx::FE],
            force_north: self.s[sx::FN],
        }
    }

    /// The estimated yaw moment (N m).
    pub fn moment(&self) -> f64 {
        self.s[sx::NZ]
    }

    /// Standard deviation of the force estimate along its worse axis (N).
    pub fn force_std(&self) -> f64 {
        let b = self.p.fixed_view::<2, 2>(sx::FE, sx::FE);
        let (a, c, d) = (b[(0, 0)], b[(0, 1)], b[(1, 1)]);
        let worst = 0.5 * (a + d) + (0.25 * (a - d).powi(2) + c * c).sqrt();
        worst.max(0.0).sqrt()
    }

    /// The force estimate may be used: initialised and its standard deviation below
    /// [`EstimatorParams::converged_std_n`].
    pub fn converged(&self) -> bool {
        self.initialised() && self.force_std() < self.params.converged_std_n
    }

    /// `s_dot` of the model (see the module documentation).
    fn f(&self, s: &Vec9) -> Vec9 {
        let psi = s[sx::PSI];
        let nu = Vector3::new(s[sx::U], s[sx::V], s[sx::R]);
        let force = Disturbance {
            force_east: s[sx::FE],
            force_north: s[sx::FN],
        };
        let mut a = self.vessel.nu_dot(&nu, &self.tau, &force.body_force(psi));
        a[2] += s[sx::NZ] / self.vessel.m33;
        let e = eta_dot(psi, &nu);
        let mut d = Vec9::zeros();
        d.fixed_rows_mut::<3>(0).copy_from(&e);
        d.fixed_rows_mut::<3>(3).copy_from(&a);
        d
    }

    /// `d f / d s` by central differences (nine states: cheap, and exact enough).
    fn jacobian(&self, s: &Vec9) -> Mat9 {
        let mut j = Mat9::zeros();
        for k in 0..N {
            let h = 1e-6 * s[k].abs().max(1.0);
            let (mut sp, mut sm) = (*s, *s);
            sp[k] += h;
            sm[k] -= h;
            j.set_column(k, &((self.f(&sp) - self.f(&sm)) / (2.0 * h)));
        }
        j
    }

    fn process_noise(&self, dt: f64) -> Mat9 {
        let q = &self.params;
        let mut d = Vec9::zeros();
        d[sx::X] = q.position_walk_m.powi(2);
        d[sx::Y] = q.position_walk_m.powi(2);
        d[sx::PSI] = q.heading_walk_deg.to_radians().powi(2);
        d[sx::U] = q.accel_noise_m_s2.powi(2);
        d[sx::V] = q.accel_noise_m_s2.powi(2);
        d[sx::R] = q.yaw_accel_noise_deg_s2.to_radians().powi(2);
        d[sx::FE] = q.force_walk_n.powi(2);
        d[sx::FN] = q.force_walk_n.powi(2);
        d[sx::NZ] = q.moment_walk_nm.powi(2);
        Mat9::from_diagonal(&(d * dt))
    }

    /// Propagate to time `t` with the command set by [`Estimator::set_tau`] (RK2 for the state,
    /// `F = I + J dt` for the covariance).
    fn predict_to(&mut self, t: f64) {
        let Some(t0) = self.t else { return };
        let mut left = t - t0;
        while left > 1e-9 {
            let dt = left.min(MAX_STEP_S);
            let k1 = self.f(&self.s);
            let k2 = self.f(&(self.s + k1 * (0.5 * dt)));
            let j = self.jacobian(&self.s);
            self.s += k2 * dt;
            self.s[sx::PSI] = wrap_pi(self.s[sx::PSI]);
            let f = Mat9::identity() + j * dt;
            self.p = f * self.p * f.transpose() + self.process_noise(dt);
            left -= dt;
        }
        self.t = Some(t);
    }

    /// Bring the filter to the measurement's time `t`: `Ok(true)` if it is ready to fuse.
    fn advance(&mut self, t: f64) -> Result<bool, Refused> {
        match self.t {
            None => Ok(false),
            // A long gap, or the autopilot's clock gone back (a reboot): start again.
            Some(t0) if t - t0 > MAX_GAP_S || t < t0 - MAX_GAP_S => {
                self.reset();
                Ok(false)
            }
            Some(t0) if t < t0 - self.params.max_lag_s => Err(Refused::Old),
            Some(t0) => {
                if t > t0 {
                    self.predict_to(t);
                }
                Ok(true)
            }
        }
    }

    /// Fuse a scalar measurement `z = h s` (one row `h`) with innovation `nu` and variance `r`,
    /// gated. Returns whether it passed the gate.
    fn fuse(&mut self, h: &SMatrix<f64, 1, N>, innovation: f64, r: f64) -> bool {
        let ph = self.p * h.transpose();
        let s = (h * ph)[0] + r;
        if !(s.is_finite() && s > 0.0) || innovation.abs() > self.params.gate_sigma * s.sqrt() {
            return false;
        }
        let k = ph / s;
        self.s += k * innovation;
        // Joseph form keeps P symmetric and positive.
        let ikh = Mat9::identity() - k * h;
        self.p = ikh * self.p * ikh.transpose() + k * k.transpose() * r;
        self.s[sx::PSI] = wrap_pi(self.s[sx::PSI]);
        true
    }

    fn row(i: usize) -> SMatrix<f64, 1, N> {
        let mut h = SMatrix::<f64, 1, N>::zeros();
        h[i] = 1.0;
        h
    }

    /// Start from a position and a heading (both needed).
    fn initialise(&mut self, p: PositionFix, h: HeadingFix) {
        let prm = self.params;
        let mut s = Vec9::zeros();
        s[sx::X] = p.x;
        s[sx::Y] = p.y;
        s[sx::PSI] = wrap_pi(h.psi);
        let v = p.velocity.unwrap_or_else(Vector2::zeros);
        let (sn, cs) = h.psi.sin_cos();
        s[sx::U] = cs * v[0] + sn * v[1];
        s[sx::V] = -sn * v[0] + cs * v[1];
        s[sx::R] = h.r;
        let mut d = Vec9::zeros();
        d[sx::X] = prm.position_noise_m.powi(2);
        d[sx::Y] = prm.position_noise_m.powi(2);
        d[sx::PSI] = prm.heading_noise_deg.to_radians().powi(2);
        let vel = if p.velocity.is_some() {
            prm.velocity_noise_m_s
        } else {
            1.0
        };
        d[sx::U] = vel.powi(2);
        d[sx::V] = vel.powi(2);
        d[sx::R] = prm.yaw_rate_noise_deg_s.to_radians().powi(2);
        d[sx::FE] = prm.force_prior_n.powi(2);
        d[sx::FN] = prm.force_prior_n.powi(2);
        d[sx::NZ] = prm.moment_prior_nm.powi(2);
        self.s = s;
        self.p = Mat9::from_diagonal(&d);
        self.t = Some(p.t.max(h.t));
        self.position_rejects = 0;
        self.heading_rejects = 0;
    }

    fn try_initialise(&mut self) {
        if let (Some(p), Some(h)) = (self.pending_position, self.pending_heading) {
            if (p.t - h.t).abs() <= MAX_GAP_S {
                self.initialise(p, h);
                self.pending_position = None;
                self.pending_heading = None;
            }
        }
    }

    /// Fuse a position fix (and its ground velocity, if any).
    pub fn on_position(&mut self, m: PositionFix) -> Result<(), Refused> {
        let finite = [m.t, m.x, m.y].iter().all(|v| v.is_finite())
            && m.velocity.is_none_or(|v| v.iter().all(|c| c.is_finite()));
        if !finite {
            return Err(Refused::NotFinite);
        }
        if !self.advance(m.t)? {
            self.pending_position = Some(m);
            self.try_initialise();
            return Ok(());
        }
        let r = self.params.position_noise_m.powi(2);
        let mut ok = self.fuse(&Self::row(sx::X), m.x - self.s[sx::X], r);
        ok &= self.fuse(&Self::row(sx::Y), m.y - self.s[sx::Y], r);
        if let Some(v) = m.velocity {
            // Ground velocity = J(psi) nu (eq 2), linearised at the estimate.
            let (sn, cs) = self.s[sx::PSI].sin_cos();
            let (u, w) = (self.s[sx::U], self.s[sx::V]);
            let rv = self.params.velocity_noise_m_s.powi(2);
            let mut he = SMatrix::<f64, 1, N>::zeros();
            he[sx::PSI] = -sn * u - cs * w;
            he[sx::U] = cs;
            he[sx::V] = -sn;
            ok &= self.fuse(&he, v[0] - (cs * u - sn * w), rv);
            let (sn, cs) = self.s[sx::PSI].sin_cos();
            let (u, w) = (self.s[sx::U], self.s[sx::V]);
            let mut hn = SMatrix::<f64, 1, N>::zeros();
            hn[sx::PSI] = cs * u - sn * w;
            hn[sx::U] = sn;
            hn[sx::V] = cs;
            ok &= self.fuse(&hn, v[1] - (sn * u + cs * w), rv);
        }
        self.count(ok, true, m, None)
    }

    /// Fuse a heading and yaw rate.
    pub fn on_heading(&mut self, m: HeadingFix) -> Result<(), Refused> {
        if ![m.t, m.psi, m.r].iter().all(|v| v.is_finite()) {
            return Err(Refused::NotFinite);
        }
        if !self.advance(m.t)? {
            self.pending_heading = Some(m);
            self.try_initialise();
            return Ok(());
        }
        let rp = self.params.heading_noise_deg.to_radians().powi(2);
        let rr = self.params.yaw_rate_noise_deg_s.to_radians().powi(2);
        let mut ok = self.fuse(&Self::row(sx::PSI), wrap_pi(m.psi - self.s[sx::PSI]), rp);
        ok &= self.fuse(&Self::row(sx::R), m.r - self.s[sx::R], rr);
        let pos = PositionFix {
            t: m.t,
            x: self.s[sx::X],
            y: self.s[sx::Y],
            velocity: None,
        };
        self.count(ok, false, pos, Some(m))
    }

    /// Count refusals in a row; restart from the measurement after [`REJECTS_TO_RESET`].
    fn count(
        &mut self,
        ok: bool,
        position: bool,
        p: PositionFix,
        h: Option<HeadingFix>,
    ) -> Result<(), Refused> {
        let n = if position {
            &mut self.position_rejects
        } else {
            &mut self.heading_rejects
        };
        if ok {
            *n = 0;
            return Ok(());
        }
        *n += 1;
        if *n >= REJECTS_TO_RESET {
            let (x, y, psi) = (self.s[sx::X], self.s[sx::Y], self.s[sx::PSI]);
            let h = h.unwrap_or(HeadingFix {
                t: p.t,
                psi,
                r: self.s[sx::R],
            });
            let p = if position {
                p
            } else {
                PositionFix {
                    t: h.t,
                    x,
                    y,
                    velocity: None,
                }
            };
            self.initialise(p, h);
        }
        Err(Refused::Gated)
    }
}

#[cfg(test)]
mod tests;
