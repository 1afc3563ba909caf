//! The servo PWM between a tlog's servo reports, from the RC_CHANNELS_OVERRIDE frames the
//! ground station recorded as it forwarded them (MAVProxy logs what it forwards from its
//! `--out` peers, `mavproxy.py`'s `process_mavlink`).
//!
//! SERVO_OUTPUT_RAW comes at 10 Hz, and an override reaches the autopilot at any phase of it:
//! taken from the reports, each change is up to a report interval off, which biases the
//! coupling terms of a hull with little sway (`docs/identify.md`). Here each override is put at
//! the autopilot's time of its stamp, goes through the MANUAL chain
//! ([`ManualChain::manual_demand`]) and MOT_SLEWRATE (`AP_MotorsUGV::slew_limit_throttle`) in
//! the autopilot's loop (SCHED_LOOP_RATE), and the track is kept only between servo reports it
//! reproduces.
//!
//! The map from the ground station's clock to the autopilot's: the autopilot's frames against
//! their boot time, fitted by a line, then offset by the least delayed frames nearby (a frame
//! is only ever stamped late). What is left of the delay to the autopilot's loop is one
//! constant, the one that best reproduces the servo reports.

use holdfast_core::actuator::slew_toward;
use holdfast_mav::dialect::MavMessage;

use super::log::ServoTrack;
use super::tlog::Record;
use crate::companion::chain::ManualChain;

/// The autopilot time (s) around a stamp over which the least delayed frame sets the offset.
const ENVELOPE_S: f64 = 1.0;
/// Candidate delays (s) from an override's mapped stamp to its effect: from `DELAY_MIN_S` to
/// `DELAY_MAX_S`, found to `DELAY_STEP_S`.
const DELAY_MIN_S: f64 = -0.05;
const DELAY_MAX_S: f64 = 0.2;
const DELAY_STEP_S: f64 = 0.0025;
/// A servo report is reproduced when the track is within this of it (us): the chain's step
/// (4 us of throttle per 1 %) and one autopilot loop of slew.
const MATCH_US: f64 = 6.0;
/// A mismatch counts at most this much (us) when choosing the delay.
const MISMATCH_CAP_US: f64 = 40.0;
/// Below this share of the servo reports reproduced, the track is not used.
const MIN_MATCHED: f64 = 0.5;
/// The autopilot's loop rate (Hz) where the log does not give SCHED_LOOP_RATE: ArduPilot's
/// default outside Copter and Sub (`SCHEDULER_DEFAULT_LOOP_RATE`,
/// libraries/AP_Scheduler/AP_Scheduler.cpp).
pub const DEFAULT_LOOP_RATE_HZ: f64 = 50.0;
/// See [`Loop::next`] (s).
const TICK_EPS_S: f64 = 1e-5;
/// Fewer overrides than this are not a drive.
const MIN_OVERRIDES: usize = 20;

/// Ground station stamp (s) to autopilot time (s).
struct ClockMap {
    /// The line: `line0 + rate (stamp - s0)`.
    s0: f64,
    line0: f64,
    rate: f64,
    /// (stamp, boot - line(stamp)) of the autopilot's frames, in stamp order.
    resid: Vec<(f64, f64)>,
}

impl ClockMap {
    fn new(mut frames: Vec<(f64, f64)>) -> Option<Self> {
        frames.sort_by(|a, b| a.0.total_cmp(&b.0));
        let n = frames.len() as f64;
        if n < 10.0 {
            return None;
        }
        let s0 = frames[0].0;
        let (mx, my) = frames
            .iter()
            .fold((0.0, 0.0), |(a, b), (s, t)| (a + (s - s0) / n, b + t / n));
        let (sxy, sxx) = frames.iter().fold((0.0, 0.0), |(a, b), (s, t)| {
            let x = s - s0 - mx;
            (a + x * (t - my), b + x * x)
        });
        let rate = sxy / sxx;
        // A ground station's clock runs with the autopilot's (or a simulator's sped up one).
        if !(rate.is_finite() && (0.05..200.0).contains(&rate)) {
            return None;
        }
        let line0 = my - rate * mx;
        let resid = frames
            .iter()
            .map(|(s, t)| (*s, t - (line0 + rate * (s - s0))))
            .collect();
        Some(ClockMap {
            s0,
            line0,
            rate,
            resid,
        })
    }

