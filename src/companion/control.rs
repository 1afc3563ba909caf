//! The control step: when fresh telemetry has advanced by a control period, the state of
//! eq (5) relative to the target goes through the DP law (LQR + MCC, eq 14-24), the command
//! is made safe and mapped to PWM through the actuator model.

use holdfast_core::actuator::ActuatorParams;
use holdfast_core::control::{DpController, DpStep};
use holdfast_core::model::frames::Pose;
use holdfast_core::model::vessel::{State, Tau};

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
}

#[derive(Debug, Clone)]
pub struct ControlLoop {
    ctl: DpController,
    /// Controller period (s, autopilot time).
    period: f64,
    last_step_t: f64,
    /// Forward/reverse branch of the thruster for the last command (with hysteresis).
    reverse_thrust: bool,
}

impl ControlLoop {
    pub fn new(ctl: DpController, period: f64) -> Self {
        ControlLoop {
            ctl,
            period,
            last_step_t: f64::NEG_INFINITY,
            reverse_thrust: false,
        }
    }

    pub fn controller(&self) -> &DpController {
        &self.ctl
    }

    pub fn controller_mut(&mut self) -> &mut DpController {
        &mut self.ctl
    }

    /// (Re)start about `target`: the MCC's hysteresis and the step spacing start over.
    pub fn start(&mut self, target: &Pose) {
        self.ctl.reset();
        self.ctl.set_goal_heading(target.psi);
        self.last_step_t = f64::NEG_INFINITY;
    }

    /// Let go: the next start chooses the thruster branch afresh.
    pub fn stop(&mut self) {
        self.reverse_thrust = false;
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
        let est = tel.estimate()?;
        self.last_step_t = t;
        let x = est.relative_to(target);
        let step = self.ctl.step(&x);
        let tau = self.safe_tau(&step);
        let pwm = actuator.tau_to_pwm_with_hysteresis(&tau, &mut self.reverse_thrust);
        Some(StepOut {
            t,
            pose: est.pose,
            x,
            step,
            pwm,
        })
    }

    /// The step's command with NaN replaced by zero and clamped to the limits again.
    fn safe_tau(&self, step: &DpStep) -> Tau {
        let t = step.tau;
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        self.ctl.saturate(&Tau::new(finite(t[0]), finite(t[1])))
    }
}
