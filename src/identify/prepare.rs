//! From a [`DriveLog`] to the uniform series the fit works on (`holdfast_core::ident::Series`):
//! resampled to a fixed rate, heading unwrapped, ground velocity rotated into the body
//! (`frames::body_velocity_from_ned`), and the PWM turned into the `tau` acting on the hull
//! through the actuator model with its thrust lag and azimuth slew, as the SITL's physics
//! applies them (`holdfast_sitl::physics::Physics::step`). A gap in the log splits the series.

use holdfast_core::actuator::{ActuatorParams, ThrusterResponse};
use holdfast_core::ident::Series;
use holdfast_core::model::frames::{body_velocity_from_ned, psi_to_yaw_ned, wrap_pi};
use holdfast_core::model::vessel::Tau;
use nalgebra::Vector3;

use super::log::{DriveLog, DriveSample, ServoTrack};

/// A gap longer than this (s) splits the log.
const MAX_GAP_S: f64 = 1.0;
/// Actuator sub-steps per sample.
const SUBSTEPS: usize = 10;

/// The actuator's response ([`ThrusterResponse`], as the SITL's physics renders it) averaged
/// over a sample.
struct Thruster<'a> {
    a: &'a ActuatorParams,
    response: ThrusterResponse,
}

impl Thruster<'_> {
    /// Advance `dt` from `t0` with the PWM `pwm_at(t)` of each sub-step's midpoint; returns
    /// the mean `tau` over the step.
    fn step(&mut self, pwm_at: &mut dyn FnMut(f64) -> (f64, f64), t0: f64, dt: f64) -> Tau {
        let h = dt / SUBSTEPS as f64;
        let mut sum = Tau::zeros();
        for k in 0..SUBSTEPS {
            let (steering, throttle) = pwm_at(t0 + (k as f64 + 0.5) * h);
            sum += self.response.step(self.a, steering, throttle, h);
        }
        sum / SUBSTEPS as f64
    }
}

/// Linear interpolation between samples `a` and `b` at fraction `f`.
fn lerp(a: f64, b: f64, f: f64) -> f64 {
    a + (b - a) * f
}

/// The usable samples (finite, with PWM) cut at gaps into runs of at least `min_s` seconds.
fn runs(samples: &[DriveSample], min_s: f64) -> Vec<Vec<DriveSample>> {
    let ok = |s: &DriveSample| {
        s.t.is_finite()
            && s.east.is_finite()
            && s.north.is_finite()
            && s.psi.is_finite()
            && s.pwm.is_some_and(|(a, b)| a.is_finite() && b.is_finite())
            && s.vel_en.is_none_or(|(a, b)| a.is_finite() && b.is_finite())
            && s.yaw_rate.is_none_or(f64::is_finite)
    };
    let mut out: Vec<Vec<DriveSample>> = Vec::new();
    let mut cur: Vec<DriveSample> = Vec::new();
    for s in samples.iter().filter(|s| ok(s)) {
        if cur
            .last()
            .is_some_and(|p| !(s.t > p.t && s.t - p.t <= MAX_GAP_S))
        {
            out.push(std::mem::take(&mut cur));
        }
        cur.push(*s);
    }
    out.push(cur);
    out.retain(|r| r.len() >= 2 && r[r.len() - 1].t - r[0].t >= min_s);
    out
}

/// How much older than its sample a logged ground velocity is, on average (s): a fix held
/// over several samples is half its hold time old, less the half interval any sample is
/// (0 for velocities that change at every sample, or that the log lacks).
fn velocity_age(run: &[DriveSample]) -> f64 {
    let changes = run
        .windows(2)
        .filter(|w| w[1].vel_en != w[0].vel_en)
        .count();
    if changes == 0 || run.iter().any(|s| s.vel_en.is_none()) {
        return 0.0;
    }
    let hold = (run[run.len() - 1].t - run[0].t) / changes as f64;
    (0.5 * (hold - median_interval(run))).clamp(0.0, 1.0)
}

/// How old the log's ground velocity is on average (s), over the stretches of `log` used for
/// the fit, weighted by duration: a fix held over several samples is half its hold time old,
/// less the half interval any sample is.
pub fn log_velocity_age(log: &DriveLog, min_s: f64) -> f64 {
    let (mut sum, mut total) = (0.0, 0.0);
    for r in runs(&log.samples, min_s) {
        let d = r[r.len() - 1].t - r[0].t;
        sum += velocity_age(&r) * d;
        total += d;
    }
    if total > 0.0 {
        sum / total
    } else {
        0.0
    }
}

