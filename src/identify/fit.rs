//! The pipeline of [`super::identify`]: series, excitation, fit, held-out judgement, checks.

use std::borrow::Borrow;

use holdfast_core::control::{ControllerConfig, DpController};
use holdfast_core::ident::{
    active, equation_error, integral_equation_error, output_error, simulate_window, theta_of,
    EquationFit, Estimate, FitConfig, FitError, Param, Series, WindowSim,
};
use holdfast_core::model::frames::{relative_state, wrap_pi, Pose};
use holdfast_core::model::vessel::VesselParams;
use nalgebra::Vector3;

use super::log::{DriveLog, LogError};
use super::report::{FitReport, HeldOut, ParamReport};
use super::{prepare, Identified, IdentifyError, IdentifyOptions};

/// Stretches shorter than this (s) are not used.
const MIN_RUN_S: f64 = 5.0;
/// Excitation thresholds: RMS `tau_x`, RMS `tau_y`, 90th percentile of `|u|` (m/s), RMS `r`
/// (rad/s).
const MIN_TAU_X: f64 = 0.05;
const MIN_TAU_Y: f64 = 0.02;
const MIN_SPEED: f64 = 0.1;
const MIN_YAW_RATE: f64 = 0.02;
/// How long before its timestamp a logged PWM acted, in log sample intervals: a command
/// that changes at any instant, sampled, changed on average half an interval earlier, and the
/// fitted yaw dynamics said more. With 0.5 the heavy hull of examples/identify_sweep.rs came
/// out with `a33` and `b3` 4-6 % fast on every seed (`a32` -0.015); 0.75 takes that out
/// (0-2 %), 1.0 turns it round (-3 to -5 %). Within 10 % and 0.02, chosen on seeds 1-20 (80
/// drives): 54 with 0.5, 57 with 0.75, 55 with 1.0; checked on seeds 21-40: 53 and 55; on the
/// scripted drives of tests/identify_sitl.rs' hulls (8 seeds each) 21 of 32 with 0.5 and 0.75,
/// 18 with 1.0.
const COMMAND_LEAD: f64 = 0.75;
/// The held-out part is simulated in windows of this length (s) from its measured states,
/// whatever the fit's windows: a judge of the candidates that does not change with them. With
/// the held-out windows as long as the fit's 64 s, the open-loop simulation of a fast,
/// course-unstable hull diverged over them, and the judge preferred the more damped equation
/// error: on the light hull 4 drives of 20 (seeds 1-20) kept an equation error 14-20 % off
/// `a11` against an output error within 1.3 %.
const HELD_OUT_WINDOW_S: f64 = 16.0;
/// Instrumental-variable passes of the equation error ([`least_squares_or_iv`]).
const IV_PASSES: usize = 3;
/// The sway parameters (a22, a23, b2) whose least squares a noisy `v` biases.
const SWAY: [usize; 3] = [1, 2, 6];
/// Durbin-Wu-Hausman threshold. The covariances are inflated for correlated residuals
/// (conservative), so the statistic runs small: measured 4.3 and 4.8 for the heavy hull of
/// tests/scenario_identify.rs on the noisy recording (least squares a22 61 % off), at most
/// 1.5 on every other drive of tests/identify_sitl.rs and tests/scenario_identify.rs. 3 (the
/// 60 % point of chi-squared with 3 degrees of freedom) is chosen on those figures.
const HAUSMAN_THRESHOLD: f64 = 3.0;

