//! Offline closed-loop simulation of a scenario (the paper's Section 5): the vessel model of
//! eq (1)-(2) integrated by RK4 in the global frame, the DP controller applied with a zero-order
//! hold at its own rate. Pure: the CLI writes the CSV and plots.

use std::ops::{Add, Mul, Sub};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::{positive, ConfigError};
use crate::control::dp::ControlError;
use crate::control::{ControllerConfig, DpController, DpStep};
use crate::model::frames::{relative_state, wrap_pi};
use crate::model::vessel::{eta_dot, Disturbance, Tau, VesselParams};
use crate::model::Pose;

/// A scenario: start and goal poses, duration, rates. Defaults are the paper's Section 5 run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    pub start: Pose,
    /// Initial body velocities `[u, v, r]`.
    pub start_nu: [f64; 3],
    pub goal: Pose,
    pub duration: f64,
    /// Controller period, s (zero-order hold between steps).
    pub control_dt: f64,
    /// Plant integration step, s.
    pub plant_dt: f64,
    /// The true force acting on the plant; `None` uses the controller's known disturbance.
    pub plant_disturbance: Option<Disturbance>,
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            start: Pose::new(-2.0, -1.0, std::f64::consts::FRAC_PI_2),
            start_nu: [0.0; 3],
            goal: Pose::new(0.0, 0.0, 0.0),
            duration: 50.0,
            control_dt: 0.1,
            plant_dt: 0.01,
            plant_disturbance: None,
        }
    }
}

impl Scenario {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        let k = |n: &str| format!("{section}.{n}");
        for (n, v) in [
            ("start.x", self.start.x),
            ("start.y", self.start.y),
            ("start.psi", self.start.psi),
            ("goal.x", self.goal.x),
            ("goal.y", self.goal.y),
            ("goal.psi", self.goal.psi),
            ("start_nu[0]", self.start_nu[0]),
            ("start_nu[1]", self.start_nu[1]),
            ("start_nu[2]", self.start_nu[2]),
        ] {
            crate::config::finite(&k(n), v)?;
        }
        positive(&k("duration"), self.duration)?;
        positive(&k("control_dt"), self.control_dt)?;
        positive(&k("plant_dt"), self.plant_dt)?;
        if self.plant_dt > self.control_dt {
            return Err(ConfigError::invalid(k("plant_dt"), "must be <= control_dt"));
        }
        if let Some(d) = &self.plant_disturbance {
            d.validate(&k("plant_disturbance"))?;
        }
        Ok(())
    }
}

/// One controller step of a run, in the global frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub pose: Pose,
    pub nu: Vector3<f64>,
    pub step: DpStep,
}

/// The global-frame plant: `nu_dot` of eq (1), `eta_dot` of eq (2).
fn plant_rhs(v: &VesselParams, d: &Disturbance, s: &[f64; 6], tau: &Tau) -> [f64; 6] {
    let nu = Vector3::new(s[3], s[4], s[5]);
    let e = eta_dot(s[2], &nu);
    let a = v.nu_dot(&nu, tau, &d.body_force(s[2]));
    [e[0], e[1], e[2], a[0], a[1], a[2]]
}

/// One RK4 step of `h` of the plant of eq (1)-(2) from `s = [east, north, psi, u, v, r]` with
/// `tau` held and the constant force `d` rotated into the body at each stage.
pub fn rk4_plant(v: &VesselParams, d: &Disturbance, s: &[f64; 6], tau: &Tau, h: f64) -> [f64; 6] {
    let add = |a: &[f64; 6], k: &[f64; 6], f: f64| std::array::from_fn(|i| a[i] + k[i] * f);
    let k1 = plant_rhs(v, d, s, tau);
    let k2 = plant_rhs(v, d, &add(s, &k1, h / 2.0), tau);
    let k3 = plant_rhs(v, d, &add(s, &k2, h / 2.0), tau);
    let k4 = plant_rhs(v, d, &add(s, &k3, h), tau);
    std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// One step of a first-order lag of time constant `tc` (s): `x` after `dt` s towards
/// `target` held meanwhile. A time constant that is not positive is no lag (`target`).
#[inline]
pub fn first_order_lag<T>(x: T, target: T, dt: f64, tc: f64) -> T
where
    T: Copy + Add<Output = T> + Sub<Output = T> + Mul<f64, Output = T>,
{
    if tc > 0.0 {
        x + (target - x) * (1.0 - (-dt / tc).exp())
    } else {
        target
    }
}

/// Run `scenario` with the controller of `cfg` on a plant with the same vessel model.
pub fn simulate(cfg: &ControllerConfig, scenario: &Scenario) -> Result<Vec<Sample>, ControlError> {
    scenario.validate("scenario")?;
    let mut dp = DpController::new(cfg)?;
    dp.set_goal_heading(scenario.goal.psi);
    let d = scenario.plant_disturbance.unwrap_or(cfg.disturbance);
    let (p0, n0) = (scenario.start, scenario.start_nu);
    let mut s = [p0.x, p0.y, p0.psi, n0[0], n0[1], n0[2]];
    let steps = (scenario.duration / scenario.control_dt).round() as usize;
    let sub = (scenario.control_dt / scenario.plant_dt).round().max(1.0) as usize;
    let h = scenario.control_dt / sub as f64;
    let mut out = Vec::with_capacity(steps + 1);
    for k in 0..=steps {
        let pose = Pose::new(s[0], s[1], wrap_pi(s[2]));
        let nu = Vector3::new(s[3], s[4], s[5]);
        let x = relative_state(&pose, &nu, &scenario.goal);
        let step = dp.step(&x);
        out.push(Sample {
            t: k as f64 * scenario.control_dt,
            pose,
            nu,
            step,
        });
        if k == steps {
            break;
        }
        for _ in 0..sub {
            s = rk4_plant(&cfg.vessel, &d, &s, &step.tau, h);
        }
    }
    Ok(out)
}

/// A small deterministic normal generator (xorshift + Box-Muller) for the tests.
#[cfg(test)]
pub(crate) struct Noise(pub u64);

#[cfg(test)]
impl Noise {
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform().max(1e-12), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}
