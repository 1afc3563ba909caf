//! One time series for every log format: what a drive recorded, in the paper's frame.
//!
//! Readers (`.tlog`, DataFlash `.bin`, holdfast's flight-log CSV, a live recording) produce a
//! [`DriveLog`]; nothing downstream knows which format it came from.

use std::collections::BTreeMap;

use thiserror::Error;

/// Where a [`DriveLog`] came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogKind {
    /// MAVLink telemetry log: a big-endian u64 microsecond timestamp before each frame.
    Tlog,
    /// ArduPilot DataFlash log (FMT-described binary records).
    Dataflash,
    /// holdfast's own flight-log CSV.
    FlightLogCsv,
    /// Recorded live by `holdfast identify --run`.
    Live,
}

/// One sample of a drive. Position is in a local frame fixed at the log's first fix (X east,
/// Y north, metres); `psi` in the paper's convention (from east, counter-clockwise, rad).
/// Samples are in time order; a field a log lacks at that instant is `None`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveSample {
    /// Seconds since the log's first sample (autopilot time where the log has it).
    pub t: f64,
    pub east: f64,
    pub north: f64,
    pub psi: f64,
    /// Yaw rate, paper convention (counter-clockwise positive), rad/s.
    pub yaw_rate: Option<f64>,
    /// Ground velocity (east, north), m/s.
    pub vel_en: Option<(f64, f64)>,
    /// (steering, throttle) PWM at the thruster: the autopilot's servo outputs where the log
    /// has them, else the RC inputs of MANUAL mapped through the autopilot's output chain.
    pub pwm: Option<(f64, f64)>,
    /// How long before `t` the log reported `pwm` (s): the servo outputs are a stream of their
    /// own, sampled at other instants than the position (0 where they are of `t` itself).
    pub pwm_age: f64,
}

/// A drive: samples plus the autopilot parameters the log carried (PARM records, PARAM_VALUE).
#[derive(Debug, Clone, PartialEq)]
pub struct DriveLog {
    pub kind: LogKind,
    pub samples: Vec<DriveSample>,
    /// Autopilot parameters by name (e.g. `SERVO1_MIN`, `MOT_THR_MAX`) as the log recorded them.
    pub params: BTreeMap<String, f64>,
    /// The servo PWM between the samples' reports, where the log lets it be reconstructed
    /// (a tlog's recorded overrides, `super::overrides`); the samples' `pwm` elsewhere.
    pub servo_track: Option<ServoTrack>,
}

/// The (steering, throttle) servo PWM as a function of time (the samples' `t`): each point's
/// value holds until the next; `None` where it is not known.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ServoTrack {
    pub points: Vec<(f64, Option<(f64, f64)>)>,
}

impl ServoTrack {
    /// The PWM in force at `t`, if known.
    pub fn at(&self, t: f64) -> Option<(f64, f64)> {
        let k = self.points.partition_point(|(tp, _)| *tp <= t);
        self.points.get(k.checked_sub(1)?)?.1
    }
}

/// Why a log could not be read.
#[derive(Debug, Error)]
pub enum LogError {
    #[error("cannot read {path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("not a log holdfast can read (tried .tlog, DataFlash .bin and the flight-log CSV)")]
    UnknownFormat,
    #[error("{kind:?} log is corrupt at byte {offset}: {reason}")]
    Corrupt {
        kind: LogKind,
        offset: u64,
        reason: String,
    },
    #[error("the log has no {0}")]
    Missing(String),
}
