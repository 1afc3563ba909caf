//! Staleness: holdfast lets go when the position or attitude it steers on is older than the
//! stale limit (`engage.stale_limit_s`, HF_STALE_S) in autopilot time.

use super::telemetry::Telemetry;
use super::time::{ApClock, WallTime};

/// The age (s) of the oldest of position and attitude at `now`, if that makes them stale.
///
/// Autopilot time is extrapolated from the wall clock here. A HEARTBEAT heard while the data
/// was already going stale shows that the autopilot is running and sending, but not
/// telemetry. Without one (the autopilot process, or holdfast's own reader, was not
/// scheduled), wait for it, or for twice the limit.
pub fn stale_age(
    tel: &Telemetry,
    clock: &ApClock,
    now: WallTime,
    limit: f64,
    last_heartbeat: Option<WallTime>,
) -> Option<f64> {
    let ap_now = clock.now(now).unwrap_or(0.0);
    if tel.fresh(ap_now, limit) {
        return None;
    }
    let age = tel.age(ap_now);
    let alive = match (age, last_heartbeat) {
        (Some(age), Some(hb)) => clock
            .wall_at(ap_now - age + 0.8 * limit)
            .is_none_or(|w| hb >= w),
        _ => true,
    };
    let age = age.unwrap_or(f64::INFINITY);
    (alive || age > 2.0 * limit).then_some(age)
}

/// The wall time at which the telemetry goes stale.
pub fn deadline(tel: &Telemetry, clock: &ApClock, limit: f64) -> Option<WallTime> {
    let (p, a) = (tel.position()?, tel.attitude()?);
    clock.wall_at(p.t.min(a.t) + limit)
}
