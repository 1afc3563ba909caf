//! The guided identification run inside the companion: started by `holdfast identify --run`
//! or MAV_CMD_USER_2, driven through the same engage machine as a hold (so every release and
//! failsafe rule stands), its excitation stepped where the controller would be.

use holdfast_core::model::frames::LocalFrame;
use holdfast_mav::dialect::{
    MavCmd, MavResult, MavSeverity, ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA,
};
use holdfast_mav::Address;
use tracing::{info, warn};

use super::Companion;
use crate::companion::engage::{Action, Event};
use crate::companion::excitation::Drive;
use crate::companion::guided::{GuidedRun, RunEnd, RunResult};
use crate::companion::time::WallTime;

/// The guided run's states as the companion holds them.
#[derive(Debug, Clone, Default)]
pub(super) struct Guided {
    /// Asked for, waiting for the engage machine's `Control`.
    pending: Option<GuidedRun>,
    run: Option<GuidedRun>,
    result: Option<RunResult>,
    /// `holdfast identify --run`: start once armed with a fix, once.
    start_when_ready: bool,
}

impl Guided {
    pub(super) fn running(&self) -> bool {
        self.run.is_some()
    }

    pub(super) fn on_position(&mut self, frame: Option<&LocalFrame>, p: &GLOBAL_POSITION_INT_DATA) {
        if let Some(r) = self.run.as_mut() {
            r.on_position(frame, p);
        }
    }

    pub(super) fn on_attitude(&mut self, frame: Option<&LocalFrame>, a: &ATTITUDE_DATA) {
        if let Some(r) = self.run.as_mut() {
            r.on_attitude(frame, a);
        }
    }
}

impl Companion {
    /// Start a guided identification run from the current pose (the operator's consent: the
    /// command line flag or MAV_CMD_USER_2). The engage machine takes control as for a
    /// component ARM, so it is refused without arming, a fix, or during a failsafe.
    pub fn start_identify(&mut self, now: WallTime, command: Option<(Address, MavCmd)>) {
        self.now = now;
        if self.guided.run.is_some() {
            self.ack(command, MavResult::MAV_RESULT_ACCEPTED);
            return;
        }
        let ctx = self.context(now);
        if let Some(fix) = ctx.fix {
            let mut run = GuidedRun::new(&self.cfg.identify, &self.cfg.actuator, ctx.now, &fix);
            run.exc
                .set_slew_rate(self.audit.value("MOT_SLEWRATE").unwrap_or(100.0));
            self.guided.pending = Some(run);
        }
        self.event(now, Event::EngageHere, command);
        // Refused: nothing pending survives.
        self.guided.pending = None;
    }

    /// Stop a guided run on command: let go and leave the boat in HOLD.
    pub fn stop_identify(&mut self, now: WallTime, command: Option<(Address, MavCmd)>) {
        self.now = now;
        if self.guided.run.is_some() {
            self.event(now, Event::Disengage, command);
        } else {
            self.ack(command, MavResult::MAV_RESULT_ACCEPTED);
        }
    }

    /// Start a guided run by itself as soon as the boat is armed with a fresh fix (the
    /// consent of `holdfast identify --run`); once.
    pub fn identify_when_ready(&mut self) {
        self.guided.start_when_ready = true;
    }

    /// The last guided run's result, once it ended (completed or aborted).
    pub fn take_identify_result(&mut self) -> Option<RunResult> {
        self.guided.result.take()
    }

    /// Whether a guided run is being driven.
    pub fn identifying(&self) -> bool {
        self.guided.running()
    }

    /// Called from the tick: the `--run` start, once armed with a fix.
    pub(super) fn poll_guided(&mut self, now: WallTime) {
        if !self.guided.start_when_ready || self.sm.controlling().is_some() {
            return;
        }
        if self.sm.armed() && self.context(now).fix.is_some() {
            self.guided.start_when_ready = false;
            self.start_identify(now, None);
        }
    }

