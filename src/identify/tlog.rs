//! MAVLink telemetry logs (`.tlog`, as MAVProxy, QGroundControl and Mission Planner write
//! them): each frame as received, after a big-endian u64 timestamp (microseconds since the
//! Unix epoch, the ground station's clock). The samples' time is the autopilot's
//! (`time_boot_ms`), not the ground station's.
//!
//! Used: GLOBAL_POSITION_INT (position, ground velocity; the sample clock), ATTITUDE (heading,
//! yaw rate), SERVO_OUTPUT_RAW (the PWM at the thruster; channels from SERVOn_FUNCTION 26
//! ground steering and 70 throttle, else 1 and 3), RC_CHANNELS with HEARTBEAT's mode when
//! there are no servo outputs (MANUAL only, through the autopilot's chain,
//! [`ManualChain::servo_for_rc`]) and PARAM_VALUE. Only the autopilot's frames count
//! (component 1 of the first system whose HEARTBEAT is not a ground station's), but for the
//! RC_CHANNELS_OVERRIDE frames sent to it, which time the servo changes between the reports
//! where they reproduce them ([`DriveLog::servo_track`], `super::overrides`).

use std::collections::BTreeMap;

use holdfast_core::model::frames::{wrap_pi, yaw_ned_to_psi, GeoPoint, LocalFrame};
use holdfast_mav::dialect::{MavAutopilot, MavMessage, MavType};
use holdfast_mav::frames::decode_datagram;
use holdfast_mav::{msg, RoverMode};
use mavlink::MavHeader;

use super::log::{DriveLog, DriveSample, LogError, LogKind};
use super::overrides;
use crate::companion::chain::{Channel, ManualChain};
use crate::companion::station::DEFAULT_SLEWRATE_PCT_S;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
/// Timestamps before 2000-01-01 or after 2100 are not a tlog's.
const T_MIN_US: u64 = 946_684_800_000_000;
const T_MAX_US: u64 = 4_102_444_800_000_000;

/// One record: the ground station's timestamp (us) and the frame.
pub type Record = (u64, MavHeader, MavMessage);

/// Whether `bytes` start like a tlog: a plausible timestamp, then a MAVLink start byte.
pub fn looks_like(bytes: &[u8]) -> bool {
    bytes.len() > 9
        && (T_MIN_US..T_MAX_US)
            .contains(&u64::from_be_bytes(bytes[..8].try_into().unwrap_or([0; 8])))
        && matches!(bytes[8], STX_V1 | STX_V2)
}

/// Length of the frame starting at `b[0]` (a start byte), if its header is there.
fn frame_len(b: &[u8]) -> Option<usize> {
    match *b.first()? {
        STX_V1 => Some(6 + *b.get(1)? as usize + 2),
        STX_V2 => {
            let signed = b.get(2)? & 0x01 != 0;
            Some(10 + *b.get(1)? as usize + 2 + if signed { 13 } else { 0 })
        }
        _ => None,
    }
}

/// Decode one whole frame with the project's decoder (`holdfast_mav::frames`); `None` for a
/// bad checksum or an unknown message. The record's length comes from [`frame_len`] first:
/// a tlog's frames sit at exact offsets, and a resynchronising reader given the rest of the
/// log would skip a damaged frame into the next record's timestamp.
fn decode(f: &[u8]) -> Option<(MavHeader, MavMessage)> {
    decode_datagram(f)
        .into_iter()
        .next()
        .filter(|fr| fr.raw.len() == f.len())
        .and_then(|fr| fr.into_message())
}

