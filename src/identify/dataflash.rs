//! ArduPilot DataFlash logs (`.bin`, from the autopilot's SD card or its SITL) into a
//! [`DriveLog`].
//!
//! The format is self-describing: every record is `0xA3 0x95 <type>` then packed little-endian
//! fields, and FMT records (type 128, `log_Format` in `libraries/AP_Logger/LogStructure.h`)
//! give each type's name, length, field types and labels. Values are decoded as pymavlink's
//! DFReader does: `c C e E` are hundredths, `L` is degrees times 1e7.
//!
//! What is used (Rover's names; AP_AHRS, AP_GPS, AP_NavEKF3, AP_InertialSensor LogStructure.h):
//! ATT (`Yaw`, the time base), POS (`Lat`, `Lng`: the EKF's position) or else GPS with a 3D fix,
//! XKF1 core 0 (`VN`, `VE`; NKF1 of EKF2 in older logs) or else GPS (`Spd`, `GCrs`) for the
//! velocity, IMU 0 (`GyrZ`) for the yaw rate, RCOU (`C1` steering, `C3` throttle as Rover's
//! SERVO1/SERVO3) for the PWM and PARM for the parameters (the last value of each). Positions and velocities are interpolated
//! linearly to each ATT time (not across a gap of more than [`MAX_GAP_S`]), the PWM is the last
//! RCOU at or before it.
//!
//! Damage: a file ending inside a record (a power cut while logging) is read up to its last
//! whole record. Bytes that are not records (a bad sector) are skipped up to the next record
//! header, as DFReader does, while they are at most 1 % of the file; beyond that, or for an
//! FMT record that cannot describe a record, [`LogError::Corrupt`] says where.

use std::collections::BTreeMap;

use holdfast_core::model::frames::{yaw_ned_to_psi, GeoPoint, LocalFrame};
use holdfast_mav::dataflash::{field_size, FMT_LEN, FMT_TYPE, HEAD};

use super::log::{DriveLog, DriveSample, LogError, LogKind};

/// Longest gap (s) between two samples that is still interpolated across.
pub const MAX_GAP_S: f64 = 2.0;

/// Whether `bytes` starts like a DataFlash log: the FMT record describing FMT itself.
pub fn looks_like(bytes: &[u8]) -> bool {
    bytes.len() >= 5 && bytes[..3] == [HEAD[0], HEAD[1], FMT_TYPE] && bytes[4] as usize == FMT_LEN
}

/// One message type, from its FMT record.
#[derive(Debug, Clone)]
struct Format {
    name: String,
    len: usize,
    /// (label, format character, offset in the record).
    fields: Vec<(String, u8, usize)>,
}

fn cstr(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

fn corrupt(offset: usize, reason: impl Into<String>) -> LogError {
    LogError::Corrupt {
        kind: LogKind::Dataflash,
        offset: offset as u64,
        reason: reason.into(),
    }
}

/// Parse the body of an FMT record (after the 3 header bytes) at `offset`.
fn parse_fmt(body: &[u8], offset: usize) -> Result<(u8, Format), LogError> {
    let (ty, len) = (body[0], body[1] as usize);
    let name = cstr(&body[2..6]);
    let format = cstr(&body[6..22]);
    let labels = cstr(&body[22..86]);
    let labels: Vec<&str> = labels.split(',').collect();
    if labels.len() != format.len() {
        return Err(corrupt(
            offset,
            format!(
                "FMT of {name}: {} fields, {} labels",
                format.len(),
                labels.len()
            ),
        ));
    }
    let mut fields = Vec::with_capacity(format.len());
    let mut at = 3;
    for (c, label) in format.bytes().zip(labels) {
        let size = field_size(c).ok_or_else(|| {
            corrupt(
                offset,
                format!("FMT of {name}: unknown field type {:?}", c as char),
            )
        })?;
        fields.push((label.to_string(), c, at));
        at += size;
    }
    if at != len {
        return Err(corrupt(
            offset,
            format!("FMT of {name}: length {len}, fields add up to {at}"),
        ));
    }
    Ok((ty, Format { name, len, fields }))
}

/// One record: its format and its bytes (header included).
struct Record<'a> {
    fmt: &'a Format,
    bytes: &'a [u8],
}

