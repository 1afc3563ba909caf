//! The SITL's DataFlash log (`.bin`), as ArduPilot's AP_Logger writes it on the autopilot's SD
//! card or in its SITL: self-describing binary records, each `0xA3 0x95 <msgid>` then the
//! packed little-endian fields, the layout of every message given first by an FMT record
//! (`log_Format` in `libraries/AP_Logger/LogStructure.h`: 128 = FMT, 89 bytes).
//!
//! The messages an identification needs, with ArduPilot's names, formats, labels and units:
//! PARM, MSG, MODE, RCIN, RCOU (`LOG_COMMON_STRUCTURES`, AP_Logger/LogStructure.h), GPS
//! (`log_GPS`, AP_GPS/LogStructure.h), ATT and POS (`log_Attitude`, `log_POS`,
//! AP_AHRS/LogStructure.h), XKF1 (`log_XKF1`, AP_NavEKF3/LogStructure.h) and IMU (`log_IMU`,
//! AP_InertialSensor/LogStructure.h). Rover logs them from its 10 Hz `update_logging1/2` tasks
//! (Rover.cpp), GPS at each fix, PARM at the start and on every change, MODE at each change.
//! The message ids are this log's own (ArduPilot's are an enum that shifts between versions);
//! readers go by the FMT records, as pymavlink's DFReader and Mission Planner do.
//!
//! [`Dataflash`] is sans-IO: records go into a memory buffer that the caller drains to a file
//! ([`Dataflash::drain_into`]) in large chunks, so the lock-step loop never waits on a disk.

use std::io::Write;

use holdfast_core::model::frames::LocalFrame;
use mavlink::dialects::ardupilotmega::MavSeverity;
use nalgebra::Vector3;

use crate::params::{Settings, TABLE};
use crate::telemetry::Snapshot;

mod formats;

use formats::*;

/// The parameters of the SITL's default configuration (PARM's Default).
fn default_settings() -> Settings {
    Settings::from(&crate::SitlConfig::default())
}

/// GPS week of the log's start (any week: the log's clock is the autopilot's boot time).
const GPS_WEEK: u16 = 2400;
/// Rover's `update_logging1/2` rate.
const LOG_HZ: f64 = 10.0;

/// The log being written: a buffer of records and what was last logged.
pub struct Dataflash {
    buf: Vec<u8>,
    next_tick_us: u64,
    last_fix_t: Option<f64>,
    last_mode: Option<u32>,
}

fn push_str<const N: usize>(b: &mut Vec<u8>, s: &str) {
    let mut a = [0u8; N];
    let bytes = s.as_bytes();
    let n = bytes.len().min(N);
    a[..n].copy_from_slice(&bytes[..n]);
    b.extend_from_slice(&a);
}

fn cdeg_u16(rad: f64) -> u16 {
    ((rad.to_degrees().rem_euclid(360.0) * 100.0).round() as u32 % 36000) as u16
}

impl Default for Dataflash {
    fn default() -> Self {
        Dataflash::new()
    }
}

impl Dataflash {
    /// A new log: the FMT record of every message, the UNIT and MULT tables and each
    /// message's FMTU, then a MSG naming the firmware, as `AP_Logger_Backend` starts a file.
    pub fn new() -> Dataflash {
        let mut d = Dataflash {
            buf: Vec::with_capacity(64 * 1024),
            next_tick_us: 0,
            last_fix_t: None,
            last_mode: None,
        };
        for def in DEFS {
            d.head(&FMT);
            d.buf.push(def.id);
            d.buf.push(record_len(def.format) as u8);
            push_str::<4>(&mut d.buf, def.name);
            push_str::<16>(&mut d.buf, def.format);
            push_str::<64>(&mut d.buf, def.labels);
        }
        for (id, label) in UNITS {
            d.time(&UNIT, 0);
            d.buf.push(id);
            push_str::<64>(&mut d.buf, label);
        }
        for (id, mult) in MULTS {
            d.time(&MULT, 0);
            d.buf.push(id);
            d.buf.extend_from_slice(&mult.to_le_bytes());
        }
        for def in DEFS {
            d.time(&FMTU, 0);
            d.buf.push(def.id);
            push_str::<16>(&mut d.buf, def.units);
            push_str::<16>(&mut d.buf, def.mults);
        }
        d.text(0, "ArduRover V4.5.0 (holdfast-sitl)");
        d
    }

    fn head(&mut self, def: &Def) {
        self.buf.extend_from_slice(&HEAD);
        self.buf.push(def.id);
    }

    fn time(&mut self, def: &Def, time_us: u64) {
        self.head(def);
        self.buf.extend_from_slice(&time_us.to_le_bytes());
    }

    fn f32(&mut self, x: f64) {
        self.buf.extend_from_slice(&(x as f32).to_le_bytes());
    }

