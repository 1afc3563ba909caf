//! The dynamic-positioning law: state feedback (eq 12) plus the MCC (eq 18, 24) switched by the
//! hysteresis of Figure 4, saturated to the actuator limits.

use thiserror::Error;

use crate::model::vessel::{Disturbance, State, Tau};

use super::closed_loop::{saturate, ClosedLoop};
use super::compensation::cap;
use super::config::{ControllerConfig, MccParams};
use super::lean::LeanGain;
use super::lqr::{lqr_gain, Gain, LqrError};
use super::mcc::{mcc_directions, mcc_move, saturate_keeping_rate, Hysteresis, MccMove};
use super::predictor::{PredictError, Predictor};

#[derive(Debug, Error, Clone, PartialEq)]
pub enum ControlError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Lqr(#[from] LqrError),
}

/// The predictor's RK4 step must resolve the fastest mode of the linearised closed loop
/// `A5 - B5 K5` (eq 11, 14): `|lambda| dt <= 1` keeps it accurate (RK4 is stable to 2.8). A
/// faster vessel or stiffer weights than the paper's need a smaller `predictor.dt`; without
/// this check the predictor would diverge and the MCC silently never run.
fn check_predictor_step(cfg: &ControllerConfig, gain: &Gain) -> Result<(), ControlError> {
    let a_cl = cfg.vessel.a5() - cfg.vessel.b5() * gain.k5;
    let fastest = a_cl
        .complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max);
    let dt = cfg.predictor.dt;
    if fastest * dt > 1.0 {
        return Err(crate::config::ConfigError::invalid(
            "predictor.dt",
            format!(
                "{dt} s is too long for this closed loop (fastest mode {fastest:.2} 1/s): use at most {:.3} s",
                1.0 / fastest
            ),
        )
        .into());
    }
    Ok(())
}

/// Why a step used the state-feedback law alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fallback {
    /// The predictor found the state outside the region of convergence (Section 3.3).
    NotConverging(PredictError),
    /// The state held NaN or infinity; the command is zero.
    NonFiniteState,
}

/// One controller step's output and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DpStep {
    /// The saturated command to apply: `sat(tau_SF + tau_MC + tau_FF)` (eq 18 with the
    /// feed-forward of [`DpController::set_environment`]), saturated keeping the MCC's rate
    /// ([`super::mcc::saturate_keeping_rate`]) while it moves along its gradient.
    pub tau: Tau,
    /// `-K x` plus the bias of [`DpController::set_environment`].
    pub tau_sf: Tau,
    /// The MCC's part of the command before the last saturation (zero when it is off or
    /// yields), capped by [`MccParams::near_max`] in a run near the manifold.
    pub tau_mc: Tau,
    pub z2_inf: Option<f64>,
    /// `V = z2_inf^2 / 2` (eq 19).
    pub lyapunov_v: Option<f64>,
    pub mcc_on: bool,
    /// The lean law of [`super::lean`] made this command, not eq (18).
    pub lean: bool,
    pub fallback: Option<Fallback>,
}

impl DpStep {
    /// A step that commands nothing, the MCC off, for `fallback`.
    pub fn idle(fallback: Option<Fallback>) -> DpStep {
        DpStep {
            tau: Tau::zeros(),
            tau_sf: Tau::zeros(),
            tau_mc: Tau::zeros(),
            z2_inf: None,
            lyapunov_v: None,
            mcc_on: false,
            lean: false,
            fallback,
        }
    }
}

/// The DP controller. Its state: the MCC hysteresis and whether the run is far, and what
/// the companion sets (goal heading, environment feed-forward, the lean law).
#[derive(Debug, Clone)]
pub struct DpController {
    cfg: ControllerConfig,
    gain: Gain,
    goal_heading: f64,
    predictor: Predictor,
    hysteresis: Hysteresis,
    /// The MCC's current run began (or has been) beyond `2 z2_tol2`: it closes a real offset
    /// and is not capped by [`MccParams::near_max`].
    mcc_far: bool,
    /// Added to the law's command after the MCC, unseen by the predictor.
    feed_forward: Tau,
    /// The lean law in place of the LQR and the MCC ([`DpController::set_lean`]).
    lean: Option<LeanGain>,
}

