//! The uniform time series the fit works on, and its smoothing.

use nalgebra::Vector3;

use crate::model::vessel::Tau;

/// Samples on a uniform grid of step `dt`, in the paper's frame: position (east, north),
/// heading `psi` (unwrapped: continuous), measured body velocities `nu = [u, v, r]` and the
/// command `tau[i]` acting on the hull over `[t[i], t[i] + dt)` (after the thruster's lag and
/// slew). A log with gaps is several series.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    pub dt: f64,
    pub t: Vec<f64>,
    pub east: Vec<f64>,
    pub north: Vec<f64>,
    pub psi: Vec<f64>,
    pub nu: Vec<Vector3<f64>>,
    pub tau: Vec<Tau>,
}

/// Why a series cannot be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SeriesError {
    #[error("the series' columns have different lengths")]
    Ragged,
    #[error("the time step {0} s is not positive and finite")]
    BadStep(f64),
    #[error("too short: {have} samples, the fit needs {need}")]
    TooShort { have: usize, need: usize },
    #[error("sample {0} is not finite")]
    NonFinite(usize),
}

impl Series {
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Duration covered (s).
    pub fn duration(&self) -> f64 {
        self.len() as f64 * self.dt
    }

    /// Check the shape and that every value is finite.
    pub fn check(&self) -> Result<(), SeriesError> {
        let n = self.t.len();
        if [
            self.east.len(),
            self.north.len(),
            self.psi.len(),
            self.nu.len(),
            self.tau.len(),
        ]
        .iter()
        .any(|&l| l != n)
        {
            return Err(SeriesError::Ragged);
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(SeriesError::BadStep(self.dt));
        }
        for i in 0..n {
            let ok = self.t[i].is_finite()
                && self.east[i].is_finite()
                && self.north[i].is_finite()
                && self.psi[i].is_finite()
                && self.nu[i].iter().all(|x| x.is_finite())
                && self.tau[i].iter().all(|x| x.is_finite());
            if !ok {
                return Err(SeriesError::NonFinite(i));
            }
        }
        Ok(())
    }

    /// Samples `[from, to)` as a new series.
    pub fn slice(&self, from: usize, to: usize) -> Series {
        let to = to.min(self.len());
        let from = from.min(to);
        Series {
            dt: self.dt,
            t: self.t[from..to].to_vec(),
            east: self.east[from..to].to_vec(),
            north: self.north[from..to].to_vec(),
            psi: self.psi[from..to].to_vec(),
            nu: self.nu[from..to].to_vec(),
            tau: self.tau[from..to].to_vec(),
        }
    }
}

/// Savitzky-Golay smoothing of `x` (quadratic over `2m + 1` samples) and its derivative
/// (per sample; divide by `dt`). Near the ends the window shrinks to what is there.
pub fn savitzky_golay(x: &[f64], m: usize) -> (Vec<f64>, Vec<f64>) {
    let n = x.len();
    let mut s = vec![0.0; n];
    let mut d = vec![0.0; n];
    for i in 0..n {
        let h = m.min(i).min(n - 1 - i);
        if h == 0 {
            s[i] = x[i];
            d[i] = match (i.checked_sub(1).map(|j| x[j]), x.get(i + 1)) {
                (Some(a), Some(b)) => (b - a) / 2.0,
                (None, Some(b)) => b - x[i],
                (Some(a), None) => x[i] - a,
                (None, None) => 0.0,
            };
            continue;
        }
        let hf = h as f64;
        let norm = (2.0 * hf + 3.0) * (2.0 * hf + 1.0) * (2.0 * hf - 1.0);
        let sk2 = hf * (hf + 1.0) * (2.0 * hf + 1.0) / 3.0;
        let (mut acc_s, mut acc_d) = (0.0, 0.0);
        for k in -(h as isize)..=(h as isize) {
            let kf = k as f64;
            let v = x[(i as isize + k) as usize];
            acc_s += (3.0 * (3.0 * hf * hf + 3.0 * hf - 1.0) - 15.0 * kf * kf) / norm * v;
            acc_d += kf / sk2 * v;
        }
        s[i] = acc_s;
        d[i] = acc_d;
    }
    (s, d)
}

/// Smoothing by a normalised Hann window of half-width `m` samples (`2m + 1` taps). Near
/// the ends the window is cut to what is there and renormalised.
pub fn hann_smooth(x: &[f64], m: usize) -> Vec<f64> {
    let n = x.len();
    let w: Vec<f64> = (0..=2 * m)
        .map(|k| {
            let phase = std::f64::consts::PI * (k as f64 + 1.0) / (2 * m + 2) as f64;
            phase.sin().powi(2)
        })
        .collect();
    (0..n)
        .map(|i| {
            let (mut acc, mut sum) = (0.0, 0.0);
            for (k, wk) in w.iter().enumerate() {
                let j = i as isize + k as isize - m as isize;
                if j >= 0 && (j as usize) < n {
                    acc += wk * x[j as usize];
                    sum += wk;
                }
            }
            acc / sum
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn savitzky_golay_is_exact_on_a_parabola() {
        let x: Vec<f64> = (0..40)
            .map(|i| 0.3 * (i as f64).powi(2) - 2.0 * i as f64 + 1.0)
            .collect();
        let (s, d) = savitzky_golay(&x, 5);
        for i in 5..35 {
            assert!((s[i] - x[i]).abs() < 1e-9, "{i}: {} vs {}", s[i], x[i]);
            // A parabola's central difference is its derivative.
            assert!((d[i] - (0.6 * i as f64 - 2.0)).abs() < 1e-9);
        }
    }
}