    fn u16(&mut self, x: u16) {
        self.buf.extend_from_slice(&x.to_le_bytes());
    }

    fn i32(&mut self, x: i32) {
        self.buf.extend_from_slice(&x.to_le_bytes());
    }

    /// PARM (`AP_Logger::Write_Parameter`): one parameter's value and its default.
    pub fn param(&mut self, time_us: u64, name: &str, value: f64, default: f64) {
        self.time(&PARM, time_us);
        push_str::<16>(&mut self.buf, name);
        self.f32(value);
        self.f32(default);
    }

    /// PARM of every parameter of the table (`AP_Logger_Backend::Write_Parameters` at the
    /// start of a log), with this SITL's defaults as Default.
    pub fn params(&mut self, time_us: u64, s: &Settings) {
        let defaults = default_settings();
        for def in TABLE.defs() {
            self.param(time_us, def.name, (def.get)(s), (def.get)(&defaults));
        }
    }

    /// PARM of parameter `index` after a PARAM_SET changed it (`AP_Param::save` logs it).
    pub fn param_changed(&mut self, time_us: u64, index: usize, s: &Settings) {
        if let Some(def) = TABLE.defs().get(index) {
            self.param(
                time_us,
                def.name,
                (def.get)(s),
                (def.get)(&default_settings()),
            );
        }
    }

    /// MSG (`AP_Logger::Write_Message`): a text, as every STATUSTEXT is also logged.
    pub fn text(&mut self, time_us: u64, text: &str) {
        self.time(&MSG, time_us);
        push_str::<64>(&mut self.buf, text);
    }

    /// MSG for each STATUSTEXT the vehicle sent this step.
    pub fn texts(&mut self, time_us: u64, texts: &[(MavSeverity, String)]) {
        for (_, t) in texts {
            self.text(time_us, t);
        }
    }

    /// After one vehicle step: MODE on a change, GPS at a new fix, and at 10 Hz the estimate
    /// (ATT, XKF1, POS), the gyro (IMU) and the RC input and servo output (RCIN, RCOU).
    pub fn step(&mut self, s: &Snapshot) {
        let a = s.autopilot;
        let mode = a.mode().number();
        if self.last_mode != Some(mode) {
            self.last_mode = Some(mode);
            self.time(&MODE, s.time_us);
            // Rsn 0: ModeReason::UNKNOWN (the SITL does not track why).
            self.buf.extend_from_slice(&[mode as u8, mode as u8, 0]);
        }
        match s.gps {
            Some(g) if self.last_fix_t != Some(g.t) => {
                self.last_fix_t = Some(g.t);
                self.gps(s.time_us, s.frame, Some(&g));
            }
            None if s.time_us >= self.next_tick_us => self.gps(s.time_us, s.frame, None),
            _ => {}
        }
        if s.time_us < self.next_tick_us {
            return;
        }
        let step_us = (1e6 / LOG_HZ) as u64;
        self.next_tick_us = (s.time_us / step_us + 1) * step_us;
        self.estimate(s);
        let t = s.time_us as f64 * 1e-6;
        self.time(&RCIN, s.time_us);
        for ch in 0..14 {
            self.u16(if ch < 8 { a.rc_input(ch, t) } else { 0 });
        }
        let out = a.outputs();
        self.time(&RCOU, s.time_us);
        for ch in 0..14 {
            self.u16(match ch {
                0 => out.steering,
                2 => out.throttle,
                _ => 0,
            });
        }
    }

    /// GPS (`AP_GPS::Write_GPS`): the receiver's own solution; status 1 (NO_FIX) without one.
    fn gps(&mut self, time_us: u64, frame: &LocalFrame, g: Option<&crate::sensors::GpsFix>) {
        self.time(&GPS, time_us);
        let (status, sats, hdop) = if g.is_some() {
            (3, 10, 121)
        } else {
            (1, 0, 9999)
        };
        let t_ms = g.map_or(time_us / 1000, |g| (g.t * 1e3).round() as u64);
        self.buf.extend_from_slice(&[0, status]);
        self.buf.extend_from_slice(&(t_ms as u32).to_le_bytes());
        self.u16(GPS_WEEK);
        self.buf.push(sats);
        self.u16(hdop);
        let (lat, lon, spd, crs) = match g {
            Some(g) => {
                let (lat, lon, _) = frame.from_ned(&Vector3::new(g.north, g.east, 0.0)).to_e7();
                let crs = g.v_east.atan2(g.v_north).to_degrees().rem_euclid(360.0);
                (lat, lon, g.v_north.hypot(g.v_east), crs)
            }
            None => (0, 0, 0.0, 0.0),
        };
        self.i32(lat);
        self.i32(lon);
        self.i32((frame.home().alt_m * 100.0).round() as i32);
        self.f32(spd);
        self.f32(crs);
        self.f32(0.0);
        self.f32(0.0);
        self.buf.push(1);
    }