/// Every record of a tlog. A record cut short at the very end (the recorder stopped mid-
/// write) is dropped; anything else out of place is an error naming its byte offset. Frames
/// with a bad checksum or an unknown id are skipped.
pub fn records(bytes: &[u8]) -> Result<Vec<Record>, LogError> {
    let corrupt = |offset: usize, reason: &str| LogError::Corrupt {
        kind: LogKind::Tlog,
        offset: offset as u64,
        reason: reason.into(),
    };
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let rest = &bytes[at..];
        if rest.len() < 9 {
            tracing::warn!("tlog: {} trailing bytes at {at} dropped", rest.len());
            break;
        }
        let t = u64::from_be_bytes(rest[..8].try_into().expect("8 bytes"));
        if !(T_MIN_US..T_MAX_US).contains(&t) {
            return Err(corrupt(at, "no timestamp where a record should start"));
        }
        let Some(len) = frame_len(&rest[8..]) else {
            return if matches!(rest[8], STX_V1 | STX_V2) {
                tracing::warn!("tlog: record cut short at byte {at} dropped");
                break;
            } else {
                Err(corrupt(at + 8, "no MAVLink start byte after the timestamp"))
            };
        };
        if rest.len() < 8 + len {
            tracing::warn!("tlog: record cut short at byte {at} dropped");
            break;
        }
        if let Some((h, m)) = decode(&rest[8..8 + len]) {
            out.push((t, h, m));
        }
        at += 8 + len;
    }
    Ok(out)
}

/// Append one record (for tests and for recording a drive).
pub fn write_record(out: &mut Vec<u8>, t_us: u64, header: &MavHeader, msg: &MavMessage) {
    out.extend_from_slice(&t_us.to_be_bytes());
    // Writing to a Vec cannot fail.
    let _ = mavlink::write_v2_msg(out, *header, msg);
}