/// Least squares, unless the instrumental-variable estimate of the sway parameters differs
/// from it by more than its own uncertainty explains (a Durbin-Wu-Hausman test with the
/// instrumental-variable covariance alone, which makes it conservative): then least squares
/// is biased by the noise in `v`, and the instrumental variables are kept. Where they fail
/// (a singular system), least squares, said in the log.
fn least_squares_or_iv(fit: Result<EquationFit, FitError>) -> Result<Estimate, FitError> {
    let EquationFit {
        least_squares: l,
        instrumental,
    } = fit?;
    let i = match instrumental {
        Some(Ok(i)) => i,
        Some(Err(e)) => {
            tracing::debug!("instrumental variables failed, least squares kept: {e}");
            return Ok(l);
        }
        None => return Ok(l),
    };
    let d = nalgebra::Vector3::from_fn(|k, _| i.theta[SWAY[k]] - l.theta[SWAY[k]]);
    let v = nalgebra::Matrix3::from_fn(|a, b| i.covariance[(SWAY[a], SWAY[b])]);
    let h = v.try_inverse().map(|vi| (d.transpose() * vi * d)[0]);
    tracing::debug!(?h, "Durbin-Wu-Hausman statistic of the sway parameters");
    match h {
        Some(h) if h.is_finite() && h > HAUSMAN_THRESHOLD => Ok(i),
        _ => Ok(l),
    }
}

/// The output error is kept unless its held-out score exceeds the equation error's by more
/// than this factor. Chosen on examples/identify_sweep.rs (four hulls, seeds 1-10, noisy
/// recorded logs): within the bounds 20 of 40 with the output error only when 0.9
/// times better (the rule before), 24 of 40 with 1.1; on seeds 11-20, not used to choose, 10
/// and 17 of 40. Raised to 1.6 on 22 Dec from the SITL's `.bin` of the same guided runs
/// (`identify_sweep --bin`, seeds 1-20): with 1.1 the light hull kept an equation error
/// 14-41 % off `a11` on 5 drives of 20, at ratios 1.10-1.52, where the output error was within
/// 6 % on all 20; 74 of 80 within the bounds with 1.1, 79 with 1.6. Seeds 21-40 (not
/// used to choose): `.bin` 78 and 79 of 80, recorded logs 78 and 79; recorded logs seeds 1-20
/// 80 and 80; the scripted tlog and `.bin` drives of tests/identify_sitl.rs' hulls (16 seeds)
/// and the 13 MAVProxy tlogs the same with both. A wrong minimum still shows: 2.2 times the
/// score on one drive of 40 (15 Dec).
const OE_MARGIN: f64 = 1.6;

/// Root mean square (0 of nothing).
pub fn rms<T: Borrow<f64>>(x: impl IntoIterator<Item = T>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for v in x {
        let v = *v.borrow();
        s += v * v;
        n += 1;
    }
    (s / n.max(1) as f64).sqrt()
}

/// What the drive lacks to determine the model; empty if nothing.
pub fn missing_excitation(segs: &[Series]) -> Vec<String> {
    let all = || segs.iter().flat_map(|s| s.tau.iter().zip(&s.nu));
    let tx = rms(all().map(|(t, _)| t[0]));
    let ty = rms(all().map(|(t, _)| t[1]));
    let r = rms(all().map(|(_, n)| n[2]));
    let mut speeds: Vec<f64> = all().map(|(_, n)| n[0].abs()).collect();
    speeds.sort_by(f64::total_cmp);
    let u90 = speeds
        .get((speeds.len() as f64 * 0.9) as usize)
        .copied()
        .unwrap_or(0.0);
    let mut m = Vec::new();
    if tx < MIN_TAU_X {
        m.push(format!(
            "thrust (RMS tau_x {tx:.3} < {MIN_TAU_X}: the throttle stayed near trim; drive surge steps forward and astern)"
        ));
    }
    if ty < MIN_TAU_Y {
        m.push(format!(
            "steering under thrust (RMS tau_y {ty:.3} < {MIN_TAU_Y}: drive zig-zags and turns)"
        ));
    }
    if u90 < MIN_SPEED {
        m.push(format!(
            "speed (90 % of the time under {u90:.2} m/s; needs {MIN_SPEED} m/s)"
        ));
    }
    if r < MIN_YAW_RATE {
        m.push(format!(
            "turning (RMS yaw rate {:.2} deg/s < {:.1} deg/s)",
            r.to_degrees(),
            MIN_YAW_RATE.to_degrees()
        ));
    }
    m
}

