//! The output error's weights: each output (`u, v, r`, east, north) weighted by the inverse
//! of its residual RMS, separately in two classes of samples, those within
//! [`AFTER_CHANGE_S`] of a change of the command and the others.
//!
//! Why two classes: a log samples the servo PWM (10 Hz), not the instant the command changed,
//! so every change acts up to half an interval early or late in the fit. Its error decays
//! with the yaw damping, seconds after the change; elsewhere the yaw rate (the SITL's gyro)
//! fits to 2-3e-5 rad/s, against 3-4e-4 rad/s after the changes (guided drives of the heavy
//! hull). Weighted by one RMS over all samples, the yaw rate's weight is set by the errors
//! after the changes, which are not noise but of one sign for seconds, and the fit explains
//! them with the sway (the Munk moment `(m11 - m22) u v` of eq (7)). On the heavy hull's
//! guided drives (`examples/identify_sweep.rs`, seeds 1-20, the recorded servo PWM exact):
//! one class, 4 of 20 within issue 12's bounds (median `a23` error 0.025); two, 20 of 20
//! (0.009). Each class weighted by its own RMS is the least squares of noise whose level
//! differs between the classes (its maximum likelihood), and the yaw rate after a change
//! counts for what it is worth.

use super::Series;

/// How long after a change of the command (s) a sample is in the "after a change" class:
/// the timing error of a change decays with the yaw damping (1/|a33|, 1.3-3 s for the hulls
/// measured). 1.5 s and 5 s gave 79 of 80 guided drives within issue 12's bounds where 3 s
/// gave 80 (seeds 1-20).
pub const AFTER_CHANGE_S: f64 = 3.0;
/// A change of `tau` (either component) between samples larger than this is a command
/// change: a step of the thruster (after its lag) or a turn of the azimuth.
pub const CHANGE_TAU: f64 = 0.01;
/// A class with fewer samples takes the other class's weights.
const MIN_CLASS_SAMPLES: usize = 50;

/// For each sample of `s`: whether the command changed within [`AFTER_CHANGE_S`] before it.
pub fn after_change(s: &Series) -> Vec<bool> {
    let span = (AFTER_CHANGE_S / s.dt).round() as usize;
    let mut last: Option<usize> = None;
    (0..s.len())
        .map(|i| {
            if i > 0 && (s.tau[i] - s.tau[i - 1]).abs().max() > CHANGE_TAU {
                last = Some(i);
            }
            last.is_some_and(|l| i - l <= span)
        })
        .collect()
}

/// A window of the fit: segment, samples `[from, to)`, start state.
pub type Window = (usize, usize, usize, [f64; 6]);

/// The weights of `k` outputs in the two classes (index 1: after a change), each segment's
/// classes by sample, and the class of each residual sample in the order the output error
/// writes them (window by window, samples `from + 1 .. to`).
#[derive(Debug, Clone)]
pub struct Weights {
    pub w: [[f64; 5]; 2],
    after: Vec<Vec<bool>>,
    class: Vec<usize>,
    k: usize,
}

/// [`Weights`] of one segment.
#[derive(Debug, Clone, Copy)]
pub struct SegmentWeights<'a> {
    w: &'a [[f64; 5]; 2],
    after: &'a [bool],
}

impl SegmentWeights<'_> {
    /// The weights of the outputs at sample `i`.
    pub fn at(&self, i: usize) -> &[f64; 5] {
        &self.w[self.after.get(i).copied().unwrap_or(false) as usize]
    }
}

impl Weights {
    /// Unit weights for the windows `wins` over `segments`, `k` outputs per sample.
    pub fn new(segments: &[Series], wins: &[Window], k: usize) -> Self {
        let after: Vec<Vec<bool>> = segments.iter().map(after_change).collect();
        let class = wins
            .iter()
            .flat_map(|&(seg, from, to, _)| {
                let a = &after[seg];
                ((from + 1)..to).map(move |i| a.get(i).copied().unwrap_or(false) as usize)
            })
            .collect();
        Weights {
            w: [[1.0; 5]; 2],
            after,
            class,
            k,
        }
    }

