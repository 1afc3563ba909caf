//! Time inside the companion. Nothing here reads a clock: the caller hands in
//! [`WallTime`], seconds of its own monotonic clock (the async shell's `tokio::time::Instant`
//! since start, or the simulated time of the lock-step harness), and the autopilot's time
//! (`time_boot_ms`) comes in the messages.
//!
//! Controller steps, staleness, timeouts and report rates are all in the autopilot's time, so
//! that holdfast behaves the same against a SITL running at any speed-up. Between samples, and
//! when telemetry stops altogether (which is exactly when staleness must be noticed),
//! [`ApClock`] extrapolates autopilot time from wall time at the measured rate of the autopilot
//! clock relative to the wall clock (1 on a real boat, the speed-up in a SITL).

use std::ops::{Add, Sub};

/// Seconds on the caller's monotonic clock.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Default)]
pub struct WallTime(pub f64);

impl WallTime {
    pub fn secs(self) -> f64 {
        self.0
    }

    /// Seconds from `earlier` to `self`, never negative.
    pub fn since(self, earlier: WallTime) -> f64 {
        (self.0 - earlier.0).max(0.0)
    }
}

impl Add<f64> for WallTime {
    type Output = WallTime;
    fn add(self, dt: f64) -> WallTime {
        WallTime(self.0 + dt)
    }
}

impl Sub for WallTime {
    type Output = f64;
    fn sub(self, other: WallTime) -> f64 {
        self.0 - other.0
    }
}

/// Shortest wall-clock window over which a rate is measured.
const MIN_WINDOW: f64 = 0.3;
/// Wall-clock length after which the measurement window restarts (keeps the rate current).
const MAX_WINDOW: f64 = 3.0;
/// Rates outside this range are measurement garbage.
const RATE_RANGE: (f64, f64) = (0.05, 200.0);
/// A timestamp this far (s) behind the last is an autopilot reboot.
const REBOOT_JUMP: f64 = 1.0;

/// The autopilot's clock as seen from the companion.
#[derive(Debug, Clone)]
pub struct ApClock {
    /// Latest (wall, autopilot s) pair.
    last: Option<(WallTime, f64)>,
    /// Start of the current measurement window.
    window: Option<(WallTime, f64)>,
    rate: f64,
    measured: bool,
    /// When `time_boot_ms` last advanced.
    advanced_at: Option<WallTime>,
    /// It went back by more than a second (a reboot), not yet reported.
    reset: bool,
}

impl Default for ApClock {
    fn default() -> Self {
        ApClock::new()
    }
}

impl ApClock {
    pub fn new() -> Self {
        ApClock {
            last: None,
            window: None,
            rate: 1.0,
            measured: false,
            advanced_at: None,
            reset: false,
        }
    }

    /// The autopilot's clock went back (a reboot) since the last call.
    pub fn take_reset(&mut self) -> bool {
        std::mem::take(&mut self.reset)
    }

    /// Autopilot seconds, at the measured rate, for which messages have kept arriving with a
    /// `time_boot_ms` that does not advance (0 while it advances).
    pub fn frozen_for(&self) -> f64 {
        match (self.advanced_at, self.last) {
            (Some(adv), Some((w, _))) => w.since(adv) * self.rate,
            _ => 0.0,
        }
    }

    /// Autopilot seconds per wall second (1 until measured).
    pub fn rate(&self) -> f64 {
        self.rate
    }

    pub fn is_synced(&self) -> bool {
        self.last.is_some()
    }

    /// A message stamped `t` (autopilot s) arrived at `wall`.
    pub fn observe(&mut self, wall: WallTime, t: f64) {
        match self.last {
            Some((_, t_last)) if t + REBOOT_JUMP < t_last => {
                // Reboot: start over, keep the rate.
                self.window = None;
                self.reset = true;
                self.advanced_at = Some(wall);
            }
            Some((_, t_last)) if t < t_last => return,
            Some((_, t_last)) if t == t_last => {
                // No advance: nothing to measure a rate from (a frozen clock would drag it).
                self.last = Some((wall, t));
                return;
            }
            _ => self.advanced_at = Some(wall),
        }
        self.last = Some((wall, t));
        match self.window {
            None => self.window = Some((wall, t)),
            Some((w0, t0)) => {
                let dw = wall.since(w0);
                if dw >= MIN_WINDOW {
                    let r = (t - t0) / dw;
                    if (RATE_RANGE.0..=RATE_RANGE.1).contains(&r) {
                        // The first measurement replaces the guess; later ones are smoothed.
                        self.rate = if self.measured {
                            0.7 * self.rate + 0.3 * r
                        } else {
                            r
                        };
                        self.measured = true;
                    }
                    if dw >= MAX_WINDOW {
                        self.window = Some((wall, t));
                    }
                }
            }
        }
    }

    /// Autopilot time (s) at `wall`; `None` before the first sample.
    pub fn now(&self, wall: WallTime) -> Option<f64> {
        let (w, t) = self.last?;
        Some(t + wall.since(w) * self.rate)
    }

    /// The wall time at which autopilot time reaches `t` (never before the last sample).
    pub fn wall_at(&self, t: f64) -> Option<WallTime> {
        let (w, t_last) = self.last?;
        let dt = ((t - t_last) / self.rate).clamp(0.0, 1e6);
        Some(w + dt)
    }

    /// Wall seconds of `dt` autopilot seconds.
    pub fn wall_duration(&self, dt: f64) -> f64 {
        (dt / self.rate).clamp(0.0, 1e6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measures_a_speed_up_and_extrapolates() {
        let w0 = WallTime(7.0);
        let mut c = ApClock::new();
        assert!(c.now(w0).is_none());
        for i in 0..=20 {
            c.observe(w0 + 0.05 * i as f64, 10.0 + 0.05 * i as f64 * 5.0);
        }
        assert!((c.rate() - 5.0).abs() < 1e-6, "{}", c.rate());
        let end = w0 + 1.0;
        assert!((c.now(end + 0.1).unwrap() - (15.0 + 0.5)).abs() < 1e-6);
        let at = c.wall_at(16.0).unwrap();
        assert!((at.since(end) - 0.2).abs() < 1e-6);
        assert!((c.wall_duration(0.5) - 0.1).abs() < 1e-9);
    }

    #[test]
    fn out_of_order_is_ignored_and_reboot_restarts() {
        let w0 = WallTime(0.0);
        let mut c = ApClock::new();
        c.observe(w0, 100.0);
        c.observe(w0 + 0.01, 99.9);
        assert_eq!(c.now(w0), Some(100.0));
        assert!(!c.take_reset());
        c.observe(w0 + 0.02, 0.5);
        assert!((c.now(w0 + 0.02).unwrap() - 0.5).abs() < 1e-9);
        assert!(c.take_reset(), "a reboot is reported");
        assert!(!c.take_reset(), "once");
    }

    #[test]
    fn a_frozen_clock_is_measured() {
        let mut c = ApClock::new();
        for i in 0..10 {
            c.observe(WallTime(0.1 * i as f64), 0.1 * i as f64);
            c.observe(WallTime(0.1 * i as f64 + 1e-4), 0.1 * i as f64);
        }
        assert!(
            c.frozen_for() < 1e-3,
            "two messages of one time are no freeze"
        );
        for i in 10..20 {
            c.observe(WallTime(0.1 * i as f64), 0.9);
        }
        assert!((c.frozen_for() - 1.0).abs() < 1e-6, "{}", c.frozen_for());
        c.observe(WallTime(2.0), 2.0);
        assert_eq!(c.frozen_for(), 0.0);
    }
}
