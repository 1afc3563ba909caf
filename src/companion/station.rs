//! The environment of a hold: the state and disturbance estimate
//! ([`holdfast_core::estimator`]) fed with the accepted telemetry and the command applied, the
//! heading policy ([`holdfast_core::control::heading`]) and the compensation
//! ([`holdfast_core::control::compensation`]). Pure: samples and steps in, the law's inputs
//! out.

use holdfast_core::actuator::ActuatorParams;
use holdfast_core::control::{
    feed_forward, CompensationParams, DpController, HeadingChange, HeadingParams, HeadingPolicy,
    Integral,
};
use holdfast_core::estimator::{Estimator, EstimatorParams, HeadingFix, PositionFix};
use holdfast_core::model::frames::{yaw_ned_to_psi, Pose};
use holdfast_core::model::vessel::{ix, State, Tau, VesselParams};
use holdfast_core::model::Disturbance;
use nalgebra::{Vector2, Vector3};

use super::telemetry::{AttitudeSample, PositionSample};

/// What the environment contributes to one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Environment {
    /// The estimated force (earth frame, N), its worse-axis standard deviation and the moment.
    pub force: Disturbance,
    pub force_std: f64,
    pub moment: f64,
    pub converged: bool,
    /// The goal heading of this step (paper psi).
    pub goal_psi: f64,
    pub weathervaning: bool,
    /// Feed-forward and integral parts of the bias added to the state feedback.
    pub tau_ff: Tau,
    pub tau_i: f64,
    /// A heading change to report.
    pub change: Option<HeadingChange>,
}

/// ArduPilot's default MOT_SLEWRATE (%/s of the full throttle range).
pub const DEFAULT_SLEWRATE_PCT_S: f64 = 100.0;
/// Integration step of the thruster's response (s).
const THRUSTER_STEP_S: f64 = 0.01;

/// What the thruster makes of the PWM sent: the autopilot's throttle slew (`MOT_SLEWRATE`,
/// `AP_MotorsUGV::slew_limit_throttle`), the thrust's first-order lag and the azimuth's rate
/// limit of `[actuator]`. The estimator is driven by the mean `tau` it renders over each
/// interval between samples: without it, every step of the command would look like a force.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Thruster {
    t: Option<f64>,
    /// The (steering, throttle) PWM commanded.
    pwm: (f64, f64),
    throttle_pwm: f64,
    thrust: f64,
    azimuth: f64,
    /// MOT_SLEWRATE (%/s); 0 = none.
    slew_pct_s: f64,
}

impl Thruster {
    fn new(a: &ActuatorParams) -> Self {
        Thruster {
            t: None,
            pwm: (a.pwm_trim, a.pwm_trim),
            throttle_pwm: a.pwm_trim,
            thrust: 0.0,
            azimuth: 0.0,
            slew_pct_s: DEFAULT_SLEWRATE_PCT_S,
        }
    }

    /// Advance to `t`; the mean `tau` over the interval, `None` for an empty one.
    fn advance(&mut self, a: &ActuatorParams, t: f64) -> Option<Tau> {
        let t0 = *self.t.get_or_insert(t);
        if t.is_nan() || t <= t0 {
            return None;
        }
        // A gap this long: the thruster has long settled.
        let span = (t - t0).min(2.0);
        let n = (span / THRUSTER_STEP_S).ceil().max(1.0);
        let dt = span / n;
        let slew = self.slew_pct_s / 100.0 * (a.pwm_max - a.pwm_trim) * dt;
        let mut sum = Tau::zeros();
        for _ in 0..n as usize {
            self.throttle_pwm = if slew > 0.0 {
                self.pwm
                    .1
                    .clamp(self.throttle_pwm - slew, self.throttle_pwm + slew)
            } else {
                self.pwm.1
            };
            let target = a.throttle_pwm_to_thrust(self.throttle_pwm);
            self.thrust = if a.thrust_time_constant > 0.0 {
                self.thrust + (target - self.thrust) * (1.0 - (-dt / a.thrust_time_constant).exp())
            } else {
                target
            };
            let az = a.steering_pwm_to_azimuth(self.pwm.0);
            let step = a.azimuth_rate_deg_s.to_radians() * dt;
            self.azimuth += if step > 0.0 {
                (az - self.azimuth).clamp(-step, step)
            } else {
                az - self.azimuth
            };
            sum += a.thrust_azimuth_to_tau(self.thrust, self.azimuth);
        }
        self.t = Some(t);
        Some(sum / n)
    }
}

#[derive(Debug, Clone)]
pub struct Station {
    vessel: VesselParams,
    actuator: ActuatorParams,
    thruster: Thruster,
    est: Estimator,
    heading: HeadingPolicy,
    comp: CompensationParams,
    integral: Integral,
}

impl Station {
    pub fn new(
        vessel: VesselParams,
        actuator: ActuatorParams,
        estimator: EstimatorParams,
        comp: CompensationParams,
        heading: HeadingParams,
    ) -> Self {
        Station {
            vessel,
            actuator,
            thruster: Thruster::new(&actuator),
            est: Estimator::new(vessel, estimator),
            heading: HeadingPolicy::new(heading),
            comp,
            integral: Integral::default(),
        }
    }

