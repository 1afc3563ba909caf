//! The control step: when fresh telemetry has advanced by a control period, the estimated
//! state of eq (5) relative to the target (at the goal heading of the heading policy) goes
//! through the DP law (LQR + MCC, eq 14-24) with the estimated environment
//! ([`super::station`]), the command is made safe and mapped to PWM through the actuator
//! model, and what the thruster renders of it drives the estimator.

use holdfast_core::actuator::ActuatorParams;
use holdfast_core::control::{DpController, DpStep};
use holdfast_core::model::frames::{relative_state, Pose};
use holdfast_core::model::vessel::{State, Tau};

use super::station::{Environment, Station};
use super::telemetry::Telemetry;

/// One step taken.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOut {
    /// Autopilot time of the samples it used (s).
    pub t: f64,
    pub pose: Pose,
    /// The state relative to the target (eq 5).
    pub x: State,
    pub step: DpStep,
    /// (steering, throttle) PWM.
    pub pwm: (u16, u16),
    pub env: Environment,
}

#[derive(Debug, Clone)]
pub struct ControlLoop {
    ctl: DpController,
    /// Controller period (s, autopilot time).
    period: f64,
    last_step_t: f64,
    /// Forward/reverse branch of the thruster for the last command (with hysteresis).
    reverse_thrust: bool,
    station: Station,
    /// The tau of the last PWM sent (the static map; the thruster's lag is the station's).
    last_tau: Tau,
}

impl ControlLoop {
    pub fn new(ctl: DpController, period: f64, station: Station) -> Self {
        ControlLoop {
            ctl,
            period,
            last_step_t: f64::NEG_INFINITY,
            reverse_thrust: false,
            station,
            last_tau: Tau::zeros(),
        }
    }

    pub fn station(&self) -> &Station {
        &self.station
    }

    pub fn station_mut(&mut self) -> &mut Station {
        &mut self.station
    }

    pub fn controller(&self) -> &DpController {
        &self.ctl
    }

    pub fn controller_mut(&mut self) -> &mut DpController {
        &mut self.ctl
    }

    /// (Re)start about `target`: the MCC's hysteresis, the step spacing, the force estimate
    /// and the integral start over; `hold_heading` keeps the target's heading whatever the
    /// heading policy (a commanded heading).
    pub fn start(&mut self, target: &Pose, hold_heading: bool) {
        self.ctl.reset();
        self.ctl.set_goal_heading(target.psi);
        self.station.start(target.psi, hold_heading);
        self.last_step_t = f64::NEG_INFINITY;
    }

    /// Let go: the next start chooses the thruster branch afresh; the thruster is at rest.
    pub fn stop(&mut self) {
        self.reverse_thrust = false;
        self.last_tau = Tau::zeros();
        self.station.stop();
    }

    /// A step about `target` if both samples are newer than the last step, a period has
    /// passed (75 % of it, so that jitter does not skip a step) and they are fresh.
    pub fn step(
        &mut self,
        tel: &Telemetry,
        target: &Pose,
        stale_limit: f64,
        actuator: &ActuatorParams,
    ) -> Option<StepOut> {
        let (p, a) = (tel.position()?, tel.attitude()?);
        let t = p.t.max(a.t);
        if p.t <= self.last_step_t
            || a.t <= self.last_step_t
            || t - self.last_step_t < 0.75 * self.period
            || !tel.fresh(t, stale_limit)
        {
            return None;
        }
        let (_, pose, nu) = self.station.estimate()?;
        let dt = if self.last_step_t.is_finite() {
            t - self.last_step_t
        } else {
            self.period
        };
        self.last_step_t = t;
        let mut env = self.station.advance(dt, &pose, target);
        let goal = Pose {
            psi: env.goal_psi,
            ..*target
        };
        self.ctl.set_goal_heading(goal.psi);
        let x = relative_state(&pose, &nu, &goal);
        self.station
            .apply(&mut env, &mut self.ctl, &x, dt, &self.last_tau);
        let step = self.ctl.step(&x);
        let tau = self.safe_tau(&step);
        let pwm = actuator.tau_to_pwm_with_hysteresis(&tau, &mut self.reverse_thrust);
        self.last_tau = actuator.pwm_to_tau(pwm.0 as f64, pwm.1 as f64);
        self.station.applied(pwm);
        Some(StepOut {
            t,
            pose,
            x,
            step,
            pwm,
            env,
        })
    }

    /// The step's command with NaN replaced by zero and clamped to the limits again.
    fn safe_tau(&self, step: &DpStep) -> Tau {
        let t = step.tau;
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        self.ctl.saturate(&Tau::new(finite(t[0]), finite(t[1])))
    }
}