impl DpController {
    /// Validate `cfg` and solve the LQR. The known disturbance of `cfg` is in the global frame
    /// (east, north); [`DpController::set_goal_heading`] rotates it into the goal frame.
    pub fn new(cfg: &ControllerConfig) -> Result<Self, ControlError> {
        cfg.validate()?;
        let gain = lqr_gain(&cfg.vessel, &cfg.lqr)?;
        check_predictor_step(cfg, &gain)?;
        let mut dp = DpController {
            cfg: *cfg,
            gain,
            goal_heading: 0.0,
            predictor: Predictor::new(
                ClosedLoop::new(cfg.vessel, &gain, cfg.limits, cfg.disturbance),
                cfg.predictor,
            ),
            hysteresis: Hysteresis::default(),
            mcc_far: false,
            feed_forward: Tau::zeros(),
            lean: None,
        };
        dp.set_goal_heading(0.0);
        Ok(dp)
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    pub fn gain(&self) -> &Gain {
        &self.gain
    }

    pub fn predictor(&self) -> &Predictor {
        &self.predictor
    }

    /// The goal's heading in the paper's global frame, rad: the known force is seen in the goal
    /// frame by the predictor.
    pub fn set_goal_heading(&mut self, psi_goal: f64) {
        self.goal_heading = psi_goal;
        self.predictor.cl.disturbance = self.cfg.disturbance.rotated(psi_goal);
    }

    /// The environment the law works in, from an estimate: the force (goal frame, N) the
    /// predictor includes (Section 3.4), the constant command added to the state feedback
    /// (feed-forward along the boat and integral action, [`super::compensation`]) and a
    /// feed-forward added after the MCC that the predictor does not see (the yaw moment's: it
    /// cancels a moment the predictor does not model). The configured known disturbance is
    /// replaced until the next [`DpController::set_goal_heading`].
    pub fn set_environment(&mut self, force_goal_frame: Disturbance, bias: Tau, feed_forward: Tau) {
        let finite = |t: Tau| {
            if t.iter().all(|v| v.is_finite()) {
                t
            } else {
                Tau::zeros()
            }
        };
        self.predictor.cl.disturbance = force_goal_frame;
        self.predictor.cl.bias = finite(bias);
        self.feed_forward = finite(feed_forward);
    }

    /// With a gain, the steps use the lean law of [`super::lean`] (`-K6 x` plus the bias and
    /// feed-forward of [`DpController::set_environment`]) instead of eq (18): a force along the
    /// goal makes `z2` controllable by the state feedback and the MCC is not run. `None`: the
    /// paper's law; a gain that is not finite is refused (the paper's law too).
    pub fn set_lean(&mut self, gain: Option<LeanGain>) {
        self.lean = gain.filter(|g| g.k.iter().all(|v| v.is_finite()));
    }

    pub fn lean(&self) -> Option<&LeanGain> {
        self.lean.as_ref()
    }

    /// Replace the configuration (e.g. a parameter change in flight); re-solves the LQR. On
    /// error the controller is unchanged.
    pub fn reconfigure(&mut self, cfg: &ControllerConfig) -> Result<(), ControlError> {
        let mut next = DpController::new(cfg)?;
        next.hysteresis = self.hysteresis;
        next.mcc_far = self.mcc_far;
        next.lean = self.lean;
        next.set_goal_heading(self.goal_heading);
        *self = next;
        Ok(())
    }

    /// Forget the hysteresis state (a new engagement).
    pub fn reset(&mut self) {
        self.hysteresis = Hysteresis::default();
        self.mcc_far = false;
    }

    /// One control step at state `x` (eq 5, relative to the goal).
    pub fn step(&mut self, x: &State) -> DpStep {
        if !x.iter().all(|v| v.is_finite()) {
            return DpStep::idle(Some(Fallback::NonFiniteState));
        }
        if let Some(g) = self.lean {
            self.hysteresis.on = false;
            self.mcc_far = false;
            let tau_sf = g.tau(x) + self.predictor.cl.bias;
            let tau = saturate(&self.cfg.limits, &(tau_sf + self.feed_forward)).0;
            return DpStep {
                tau: if tau.iter().all(|v| v.is_finite()) {
                    tau
                } else {
                    Tau::zeros()
                },
                tau_sf,
                lean: true,
                ..DpStep::idle(None)
            };
        }
        let cl = &self.predictor.cl;
        let tau_sf = cl.tau_sf(x);
        let dirs = mcc_directions(cl, x);
        let limits = &self.cfg.limits;
        let (z2_inf, mv, fallback, gb) = match self.predictor.predict_with_directional(x, &dirs) {
            Ok((p, g_dirs)) => {
                let m = &self.cfg.mcc;
                let mv = if self.hysteresis.update(
                    p.z2_inf,
                    m.z2_tol1,
                    m.z2_tol2,
                    m.on_steps.unwrap_or(1),
                ) {
                    // T_V shortened for large offsets (Section 4 allows a varying T_V).
                    let m = MccParams {
                        t_v: m.t_v_at(p.z2_inf),
                        ..*m
                    };
                    mcc_move(&self.predictor, x, p.z2_inf, &g_dirs, &m)
                } else {
                    MccMove::Yield
                };
                if mv == MccMove::Yield {
                    self.hysteresis.on = false;
                }
                let gb = Tau::new(g_dirs[0], g_dirs[1]);
                (Some(p.z2_inf), mv, None, gb)
            }
            Err(e) => {
                self.hysteresis.on = false;
                let none = Tau::zeros();
                (None, MccMove::Yield, Some(Fallback::NotConverging(e)), none)
            }
        };
        let near = 2.0 * self.cfg.mcc.z2_tol2;
        let far = z2_inf.is_some_and(|z| z.abs() > near);
        self.mcc_far = self.hysteresis.on && (self.mcc_far || far);
        let tau_mc = match mv {
            MccMove::Yield => Tau::zeros(),
            MccMove::Gradient(t) | MccMove::Probe(t) => t - tau_sf,
        };
        let (tau_mc, capped) = match self.cfg.mcc.near_max {
            Some(max) if !self.mcc_far => (cap(&tau_mc, max), true),
            _ => (tau_mc, false),
        };
        let want = tau_sf + tau_mc + self.feed_forward;
        // A capped run asks for little beyond the state feedback: clipped like it. An uncapped
        // one may ask for many times the box along a small gB: its rate is kept.
        let tau = match mv {
            MccMove::Gradient(_) if !capped => saturate_keeping_rate(limits, &gb, &want),
            _ => saturate(limits, &want).0,
        };
        let tau = if tau.iter().all(|v| v.is_finite()) {
            tau
        } else {
            Tau::zeros()
        };
        DpStep {
            tau,
            tau_sf,
            tau_mc,
            z2_inf,
            lyapunov_v: z2_inf.map(|z| 0.5 * z * z),
            mcc_on: self.hysteresis.on,
            lean: false,
            fallback,
        }
    }

    /// Clamp to the box limits of [`super::config::TauLimits`].
    pub fn saturate(&self, tau: &Tau) -> Tau {
        saturate(&self.cfg.limits, tau).0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::vessel::ix;

    #[test]
    fn the_feed_forward_reaches_the_command_unseen_by_the_predictor() {
        let cfg = ControllerConfig::paper();
        let mut dp = DpController::new(&cfg).unwrap();
        let x = State::zeros();
        let plain = dp.step(&x);
        dp.set_environment(Disturbance::default(), Tau::zeros(), Tau::new(0.0, 0.2));
        let fed = dp.step(&x);
        assert_eq!(
            fed.tau_sf, plain.tau_sf,
            "the state feedback does not see it"
        );
        assert!((fed.tau - plain.tau - Tau::new(0.0, 0.2)).norm() < 1e-12);
        assert_eq!(dp.predictor().cl.bias, Tau::zeros());
        // Not finite: dropped.
        dp.set_environment(
            Disturbance::default(),
            Tau::zeros(),
            Tau::new(f64::NAN, 0.0),
        );
        assert_eq!(dp.step(&x).tau, plain.tau);
    }

    #[test]
    fn the_lean_law_replaces_the_mcc_and_keeps_the_bias_and_feed_forward() {
        use crate::control::lean::{lean_gain, LeanWeights};
        let cfg = ControllerConfig::paper();
        let mut dp = DpController::new(&cfg).unwrap();
        let mut x = State::zeros();
        x[ix::Z2] = 1.0;
        assert!(dp.step(&x).mcc_on, "the paper's law runs the MCC");
        let w = LeanWeights {
            lqr: cfg.lqr,
            q_z2: 10.0,
            q_psi: 100.0,
        };
        let g = lean_gain(&cfg.vessel, &w, -5.0, 0.1).unwrap();
        let (bias, ff) = (Tau::new(0.1, 0.0), Tau::new(0.0, 0.02));
        dp.set_environment(Disturbance::default(), bias, ff);
        dp.set_lean(Some(g));
        let s = dp.step(&x);
        assert!(
            !s.mcc_on && s.z2_inf.is_none() && s.tau_mc == Tau::zeros(),
            "{s:?}"
        );
        assert!((s.tau - dp.saturate(&(g.tau(&x) + bias + ff))).norm() < 1e-12);
        assert!(s.tau[1].abs() > 1e-3, "it leans on z2");
        // A gain that is not finite is refused: the paper's law again.
        let mut bad = g;
        bad.k[(0, 0)] = f64::NAN;
        dp.set_lean(Some(bad));
        assert!(dp.lean().is_none() && dp.step(&x).mcc_on);
    }

    #[test]
    fn a_run_near_the_manifold_is_capped_and_a_far_one_is_not() {
        let mut cfg = ControllerConfig::paper();
        let x_near = {
            let mut x = State::zeros();
            x[ix::Z2] = 1.5 * cfg.mcc.z2_tol2;
            x
        };
        let uncapped = DpController::new(&cfg).unwrap().step(&x_near);
        assert!(
            uncapped.mcc_on && uncapped.tau_mc.norm() > 0.05,
            "{uncapped:?}"
        );
        let max = 0.5 * uncapped.tau_mc.norm();
        cfg.mcc.near_max = Some(max);
        let mut dp = DpController::new(&cfg).unwrap();
        let capped = dp.step(&x_near);
        assert!(
            capped.mcc_on && (capped.tau_mc.norm() - max).abs() < 1e-9,
            "{capped:?}"
        );
        // A run that began far out keeps the paper's law.
        let mut x_far = State::zeros();
        x_far[ix::Z2] = 5.0;
        let mut dp = DpController::new(&cfg).unwrap();
        let far = dp.step(&x_far);
        let paper = DpController::new(&ControllerConfig::paper())
            .unwrap()
            .step(&x_far);
        assert!(far.mcc_on && far.tau == paper.tau, "{far:?} {paper:?}");
        // ... and stays uncapped when it comes near in the same run.
        let again = dp.step(&x_near);
        assert!(
            again.mcc_on && again.tau_mc.norm() > max + 1e-6,
            "{again:?}"
        );
    }
}