/// Split the segments at `fraction` of their total duration from the end.
fn split(segs: Vec<Series>, fraction: f64) -> (Vec<Series>, Vec<Series>) {
    let total: f64 = segs.iter().map(Series::duration).sum();
    let mut keep = total * (1.0 - fraction.clamp(0.0, 0.9));
    let (mut fit, mut held) = (Vec::new(), Vec::new());
    for s in segs {
        let d = s.duration();
        if keep >= d {
            keep -= d;
            fit.push(s);
        } else if keep <= 0.0 {
            held.push(s);
        } else {
            let k = (keep / s.dt) as usize;
            fit.push(s.slice(0, k));
            held.push(s.slice(k, s.len()));
            keep = 0.0;
        }
    }
    fit.retain(|s| s.len() > 1);
    held.retain(|s| s.len() > 1);
    (fit, held)
}

/// The held-out series cut into windows of [`HELD_OUT_WINDOW_S`], each with `theta`
/// simulated over it from its measured start.
fn window_sims(
    held: &[Series],
    theta: &holdfast_core::ident::Theta,
    cfg: &FitConfig,
) -> Vec<(Series, WindowSim)> {
    let mut out = Vec::new();
    for s in held {
        let len = ((HELD_OUT_WINDOW_S / s.dt) as usize).max(2);
        let mut from = 0;
        while from + 1 < s.len() {
            let to = (from + len).min(s.len());
            let w = s.slice(from, to);
            let sim = simulate_window(&w, theta, cfg);
            out.push((w, sim));
            from = to;
        }
    }
    out
}

/// The held-out windows simulated with `est`.
fn held_out(held: &[Series], est: &Estimate, cfg: &FitConfig) -> Option<HeldOut> {
    let (mut dp, mut dh, mut dv, mut dr, mut n) = (0.0, 0.0, 0.0, 0.0, 0usize);
    let duration = held.iter().map(Series::duration).sum();
    for (w, sim) in window_sims(held, &est.theta, cfg) {
        for (i, x) in sim.sim.iter().enumerate().skip(1) {
            dp += (x[0] - w.east[i]).powi(2) + (x[1] - w.north[i]).powi(2);
            dh += wrap_pi(x[2] - w.psi[i]).powi(2);
            dv += (x[3] - w.nu[i][0]).powi(2) + (x[4] - w.nu[i][1]).powi(2);
            dr += (x[5] - w.nu[i][2]).powi(2);
            n += 1;
        }
    }
    (n > 0).then(|| {
        let n = n as f64;
        HeldOut {
            duration_s: duration,
            window_s: HELD_OUT_WINDOW_S,
            rms_position_m: (dp / n).sqrt(),
            rms_heading_deg: (dh / n).sqrt().to_degrees(),
            rms_velocity_m_s: (dv / n).sqrt(),
            rms_yaw_rate_deg_s: (dr / n).sqrt().to_degrees(),
        }
    })
}

fn reports(est: &Estimate, cfg: &FitConfig) -> Vec<ParamReport> {
    active(cfg)
        .into_iter()
        .map(|i| {
            let p = Param::ALL[i];
            ParamReport::new(p, est.get(p), est.std(p))
        })
        .collect()
}