impl Record<'_> {
    /// A numeric field by label, scaled as DFReader does; `None` if absent or not finite.
    fn get(&self, label: &str) -> Option<f64> {
        let &(_, c, at) = self.fmt.fields.iter().find(|f| f.0 == label)?;
        let b = &self.bytes[at..at + field_size(c)?];
        let a2 = || [b[0], b[1]];
        let a4 = || [b[0], b[1], b[2], b[3]];
        let a8 = || [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
        let v = match c {
            b'b' => b[0] as i8 as f64,
            b'B' | b'M' => b[0] as f64,
            b'h' => i16::from_le_bytes(a2()) as f64,
            b'H' => u16::from_le_bytes(a2()) as f64,
            b'c' => i16::from_le_bytes(a2()) as f64 * 0.01,
            b'C' => u16::from_le_bytes(a2()) as f64 * 0.01,
            b'i' => i32::from_le_bytes(a4()) as f64,
            b'I' => u32::from_le_bytes(a4()) as f64,
            b'e' => i32::from_le_bytes(a4()) as f64 * 0.01,
            b'E' => u32::from_le_bytes(a4()) as f64 * 0.01,
            b'L' => i32::from_le_bytes(a4()) as f64 * 1e-7,
            b'f' => f32::from_le_bytes(a4()) as f64,
            b'd' => f64::from_le_bytes(a8()),
            b'q' => i64::from_le_bytes(a8()) as f64,
            b'Q' => u64::from_le_bytes(a8()) as f64,
            _ => return None,
        };
        v.is_finite().then_some(v)
    }

    fn text(&self, label: &str) -> Option<String> {
        let &(_, c, at) = self.fmt.fields.iter().find(|f| f.0 == label)?;
        let size = field_size(c).filter(|_| matches!(c, b'n' | b'N' | b'Z'))?;
        Some(cstr(&self.bytes[at..at + size]))
    }

    fn time_us(&self) -> Option<u64> {
        self.get("TimeUS").map(|t| t as u64)
    }
}

/// Walk every record of `bytes` in file order.
fn for_each_record(bytes: &[u8], mut f: impl FnMut(&Record)) -> Result<(), LogError> {
    let mut formats: BTreeMap<u8, Format> = BTreeMap::new();
    let (mut i, mut skipped, mut first_bad) = (0usize, 0usize, None);
    let known = |formats: &BTreeMap<u8, Format>, j: usize| {
        bytes
            .get(j..j + 3)
            .is_some_and(|h| h[..2] == HEAD && (h[2] == FMT_TYPE || formats.contains_key(&h[2])))
    };
    while i + 3 <= bytes.len() {
        if !known(&formats, i) {
            first_bad.get_or_insert(i);
            let next = (i + 1..bytes.len()).find(|&j| known(&formats, j));
            skipped += next.unwrap_or(bytes.len()) - i;
            match next {
                Some(j) => i = j,
                None => break,
            }
            continue;
        }
        let ty = bytes[i + 2];
        let len = if ty == FMT_TYPE {
            FMT_LEN
        } else {
            formats[&ty].len
        };
        let Some(rec) = bytes.get(i..i + len) else {
            tracing::debug!(offset = i, "DataFlash log ends inside a record");
            break;
        };
        if ty == FMT_TYPE {
            let (t, fmt) = parse_fmt(&rec[3..], i)?;
            if t == FMT_TYPE && fmt.len != FMT_LEN {
                return Err(corrupt(i, "FMT redefines FMT"));
            }
            formats.insert(t, fmt);
        } else {
            f(&Record {
                fmt: &formats[&ty],
                bytes: rec,
            });
        }
        i += len;
    }
    if skipped * 100 > bytes.len() {
        return Err(corrupt(
            first_bad.unwrap_or(0),
            format!(
                "{skipped} of {} bytes are not DataFlash records",
                bytes.len()
            ),
        ));
    }
    if skipped > 0 {
        tracing::warn!(skipped, first = ?first_bad, "DataFlash log: skipped bytes that are not records");
    }
    Ok(())
}

/// A time series: (time in µs, values), sorted by time.
type Series<const N: usize> = Vec<(u64, [f64; N])>;

/// Linear interpolation at `t`, `None` outside the series or across a gap over [`MAX_GAP_S`].
fn interp<const N: usize>(s: &Series<N>, t: u64) -> Option<[f64; N]> {
    let k = s.partition_point(|(ts, _)| *ts <= t);
    if k == 0 {
        return None;
    }
    let (t0, a) = s[k - 1];
    if t0 == t {
        return Some(a);
    }
    let (t1, b) = *s.get(k)?;
    if (t1 - t0) as f64 * 1e-6 > MAX_GAP_S {
        return None;
    }
    let w = (t - t0) as f64 / (t1 - t0) as f64;
    Some(std::array::from_fn(|i| a[i] + w * (b[i] - a[i])))
}

/// The last value of `s` at or before `t` and its age there (s), if not older than
/// [`MAX_GAP_S`].
fn hold<const N: usize>(s: &Series<N>, t: u64) -> Option<([f64; N], f64)> {
    let k = s.partition_point(|(ts, _)| *ts <= t);
    let (t0, a) = *s.get(k.checked_sub(1)?)?;
    let age = (t - t0) as f64 * 1e-6;
    (age <= MAX_GAP_S).then_some((a, age))
}

#[derive(Default)]
struct Collected {
    att: Series<1>,
    pos: Series<2>,
    gps_pos: Series<2>,
    xkf_vel: Series<2>,
    nkf_vel: Series<2>,
    gps_vel: Series<2>,
    gyro: Series<1>,
    rcou: Series<2>,
    params: BTreeMap<String, f64>,
}

