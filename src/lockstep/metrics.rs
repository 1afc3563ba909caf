//! Control quality judged on the simulator's truth: p95 and worst position error, RMS and
//! worst heading error over a window, and the settle time (from when the boat stays within a
//! tolerance to the end).

use holdfast_core::model::frames::Pose;
use holdfast_sitl::physics::Truth;

use crate::companion::report::errors;

/// Statistics of a hold, over `[from, to]` of simulated time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldMetrics {
    pub from: f64,
    pub to: f64,
    pub samples: usize,
    pub p95_position_m: f64,
    pub max_position_m: f64,
    pub rms_position_m: f64,
    pub rms_heading_deg: f64,
    pub max_heading_deg: f64,
    /// Simulated time from which the boat stayed within the tolerance to the end of the
    /// truth log; `None` if it was outside at the end.
    pub settled_at: Option<f64>,
}

/// Distance (m) and heading error (deg, absolute) of `t` from `target`, as the companion
/// reports them (`report::errors`).
pub fn error(t: &Truth, target: &Pose) -> (f64, f64) {
    let (d, h) = errors(&Pose::new(t.eta[0], t.eta[1], t.eta[2]), target);
    (d, h.abs().to_degrees())
}

/// The `q` quantile (0..1) of `v` by the nearest-rank method; NaN for an empty slice.
pub fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

/// When the boat entered `(tol_m, tol_deg)` of `target` for good (searched over the whole
/// log, from `from` on).
pub fn settled_at(
    truth: &[Truth],
    target: &Pose,
    from: f64,
    tol_m: f64,
    tol_deg: f64,
) -> Option<f64> {
    let mut at = None;
    for s in truth.iter().filter(|s| s.t >= from) {
        let (d, h) = error(s, target);
        if d <= tol_m && h <= tol_deg {
            at.get_or_insert(s.t);
        } else {
            at = None;
        }
    }
    at
}

/// Statistics of `truth` against `target` over `[from, to]`, with the settle time for the
/// tolerance `(tol_m, tol_deg)` searched from `settle_from`.
pub fn hold_metrics(
    truth: &[Truth],
    target: &Pose,
    from: f64,
    to: f64,
    settle_from: f64,
    tol: (f64, f64),
) -> HoldMetrics {
    let window: Vec<(f64, f64)> = truth
        .iter()
        .filter(|s| s.t >= from && s.t <= to)
        .map(|s| error(s, target))
        .collect();
    let n = window.len();
    let mut d: Vec<f64> = window.iter().map(|e| e.0).collect();
    let rms = |f: &dyn Fn(&(f64, f64)) -> f64| {
        (window.iter().map(|e| f(e).powi(2)).sum::<f64>() / n.max(1) as f64).sqrt()
    };
    HoldMetrics {
        from,
        to,
        samples: n,
        p95_position_m: quantile(&mut d, 0.95),
        max_position_m: window.iter().map(|e| e.0).fold(f64::NAN, f64::max),
        rms_position_m: rms(&|e| e.0),
        rms_heading_deg: rms(&|e| e.1),
        max_heading_deg: window.iter().map(|e| e.1).fold(f64::NAN, f64::max),
        settled_at: settled_at(truth, target, settle_from, tol.0, tol.1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn at(t: f64, x: f64, psi: f64) -> Truth {
        Truth {
            t,
            eta: Vector3::new(x, 0.0, psi),
            ..Default::default()
        }
    }

    #[test]
    fn statistics_of_a_known_track() {
        // 100 samples: x = 0.00 .. 0.99 m, heading 0.
        let truth: Vec<Truth> = (0..100)
            .map(|i| at(i as f64, i as f64 / 100.0, 0.0))
            .collect();
        let m = hold_metrics(&truth, &Pose::default(), 0.0, 99.0, 0.0, (0.5, 5.0));
        assert_eq!(m.samples, 100);
        assert!(
            (m.p95_position_m - 0.94).abs() < 1e-12,
            "{}",
            m.p95_position_m
        );
        assert!((m.max_position_m - 0.99).abs() < 1e-12);
        assert_eq!(m.settled_at, None, "outside at the end");
        let back: Vec<Truth> = (0..100)
            .map(|i| at(i as f64, 1.0 - i as f64 / 100.0, 0.0))
            .collect();
        let m = hold_metrics(&back, &Pose::default(), 50.0, 99.0, 0.0, (0.5, 5.0));
        assert_eq!(m.settled_at, Some(50.0));
        assert_eq!(m.samples, 50);
        // A heading error wraps: 350 deg is 10 deg off.
        let h = [at(0.0, 0.0, 350f64.to_radians())];
        let m = hold_metrics(&h, &Pose::default(), 0.0, 1.0, 0.0, (0.5, 5.0));
        assert!((m.rms_heading_deg - 10.0).abs() < 1e-9);
        assert_eq!(m.settled_at, None);
    }
}