    pub fn of(&self, seg: usize) -> SegmentWeights<'_> {
        SegmentWeights {
            w: &self.w,
            after: &self.after[seg],
        }
    }

    /// The RMS of output `j` of the residuals `r` over class `c`, if it has enough samples.
    fn class_rms(&self, r: &[f64], j: usize, c: usize) -> Option<f64> {
        let (mut sum, mut n) = (0.0, 0usize);
        for (x, _) in r
            .iter()
            .skip(j)
            .step_by(self.k)
            .zip(&self.class)
            .filter(|(_, &cl)| cl == c)
        {
            sum += x * x;
            n += 1;
        }
        (n >= MIN_CLASS_SAMPLES).then(|| (sum / n as f64).sqrt())
    }

    /// The weights that bring each output's RMS in each class, of the residuals `r` weighted
    /// by the current weights, to one.
    pub fn reweighted(&self, r: &[f64]) -> [[f64; 5]; 2] {
        let per: [[Option<f64>; 5]; 2] = [0, 1].map(|c| {
            [0, 1, 2, 3, 4].map(|j| {
                (j < self.k)
                    .then(|| self.class_rms(r, j, c))
                    .flatten()
                    .map(|m| self.w[c][j] / m.max(1e-6 * self.w[c][j]))
            })
        });
        [0, 1].map(|c| {
            [0, 1, 2, 3, 4].map(|j| match (per[c][j], per[1 - c][j]) {
                (Some(x), _) | (None, Some(x)) => x,
                (None, None) => self.w[c][j],
            })
        })
    }

    /// The largest relative change of a weight from the current ones to `next`.
    pub fn change(&self, next: &[[f64; 5]; 2]) -> f64 {
        (0..2)
            .flat_map(|c| (0..self.k).map(move |j| (c, j)))
            .map(|(c, j)| (next[c][j] / self.w[c][j] - 1.0).abs())
            .fold(0.0, f64::max)
    }

    /// The RMS of output `j` of the weighted residuals `r`, unweighted, over all samples.
    pub fn unweighted_rms(&self, r: &[f64], j: usize) -> f64 {
        let n = (r.len() / self.k).max(1) as f64;
        let sum: f64 = r
            .iter()
            .skip(j)
            .step_by(self.k)
            .zip(&self.class)
            .map(|(x, &c)| (x / self.w[c][j]).powi(2))
            .sum();
        (sum / n).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::vessel::Tau;

    fn series(tau: Vec<Tau>) -> Series {
        let n = tau.len();
        Series {
            dt: 0.1,
            t: (0..n).map(|i| i as f64 * 0.1).collect(),
            east: vec![0.0; n],
            north: vec![0.0; n],
            psi: vec![0.0; n],
            nu: vec![nalgebra::Vector3::zeros(); n],
            tau,
        }
    }

    /// A step of the command opens the class for `AFTER_CHANGE_S`; a steady command, or one
    /// creeping by less than `CHANGE_TAU` a sample, does not.
    #[test]
    fn a_command_step_opens_the_after_change_class() {
        let mut tau = vec![Tau::new(0.5, 0.0); 100];
        for (i, t) in tau.iter_mut().enumerate().skip(40) {
            *t = Tau::new(0.8, 0.005 * (i - 40) as f64 / 10.0);
        }
        let a = after_change(&series(tau));
        assert!(a[..40].iter().all(|x| !x));
        assert!(a[40..=70].iter().all(|x| *x), "{a:?}");
        assert!(a[71..].iter().all(|x| !x), "{a:?}");
    }

    /// Residuals three times larger after a change get a third of the weight there.
    #[test]
    fn each_class_is_weighted_by_its_own_rms() {
        let mut tau = vec![Tau::zeros(); 400];
        tau[100..200].fill(Tau::new(1.0, 0.0));
        tau[300..].fill(Tau::new(0.5, 0.0));
        let s = series(tau);
        let wins = [(0, 0, 400, [0.0; 6])];
        let w = Weights::new(std::slice::from_ref(&s), &wins, 3);
        // Residuals of samples 1..400, three outputs each, alternating signs.
        let r: Vec<f64> = (1..400)
            .flat_map(|i| {
                let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                let after = [100, 200, 300].iter().any(|c| (*c..=c + 30).contains(&i));
                let size = if after { 3.0 } else { 1.0 };
                [sign * size * 0.05, sign * size * 0.05, sign * size * 1e-4]
            })
            .collect();
        let next = w.reweighted(&r);
        assert!((next[0][2] * 1e-4 - 1.0).abs() < 1e-9, "{next:?}");
        assert!((next[1][2] * 3e-4 - 1.0).abs() < 1e-9, "{next:?}");
        assert!((next[0][0] * 0.05 - 1.0).abs() < 1e-9, "{next:?}");
    }
}
