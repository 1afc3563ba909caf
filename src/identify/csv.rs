//! holdfast's flight-log CSV (`companion::flightlog`, written while holding): pose, body
//! velocities and the PWM holdfast wanted at the thruster (before the MANUAL chain's
//! inversion, which makes it the servo PWM).

use std::collections::BTreeMap;

use holdfast_core::model::frames::{body_velocity_to_ned, psi_to_yaw_ned};
use nalgebra::Vector3;

use super::log::{DriveLog, DriveSample, LogError, LogKind};
use crate::companion::flightlog::HEADER;

/// The columns the reader needs.
const NEEDED: [&str; 9] = [
    "t_s",
    "x_east",
    "y_north",
    "psi",
    "u",
    "v",
    "r",
    "pwm_steering",
    "pwm_throttle",
];

/// Whether `bytes` start with a header line naming the flight log's columns.
pub fn looks_like(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(4096)];
    let Ok(text) =
        std::str::from_utf8(head).or_else(|e| std::str::from_utf8(&head[..e.valid_up_to()]))
    else {
        return false;
    };
    let first = text.lines().next().unwrap_or("");
    let cols: Vec<&str> = first.split(',').map(str::trim).collect();
    first.starts_with("t_s,") && NEEDED.iter().all(|n| cols.contains(n))
}

/// Read a flight-log CSV. The header may have more columns than [`HEADER`] (in any order);
/// a row with a missing or unreadable needed field is an error naming its line, but a last
/// line cut short (the process was killed mid-write) is dropped.
pub fn read(bytes: &[u8]) -> Result<DriveLog, LogError> {
    let corrupt = |offset: usize, reason: String| LogError::Corrupt {
        kind: LogKind::FlightLogCsv,
        offset: offset as u64,
        reason,
    };
    let text = std::str::from_utf8(bytes)
        .map_err(|e| corrupt(e.valid_up_to(), "not UTF-8 text".into()))?;
    let mut lines = text.split_inclusive('\n');
    let header = lines.next().ok_or(LogError::UnknownFormat)?;
    let cols: Vec<&str> = header.trim_end().split(',').map(str::trim).collect();
    let idx: Vec<usize> = NEEDED
        .iter()
        .map(|n| cols.iter().position(|c| c == n))
        .collect::<Option<_>>()
        .ok_or_else(|| LogError::Missing(format!("flight-log columns (want {HEADER})")))?;
    let mut samples: Vec<DriveSample> = Vec::new();
    let mut offset = header.len();
    let mut t0 = None;
    for (n, line) in lines.enumerate() {
        let at = offset;
        offset += line.len();
        let complete = line.ends_with('\n');
        let fields: Vec<&str> = line.trim_end().split(',').collect();
        if line.trim().is_empty() {
            continue;
        }
        let parse = || -> Option<[f64; 9]> {
            let mut v = [0.0; 9];
            for (k, &i) in idx.iter().enumerate() {
                v[k] = fields
                    .get(i)?
                    .trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())?;
            }
            Some(v)
        };
        let Some([t, x, y, psi, u, v, r, st, th]) = parse() else {
            if !complete {
                tracing::warn!("flight log: last line cut short, dropped");
                break;
            }
            return Err(corrupt(
                at,
                format!("line {} has an unreadable field", n + 2),
            ));
        };
        let t0 = *t0.get_or_insert(t);
        let (vn, ve, _) = body_velocity_to_ned(&Vector3::new(u, v, r), psi_to_yaw_ned(psi));
        let s = DriveSample {
            t: t - t0,
            east: x,
            north: y,
            psi,
            yaw_rate: Some(r),
            vel_en: Some((ve, vn)),
            pwm: Some((st, th)),
            pwm_age: 0.0,
        };
        if samples.last().is_none_or(|p| s.t > p.t) {
            samples.push(s);
        }
    }
    if samples.is_empty() {
        return Err(LogError::Missing("flight-log rows".into()));
    }
    Ok(DriveLog {
        kind: LogKind::FlightLogCsv,
        samples,
        params: BTreeMap::new(),
        servo_track: None,
    })
}
