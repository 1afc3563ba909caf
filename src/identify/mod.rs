//! `holdfast identify`: the vessel model of eq (7-8) fitted from a log of the boat being driven
//! (issue 12). Every log format is read into one [`log::DriveLog`]; the fit works on that.
//!
//! - [`read_log`] detects the format from the content: `.tlog` ([`tlog`]), DataFlash `.bin`
//!   ([`dataflash`]) or holdfast's flight-log CSV ([`csv`]).
//! - [`identify`] turns the log into a uniform series ([`prepare`]), refuses a log without
//!   excitation, fits on all but the last `holdout_fraction` (`holdfast_core::ident`: equation
//!   error, then output error), judges the fit on the held-out part and checks that the LQR
//!   and the predictor accept the model.

pub mod cli;
pub mod csv;
pub mod dataflash;
mod fit;
pub mod log;
mod overrides;
#[cfg(feature = "sim")]
pub mod plots;
pub mod prepare;
pub mod report;
pub mod run;
pub mod tlog;

use std::path::Path;

use holdfast_core::actuator::ActuatorParams;
use holdfast_core::ident::{theta_of, with_theta, FitError, Param};
use holdfast_core::model::vessel::VesselParams;
use thiserror::Error;

pub use fit::{check_controller, held_out_windows, missing_excitation, rms};
pub use report::{FitReport, HeldOut, ParamReport};

use log::{DriveLog, LogError};

/// Read a log of any supported format, detected from its content.
pub fn read_log(path: &Path) -> Result<DriveLog, LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse_log(&bytes)
}

/// [`read_log`] on bytes already read.
pub fn parse_log(bytes: &[u8]) -> Result<DriveLog, LogError> {
    if dataflash_magic(bytes) {
        dataflash::read(bytes)
    } else if tlog::looks_like(bytes) {
        tlog::read(bytes)
    } else if csv::looks_like(bytes) {
        csv::read(bytes)
    } else {
        Err(LogError::UnknownFormat)
    }
}

/// A DataFlash log starts with a record header.
fn dataflash_magic(bytes: &[u8]) -> bool {
    bytes.len() >= 3 && bytes[..2] == holdfast_mav::dataflash::HEAD
}

/// How to fit.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyOptions {
    /// The thruster model that turns PWM into `tau` (with its lag and azimuth rate).
    pub actuator: ActuatorParams,
    /// `m11, m22, m33`: kept from the configuration, not fitted (they only scale the
    /// Coriolis terms and external forces).
    pub masses: (f64, f64, f64),
    /// The last part of the log kept out of the fit and used to judge it.
    pub holdout_fraction: f64,
    /// Output-error window (s). The fit's windows are cut shorter where the hull is unstable
    /// (`ident::output`), so a stable hull's sway gets long ones. Within 10 % and 0.02 over
    /// the guided drives of examples/identify_sweep.rs (four hulls, one drive per seed),
    /// seeds 1-20: 57 of 80 with 16 s, 60 with 32 s (its held-out judge also at 32 s), 70
    /// with 48 s, 70 with 64 s, 67 with 96 s (heavy hull 7, 5, 14, 14, 12 of 20); seeds
    /// 21-40, not used to choose: 58, 69 and 71 of 80 with 16, 48 and 64 s. Shorter windows bias the heavy hull's sway (`a22` off
    /// by -7.6 % on average with 16 s, -6.1 % with 32 s, -1.7 % with 64 s; seeds 1-20), once
    /// the output error weights the yaw rate by its noise. (Before that re-weighting: 63 of
    /// 80 with 16 s, heavy hull 8; seeds 21-40: 62, heavy hull 4.) Measured with the exact
    /// variable-projection Jacobian; with Kaufman's (`ident::output`, 2x faster) 64 s gives
    /// 71 and 74 of 80 (heavy hull 13 and 15), and with the samples after a command change
    /// weighted apart (`ident::weights`) and the guided run's log carrying the servo PWM its
    /// override ends as, 80 and 78 of 80 (heavy hull 20 and 20). Those two were not measured
    /// with other windows.
    pub window_s: f64,
    /// Grid the log is resampled to (Hz).
    pub rate_hz: f64,
    /// Fit a constant external force (wind, current).
    pub fit_force: bool,
    /// Include the Coriolis terms of eq (7).
    pub coriolis: bool,
    /// How late the log's ground velocity is (s): a GPS velocity held for its fix period
    /// (5 Hz) and sampled at 10 Hz is on average 0.05 s old. `None`: estimated from how long
    /// the log holds each velocity.
    pub velocity_lag_s: Option<f64>,
}

impl Default for IdentifyOptions {
    /// The shipped `config/holdfast.toml`'s actuator and masses.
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
            window_s: 64.0,
            rate_hz: 10.0,
            fit_force: true,
            coriolis: v.coriolis,
            velocity_lag_s: None,
        }
    }
}

/// The identified model and how good it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Identified {
    pub vessel: VesselParams,
    /// The constant external force seen during the drive (east, north; N).
    pub force_en: (f64, f64),
    pub report: FitReport,
    /// The actuator the fit assumed.
    pub actuator: ActuatorParams,
}

/// The equation-error estimate (the form the held-out part chose) and the output-error
/// estimate refined from it, each as the vessel with the fit's masses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidates {
    pub equation_error: VesselParams,
    pub output_error: VesselParams,
}

/// Why no model came out.
#[derive(Debug, Error)]
pub enum IdentifyError {
    #[error(transparent)]
    Log(#[from] LogError),
    #[error("the drive did not excite the boat: {0}")]
    NotExcited(String),
    #[error("the fit failed")]
    Fit(#[from] FitError),
    #[error("the identified model is not usable: {0}")]
    Rejected(String),
}

/// Fit the model of eq (7-8) to `log`.
pub fn identify(log: &DriveLog, opts: &IdentifyOptions) -> Result<Identified, IdentifyError> {
    fit::run(log, opts)
}

impl Identified {
    /// The `[vessel]` section `holdfast run` loads, each value with its uncertainty, and the
    /// actuator the fit assumed as comments.
    pub fn vessel_toml(&self) -> String {
        report::vessel_toml(self)
    }

    /// The two estimates the report compares (`vessel` is one of them), each with the fit's
    /// masses.
    pub fn candidates(&self) -> Candidates {
        let of = |params: &[ParamReport]| {
            let mut theta = theta_of(&self.vessel, self.force_en);
            for p in params {
                if let Some(q) = Param::ALL.iter().find(|q| q.name() == p.name) {
                    theta[q.index()] = p.value;
                }
            }
            with_theta(&self.vessel, &theta)
        };
        Candidates {
            equation_error: of(&self.report.equation_error),
            output_error: of(&self.report.output_error),
        }
    }
}