    /// ATT, XKF1, POS and IMU from the estimate (`AP_AHRS::Write_Attitude`,
    /// `NavEKF3_core::Log_Write_XKF1`, `AP_AHRS::Write_POS`, `AP_InertialSensor::Write_IMU`).
    fn estimate(&mut self, s: &Snapshot) {
        let n = s.nav;
        let yaw = cdeg_u16(n.yaw);
        self.time(&ATT, s.time_us);
        self.buf.extend_from_slice(&[0; 8]);
        self.u16(yaw);
        self.u16(yaw);
        self.u16(0);
        self.u16(0);
        self.buf.push(3);

        self.time(&XKF1, s.time_us);
        self.buf.extend_from_slice(&[0; 5]);
        self.u16(yaw);
        for x in [n.v_north, n.v_east, 0.0, 0.0, n.north, n.east, 0.0] {
            self.f32(x);
        }
        self.buf.extend_from_slice(&[0; 6]);
        self.i32(0);

        let home = s.frame.home();
        let (lat, lon, _) = s
            .frame
            .from_ned(&Vector3::new(n.north, n.east, 0.0))
            .to_e7();
        self.time(&POS, s.time_us);
        self.i32(lat);
        self.i32(lon);
        self.f32(home.alt_m);
        self.f32(0.0);
        self.f32(0.0);

        self.time(&IMU, s.time_us);
        self.buf.push(0);
        for x in [0.0, 0.0, n.yaw_rate, 0.0, 0.0, -9.80665] {
            self.f32(x);
        }
        self.buf.extend_from_slice(&[0; 8]);
        self.f32(25.0);
        self.buf.extend_from_slice(&[1, 1]);
        self.u16(400);
        self.u16(400);
    }

    /// Bytes buffered and not yet drained.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// Take the buffered bytes (the in-process harness keeps the log in memory).
    pub fn take(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.buf)
    }

    /// Write the buffered bytes to `w`; they are gone even if the write fails (the runner
    /// then stops the log: a full disk must not stop the simulation, as AP_Logger stops
    /// logging).
    pub fn drain_into(&mut self, w: &mut impl Write) -> std::io::Result<()> {
        let r = w.write_all(&self.buf).and_then(|_| w.flush());
        self.buf.clear();
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_lengths_are_ardupilot_struct_sizes() {
        // sizeof(log_Format) 89, log_Unit 76, log_Format_Units 44, log_Format_Multiplier 20,
        // log_Parameter 35, log_Message 75, log_RCIN 39, log_GPS 51,
        // log_Attitude 28, log_POS 31, log_XKF1 56, log_Mode 14, log_IMU 54.
        let want = [
            ("FMT", 89),
            ("UNIT", 76),
            ("FMTU", 44),
            ("MULT", 20),
            ("PARM", 35),
            ("MSG", 75),
            ("RCIN", 39),
            ("RCOU", 39),
            ("GPS", 51),
            ("ATT", 28),
            ("POS", 31),
            ("XKF1", 56),
            ("MODE", 14),
            ("IMU", 54),
        ];
        for (name, len) in want {
            let d = DEFS.iter().find(|d| d.name == name).unwrap();
            assert_eq!(record_len(d.format), len, "{name}");
            assert_eq!(
                d.format.len(),
                d.labels.split(',').count(),
                "{name}: one label per field"
            );
            assert_eq!(d.units.len(), d.format.len(), "{name}: one unit per field");
            assert_eq!(
                d.mults.len(),
                d.format.len(),
                "{name}: one multiplier per field"
            );
            for (u, m) in d.units.bytes().zip(d.mults.bytes()) {
                assert!(UNITS.iter().any(|x| x.0 == u), "{name}: unit {}", u as char);
                assert!(MULTS.iter().any(|x| x.0 == m), "{name}: mult {}", m as char);
            }
        }
        let mut ids: Vec<u8> = DEFS.iter().map(|d| d.id).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), DEFS.len(), "ids unique");
    }

    #[test]
    fn starts_with_the_fmt_of_fmt() {
        let mut d = Dataflash::new();
        let b = d.take();
        assert_eq!(&b[..5], &[0xA3, 0x95, 128, 128, 89]);
        assert_eq!(&b[5..8], b"FMT");
        assert_eq!(
            b.len(),
            89 * DEFS.len() + 76 * UNITS.len() + 20 * MULTS.len() + 44 * DEFS.len() + 75
        );
    }

    struct Full;
    impl Write for Full {
        fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
            Err(std::io::Error::other("disk full"))
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_write_error_is_reported_and_drops_what_was_buffered() {
        let mut d = Dataflash::new();
        assert!(d.pending() > 0);
        assert!(d.drain_into(&mut Full).is_err());
        assert_eq!(d.pending(), 0);
    }
}