    pub fn set_heading_params(&mut self, p: HeadingParams) {
        self.heading.set_params(p);
    }

    /// Samples gone (a reboot, a lost link).
    pub fn clear(&mut self) {
        self.est.reset();
        self.thruster = Thruster {
            slew_pct_s: self.thruster.slew_pct_s,
            ..Thruster::new(&self.actuator)
        };
    }

    /// The autopilot's MOT_SLEWRATE (%/s), once read.
    pub fn set_slewrate(&mut self, pct_s: f64) {
        if pct_s.is_finite() && pct_s >= 0.0 {
            self.thruster.slew_pct_s = pct_s;
        }
    }

    /// The thrust over the interval up to a sample at `t` drives the prediction to it.
    fn render_to(&mut self, t: f64) {
        if let Some(tau) = self.thruster.advance(&self.actuator, t) {
            self.est.set_tau(tau);
        }
    }

    pub fn on_position(&mut self, p: &PositionSample) {
        self.render_to(p.t);
        let fix = PositionFix {
            t: p.t,
            x: p.east,
            y: p.north,
            velocity: Some(Vector2::new(p.v_east, p.v_north)),
        };
        if let Err(e) = self.est.on_position(fix) {
            tracing::debug!("position not fused: {e}");
        }
    }

    pub fn on_attitude(&mut self, a: &AttitudeSample) {
        self.render_to(a.t);
        let fix = HeadingFix {
            t: a.t,
            psi: yaw_ned_to_psi(a.yaw),
            r: -a.yaw_rate,
        };
        if let Err(e) = self.est.on_heading(fix) {
            tracing::debug!("heading not fused: {e}");
        }
    }

    /// The estimated pose and body velocities, and their time.
    pub fn estimate(&self) -> Option<(f64, Pose, Vector3<f64>)> {
        let t = self.est.time()?;
        let (eta, nu) = self.est.pose_nu();
        Some((t, Pose::new(eta[0], eta[1], eta[2]), nu))
    }

    /// The PWM (steering, throttle) sent from now on.
    pub fn applied(&mut self, pwm: (u16, u16)) {
        self.thruster.pwm = (pwm.0 as f64, pwm.1 as f64);
    }

    /// A new engagement about heading `psi` (`hold`: keep it whatever the force): the force
    /// estimate starts again (the command before was not ours), the integral from zero.
    pub fn start(&mut self, psi: f64, hold: bool) {
        self.est.forget_disturbance();
        self.integral = Integral::default();
        self.heading.start(psi, hold);
    }

    /// Let go: the thruster goes to rest.
    pub fn stop(&mut self) {
        let trim = self.actuator.pwm_trim;
        self.thruster.pwm = (trim, trim);
    }

    /// The goal heading after `dt` s, and the force while it may be used.
    pub fn advance(&mut self, dt: f64) -> Environment {
        let converged = self.est.converged();
        let force = self.est.force();
        let f = Vector2::new(force.force_east, force.force_north);
        let (goal_psi, change) = self.heading.update(dt, converged.then_some(f));
        Environment {
            force,
            force_std: self.est.force_std(),
            moment: self.est.moment(),
            converged,
            goal_psi,
            weathervaning: self.heading.weathervaning(),
            change,
            ..Environment::default()
        }
    }

    /// Set the law's environment for state `x` about the goal: the along-boat feed-forward
    /// and the integral (over `dt`, with the command `last` applied over it) as the bias, and
    /// the force along the goal heading for the predictor (across it, one thruster cannot
    /// hold it and the prediction would not converge), and `env.tau_ff[1]`, the moment's
    /// feed-forward, added after the MCC (it cancels a moment the predictor does not model,
    /// so the predictor must not see it either). Nothing is used before the estimate
    /// converged.
    pub fn apply(
        &mut self,
        env: &mut Environment,
        ctl: &mut DpController,
        x: &State,
        dt: f64,
        last: &Tau,
    ) {
        if !env.converged {
            ctl.set_environment(Disturbance::default(), Tau::zeros(), Tau::zeros());
            return;
        }
        let psi = env.goal_psi + x[ix::PSI];
        env.tau_ff = if self.comp.feed_forward {
            feed_forward(&self.vessel, &env.force.body_force(psi), env.moment)
        } else {
            Tau::zeros()
        };
        let k_p1 = ctl.gain().k6()[(0, ix::Z1)];
        let limits = ctl.config().limits;
        env.tau_i = self.integral.update(&self.comp, k_p1, x, dt, last, &limits);
        let along = env.force.rotated(env.goal_psi);
        let known = Disturbance {
            force_east: along.force_east,
            force_north: 0.0,
        };
        ctl.set_environment(
            known,
            Tau::new(env.tau_ff[0] + env.tau_i, 0.0),
            Tau::new(0.0, env.tau_ff[1]),
        );
    }
}
