//! The recorded overrides against ArduPilot's chain as the SITL runs it
//! (`holdfast_sitl::output`, 100 Hz), with a ground station that stamps frames late.

use holdfast_mav::dialect::{
    ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA, RC_CHANNELS_OVERRIDE_DATA, SERVO_OUTPUT_RAW_DATA,
};
use holdfast_sitl::output::{OutputChain, OutputParams, Steering};
use holdfast_sitl::rng::Rng;
use mavlink::MavHeader;

use super::*;
use crate::companion::chain::Channel;

const EPOCH_US: u64 = 1_767_225_600_000_000;
const TICK_S: f64 = 0.01;
/// The SITL's loop rate, as its SCHED_LOOP_RATE says.
const LOOP_HZ: f64 = 1.0 / TICK_S;

/// The chain with Rover's defaults, as a tlog without PARAM_VALUEs gets it.
fn rover() -> ManualChain {
    ManualChain::from_params(&|_| None, 1, 3, Channel::ROVER)
}

/// A drive as a ground station records it.
struct Drive {
    recs: Vec<Record>,
    /// (autopilot time, servo PWM) reported at 10 Hz.
    reports: Vec<(f64, (f64, f64))>,
    /// The servo PWM of every autopilot tick (from its instant to the next).
    truth: Vec<(f64, (f64, f64))>,
}

/// `duration_s` of overrides every 0.05-0.15 s (a throttle step of up to 40 % now and then),
/// on an autopilot running `speedup` times the ground station's clock. The ground station
/// stamps each of the autopilot's frames up to `late_s` of its own clock after it was sent;
/// each override reaches the autopilot 1 ms after its stamp. `hold` is a span of autopilot
/// time in which the autopilot outputs trim (HOLD) whatever the overrides say.
fn drive(seed: u64, speedup: f64, late_s: f64, duration_s: f64, hold: (f64, f64)) -> Drive {
    let mut rng = Rng::new(seed);
    let stamp = |wall: f64| EPOCH_US + (wall * 1e6) as u64;
    let header = |sys: u32, comp: u8| MavHeader {
        system_id: sys,
        component_id: comp,
        sequence: 0,
    };
    // Overrides at ground-station times.
    let mut ovr: Vec<(f64, (u16, u16))> = Vec::new();
    let (mut wall, mut st, mut th) = (0.5 / speedup, 1500.0, 1500.0);
    while wall * speedup < duration_s {
        st = (st + (rng.uniform() - 0.5) * 120.0).clamp(1100.0, 1900.0);
        th = if rng.uniform() < 0.05 {
            1500.0 + (rng.uniform() - 0.3) * 400.0
        } else {
            (th + (rng.uniform() - 0.5) * 30.0).clamp(1100.0, 1900.0)
        };
        ovr.push((wall, (st as u16, th as u16)));
        wall += (0.05 + 0.1 * rng.uniform()) / speedup;
    }
    let mut recs: Vec<Record> = ovr
        .iter()
        .map(|(w, (s, t))| {
            let mut o = RC_CHANNELS_OVERRIDE_DATA {
                target_system: 1,
                target_component: 1,
                chan1_raw: *s,
                chan3_raw: *t,
                ..Default::default()
            };
            (o.chan2_raw, o.chan4_raw) = (u16::MAX, u16::MAX);
            (
                stamp(*w),
                header(255, 190),
                MavMessage::RC_CHANNELS_OVERRIDE(o),
            )
        })
        .collect();
    let mut chain = OutputChain::new(OutputParams::default());
    let (mut reports, mut truth) = (Vec::new(), Vec::new());
    let (mut k, mut rc) = (0, (1500, 1500));
    let phase = rng.uniform() * 0.1;
    let mut next_report = phase;
    let mut boot = 0.0;
    while boot < duration_s {
        let now = boot / speedup;
        while k < ovr.len() && ovr[k].0 + 0.001 / speedup <= now {
            rc = ovr[k].1;
            k += 1;
        }
        let (s, t) = chain.pilot_steering_and_throttle(rc.0, rc.1, TICK_S);
        let out = chain.output(true, s, t, Steering::Manual, TICK_S);
        let pwm = if (hold.0..hold.1).contains(&boot) {
            (1500.0, 1500.0)
        } else {
            (out.steering as f64, out.throttle as f64)
        };
        truth.push((boot, pwm));
        if boot >= next_report {
            next_report += 0.1;
            reports.push((boot, pwm));
            let ms = (boot * 1e3).round() as u32;
            let late = |rng: &mut Rng| stamp(now + late_s * rng.uniform());
            let msgs = [
                MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                    time_usec: (boot * 1e6).round() as u32,
                    servo1_raw: pwm.0 as u16,
                    servo3_raw: pwm.1 as u16,
                    ..Default::default()
                }),
                MavMessage::ATTITUDE(ATTITUDE_DATA {
                    time_boot_ms: ms,
                    ..Default::default()
                }),
                MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: ms,
                    ..Default::default()
                }),
            ];
            for m in msgs {
                recs.push((late(&mut rng), header(1, 1), m));
            }
        }
        boot += TICK_S;
    }
    recs.sort_by_key(|r| r.0);
    Drive {
        recs,
        reports,
        truth,
    }
}

