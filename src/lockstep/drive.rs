//! A scripted drive in MANUAL through RC overrides on the lock-step harness, recorded as the
//! ground station sees it: a `.tlog` (as MAVProxy writes it, `identify::tlog`) and the
//! autopilot's DataFlash `.bin`.
//! The data the identification tests and benchmark fit.

use holdfast_mav::dialect::{
    MavMessage, ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA, RC_CHANNELS_DATA, SERVO_OUTPUT_RAW_DATA,
};
use holdfast_mav::{msg, Address, RoverMode};
use holdfast_sitl::SitlConfig;
use mavlink::MessageData;

use super::harness::Harness;
use crate::companion::CompanionConfig;
use crate::identify::log::{DriveLog, DriveSample, LogKind};
use crate::identify::tlog;

/// Sticks `(steering, throttle)` RC PWM from a time on.
pub type Stick = (f64, (u16, u16));

/// A recorded drive.
#[derive(Debug, Clone)]
pub struct Recording {
    pub tlog: Vec<u8>,
    /// The autopilot's DataFlash log of the same drive, as its SD card would hold it.
    pub bin: Vec<u8>,
}

/// Surge steps forward and astern, a zig-zag, turns both ways and a pseudo-random sequence of
/// stick steps (a deterministic LCG seeded by `seed`), starting at 5 s and lasting
/// `duration_s` in all (about 300 s covers each part once; a longer one repeats the random
/// part).
pub fn manoeuvre(duration_s: f64, seed: u64) -> Vec<Stick> {
    let mut s: Vec<Stick> = Vec::new();
    let mut t = 5.0;
    let mut put = |t: &mut f64, d: f64, st: u16, th: u16| {
        s.push((*t, (st, th)));
        *t += d;
    };
    // Surge steps.
    put(&mut t, 30.0, 1500, 1750);
    put(&mut t, 15.0, 1500, 1500);
    put(&mut t, 20.0, 1500, 1280);
    put(&mut t, 10.0, 1500, 1500);
    // Zig-zag.
    for k in 0..8 {
        put(&mut t, 7.0, if k % 2 == 0 { 1720 } else { 1280 }, 1780);
    }
    // Turns both ways at two speeds.
    put(&mut t, 20.0, 1850, 1650);
    put(&mut t, 20.0, 1150, 1850);
    put(&mut t, 8.0, 1500, 1500);
    // Pseudo-random steps.
    let mut x = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 33) as f64 / (1u64 << 31) as f64
    };
    while t < duration_s {
        let st = 1150.0 + 700.0 * next();
        let th = if next() < 0.2 {
            1250.0 + 150.0 * next()
        } else {
            1600.0 + 300.0 * next()
        };
        let d = 2.0 + 5.0 * next();
        put(&mut t, d, st as u16, th as u16);
    }
    s
}

/// Drive `sticks` for `duration_s` on a harness of `sitl` (the companion idle), the ground
/// station asking for position, attitude, servo outputs and RC inputs at `stream_hz`
/// (MAVProxy's `streamrate` does the same with REQUEST_DATA_STREAM), and record.
pub fn record(
    sitl: &SitlConfig,
    sticks: &[Stick],
    duration_s: f64,
    stream_hz: f64,
) -> anyhow::Result<Recording> {
    let mut h = Harness::new(sitl, CompanionConfig::shipped()?)?;
    h.vehicle.start_dataflash();
    let ap = Address::AUTOPILOT;
    let gcs = h.gcs();
    let mut out = Vec::new();
    // A fixed epoch for the ground station's clock: 2026-01-01.
    let epoch_us: u64 = 1_767_225_600_000_000;
    let record = |out: &mut Vec<u8>, t: f64, hd: &mavlink::MavHeader, m: &MavMessage| {
        tlog::write_record(out, epoch_us + (t * 1e6) as u64, hd, m);
    };
    let send = |h: &mut Harness, out: &mut Vec<u8>, m: MavMessage| {
        record(out, h.t(), &gcs.header(0), &m);
        h.gcs_send(m);
    };
    for id in [
        GLOBAL_POSITION_INT_DATA::ID,
        ATTITUDE_DATA::ID,
        SERVO_OUTPUT_RAW_DATA::ID,
        RC_CHANNELS_DATA::ID,
    ] {
        send(
            &mut h,
            &mut out,
            msg::set_message_interval(ap, id, stream_hz),
        );
    }
    let dt = h.vehicle.physics.dt();
    let (mut armed, mut manual) = (false, false);
    let mut k = 0;
    let mut next_override = 0.0;
    while h.t() + 0.5 * dt < duration_s {
        let t = h.t();
        if !armed && t >= 1.0 {
            armed = true;
            send(&mut h, &mut out, msg::arm(ap, true));
        }
        if !manual && t >= 1.5 {
            manual = true;
            send(&mut h, &mut out, msg::set_mode(ap, RoverMode::Manual));
        }
        while k < sticks.len() && sticks[k].0 <= t {
            k += 1;
            next_override = t;
        }
        if k > 0 && t >= next_override {
            next_override = t + 0.2;
            let (st, th) = sticks[k - 1].1;
            let m = msg::RcOverride::new(ap).set(1, st).set(3, th).build();
            send(&mut h, &mut out, m);
        }
        h.step();
        for (hd, m) in h.gcs_take() {
            record(&mut out, h.t(), &hd, &m);
        }
    }
    let bin = h.vehicle.dataflash().map(|d| d.take()).unwrap_or_default();
    Ok(Recording { tlog: out, bin })
}

/// The drive as the truth saw it between autopilot times `from` and `to`: the hull's own
/// position, heading, velocities and the PWM at its servos (what a fit would get with perfect
/// sensors), times from `from`.
pub fn truth_log(truth: &[holdfast_sitl::physics::Truth], from: f64, to: f64) -> DriveLog {
    let samples = truth
        .iter()
        .filter(|t| t.t >= from && t.t <= to)
        .map(|t| {
            let (v_north, v_east, _) = t.ned_velocity();
            DriveSample {
                t: t.t - from,
                east: t.east(),
                north: t.north(),
                psi: t.eta[2],
                yaw_rate: Some(t.nu[2]),
                vel_en: Some((v_east, v_north)),
                pwm: Some((t.steering_pwm, t.throttle_pwm)),
                pwm_age: 0.0,
            }
        })
        .collect();
    DriveLog {
        kind: LogKind::Live,
        samples,
        params: Default::default(),
        servo_track: None,
    }
}
