//! The environment of a hold: the state and disturbance estimate
//! ([`holdfast_core::estimator`]) fed with the accepted telemetry and the command applied, the
//! heading policy ([`holdfast_core::control::heading`]) and the compensation
//! ([`holdfast_core::control::compensation`]). Pure: samples and steps in, the law's inputs
//! out.

use holdfast_core::actuator::{slew_toward, ActuatorParams, ThrusterResponse};
use holdfast_core::control::heading::LEAN_MIN_FORCE_N;
use holdfast_core::control::lean::{lean_gain, LeanGain, LeanWeights};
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
    response: ThrusterResponse,
    /// MOT_SLEWRATE (%/s); 0 = none.
    slew_pct_s: f64,
}

impl Thruster {
    fn new(a: &ActuatorParams) -> Self {
        Thruster {
            t: None,
            pwm: (a.pwm_trim, a.pwm_trim),
            throttle_pwm: a.pwm_trim,
            response: ThrusterResponse::default(),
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
        let slew = self.slew_pct_s / 100.0 * (a.pwm_max - a.pwm_trim);
        let mut sum = Tau::zeros();
        for _ in 0..n as usize {
            self.throttle_pwm = slew_toward(self.throttle_pwm, self.pwm.1, slew, dt);
            sum += self.response.step(a, self.pwm.0, self.throttle_pwm, dt);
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
    /// The last solve of the lean law, kept while the force along the goal stays within
    /// [`LEAN_RESOLVE`] of the one it was solved for.
    lean: Option<LeanSolve>,
}

/// One solve of the lean law: what it was asked for and its gain, `None` where it had none
/// (kept too, so that a force without a lean law is not solved again every step).
#[derive(Debug, Clone, Copy, PartialEq)]
struct LeanSolve {
    f_a: f64,
    dt: f64,
    weights: LeanWeights,
    gain: Option<LeanGain>,
}

/// The lean law's gain is solved again when the force along the goal (or the step) has
/// changed by more than this fraction.
const LEAN_RESOLVE: f64 = 0.1;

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
            lean: None,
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

    /// The goal heading after `dt` s with the boat at `pose` about `target`, and the force
    /// while it may be used.
    pub fn advance(&mut self, dt: f64, pose: &Pose, target: &Pose) -> Environment {
        let offset = Vector2::new(pose.x - target.x, pose.y - target.y);
        self.heading.set_offset(&offset);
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
    /// so the predictor must not see it either). Nothing of the estimate is used before it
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
            ctl.set_lean(None);
            // Until then the configured known force (`[disturbance]`, HF_DIST_E/N) is the
            // predictor's; the estimate, once converged, measures it with the rest.
            let known = ctl.config().disturbance.rotated(env.goal_psi);
            ctl.set_environment(known, Tau::zeros(), Tau::zeros());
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
        let lean = if self.heading.leaning() {
            self.lean_gain(ctl, along.force_east, dt)
        } else {
            None
        };
        ctl.set_lean(lean);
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

    /// The lean law's gain for a force `f_a` along the goal (N; negative from ahead, positive
    /// from astern) at step `dt`, reused while both are within [`LEAN_RESOLVE`] of the last
    /// solve's (and the heading weight is the same), and so is a failed solve. None for a
    /// force weaker than [`LEAN_MIN_FORCE_N`] along the goal: across it the lean cannot hold.
    fn lean_gain(&mut self, ctl: &DpController, f_a: f64, dt: f64) -> Option<LeanGain> {
        if f_a.is_nan() || f_a.abs() < LEAN_MIN_FORCE_N {
            return None;
        }
        let cfg = ctl.config();
        let w = LeanWeights {
            lqr: cfg.lqr,
            q_z2: self.heading.params.lean_q_z2,
            q_psi: self.heading.lean_q_psi(),
        };
        let near = |a: f64, b: f64| (a - b).abs() <= LEAN_RESOLVE * b.abs();
        let kept = self
            .lean
            .filter(|l| l.weights == w && near(f_a, l.f_a) && near(dt, l.dt));
        if let Some(l) = kept {
            return l.gain;
        }
        let gain = match lean_gain(&cfg.vessel, &w, f_a, dt) {
            Ok(g) => Some(g),
            Err(e) => {
                tracing::debug!("no lean law for {f_a:.2} N along the goal: {e}");
                None
            }
        };
        self.lean = Some(LeanSolve {
            f_a,
            dt,
            weights: w,
            gain,
        });
        gain
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use holdfast_core::control::{ControllerConfig, HeadingMode};
    use holdfast_core::model::frames::GeoPoint;
    use std::f64::consts::FRAC_PI_2;

    fn station(heading: HeadingParams) -> Station {
        Station::new(
            VesselParams::paper(),
            ActuatorParams::default(),
            EstimatorParams::default(),
            CompensationParams::default(),
            heading,
        )
    }

    fn at_rest(s: &mut Station, t: f64) {
        s.on_position(&PositionSample {
            t,
            geo: GeoPoint::new(0.0, 0.0, 0.0),
            north: 2.0,
            east: 1.0,
            v_north: 0.0,
            v_east: 0.0,
        });
        s.on_attitude(&AttitudeSample {
            t,
            yaw: 0.0,
            yaw_rate: 0.0,
        });
    }

    #[test]
    fn the_thruster_slews_and_lags_towards_the_command() {
        let a = ActuatorParams::default();
        let mut th = Thruster::new(&a);
        assert_eq!(
            th.advance(&a, 0.0),
            None,
            "the first time only starts the clock"
        );
        th.pwm = (a.pwm_trim, a.pwm_max);
        let full = a.pwm_to_tau(a.pwm_trim, a.pwm_max);
        // 100 %/s: the 400 us to full throttle take 1 s; the first 0.1 s render a little.
        let first = th.advance(&a, 0.1).unwrap();
        assert!(
            first[0] > 0.0 && first[0] < 0.1 * full[0],
            "{first:?} {full:?}"
        );
        let later = th.advance(&a, 0.5).unwrap();
        assert!(later[0] > first[0] && later[0] < full[0]);
        let settled = th.advance(&a, 5.0).unwrap();
        let end = th.advance(&a, 6.0).unwrap();
        // The lag of thrust_time_constant (0.3 s) is all that is left.
        assert!(
            (end - full).norm() < 1e-2 && settled[0] < end[0],
            "{end:?} {settled:?} {full:?}"
        );
        // No slew: the lag alone.
        let mut quick = Thruster {
            slew_pct_s: 0.0,
            ..Thruster::new(&a)
        };
        quick.advance(&a, 0.0);
        quick.pwm = (a.pwm_trim, a.pwm_max);
        assert!(quick.advance(&a, 0.1).unwrap()[0] > first[0]);
        // Time going backwards or NaN renders nothing and keeps the clock.
        assert_eq!(quick.advance(&a, 0.05), None);
        assert_eq!(quick.advance(&a, f64::NAN), None);
        assert_eq!(quick.t, Some(0.1));
    }

    #[test]
    fn a_bad_slewrate_is_ignored_and_clear_keeps_a_good_one() {
        let mut s = station(HeadingParams::default());
        s.set_slewrate(f64::NAN);
        s.set_slewrate(-5.0);
        assert_eq!(s.thruster.slew_pct_s, DEFAULT_SLEWRATE_PCT_S);
        s.set_slewrate(40.0);
        at_rest(&mut s, 1.0);
        s.clear();
        assert_eq!(s.thruster.slew_pct_s, 40.0);
        assert!(s.estimate().is_none(), "samples forgotten");
    }

    #[test]
    fn the_estimate_follows_the_samples_and_nothing_is_used_before_it_converges() {
        let mut s = station(HeadingParams::default());
        assert!(s.estimate().is_none());
        let mut ctl = DpController::new(&ControllerConfig::paper()).unwrap();
        at_rest(&mut s, 0.0);
        s.start(FRAC_PI_2, false);
        let (_, pose, _) = s.estimate().unwrap();
        // NED yaw 0 (north) is paper psi pi/2; east 1, north 2.
        assert!((pose.x - 1.0).abs() < 1e-6 && (pose.y - 2.0).abs() < 1e-6);
        assert!((pose.psi - FRAC_PI_2).abs() < 1e-6, "{pose:?}");
        let target = Pose::new(1.0, 2.0, FRAC_PI_2);
        let mut env = s.advance(0.1, &pose, &target);
        assert!(!env.converged);
        s.apply(&mut env, &mut ctl, &State::zeros(), 0.1, &Tau::zeros());
        assert_eq!(ctl.predictor().cl.bias, Tau::zeros());
        assert!(ctl.predictor().cl.disturbance.is_zero());
        assert_eq!(env.goal_psi, FRAC_PI_2);
        // A configured known force is the predictor's until then.
        let mut cfg = ControllerConfig::paper();
        cfg.disturbance = Disturbance {
            force_east: 3.0,
            force_north: -1.0,
        };
        let mut known = DpController::new(&cfg).unwrap();
        s.apply(&mut env, &mut known, &State::zeros(), 0.1, &Tau::zeros());
        assert_eq!(
            known.predictor().cl.disturbance,
            cfg.disturbance.rotated(FRAC_PI_2)
        );
        // At rest for a minute with the thruster idle: the force converges near zero and the
        // goal heading stays.
        for k in 1..=600 {
            at_rest(&mut s, k as f64 * 0.1);
        }
        let mut env = s.advance(0.1, &pose, &target);
        assert!(env.converged && env.force_std < 1.5, "{env:?}");
        assert!(env.force.body_force(0.0).norm() < 0.5, "{env:?}");
        s.apply(&mut env, &mut ctl, &State::zeros(), 0.1, &Tau::zeros());
        assert!((env.goal_psi - FRAC_PI_2).abs() < 1e-9 && !env.weathervaning);
    }

    /// A station leaning into 5 N from ahead of a boat facing north (pushing south), settled
    /// and converged, with its controller and environment.
    fn leaning() -> (Station, DpController, Environment) {
        let mut s = station(HeadingParams::default());
        s.start(FRAC_PI_2, true);
        for _ in 0..600 {
            s.heading.update(0.1, Some(Vector2::new(0.0, -5.0)));
        }
        s.heading.set_offset(&Vector2::new(0.3, 0.0));
        assert!(s.heading.leaning());
        let ctl = DpController::new(&ControllerConfig::paper()).unwrap();
        let env = Environment {
            force: Disturbance {
                force_east: 0.0,
                force_north: -5.0,
            },
            converged: true,
            goal_psi: FRAC_PI_2,
            ..Environment::default()
        };
        (s, ctl, env)
    }

    #[test]
    fn a_settled_force_along_the_goal_puts_the_lean_law_in_and_keeps_its_gain() {
        let (mut s, mut ctl, mut env) = leaning();
        let apply = |s: &mut Station, env: &mut Environment, ctl: &mut DpController| {
            s.apply(env, ctl, &State::zeros(), 0.1, &Tau::zeros());
            ctl.lean().copied()
        };
        let g = apply(&mut s, &mut env, &mut ctl).expect("leaning");
        assert!((g.f_a + 5.0).abs() < 1e-9, "{g:?}");
        let hold = HeadingParams::default().lean_q_psi_hold;
        assert_eq!(s.lean.unwrap().weights.q_psi, hold, "hold's heading weight");
        // 4 % more force: the same gain; 30 % more: solved again.
        env.force.force_north = -5.2;
        assert_eq!(apply(&mut s, &mut env, &mut ctl), Some(g));
        env.force.force_north = -6.5;
        let again = apply(&mut s, &mut env, &mut ctl).unwrap();
        assert!((again.f_a + 6.5).abs() < 1e-9 && again.k != g.k);
        // Across the goal (east-west) the lean cannot hold it; unconverged, nothing is used.
        env.force = Disturbance {
            force_east: -5.0,
            force_north: 0.0,
        };
        assert_eq!(apply(&mut s, &mut env, &mut ctl), None);
        env.force.force_north = -5.0;
        env.converged = false;
        assert_eq!(apply(&mut s, &mut env, &mut ctl), None);
    }

    /// A solve that fails (here: a zero step, as a repeated timestamp gives) is not tried
    /// again every step: it is kept like a gain, until the force moves on.
    #[test]
    fn a_failed_lean_solve_is_kept_until_the_force_changes() {
        let (mut s, mut ctl, mut env) = leaning();
        let mut apply = |s: &mut Station, north: f64| {
            env.force.force_north = north;
            s.apply(&mut env, &mut ctl, &State::zeros(), 0.0, &Tau::zeros());
            (ctl.lean().copied(), s.lean.map(|l| (l.f_a, l.gain)))
        };
        assert_eq!(apply(&mut s, -5.0), (None, Some((-5.0, None))));
        // Within 10 %: the failed solve for -5 N is what is kept, not a new one for -5.2 N.
        assert_eq!(apply(&mut s, -5.2), (None, Some((-5.0, None))));
        assert_eq!(apply(&mut s, -6.5), (None, Some((-6.5, None))));
    }

    #[test]
    fn a_converged_force_is_fed_forward_along_the_boat_and_predicted_along_the_goal() {
        let s0 = station(HeadingParams {
            mode: HeadingMode::Hold,
            ..HeadingParams::default()
        });
        let mut s = s0.clone();
        let mut ctl = DpController::new(&ControllerConfig::paper()).unwrap();
        // 5 N pushing west on a boat facing north (goal psi pi/2), and a moment.
        let mut env = Environment {
            force: Disturbance {
                force_east: -5.0,
                force_north: -2.0,
            },
            moment: 1.0,
            converged: true,
            goal_psi: FRAC_PI_2,
            ..Environment::default()
        };
        s.apply(&mut env, &mut ctl, &State::zeros(), 0.1, &Tau::zeros());
        let v = VesselParams::paper();
        // Along the boat (north) the force is -2 N: tau_x = 2 / (m11 b1); the moment's tau_y.
        assert!(
            (env.tau_ff[0] - 2.0 / (v.m11 * v.b1)).abs() < 1e-12,
            "{env:?}"
        );
        assert!(
            (env.tau_ff[1] + 1.0 / (v.m33 * v.b3)).abs() < 1e-12,
            "{env:?}"
        );
        assert_eq!(env.tau_i, 0.0, "no offset, no integral");
        let cl = &ctl.predictor().cl;
        assert_eq!(cl.bias, Tau::new(env.tau_ff[0], 0.0));
        // The predictor sees only the part along the goal heading (-2 N along it).
        assert!(
            (cl.disturbance.force_east + 2.0).abs() < 1e-12,
            "{:?}",
            cl.disturbance
        );
        assert_eq!(cl.disturbance.force_north, 0.0);
        // Without feed-forward, nothing but the integral.
        let mut s = Station {
            comp: CompensationParams {
                feed_forward: false,
                ..CompensationParams::default()
            },
            ..s0
        };
        let mut x = State::zeros();
        x[ix::Z1] = -1.0;
        s.apply(&mut env, &mut ctl, &x, 0.1, &Tau::zeros());
        assert_eq!(env.tau_ff, Tau::zeros());
        assert!(env.tau_i > 0.0, "behind the goal: forward integral");
        assert_eq!(ctl.predictor().cl.bias, Tau::new(env.tau_i, 0.0));
    }
}