/// The median time between a run's samples (s).
fn median_interval(run: &[DriveSample]) -> f64 {
    let mut d: Vec<f64> = run.windows(2).map(|w| w[1].t - w[0].t).collect();
    if d.is_empty() {
        return 0.0;
    }
    let mid = d.len() / 2;
    *d.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// Resample one run to `rate_hz`.
fn resample(
    run: &[DriveSample],
    track: Option<&ServoTrack>,
    rate_hz: f64,
    a: &ActuatorParams,
    velocity_lag_s: f64,
    command_lead: f64,
) -> Series {
    let dt = 1.0 / rate_hz;
    // Unwrapped heading.
    let mut psi = Vec::with_capacity(run.len());
    for (i, s) in run.iter().enumerate() {
        psi.push(if i == 0 {
            s.psi
        } else {
            psi[i - 1] + wrap_pi(s.psi - run[i - 1].psi)
        });
    }
    let n = ((run[run.len() - 1].t - run[0].t) / dt).floor() as usize + 1;
    let mut out = Series {
        dt,
        ..Series::default()
    };
    let mut thruster = Thruster {
        a,
        response: ThrusterResponse::default(),
    };
    let (mut j, mut jv) = (0, 0);
    // Velocities a log lacks come from differences of positions and heading.
    let vel = |k: usize| -> (f64, f64) {
        run[k].vel_en.unwrap_or_else(|| {
            let (p, q) = (k.saturating_sub(1), (k + 1).min(run.len() - 1));
            let h = (run[q].t - run[p].t).max(1e-3);
            (
                (run[q].east - run[p].east) / h,
                (run[q].north - run[p].north) / h,
            )
        })
    };
    let rate = |k: usize, psi: &[f64]| -> f64 {
        run[k].yaw_rate.unwrap_or_else(|| {
            let (p, q) = (k.saturating_sub(1), (k + 1).min(run.len() - 1));
            (psi[q] - psi[p]) / (run[q].t - run[p].t).max(1e-3)
        })
    };
    // Settle the thruster on the first command.
    let trim = (a.pwm_trim, a.pwm_trim);
    let first = run[0].pwm.unwrap_or(trim);
    thruster.step(&mut |_| first, 0.0, 5.0);
    // A logged PWM is a sample of a command that changed somewhere in the interval before
    // it (or earlier still, when the log's clock is the receiver's): each is taken to act
    // `lead` intervals before the instant it was reported (`pwm_age` before its sample).
    // Where the log's servo track knows the PWM, it is that.
    let lead = command_lead * median_interval(run);
    let mut jp = 0;
    let mut pwm_at = move |tt: f64| -> (f64, f64) {
        while jp + 1 < run.len() && run[jp + 1].t - run[jp + 1].pwm_age - lead <= tt {
            jp += 1;
        }
        track
            .and_then(|k| k.at(tt))
            .unwrap_or(run[jp].pwm.unwrap_or(trim))
    };
    for i in 0..n {
        let t = run[0].t + i as f64 * dt;
        while j + 2 < run.len() && run[j + 1].t <= t {
            j += 1;
        }
        let (s0, s1) = (&run[j], &run[(j + 1).min(run.len() - 1)]);
        let f = if s1.t > s0.t {
            ((t - s0.t) / (s1.t - s0.t)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let k1 = (j + 1).min(run.len() - 1);
        // The ground velocity of instant t arrives `velocity_lag_s` later.
        let tv = t + velocity_lag_s;
        while jv + 2 < run.len() && run[jv + 1].t <= tv {
            jv += 1;
        }
        let kv = (jv + 1).min(run.len() - 1);
        let fv = if run[kv].t > run[jv].t {
            ((tv - run[jv].t) / (run[kv].t - run[jv].t)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (ve0, vn0) = vel(jv);
        let (ve1, vn1) = vel(kv);
        let (ve, vn) = (lerp(ve0, ve1, fv), lerp(vn0, vn1, fv));
        let p = lerp(psi[j], psi[k1], f);
        let r = lerp(rate(j, &psi), rate(k1, &psi), f);
        let yaw = psi_to_yaw_ned(p);
        // body_velocity_from_ned takes the NED yaw rate (clockwise).
        let nu = body_velocity_from_ned(vn, ve, yaw, -r);
        out.t.push(t);
        out.east.push(lerp(s0.east, s1.east, f));
        out.north.push(lerp(s0.north, s1.north, f));
        out.psi.push(p);
        out.nu.push(Vector3::new(nu[0], nu[1], nu[2]));
        out.tau.push(thruster.step(&mut pwm_at, t, dt));
    }
    out
}

/// The log as uniform series, one per stretch without gaps of at least `min_s` seconds. The
/// ground velocity is taken `velocity_lag_s` after each instant: a GPS reports the velocity of its fix, held until the
/// next (on average half a fix period late), and rotating it with the current heading in a
/// turn would show a side slip that is not there. Each logged PWM acts from `command_lead`
/// of the log's median sample interval before its timestamp.
pub fn segments(
    log: &DriveLog,
    rate_hz: f64,
    a: &ActuatorParams,
    min_s: f64,
    velocity_lag_s: f64,
    command_lead: f64,
) -> Vec<Series> {
    runs(&log.samples, min_s)
        .iter()
        .map(|r| {
            let track = log.servo_track.as_ref();
            resample(r, track, rate_hz, a, velocity_lag_s, command_lead)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::log::LogKind;

    /// 5 s at 10 Hz, throttle up from sample 21 on, each PWM reported `age` s before its
    /// sample (a servo stream at another phase than the positions').
    fn log(age: f64) -> DriveLog {
        let samples = (0..50)
            .map(|i| DriveSample {
                t: i as f64 * 0.1,
                east: 0.0,
                north: 0.0,
                psi: 0.0,
                yaw_rate: Some(0.0),
                vel_en: Some((0.0, 0.0)),
                pwm: Some((1500.0, if i >= 21 { 1800.0 } else { 1500.0 })),
                pwm_age: age,
            })
            .collect();
        DriveLog {
            kind: LogKind::Tlog,
            samples,
            params: Default::default(),
            servo_track: None,
        }
    }

    /// The first sample interval with thrust.
    fn first_thrust(age: f64) -> usize {
        let s = &segments(&log(age), 10.0, &ActuatorParams::default(), 1.0, 0.0, 0.75)[0];
        s.tau.iter().position(|t| t[0] > 0.0).expect("thrust")
    }

    /// A PWM acts from `command_lead` intervals before the instant the log reported it, not
    /// before the position sample it was paired with: reported 0.06 s earlier, the change
    /// (at 2.1 - 0.075 s without the age) moves into the interval before.
    #[test]
    fn a_servo_report_acts_from_its_own_instant() {
        assert_eq!(first_thrust(0.0), 20);
        assert_eq!(first_thrust(0.06), 19);
    }
}