impl Collected {
    fn take(&mut self, r: &Record) {
        let Some(t) = r.time_us() else { return };
        let g = |l: &str| r.get(l);
        match r.fmt.name.as_str() {
            "ATT" => {
                if let Some(y) = g("Yaw") {
                    self.att.push((t, [y]));
                }
            }
            "POS" => {
                if let (Some(lat), Some(lng)) = (g("Lat"), g("Lng")) {
                    self.pos.push((t, [lat, lng]));
                }
            }
            "GPS" => {
                let fix = g("Status").is_some_and(|s| s >= 3.0) && g("I").unwrap_or(0.0) == 0.0;
                if let (true, Some(lat), Some(lng)) = (fix, g("Lat"), g("Lng")) {
                    self.gps_pos.push((t, [lat, lng]));
                    if let (Some(spd), Some(crs)) = (g("Spd"), g("GCrs")) {
                        let (s, c) = crs.to_radians().sin_cos();
                        self.gps_vel.push((t, [spd * s, spd * c]));
                    }
                }
            }
            name @ ("XKF1" | "NKF1") if g("C").unwrap_or(0.0) == 0.0 => {
                if let (Some(vn), Some(ve)) = (g("VN"), g("VE")) {
                    let s = if name == "XKF1" {
                        &mut self.xkf_vel
                    } else {
                        &mut self.nkf_vel
                    };
                    s.push((t, [ve, vn]));
                }
            }
            "IMU" if g("I").unwrap_or(0.0) == 0.0 => {
                if let Some(gz) = g("GyrZ") {
                    self.gyro.push((t, [-gz]));
                }
            }
            "RCOU" => {
                if let (Some(c1), Some(c3)) = (g("C1"), g("C3")) {
                    if c1 > 0.0 && c3 > 0.0 {
                        self.rcou.push((t, [c1, c3]));
                    }
                }
            }
            "PARM" => {
                if let (Some(name), Some(v)) = (r.text("Name"), g("Value")) {
                    self.params.insert(name, v);
                }
            }
            _ => {}
        }
    }
}

fn sort<const N: usize>(s: &mut Series<N>) {
    s.sort_by_key(|(t, _)| *t);
    s.dedup_by_key(|(t, _)| *t);
}

/// Read a DataFlash log into samples at its ATT times (see the module documentation).
pub fn read(bytes: &[u8]) -> Result<DriveLog, LogError> {
    if !looks_like(bytes) {
        return Err(corrupt(
            0,
            "does not start with the FMT record of a DataFlash log",
        ));
    }
    let mut c = Collected::default();
    for_each_record(bytes, |r| c.take(r))?;
    for s in [
        &mut c.pos,
        &mut c.gps_pos,
        &mut c.xkf_vel,
        &mut c.nkf_vel,
        &mut c.gps_vel,
        &mut c.rcou,
    ] {
        sort(s);
    }
    sort(&mut c.att);
    sort(&mut c.gyro);
    if c.att.is_empty() {
        return Err(LogError::Missing("ATT records (the heading)".into()));
    }
    let pos = if c.pos.is_empty() { &c.gps_pos } else { &c.pos };
    let Some(&(_, [lat0, lon0])) = pos.first() else {
        return Err(LogError::Missing(
            "position (POS records, or GPS records with a 3D fix)".into(),
        ));
    };
    let frame = LocalFrame::new(GeoPoint::new(lat0, lon0, 0.0));
    let vel = [&c.xkf_vel, &c.nkf_vel, &c.gps_vel]
        .into_iter()
        .find(|s| !s.is_empty())
        .unwrap_or(&c.gps_vel);
    let mut samples = Vec::with_capacity(c.att.len());
    let mut t0 = None;
    for &(t, [yaw_deg]) in &c.att {
        let Some([lat, lon]) = interp(pos, t) else {
            continue;
        };
        let ned = frame.to_ned(&GeoPoint::new(lat, lon, 0.0));
        let t0 = *t0.get_or_insert(t);
        let rcou = hold(&c.rcou, t);
        samples.push(DriveSample {
            t: (t - t0) as f64 * 1e-6,
            east: ned[1],
            north: ned[0],
            psi: yaw_ned_to_psi(yaw_deg.to_radians()),
            yaw_rate: interp(&c.gyro, t).map(|[r]| r),
            vel_en: interp(vel, t).map(|[e, n]| (e, n)),
            pwm: rcou.map(|([s, th], _)| (s, th)),
            pwm_age: rcou.map_or(0.0, |(_, age)| age),
        });
    }
    if samples.is_empty() {
        return Err(LogError::Missing(
            "ATT records while the position is known".into(),
        ));
    }
    Ok(DriveLog {
        kind: LogKind::Dataflash,
        samples,
        params: c.params,
        servo_track: None,
    })
}

#[cfg(test)]
#[path = "dataflash_tests.rs"]
mod tests;
