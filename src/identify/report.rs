//! What `holdfast identify` says about a fit: each parameter with its uncertainty and whether
//! the drive excited it, the held-out fit, warnings, and the `[vessel]` section it writes.

use std::fmt::Write as _;

use holdfast_core::ident::Param;

use super::Identified;

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamReport {
    pub name: &'static str,
    pub value: f64,
    /// One standard deviation.
    pub std: f64,
    /// The drive determined it: relative std below 10 % (a11, a22, a33, b_i), std below
    /// 0.01 1/s (a23, a32) or 5 N (the constant force).
    pub excited: bool,
}

impl ParamReport {
    pub fn new(p: Param, value: f64, std: f64) -> Self {
        let excited = match p {
            Param::A23 | Param::A32 => std < 0.01,
            Param::ForceEast | Param::ForceNorth => std < 5.0,
            _ => std < 0.1 * value.abs(),
        };
        ParamReport {
            name: p.name(),
            value,
            std,
            excited,
        }
    }
}

/// The model simulated against the held-out part of the log, window by window (each window
/// starting at the measured state): RMS errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldOut {
    pub duration_s: f64,
    pub window_s: f64,
    pub rms_position_m: f64,
    pub rms_heading_deg: f64,
    /// Of the body velocity `(u, v)` (m/s).
    pub rms_velocity_m_s: f64,
    pub rms_yaw_rate_deg_s: f64,
}

/// Everything about one fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    /// The estimate kept (a11 ... b3, force_east, force_north): of the two below, the output
    /// error unless it predicts the held-out part clearly worse.
    pub params: Vec<ParamReport>,
    /// The equation-error estimate (least squares): of the differential and the integral
    /// form, the one that predicts the held-out part better.
    pub equation_error: Vec<ParamReport>,
    /// The output-error estimate refined from it (Levenberg-Marquardt).
    pub output_error: Vec<ParamReport>,
    /// Which one is kept: "equation error (differential)", "equation error (integral)" or
    /// "output error".
    pub chosen: &'static str,
    /// `None` when nothing was held out.
    pub held_out: Option<HeldOut>,
    pub warnings: Vec<String>,
    /// Seconds of log used for the fit, and in all.
    pub fit_s: f64,
    pub total_s: f64,
    pub iterations: usize,
    /// The age of the log's ground velocity the fit assumed (s).
    pub velocity_lag_s: f64,
    /// How long before its timestamp each logged PWM was taken to act (log intervals).
    pub command_lead: f64,
}

impl FitReport {
    pub fn param(&self, name: &str) -> Option<&ParamReport> {
        self.params.iter().find(|p| p.name == name)
    }

    /// A table for the terminal.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:<12} {:>10} {:>10} {:>12} {:>12}  excited   (kept: {})",
            "parameter", "value", "std", "eq. error", "out. error", self.chosen
        );
        for ((p, e), o) in self
            .params
            .iter()
            .zip(&self.equation_error)
            .zip(&self.output_error)
        {
            let _ = writeln!(
                s,
                "{:<12} {:>10.4} {:>10.4} {:>12.4} {:>12.4}  {}",
                p.name,
                p.value,
                p.std,
                e.value,
                o.value,
                if p.excited { "yes" } else { "NO" }
            );
        }
        match &self.held_out {
            Some(h) => {
                let _ = writeln!(
                    s,
                    "held out {:.0} s ({:.0} s windows): RMS position {:.2} m, heading {:.1} deg, \
                     velocity {:.3} m/s, yaw rate {:.2} deg/s",
                    h.duration_s,
                    h.window_s,
                    h.rms_position_m,
                    h.rms_heading_deg,
                    h.rms_velocity_m_s,
                    h.rms_yaw_rate_deg_s
                );
            }
            None => {
                let _ = writeln!(s, "nothing held out");
            }
        }
        for w in &self.warnings {
            let _ = writeln!(s, "warning: {w}");
        }
        s
    }
}

/// The `[vessel]` section of `id`, values with their standard deviation as comments.
pub fn vessel_toml(id: &Identified) -> String {
    let v = &id.vessel;
    let r = &id.report;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# holdfast identify: {:.0} s of log, {:.0} s fitted; {} kept ({} LM iterations)",
        r.total_s, r.fit_s, r.chosen, r.iterations
    );
    if let Some(h) = &r.held_out {
        let _ = writeln!(
            s,
            "# held out {:.0} s ({:.0} s windows): RMS position {:.2} m, heading {:.1} deg, velocity {:.3} m/s",
            h.duration_s, h.window_s, h.rms_position_m, h.rms_heading_deg, h.rms_velocity_m_s
        );
    }
    for w in &r.warnings {
        let _ = writeln!(s, "# warning: {w}");
    }
    let _ = writeln!(
        s,
        "[vessel]   # a_ij in 1/s, b_i in 1/kg (b3 in 1/(kg m)), m_ii in kg or kg m^2"
    );
    for (name, val) in [
        ("a11", v.a11),
        ("a22", v.a22),
        ("a23", v.a23),
        ("a32", v.a32),
        ("a33", v.a33),
        ("b1", v.b1),
        ("b2", v.b2),
        ("b3", v.b3),
    ] {
        let std = r.param(name).map(|p| p.std).unwrap_or(f64::NAN);
        let _ = writeln!(s, "{name} = {val:.5}   # +- {std:.5}");
    }
    let _ = writeln!(s, "m11 = {:.3}   # given, not fitted", v.m11);
    let _ = writeln!(s, "m22 = {:.3}", v.m22);
    let _ = writeln!(s, "m33 = {:.3}", v.m33);
    let _ = writeln!(s, "coriolis = {}", v.coriolis);
    let a = &id.actuator;
    let _ = writeln!(
        s,
        "# The fit assumed this [actuator] (tau is only defined through it; keep it in holdfast.toml):\n\
         # pwm_min = {}, pwm_trim = {}, pwm_max = {}, throttle_deadband_pwm = {},\n\
         # thrust_forward_max = {}, thrust_reverse_max = {}, thrust_time_constant = {},\n\
         # azimuth_max_deg = {}, azimuth_rate_deg_s = {}",
        a.pwm_min,
        a.pwm_trim,
        a.pwm_max,
        a.throttle_deadband_pwm,
        a.thrust_forward_max,
        a.thrust_reverse_max,
        a.thrust_time_constant,
        a.azimuth_max_deg,
        a.azimuth_rate_deg_s
    );
    let _ = writeln!(
        s,
        "# Constant force during the drive (wind, current; not written as [disturbance]): \
         east {:.1} N, north {:.1} N",
        id.force_en.0, id.force_en.1
    );
    s
}