/// The LQR and the predictor accept `v`: the controller builds and a step from 3 m off and
/// 30 deg off gives a finite command.
pub fn check_controller(v: &VesselParams) -> Result<(), IdentifyError> {
    v.validate("vessel")
        .map_err(|e| IdentifyError::Rejected(e.to_string()))?;
    let base = crate::companion::CompanionConfig::shipped()
        .map(|c| c.controller)
        .unwrap_or_else(|_| ControllerConfig::paper());
    let cfg = ControllerConfig { vessel: *v, ..base };
    let mut dp = DpController::new(&cfg).map_err(|e| IdentifyError::Rejected(e.to_string()))?;
    let x = relative_state(
        &Pose::new(3.0, -2.0, 0.5),
        &Vector3::zeros(),
        &Pose::new(0.0, 0.0, 0.0),
    );
    let step = dp.step(&x);
    if !step.tau.iter().all(|t| t.is_finite()) || step.fallback.is_some() {
        return Err(IdentifyError::Rejected(format!(
            "the controller's first step with this model is unusable ({:?})",
            step.fallback
        )));
    }
    Ok(())
}

/// The fit's configuration from the options.
fn fit_config(opts: &IdentifyOptions) -> FitConfig {
    FitConfig {
        masses: opts.masses,
        coriolis: opts.coriolis,
        fit_force: opts.fit_force,
        window_s: opts.window_s,
        ..FitConfig::default()
    }
}

pub fn run(log: &DriveLog, opts: &IdentifyOptions) -> Result<Identified, IdentifyError> {
    if !(opts.rate_hz.is_finite() && (1.0..=100.0).contains(&opts.rate_hz)) {
        return Err(IdentifyError::Rejected(format!(
            "rate_hz {} is outside 1..100",
            opts.rate_hz
        )));
    }
    // The velocity's age, given, or else chosen by how well the fit predicts the held-out
    // position and heading (measured quantities that it does not change): none, or the one
    // the log's holding of each value implies (a log at the fix rate cannot tell its phase).
    let lags = match opts.velocity_lag_s {
        Some(l) => vec![l],
        None => {
            let age = prepare::log_velocity_age(log, MIN_RUN_S);
            if age > 1e-3 {
                vec![0.0, age]
            } else {
                vec![0.0]
            }
        }
    };
    let track = |id: &Identified| {
        id.report
            .held_out
            .map(|h| h.rms_position_m + h.rms_heading_deg.to_radians() * 3.0)
            .unwrap_or(f64::INFINITY)
    };
    let mut best: Option<Identified> = None;
    for &lag in &lags {
        let id = run_with_timing(log, opts, lag, COMMAND_LEAD)?;
        if best.as_ref().is_none_or(|b| track(&id) < track(b)) {
            best = Some(id);
        }
    }
    best.ok_or_else(|| IdentifyError::Rejected("no estimate".into()))
}

