//! Issue 12's guided identification run (`holdfast identify --run`) on the lock-step harness,
//! and how a fit of it is judged against the truth hull: the part `tests/scenario_identify.rs`
//! and `examples/identify_sweep.rs` share.

use holdfast_core::model::vessel::VesselParams;
use holdfast_mav::addr::COMPID_COMPANION;
use holdfast_mav::dialect::MavMessage;
use holdfast_mav::{msg, Address, RoverMode};

use super::drive::truth_log;
use super::{Op, Outcome, Scenario, Session};
use crate::companion::guided::{RunResult, IDENTIFY_COMMAND};
use crate::identify::log::DriveLog;
use crate::identify::IdentifyOptions;

/// The companion's address on the harness.
pub const COMPANION: Address = Address::new(1, COMPID_COMPANION);

/// MAV_CMD_USER_2 to the companion: `param1` 1 starts the run, 0 stops it.
pub fn identify_cmd(param1: f32) -> MavMessage {
    msg::command_long(
        COMPANION,
        IDENTIFY_COMMAND,
        [param1, 0., 0., 0., 0., 0., 0.],
    )
}

/// Armed, in HOLD, the operator asks for a run of `duration_s` at 3 s, with the SITL's
/// sensor noise and a 0.3 m GPS wander, the vehicle being `truth`.
pub fn guided(seed: u64, truth: VesselParams, duration_s: f64) -> Scenario {
    let mut s = Scenario::quiet(seed).with_noise();
    s.sitl.sensors.gps_wander_m = 0.3;
    s.sitl.vessel = truth;
    s.companion.identify.duration_s = duration_s;
    s.script = vec![
        (1.0, Op::Arm),
        (1.2, Op::Mode(RoverMode::Hold)),
        (3.0, Op::send(identify_cmd(1.0))),
    ];
    s.duration = duration_s + 20.0;
    s
}

/// Run until the companion hands over a result (or `t_max`).
pub fn run_to_result(s: &mut Session, t_max: f64) -> Option<RunResult> {
    s.run_until_cond(t_max, |s| s.h.companion.identifying());
    s.run_until_cond(t_max, |s| !s.h.companion.identifying());
    s.h.companion.take_identify_result()
}

/// A run that handed over its result, seen 3 s after.
#[derive(Debug, Clone)]
pub struct FinishedRun {
    pub result: RunResult,
    pub outcome: Outcome,
    /// The companion still overrode the sticks then.
    pub overriding: bool,
    /// The SITL's DataFlash log of the whole session (`.bin`, as on the autopilot's SD card).
    pub bin: Vec<u8>,
}

impl FinishedRun {
    /// The drive as the truth saw it over the result's log: [`truth_log`].
    pub fn truth_log(&self) -> DriveLog {
        let t0 = self.result.origin.0;
        let t1 = t0 + self.result.log.samples.last().map_or(0.0, |x| x.t);
        truth_log(&self.outcome.truth, t0, t1)
    }
}

/// Start `s` with the SITL's DataFlash log and run it to the companion's result (`None` if
/// none by `t_max`), then 3 s on.
pub fn run_guided(s: &Scenario, t_max: f64) -> anyhow::Result<Option<FinishedRun>> {
    let mut sess = s.start()?;
    sess.h.vehicle.start_dataflash();
    let Some(result) = run_to_result(&mut sess, t_max) else {
        return Ok(None);
    };
    sess.run_until(sess.t() + 3.0);
    let bin = sess
        .h
        .vehicle
        .dataflash()
        .map(|d| d.take())
        .unwrap_or_default();
    Ok(Some(FinishedRun {
        result,
        outcome: sess.outcome(),
        overriding: sess.overriding(),
        bin,
    }))
}

/// How the runs are fitted: the harness's actuator, the paper's masses, the Coriolis terms.
pub fn fit_options() -> IdentifyOptions {
    let p = VesselParams::paper();
    IdentifyOptions {
        actuator: Scenario::quiet(1).sitl.actuator,
        masses: (p.m11, p.m22, p.m33),
        coriolis: true,
        ..IdentifyOptions::default()
    }
}

/// A fitted vessel against the truth: issue 12's measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamErrors {
    /// Relative errors of `a11 a22 a33 b1 b2 b3` and absolute errors of `a23 a32`.
    pub rel: [f64; 6],
    pub abs: [f64; 2],
    /// The worst relative error of `a11 a22 a33 b1 b2 b3`, and which.
    pub worst_rel: f64,
    pub worst: &'static str,
    /// The worst absolute error of the couplings `a23 a32` (1/s).
    pub coupling: f64,
}

impl ParamErrors {
    /// The parameters of [`ParamErrors::rel`] and of [`ParamErrors::abs`], in their order.
    pub const REL: [&'static str; 6] = ["a11", "a22", "a33", "b1", "b2", "b3"];
    pub const ABS: [&'static str; 2] = ["a23", "a32"];

    pub fn of(truth: &VesselParams, fit: &VesselParams) -> ParamErrors {
        let pairs = [
            (truth.a11, fit.a11),
            (truth.a22, fit.a22),
            (truth.a33, fit.a33),
            (truth.b1, fit.b1),
            (truth.b2, fit.b2),
            (truth.b3, fit.b3),
        ];
        let rel = pairs.map(|(t, f)| ((f - t) / t).abs());
        let abs = [(fit.a23 - truth.a23).abs(), (fit.a32 - truth.a32).abs()];
        let (worst_rel, worst) = rel
            .iter()
            .zip(Self::REL)
            .map(|(r, n)| (*r, n))
            .fold((0.0, ""), |a, b| if b.0 > a.0 { b } else { a });
        let coupling = abs[0].max(abs[1]);
        ParamErrors {
            rel,
            abs,
            worst_rel,
            worst,
            coupling,
        }
    }

    /// Issue 12's bounds: 10 % for the parameters of [`ParamErrors::REL`], 0.02 (1/s) for
    /// those of [`ParamErrors::ABS`].
    pub const REL_BOUND: f64 = 0.10;
    pub const ABS_BOUND: f64 = 0.02;

    /// Within issue 12's bounds.
    pub fn within_issue(&self) -> bool {
        self.beyond_issue().is_empty()
    }

    /// The parameters outside issue 12's bounds, with their errors.
    pub fn beyond_issue(&self) -> Vec<(&'static str, f64)> {
        let rel = Self::REL
            .into_iter()
            .zip(self.rel)
            .map(|(p, e)| (p, e, Self::REL_BOUND));
        let abs = Self::ABS
            .into_iter()
            .zip(self.abs)
            .map(|(p, e)| (p, e, Self::ABS_BOUND));
        rel.chain(abs)
            .filter(|(_, e, bound)| *e >= *bound)
            .map(|(p, e, _)| (p, e))
            .collect()
    }
}
