//! The autopilot's clock as seen from the companion.
//!
//! Controller steps, staleness, timeouts and report rates are all in the autopilot's time
//! (`time_boot_ms`), so that holdfast behaves the same against a SITL running at any speed-up.
//! Between samples, and when telemetry stops altogether (which is exactly when staleness must
//! be noticed), autopilot time is extrapolated from the wall clock at the measured rate of the
//! autopilot clock relative to the wall clock (1 on a real boat, the speed-up in a SITL).

use std::time::{Duration, Instant};

/// Shortest wall-clock window over which a rate is measured.
const MIN_WINDOW: f64 = 0.3;
/// Wall-clock length after which the measurement window restarts (keeps the rate current).
const MAX_WINDOW: f64 = 3.0;
/// Rates outside this range are measurement garbage.
const RATE_RANGE: (f64, f64) = (0.05, 200.0);

#[derive(Debug, Clone)]
pub struct ApClock {
    /// Latest (wall, autopilot s) pair.
    last: Option<(Instant, f64)>,
    /// Start of the current measurement window.
    window: Option<(Instant, f64)>,
    rate: f64,
    measured: bool,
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
    pub fn observe(&mut self, wall: Instant, t: f64) {
        if let Some((_, t_last)) = self.last {
            if t + 1.0 < t_last {
                // Reboot: start over, keep the rate.
                self.window = None;
            } else if t < t_last {
                return;
            }
        }
        self.last = Some((wall, t));
        match self.window {
            None => self.window = Some((wall, t)),
            Some((w0, t0)) => {
                let dw = wall.saturating_duration_since(w0).as_secs_f64();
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
    pub fn now(&self, wall: Instant) -> Option<f64> {
        let (w, t) = self.last?;
        Some(t + wall.saturating_duration_since(w).as_secs_f64() * self.rate)
    }

    /// The wall instant at which autopilot time reaches `t` (never before the last sample).
    pub fn wall_at(&self, t: f64) -> Option<Instant> {
        let (w, t_last) = self.last?;
        let dt = ((t - t_last) / self.rate).max(0.0);
        Some(w + Duration::from_secs_f64(dt.min(1e6)))
    }

    /// Wall duration of `dt` autopilot seconds.
    pub fn wall_duration(&self, dt: f64) -> Duration {
        Duration::from_secs_f64((dt / self.rate).clamp(0.0, 1e6))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measures_a_speed_up_and_extrapolates() {
        let w0 = Instant::now();
        let mut c = ApClock::new();
        assert!(c.now(w0).is_none());
        for i in 0..=20 {
            let wall = w0 + Duration::from_millis(50 * i);
            c.observe(wall, 10.0 + 0.05 * i as f64 * 5.0);
        }
        assert!((c.rate() - 5.0).abs() < 1e-6, "{}", c.rate());
        let end = w0 + Duration::from_millis(1000);
        let later = end + Duration::from_millis(100);
        assert!((c.now(later).unwrap() - (15.0 + 0.5)).abs() < 1e-6);
        let at = c.wall_at(16.0).unwrap();
        assert!((at.duration_since(end).as_secs_f64() - 0.2).abs() < 1e-6);
        assert!((c.wall_duration(0.5).as_secs_f64() - 0.1).abs() < 1e-9);
    }

    #[test]
    fn out_of_order_is_ignored_and_reboot_restarts() {
        let w0 = Instant::now();
        let mut c = ApClock::new();
        c.observe(w0, 100.0);
        c.observe(w0 + Duration::from_millis(10), 99.9);
        assert_eq!(c.now(w0), Some(100.0));
        c.observe(w0 + Duration::from_millis(20), 0.5);
        assert!((c.now(w0 + Duration::from_millis(20)).unwrap() - 0.5).abs() < 1e-9);
    }
}