fn run_with_timing(
    log: &DriveLog,
    opts: &IdentifyOptions,
    velocity_lag_s: f64,
    command_lead: f64,
) -> Result<Identified, IdentifyError> {
    let segs = prepare::segments(
        log,
        opts.rate_hz,
        &opts.actuator,
        MIN_RUN_S,
        velocity_lag_s,
        command_lead,
    );
    if segs.is_empty() {
        return Err(LogError::Missing(format!(
            "stretch of {MIN_RUN_S} s or more with position, heading and thruster PWM"
        ))
        .into());
    }
    let missing = missing_excitation(&segs);
    if !missing.is_empty() {
        return Err(IdentifyError::NotExcited(format!(
            "no {}",
            missing.join("; no ")
        )));
    }
    let total_s: f64 = segs.iter().map(Series::duration).sum();
    let (fit, held) = split(segs, opts.holdout_fraction);
    let cfg = fit_config(opts);
    // Two equation-error estimates: the differential form differentiates the velocities
    // (through a 2 s smoothing), the integral form's 1 s windows take the noise of their end
    // points. Neither predicts better on every drive; the held-out part judges. Each is least
    // squares or, where the test says least squares is biased, instrumental variables (as two
    // more candidates for the held-out part, it chose them for tests/identify_sitl.rs's hull 1
    // with a23 0.074 off against 0.002).
    let score = |h: &Option<HeldOut>| {
        h.map(|h| h.rms_velocity_m_s + h.rms_yaw_rate_deg_s.to_radians() * 3.0)
            .unwrap_or(f64::INFINITY)
    };
    let mut candidates = Vec::new();
    let mut first_err = None;
    let cfg_iv = FitConfig {
        iv_passes: IV_PASSES,
        ..cfg
    };
    for (name, est) in [
        (
            "equation error (differential)",
            least_squares_or_iv(equation_error(&fit, &cfg_iv)),
        ),
        (
            "equation error (integral)",
            least_squares_or_iv(integral_equation_error(&fit, &cfg_iv)),
        ),
    ] {
        match est {
            Ok(e) => {
                let ho = held_out(&held, &e, &cfg);
                tracing::debug!(name, score = score(&ho), "equation-error candidate");
                candidates.push((name, e, ho));
            }
            Err(e) => first_err = first_err.or(Some(e)),
        }
    }
    let Some(ie_best) = (0..candidates.len())
        .min_by(|&a, &b| score(&candidates[a].2).total_cmp(&score(&candidates[b].2)))
    else {
        return Err(first_err
            .map(IdentifyError::from)
            .unwrap_or_else(|| IdentifyError::Rejected("no estimate".into())));
    };
    let (ee_name, ee, ho_ee) = candidates.swap_remove(ie_best);
    let oe = output_error(&fit, &cfg, &ee)?;
    // The output error (simulated velocities and positions, each window's start state
    // fitted; the noise is in its outputs only, not in its regressors as in the equation
    // error) is kept unless it predicts the
    // held-out part clearly worse than the equation error, which is how a wrong minimum shows
    // (measured: 2.2 times the score on one drive of 40). The held-out score cannot rank them
    // otherwise: it is mostly the measurement noise, and two estimates 1 % apart in it were
    // 9 % and 117 % off a22 (examples/identify_sweep.rs).
    let ho_oe = held_out(&held, &oe, &cfg);
    let (best, ho, chosen) = if score(&ho_oe) <= OE_MARGIN * score(&ho_ee) {
        (&oe, ho_oe, "output error")
    } else {
        (&ee, ho_ee, ee_name)
    };
    let params = reports(best, &cfg);
    let mut warnings: Vec<String> = params
        .iter()
        .filter(|p| !p.excited)
        .map(|p| {
            format!(
                "{} = {:.4} +- {:.4} is not determined well by this drive",
                p.name, p.value, p.std
            )
        })
        .collect();
    let vessel = best.vessel(&cfg);
    for (name, a) in [
        ("a11", vessel.a11),
        ("a22", vessel.a22),
        ("a33", vessel.a33),
    ] {
        if a >= 0.0 {
            warnings.push(format!(
                "{name} = {a:.4} is not damping (should be negative)"
            ));
        }
    }
    check_controller(&vessel)?;
    let report = FitReport {
        params,
        equation_error: reports(&ee, &cfg),
        output_error: reports(&oe, &cfg),
        chosen,
        held_out: ho,
        warnings,
        fit_s: fit.iter().map(Series::duration).sum(),
        total_s,
        iterations: oe.iterations,
        velocity_lag_s,
        command_lead,
    };
    Ok(Identified {
        vessel,
        force_en: best.force(),
        report,
        actuator: opts.actuator,
    })
}

/// The held-out part of `log` window by window: the measured series and the model `id`
/// simulated over it (for the plots).
pub fn held_out_windows(
    log: &DriveLog,
    opts: &IdentifyOptions,
    id: &Identified,
) -> Vec<(Series, WindowSim)> {
    let segs = prepare::segments(
        log,
        opts.rate_hz,
        &opts.actuator,
        MIN_RUN_S,
        id.report.velocity_lag_s,
        id.report.command_lead,
    );
    let (_, held) = split(segs, opts.holdout_fraction);
    let theta = theta_of(&id.vessel, id.force_en);
    let cfg = fit_config(opts);
    window_sims(&held, &theta, &cfg)
}