/// Read a tlog into a [`DriveLog`].
pub fn read(bytes: &[u8]) -> Result<DriveLog, LogError> {
    let recs = records(bytes)?;
    let ap = recs
        .iter()
        .find_map(|(_, h, m)| match m {
            MavMessage::HEARTBEAT(hb)
                if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                    && hb.mavtype != MavType::MAV_TYPE_GCS =>
            {
                Some(h.system_id)
            }
            _ => None,
        })
        .ok_or_else(|| LogError::Missing("autopilot HEARTBEAT".into()))?;
    let mut params = BTreeMap::new();
    for (_, h, m) in &recs {
        if let (true, MavMessage::PARAM_VALUE(p)) = (h.system_id == ap, m) {
            params.insert(msg::text(&p.param_id), p.param_value as f64);
        }
    }
    let servo_ch = |function: f64, default: usize| {
        (1..=16)
            .find(|i| params.get(&format!("SERVO{i}_FUNCTION")) == Some(&function))
            .unwrap_or(default)
    };
    let (st_ch, th_ch) = (servo_ch(26.0, 1), servo_ch(70.0, 3));
    let chain = ManualChain::from_params(&|k| params.get(k).copied(), 1, 3, Channel::ROVER);

    // Servo outputs by their own time (us since boot), so that each position sample gets the
    // output in force at its instant even when the frame came after it.
    let mut servos: Vec<(f64, (f64, f64))> = Vec::new();
    for (_, h, m) in &recs {
        if let (true, MavMessage::SERVO_OUTPUT_RAW(s)) =
            (h.system_id == ap && h.component_id == 1, m)
        {
            let raw = [
                s.servo1_raw,
                s.servo2_raw,
                s.servo3_raw,
                s.servo4_raw,
                s.servo5_raw,
                s.servo6_raw,
                s.servo7_raw,
                s.servo8_raw,
            ];
            let get = |ch: usize| raw.get(ch - 1).copied().unwrap_or(0) as f64;
            let t = s.time_usec as f64 * 1e-6;
            if servos.last().is_none_or(|(p, _)| t > *p) {
                servos.push((t, (get(st_ch), get(th_ch))));
            }
        }
    }
    // The last servo output reported by `t`, and how long before `t`.
    let servo_at = |t: f64| -> Option<((f64, f64), f64)> {
        let k = servos.partition_point(|(ts, _)| *ts <= t + 1e-6);
        let (ts, pwm) = *servos.get(k.checked_sub(1)?)?;
        (t - ts < 1.0 && pwm.0 > 0.0 && pwm.1 > 0.0).then_some((pwm, (t - ts).max(0.0)))
    };
    // Attitude by its own time (ms since boot): heading and yaw rate interpolated to each
    // position sample's instant.
    let mut atts: Vec<(f64, f64, f64)> = Vec::new();
    for (_, h, m) in &recs {
        if let (true, MavMessage::ATTITUDE(a)) = (h.system_id == ap && h.component_id == 1, m) {
            let t = a.time_boot_ms as f64 * 1e-3;
            let (psi, r) = (yaw_ned_to_psi(a.yaw as f64), -(a.yawspeed as f64));
            if psi.is_finite() && r.is_finite() && atts.last().is_none_or(|(p, _, _)| t > *p) {
                atts.push((t, psi, r));
            }
        }
    }
    let att_at = |t: f64| -> Option<(f64, f64)> {
        let k = atts.partition_point(|(ta, _, _)| *ta <= t);
        let a = atts.get(k.checked_sub(1)?)?;
        match atts.get(k) {
            Some(b) if b.0 - a.0 < 0.5 => {
                let f = (t - a.0) / (b.0 - a.0);
                Some((a.1 + f * wrap_pi(b.1 - a.1), a.2 + f * (b.2 - a.2)))
            }
            _ => (t - a.0 < 0.2).then_some((a.1, a.2)),
        }
    };
    let mut frame: Option<LocalFrame> = None;
    let mut rc: Option<(f64, f64)> = None;
    let mut mode: Option<u32> = None;
    let mut t0: Option<f64> = None;
    let mut samples: Vec<DriveSample> = Vec::new();
    for (_, h, m) in &recs {
        if h.system_id != ap || h.component_id != 1 {
            continue;
        }
        match m {
            MavMessage::HEARTBEAT(hb) => mode = Some(hb.custom_mode),
            MavMessage::RC_CHANNELS(r) => {
                rc = Some((r.chan1_raw as f64, r.chan3_raw as f64));
            }
            MavMessage::GLOBAL_POSITION_INT(g) => {
                if g.lat == 0 && g.lon == 0 {
                    continue;
                }
                let geo = GeoPoint::from_e7(g.lat, g.lon, 0);
                if !geo.is_valid() {
                    continue;
                }
                let f = frame.get_or_insert_with(|| LocalFrame::new(geo));
                let ned = f.to_ned(&geo);
                let t = g.time_boot_ms as f64 * 1e-3;
                let t0 = *t0.get_or_insert(t);
                let fresh = att_at(t);
                let psi = match fresh {
                    Some((psi, _)) => psi,
                    None if g.hdg != u16::MAX => yaw_ned_to_psi((g.hdg as f64 * 0.01).to_radians()),
                    None => continue,
                };
                let (pwm, pwm_age) = match servo_at(t) {
                    Some((pwm, age)) => (Some(pwm), age),
                    None => (
                        rc.filter(|_| mode == Some(RoverMode::Manual.number()))
                            .map(|(s, t)| chain.servo_for_rc((s, t))),
                        0.0,
                    ),
                };
                let s = DriveSample {
                    t: t - t0,
                    east: ned[1],
                    north: ned[0],
                    psi,
                    yaw_rate: fresh.map(|(_, r)| r),
                    vel_en: Some((g.vy as f64 * 0.01, g.vx as f64 * 0.01)),
                    pwm,
                    pwm_age,
                };
                // The autopilot's clock only goes forward; a repeat or a reboot is skipped.
                if samples.last().is_none_or(|p| s.t > p.t) {
                    samples.push(s);
                }
            }
            _ => {}
        }
    }
    if samples.is_empty() {
        return Err(LogError::Missing(
            "GLOBAL_POSITION_INT from the autopilot".into(),
        ));
    }
    // The recorded overrides, where they reproduce the servo reports, time each change.
    let slew = params
        .get("MOT_SLEWRATE")
        .copied()
        .filter(|v| (0.0..=1000.0).contains(v))
        .unwrap_or(DEFAULT_SLEWRATE_PCT_S);
    let loop_hz = params
        .get("SCHED_LOOP_RATE")
        .copied()
        .filter(|v| (10.0..=2000.0).contains(v))
        .unwrap_or(overrides::DEFAULT_LOOP_RATE_HZ);
    let servo_track = t0.and_then(|t0| {
        let mut k = overrides::track(&recs, ap, &chain, slew, loop_hz, &servos)?;
        k.points.iter_mut().for_each(|p| p.0 -= t0);
        Some(k)
    });
    Ok(DriveLog {
        kind: LogKind::Tlog,
        samples,
        params,
        servo_track,
    })
}