    /// The autopilot time of stamp `s`: the line, offset by the least delayed frame within
    /// [`ENVELOPE_S`] of it.
    fn boot(&self, s: f64) -> f64 {
        let w = ENVELOPE_S / self.rate;
        let a = self.resid.partition_point(|(t, _)| *t < s - w);
        let b = self.resid.partition_point(|(t, _)| *t <= s + w);
        let offset = self.resid[a..b]
            .iter()
            .map(|(_, r)| *r)
            .fold(f64::NEG_INFINITY, f64::max);
        let offset = if offset.is_finite() { offset } else { 0.0 };
        self.line0 + self.rate * (s - self.s0) + offset
    }
}

/// The overrides of channels 1 and 3 as (autopilot time, RC) with 65535 resolved to the
/// channel's previous value and a release (0) as `None`.
fn overrides(recs: &[Record], ap: u32, map: &ClockMap) -> Vec<(f64, Option<(f64, f64)>)> {
    let mut out = Vec::new();
    let mut cur: (Option<u16>, Option<u16>) = (None, None);
    for (stamp, h, m) in recs {
        let MavMessage::RC_CHANNELS_OVERRIDE(o) = m else {
            continue;
        };
        if u32::from(o.target_system) != ap || h.system_id == ap {
            continue;
        }
        let ch = |v: u16, prev: Option<u16>| match v {
            u16::MAX => prev,
            0 => None,
            v => Some(v),
        };
        cur = (ch(o.chan1_raw, cur.0), ch(o.chan3_raw, cur.1));
        let rc = match cur {
            (Some(s), Some(t)) => Some((s as f64, t as f64)),
            _ => None,
        };
        out.push((map.boot(*stamp as f64 * 1e-6), rc));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// The autopilot's loop: ticks every `period` s at `phase` (s) of it.
#[derive(Debug, Clone, Copy)]
struct Loop {
    period: f64,
    phase: f64,
}

impl Loop {
    /// The loop of `hz` whose ticks the servo reports were sent on: the circular mean of their
    /// times modulo the period (a report goes out in the loop that wrote the servos).
    fn of(hz: f64, reports: &[(f64, (f64, f64))]) -> Loop {
        let period = 1.0 / hz;
        let w = std::f64::consts::TAU / period;
        let (c, s) = reports.iter().fold((0.0, 0.0), |(c, s), (t, _)| {
            let t = t.rem_euclid(period);
            (c + (w * t).cos(), s + (w * t).sin())
        });
        let phase = if c == 0.0 && s == 0.0 {
            0.0
        } else {
            s.atan2(c).rem_euclid(std::f64::consts::TAU) / w
        };
        Loop { period, phase }
    }

    /// The first tick at or after `t`, less [`TICK_EPS_S`]: a report of that tick, stamped
    /// with its time, shows its output however the times round.
    fn next(&self, t: f64) -> f64 {
        self.phase + ((t - self.phase) / self.period).ceil() * self.period - TICK_EPS_S
    }
}

/// The chain's output over time for the overrides `ovr` taking effect `delay` after their
/// instants, at the next tick of the autopilot's loop `lp`: the tick that first sees an
/// override sets the steering and takes the throttle one slew step (`slew` %/s times the
/// period) toward it, each later tick one more, and of two overrides before the same tick only
/// the later counts (Rover's `set_servos` through `AP_MotorsUGV::output`, which slews in the
/// call that takes the new demand).
fn simulate(
    ovr: &[(f64, Option<(f64, f64)>)],
    chain: &ManualChain,
    slew: f64,
    lp: Loop,
    delay: f64,
) -> Vec<(f64, Option<(f64, f64)>)> {
    let mut out = Vec::with_capacity(ovr.len() * 2);
    // (steering demand, throttle target, throttle after the slew)
    let mut state: Option<(f64, f64, f64)> = None;
    for (k, (t, rc)) in ovr.iter().enumerate() {
        let t = lp.next(t + delay);
        let end = ovr.get(k + 1).map_or(t + 1.0, |n| lp.next(n.0 + delay));
        if end <= t {
            continue;
        }
        state = rc.map(|rc| {
            let (st, th) = chain.manual_demand(rc);
            // The first override after none: the throttle is taken as already there.
            let prev = state.map_or(th, |s| s.2);
            (st, th, prev)
        });
        let Some((st, target, mut th)) = state else {
            out.push((t, None));
            continue;
        };
        // Both on the loop's grid: a whole number of ticks, at least one.
        let ticks = ((end - t) / lp.period).round().max(1.0) as usize;
        for i in 0..ticks {
            th = slew_toward(th, target, slew, lp.period);
            let tt = t + i as f64 * lp.period;
            out.push((tt, Some(chain.servo_for_demand((st, th)))));
            if th == target {
                break;
            }
        }
        state = Some((st, target, th));
    }
    out
}

/// How far the track is from each servo report (us, steering plus throttle), `None` where it
/// does not know.
fn mismatches(track: &ServoTrack, reports: &[(f64, (f64, f64))]) -> Vec<Option<f64>> {
    reports
        .iter()
        .map(|(t, (s, th))| {
            track
                .at(*t)
                .map(|(ts, tth)| (ts - s).abs() + (tth - th).abs())
        })
        .collect()
}

/// The servo track of a tlog's recorded overrides, in autopilot time (s since boot), kept
/// between the servo `reports` (autopilot time, PWM) it reproduces; `None` when the log has
/// no overrides or they do not explain the reports.
pub fn track(
    recs: &[Record],
    ap: u32,
    chain: &ManualChain,
    slew_pct_s: f64,
    loop_hz: f64,
    reports: &[(f64, (f64, f64))],
) -> Option<ServoTrack> {
    let lp = Loop::of(loop_hz, reports);
    let frames: Vec<(f64, f64)> = recs
        .iter()
        .filter(|(_, h, _)| h.system_id == ap && h.component_id == 1)
        .filter_map(|(s, _, m)| {
            let boot = match m {
                MavMessage::ATTITUDE(a) => a.time_boot_ms as f64 * 1e-3,
                MavMessage::GLOBAL_POSITION_INT(g) => g.time_boot_ms as f64 * 1e-3,
                _ => return None,
            };
            Some((*s as f64 * 1e-6, boot))
        })
        .collect();
    let map = ClockMap::new(frames)?;
    let ovr = overrides(recs, ap, &map);
    if ovr.len() < MIN_OVERRIDES || reports.is_empty() {
        return None;
    }
    let score = |delay: f64| -> (f64, ServoTrack) {
        let track = ServoTrack {
            points: simulate(&ovr, chain, slew_pct_s, lp, delay),
        };
        let s = mismatches(&track, reports)
            .iter()
            .flatten()
            .map(|m| m.min(MISMATCH_CAP_US))
            .sum::<f64>();
        (s, track)
    };
    // Every fourth candidate, then the candidates around the best of those.
    let best = |from: f64, to: f64, step: f64| {
        let n = ((to - from) / step).round() as usize;
        (0..=n)
            .map(|i| from + i as f64 * step)
            .map(|d| (d, score(d).0))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let (coarse, _) = best(DELAY_MIN_S, DELAY_MAX_S, 4.0 * DELAY_STEP_S)?;
    let (delay, _) = best(
        coarse - 4.0 * DELAY_STEP_S,
        coarse + 4.0 * DELAY_STEP_S,
        DELAY_STEP_S,
    )?;
    let (_, track) = score(delay);
    let ok: Vec<bool> = mismatches(&track, reports)
        .iter()
        .map(|m| m.is_some_and(|m| m <= MATCH_US))
        .collect();
    let matched = ok.iter().filter(|o| **o).count() as f64 / reports.len() as f64;
    let pct = (100.0 * matched).round();
    if matched < MIN_MATCHED {
        tracing::warn!(
            "tlog: the {} recorded overrides reproduce only {pct} % of the servo reports; \
             the reports alone time the servo changes",
            ovr.len()
        );
        return None;
    }
    tracing::info!(
        "tlog: {} recorded overrides time the servo changes ({pct} % of the servo reports \
         reproduced, {:.1} ms after their stamps)",
        ovr.len(),
        delay * 1e3
    );
    Some(trusted(track, reports, &ok))
}

/// `track` kept only between two consecutive reports it reproduces (`ok`): unknown before
/// the first report, after the last, and over each interval with an end not reproduced.
fn trusted(track: ServoTrack, reports: &[(f64, (f64, f64))], ok: &[bool]) -> ServoTrack {
    let mut points = Vec::with_capacity(track.points.len() + reports.len());
    let mut i = 0;
    for (k, w) in reports.windows(2).enumerate() {
        let (from, to) = (w[0].0, w[1].0);
        while i < track.points.len() && track.points[i].0 <= from {
            i += 1;
        }
        if !(ok[k] && ok[k + 1]) {
            points.push((from, None));
            continue;
        }
        points.push((from, track.at(from)));
        while i < track.points.len() && track.points[i].0 < to {
            points.push(track.points[i]);
            i += 1;
        }
    }
    if let Some((last, _)) = reports.last() {
        points.push((*last, None));
    }
    ServoTrack { points }
}

#[cfg(all(test, feature = "sim"))]
#[path = "overrides_tests.rs"]
mod tests;