    /// The engage machine's actions seen before they are applied: its `Control` starts a
    /// pending run (or, for another target, ends a running one: the hold takes over); its
    /// `Release` aborts a running one, with the release's STATUSTEXT as the reason.
    pub(super) fn watch_guided(&mut self, actions: &[Action]) {
        if actions.iter().any(|a| matches!(a, Action::Control { .. })) {
            if let Some(run) = self.guided.pending.take() {
                let c = &self.cfg.identify;
                let text = format!(
                    "identify: started, {:.0} s within {:.0} m",
                    c.duration_s, c.radius_m
                );
                info!("{text}");
                self.text(MavSeverity::MAV_SEVERITY_NOTICE, &text);
                self.guided.run = Some(run);
                return;
            }
            self.abort_guided("a new target to hold".into());
        }
        if actions.iter().any(|a| matches!(a, Action::Release)) {
            let why = actions
                .iter()
                .find_map(|a| match a {
                    Action::Status(_, t) => Some(t.trim_start_matches("holdfast: ").to_string()),
                    _ => None,
                })
                .unwrap_or_else(|| "released".into());
            self.abort_guided(why);
        }
    }

    fn abort_guided(&mut self, why: String) {
        let Some(run) = self.guided.run.take() else {
            return;
        };
        let (frac, phase) = run.exc.progress(self.clock.now(self.now).unwrap_or(0.0));
        let text = format!("identify: aborted at {:.0}% ({phase}): {why}", 100.0 * frac);
        warn!("{text}");
        self.text(MavSeverity::MAV_SEVERITY_WARNING, &text);
        let params = self.chain_params();
        self.guided.result = Some(run.finish(RunEnd::Aborted(why), params));
    }

    /// The autopilot parameters of its MANUAL output chain, as the audit read them, for the
    /// log (the fit models what the autopilot does between override and servo).
    fn chain_params(&self) -> std::collections::BTreeMap<String, f64> {
        let (st, th) = (self.cfg.rc.steering_channel, self.cfg.rc.throttle_channel);
        crate::companion::chain::param_names(st, th)
            .into_iter()
            .filter_map(|n| self.audit.value(&n).map(|v| (n, v)))
            .collect()
    }

    /// The excitation's step, at the controller's cadence on fresh telemetry.
    pub(super) fn guided_step(&mut self) {
        let (Some(p), Some(a), Some(est)) = (
            self.tel.position().copied(),
            self.tel.attitude().copied(),
            self.tel.estimate(),
        ) else {
            return;
        };
        let Some(run) = self.guided.run.as_mut() else {
            return;
        };
        let t = p.t.max(a.t);
        if p.t <= run.last_step_t
            || a.t <= run.last_step_t
            || t - run.last_step_t < 0.75 * self.cfg.control_period()
            || !self.tel.fresh(t, self.tunables.stale_limit_s)
        {
            return;
        }
        run.last_step_t = t;
        match run.exc.step(t, &est.pose, (p.v_east, p.v_north)) {
            Drive::Pwm(pwm, phase) => {
                let progress = (t >= run.next_progress).then(|| {
                    run.next_progress += self.cfg.identify.progress_s;
                    run.exc.progress(t).0
                });
                // The log carries the servo PWM the override ends as, not the one wanted: the
                // chain takes the throttle in whole percent (4 us steps), and the wanted PWM
                // was 1-3 us off the servo output on most samples.
                let out = self.override_servo(pwm);
                if let Some(run) = self.guided.run.as_mut() {
                    run.sent(out);
                }
                let st = &mut self.status;
                st.pwm = Some(pwm);
                st.last_step_t = Some(t);
                st.steps += 1;
                if let Some(frac) = progress {
                    let text = format!("identify: {:.0}% ({phase})", 100.0 * frac);
                    info!("{text}");
                    self.text(MavSeverity::MAV_SEVERITY_INFO, &text);
                }
            }
            Drive::Done => {
                let run = self.guided.run.take().expect("checked");
                let n = run.samples();
                let params = self.chain_params();
                self.guided.result = Some(run.finish(RunEnd::Complete, params));
                let text = format!("identify: manoeuvre complete, {n} samples");
                info!("{text}");
                self.text(MavSeverity::MAV_SEVERITY_NOTICE, &text);
                let now = self.now;
                self.event(now, Event::Finished, None);
            }
            Drive::OutOfBounds(d) => {
                warn!("identify: {d:.0} m from the start");
                let now = self.now;
                self.event(now, Event::Untrusted("outside the identify radius"), None);
            }
        }
    }
}
