//! A stand-in for the `ident` helper's fit (issue 12), with the same call shape
//! (`identify(&DriveLog, &IdentifyOptions) -> Result<Identified, IdentifyError>`,
//! `Identified::vessel_toml()`), so that `identify --run` can be built and tested before the
//! real fit lands. Equation error in integral form: over 1 s windows the change of `u`, `v`,
//! `r` against the integrals of eq (7-8)'s regressors, with the PWM taken through the actuator
//! model and its lag and slew (the SITL's `[actuator]`). To be replaced by `identify::fit`.

use holdfast_core::actuator::ActuatorParams;
use holdfast_core::model::vessel::VesselParams;
use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use super::log::DriveLog;

/// What the fit is told besides the log (the fields of the real `IdentifyOptions`; the
/// stand-in uses `actuator`, `masses` and `coriolis`).
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyOptions {
    pub actuator: ActuatorParams,
    pub masses: (f64, f64, f64),
    pub holdout_fraction: f64,
    pub window_s: f64,
    pub rate_hz: f64,
    pub fit_force: bool,
    pub coriolis: bool,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        let shipped = crate::companion::CompanionConfig::shipped();
        let (actuator, v) = match shipped {
            Ok(c) => (c.actuator, c.controller.vessel),
            Err(_) => (ActuatorParams::default(), VesselParams::paper()),
        };
        IdentifyOptions {
            actuator,
            masses: (v.m11, v.m22, v.m33),
            holdout_fraction: 0.2,
            window_s: 20.0,
            rate_hz: 10.0,
            fit_force: true,
            coriolis: v.coriolis,
        }
    }
}

/// The stand-in's report: the samples used.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    pub samples: usize,
}

impl FitReport {
    pub fn table(&self) -> String {
        format!(
            "fitted on {} samples (stand-in fit, no uncertainties)\n",
            self.samples
        )
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Identified {
    pub vessel: VesselParams,
    pub report: FitReport,
}

#[derive(Debug, Error)]
pub enum IdentifyError {
    #[error("the drive did not excite the boat: {0}")]
    NotExcited(String),
}

impl Identified {
    /// A `[vessel]` section `holdfast run` loads.
    pub fn vessel_toml(&self) -> String {
        let v = &self.vessel;
        format!(
            "[vessel]\na11 = {:.5}\na22 = {:.5}\na23 = {:.5}\na32 = {:.5}\na33 = {:.5}\n\
             b1 = {:.5}\nb2 = {:.5}\nb3 = {:.5}\nm11 = {}\nm22 = {}\nm33 = {}\ncoriolis = {}\n",
            v.a11, v.a22, v.a23, v.a32, v.a33, v.b1, v.b2, v.b3, v.m11, v.m22, v.m33, v.coriolis
        )
    }
}

/// Samples per integration window.
const WINDOW: usize = 10;

struct Row {
    t: f64,
    nu: [f64; 3],
    tau: [f64; 2],
}

fn rows(log: &DriveLog, a: &ActuatorParams) -> Vec<Row> {
    let mut out: Vec<Row> = Vec::new();
    let (mut thrust, mut delta) = (0.0, 0.0);
    let rate = a.azimuth_rate_deg_s.to_radians();
    for s in &log.samples {
        let (Some((st, th)), Some((ve, vn)), Some(r)) = (s.pwm, s.vel_en, s.yaw_rate) else {
            continue;
        };

        let dt = out.last().map_or(0.0, |p| s.t - p.t);
        let (t_cmd, d_cmd) = (a.throttle_pwm_to_thrust(th), a.steering_pwm_to_azimuth(st));
        if a.thrust_time_constant > 0.0 {
            thrust += (t_cmd - thrust) * (1.0 - (-dt / a.thrust_time_constant).exp());
        } else {
            thrust = t_cmd;
        }
        delta += (d_cmd - delta).clamp(-rate * dt, rate * dt);
        let (c, sn) = (s.psi.cos(), s.psi.sin());
        out.push(Row {
            t: s.t,
            nu: [ve * c + vn * sn, -ve * sn + vn * c, r],
            tau: [thrust * delta.cos(), thrust * delta.sin()],
        });
    }
    out
}

fn solve(
    a: Vec<[f64; 3]>,
    b: Vec<f64>,
    n: usize,
    what: &'static str,
) -> Result<Vec<f64>, IdentifyError> {
    let m = DMatrix::from_fn(a.len(), n, |i, j| a[i][j]);
    let y = DVector::from_vec(b);
    let svd = m.svd(true, true);
    if svd.singular_values.min() < 1e-9 * svd.singular_values.max().max(1e-300) {
        return Err(IdentifyError::NotExcited(what.into()));
    }
    let x = svd
        .solve(&y, 1e-12)
        .map_err(|_| IdentifyError::NotExcited(what.into()))?;
    Ok(x.iter().copied().collect())
}

pub fn identify(log: &DriveLog, opts: &IdentifyOptions) -> Result<Identified, IdentifyError> {
    let rows = rows(log, &opts.actuator);
    if rows.len() < 20 * WINDOW {
        return Err(IdentifyError::NotExcited(format!(
            "{} driven samples",
            rows.len()
        )));
    }
    let (m11, m22, m33) = opts.masses;
    let p = &VesselParams {
        m11,
        m22,
        m33,
        coriolis: opts.coriolis,
        ..VesselParams::paper()
    };
    let k = if p.coriolis { 1.0 } else { 0.0 };
    let (mut au, mut bu, mut av, mut bv, mut ar, mut br) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    let mut i = 0;
    while i + WINDOW < rows.len() {
        let w = &rows[i..=i + WINDOW];
        if w.windows(2).any(|p| p[1].t - p[0].t > 0.5) {
            i += WINDOW / 2;
            continue;
        }
        let int = |f: &dyn Fn(&Row) -> f64| {
            w.windows(2)
                .map(|p| 0.5 * (f(&p[0]) + f(&p[1])) * (p[1].t - p[0].t))
                .sum::<f64>()
        };
        let d = |j: usize| w[WINDOW].nu[j] - w[0].nu[j];
        let (iu, iv, ir) = (int(&|r| r.nu[0]), int(&|r| r.nu[1]), int(&|r| r.nu[2]));
        let (ivr, iur, iuv) = (
            int(&|r| r.nu[1] * r.nu[2]),
            int(&|r| r.nu[0] * r.nu[2]),
            int(&|r| r.nu[0] * r.nu[1]),
        );
        let (itx, ity) = (int(&|r| r.tau[0]), int(&|r| r.tau[1]));
        au.push([iu, itx, 0.0]);
        bu.push(d(0) - k * p.m22 / p.m11 * ivr);
        av.push([iv, ir, ity]);
        bv.push(d(1) + k * p.m11 / p.m22 * iur);
        ar.push([iv, ir, ity]);
        br.push(d(2) - k * (p.m11 - p.m22) / p.m33 * iuv);
        i += WINDOW / 2;
    }
    let s = solve(au, bu, 2, "surge (a11, b1)")?;
    let v = solve(av, bv, 3, "sway (a22, a23, b2)")?;
    let r = solve(ar, br, 3, "yaw (a32, a33, b3)")?;
    Ok(Identified {
        vessel: VesselParams {
            a11: s[0],
            b1: s[1],
            a22: v[0],
            a23: v[1],
            b2: v[2],
            a32: r[0],
            a33: r[1],
            b3: r[2],
            ..*p
        },
        report: FitReport {
            samples: rows.len(),
        },
    })
}