/// Over the autopilot's ticks from `from` to `to`: the share `pwm_at` knows, and its mean
/// error where it knows (us, steering plus throttle).
fn error(
    d: &Drive,
    (from, to): (f64, f64),
    pwm_at: &dyn Fn(f64) -> Option<(f64, f64)>,
) -> (f64, f64) {
    let ticks: Vec<_> = d
        .truth
        .iter()
        .filter(|(t, _)| (from..to).contains(t))
        .collect();
    let err: Vec<f64> = ticks
        .iter()
        .filter_map(|(t, (s, th))| {
            pwm_at(t + 0.5 * TICK_S).map(|(ps, pt)| (ps - s).abs() + (pt - th).abs())
        })
        .collect();
    (
        err.len() as f64 / ticks.len() as f64,
        err.iter().sum::<f64>() / err.len().max(1) as f64,
    )
}

/// The reports alone, each taken to act 0.75 of an interval before it (`prepare`'s lead).
fn from_reports(d: &Drive) -> impl Fn(f64) -> Option<(f64, f64)> + '_ {
    |t| {
        let k = d.reports.partition_point(|(tr, _)| tr - 0.075 <= t);
        Some(d.reports.get(k.checked_sub(1)?)?.1)
    }
}

/// A 120 s drive of `drive(seed, speedup, late_s, ..)`: the track knows over 95 % of the
/// autopilot's ticks, with an eighth of the reports' mean error or less. (A track whose ticks
/// a report of the same instant did not see, by rounding, was a tick early: 3.5 us.)
fn timed_better_than_the_reports(seed: u64, speedup: f64, late_s: f64) {
    let d = drive(seed, speedup, late_s, 120.0, (0.0, 0.0));
    let track = track(&d.recs, 1, &rover(), 100.0, LOOP_HZ, &d.reports).expect("a track");
    let by_track = error(&d, (1.0, 120.0), &|t| track.at(t));
    let by_reports = error(&d, (1.0, 120.0), &from_reports(&d));
    eprintln!("{by_track:?} {by_reports:?}");
    assert!(
        by_track.0 > 0.95 && by_track.1 < by_reports.1 / 8.0,
        "{by_track:?} {by_reports:?}"
    );
}

/// Overrides at any phase of the 10 Hz reports, the autopilot 10x the ground station's clock
/// (as the MAVProxy test's SITL), frames stamped up to 2 ms of its clock (20 ms of the
/// autopilot's) late: the track has the servo PWM of nearly every autopilot tick (measured
/// 0.36-0.47 us mean error over 98.1-98.8 % of them), the reports far fewer (12.4-13.4 us).
#[test]
fn the_recorded_overrides_time_each_servo_change() {
    for seed in 1..4 {
        timed_better_than_the_reports(seed, 10.0, 0.002);
    }
}

/// At the autopilot's own pace with frames stamped up to 20 ms late, too (0.49 us against
/// 12.9 us).
#[test]
fn a_real_time_drive_is_timed_as_well() {
    timed_better_than_the_reports(7, 1.0, 0.02);
}

/// Where the autopilot did not follow the overrides (20 s in HOLD at trim), the track does
/// not claim to know; it does again after.
#[test]
fn the_track_is_kept_only_where_it_reproduces_the_reports() {
    let d = drive(3, 10.0, 0.002, 120.0, (40.0, 60.0));
    let track = track(&d.recs, 1, &rover(), 100.0, LOOP_HZ, &d.reports).expect("a track");
    let (hold, after) = (
        error(&d, (40.0, 60.0), &|t| track.at(t)),
        error(&d, (61.0, 120.0), &|t| track.at(t)),
    );
    eprintln!("{hold:?} {after:?}");
    assert!(
        hold.0 < 0.1 && hold.1 < 1.0 && after.0 > 0.95,
        "{hold:?} {after:?}"
    );
}

/// Overrides that do not explain the reports (the autopilot's throttle reversed against the
/// chain assumed) give no track; nor does a log without overrides.
#[test]
fn overrides_that_do_not_explain_the_reports_are_not_used() {
    let d = drive(5, 10.0, 0.002, 60.0, (0.0, 0.0));
    let reversed: Vec<_> = d
        .reports
        .iter()
        .map(|(t, (s, th))| (*t, (*s, 3000.0 - th)))
        .collect();
    assert!(track(&d.recs, 1, &rover(), 100.0, LOOP_HZ, &reversed).is_none());
    let no_overrides: Vec<Record> = d
        .recs
        .iter()
        .filter(|r| !matches!(r.2, MavMessage::RC_CHANNELS_OVERRIDE(_)))
        .cloned()
        .collect();
    assert!(track(&no_overrides, 1, &rover(), 100.0, LOOP_HZ, &d.reports).is_none());
    assert!(track(&d.recs, 1, &rover(), 100.0, LOOP_HZ, &d.reports).is_some());
}
