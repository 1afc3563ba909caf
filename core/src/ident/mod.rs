//! Identification of the vessel model of eq (7)-(8) from a drive: the parameters
//! `a11, a22, a23, a32, a33, b1, b2, b3` (and a constant external force) with the masses
//! `m11, m22, m33` given, first by least squares on the equation error (accelerations from
//! smoothed differentiation, [`equation_error`], or in integral form over short windows,
//! [`integral_equation_error`]), then by Levenberg-Marquardt on the output
//! error of the body velocities simulated over windows from the measured `tau`
//! ([`output_error`]). Pure: plain data in, estimates out.

mod equation;
mod integral;
mod output;
mod regress;
mod series;
mod weights;

pub use equation::equation_error;
pub use integral::integral_equation_error;
pub use output::{output_error, simulate_window, WindowSim};
pub use series::{hann_smooth, savitzky_golay, Series, SeriesError};

use nalgebra::{SMatrix, SVector};

use crate::model::vessel::{Disturbance, VesselParams};

/// Number of fitted parameters: [`Param::ALL`].
pub const N_PARAMS: usize = 10;
/// The parameter vector, in the order of [`Param::ALL`].
pub type Theta = SVector<f64, N_PARAMS>;
/// Its covariance.
pub type Covariance = SMatrix<f64, N_PARAMS, N_PARAMS>;

/// The fitted parameters: eq (7)-(8) and a constant force in the paper's global frame (N).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    A11,
    A22,
    A23,
    A32,
    A33,
    B1,
    B2,
    B3,
    ForceEast,
    ForceNorth,
}

impl Param {
    pub const ALL: [Param; N_PARAMS] = [
        Param::A11,
        Param::A22,
        Param::A23,
        Param::A32,
        Param::A33,
        Param::B1,
        Param::B2,
        Param::B3,
        Param::ForceEast,
        Param::ForceNorth,
    ];

    /// The `[vessel]` key (or `force_east` / `force_north`).
    pub fn name(self) -> &'static str {
        match self {
            Param::A11 => "a11",
            Param::A22 => "a22",
            Param::A23 => "a23",
            Param::A32 => "a32",
            Param::A33 => "a33",
            Param::B1 => "b1",
            Param::B2 => "b2",
            Param::B3 => "b3",
            Param::ForceEast => "force_east",
            Param::ForceNorth => "force_north",
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

/// The known parts of the model and how to fit the rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitConfig {
    /// `m11, m22, m33` (kg, kg, kg m^2): they scale the Coriolis terms and external forces.
    pub masses: (f64, f64, f64),
    /// Include the Coriolis terms of eq (7), as the controller's model does.
    pub coriolis: bool,
    /// Fit a constant external force (wind, current); off: it is taken as zero.
    pub fit_force: bool,
    /// Output-error window (s): each window's simulation starts from the measured velocities.
    pub window_s: f64,
    /// Levenberg-Marquardt iterations at most.
    pub max_iterations: usize,
    /// Compare the simulated positions (east, north) with the measured ones too in the output
    /// error, each window's start position fitted (which takes out the GPS's slow wander):
    /// below about 0.25 rad/s a 0.2 m position noise tells the velocity better than a
    /// 0.05 m/s velocity noise does, and a heavy hull's sway lives there.
    pub positions: bool,
    /// Instrumental-variable passes of the equation error after its least squares (0: plain
    /// weighted least squares).
    pub iv_passes: usize,
}

impl Default for FitConfig {
    fn default() -> Self {
        let p = VesselParams::paper();
        FitConfig {
            masses: (p.m11, p.m22, p.m33),
            coriolis: true,
            fit_force: true,
            window_s: 16.0,
            max_iterations: 30,
            positions: true,
            iv_passes: 0,
        }
    }
}

/// One estimate: the parameters, their covariance and the fit's residual statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub theta: Theta,
    /// Covariance from the Jacobian and the residual variance, inflated for the residuals'
    /// correlation (`1 + 2 sum rho_k` over the smoothing or window length).
    pub covariance: Covariance,
    /// RMS of the residuals per equation `(u, v, r)`: accelerations (m/s^2, rad/s^2) for the
    /// equation error, velocities (m/s, rad/s) for the output error.
    pub rms: (f64, f64, f64),
    /// Iterations used (0 for the equation error).
    pub iterations: usize,
}

impl Estimate {
    pub fn get(&self, p: Param) -> f64 {
        self.theta[p.index()]
    }

    /// Standard deviation of a parameter.
    pub fn std(&self, p: Param) -> f64 {
        self.covariance[(p.index(), p.index())].max(0.0).sqrt()
    }

    /// The vessel with these parameters and `cfg`'s masses.
    pub fn vessel(&self, cfg: &FitConfig) -> VesselParams {
        vessel_of(&self.theta, cfg)
    }

    /// The constant force (east, north; N).
    pub fn force(&self) -> (f64, f64) {
        (self.get(Param::ForceEast), self.get(Param::ForceNorth))
    }
}

/// An equation-error fit: its weighted least squares and, with `cfg.iv_passes`, the
/// instrumental-variable estimate refined from it on the same rows.
#[derive(Debug, Clone, PartialEq)]
pub struct EquationFit {
    pub least_squares: Estimate,
    /// `None` without instrumental-variable passes; an error if one of them failed.
    pub instrumental: Option<Result<Estimate, FitError>>,
}

/// The parameter vector of a vessel and a constant force (east, north; N): the inverse of
/// [`Estimate::vessel`] and [`Estimate::force`].
pub fn theta_of(v: &VesselParams, force_en: (f64, f64)) -> Theta {
    Theta::from([
        v.a11, v.a22, v.a23, v.a32, v.a33, v.b1, v.b2, v.b3, force_en.0, force_en.1,
    ])
}

/// The constant force of `theta` (its last two entries).
fn disturbance_of(theta: &Theta) -> Disturbance {
    Disturbance {
        force_east: theta[8],
        force_north: theta[9],
    }
}

fn vessel_of(theta: &Theta, cfg: &FitConfig) -> VesselParams {
    let (m11, m22, m33) = cfg.masses;
    let base = VesselParams {
        m11,
        m22,
        m33,
        coriolis: cfg.coriolis,
        ..VesselParams::paper()
    };
    with_theta(&base, theta)
}

/// `base` with the damping and thrust terms of `theta` (its masses and Coriolis flag kept):
/// the inverse of [`theta_of`] for the vessel.
pub fn with_theta(base: &VesselParams, theta: &Theta) -> VesselParams {
    VesselParams {
        a11: theta[0],
        a22: theta[1],
        a23: theta[2],
        a32: theta[3],
        a33: theta[4],
        b1: theta[5],
        b2: theta[6],
        b3: theta[7],
        ..*base
    }
}

/// The indices of the parameters being fitted, in the order of [`Param::ALL`].
pub fn active(cfg: &FitConfig) -> Vec<usize> {
    let n = if cfg.fit_force { N_PARAMS } else { 8 };
    (0..n).collect()
}

/// Solve the normal equations `jtj theta = jty` on the `act` parameters (the others zero);
/// returns the solution and `jtj^-1` (zero outside `act`).
fn solve_normal(
    jtj: &Covariance,
    jty: &Theta,
    act: &[usize],
) -> Result<(Theta, Covariance), FitError> {
    let k = act.len();
    let a = nalgebra::DMatrix::from_fn(k, k, |i, j| jtj[(act[i], act[j])]);
    let b = nalgebra::DVector::from_fn(k, |i, _| jty[act[i]]);
    // Scale to unit diagonal so that parameters of different units condition alike.
    let d: Vec<f64> = (0..k).map(|i| a[(i, i)].abs().max(1e-300).sqrt()).collect();
    let an = nalgebra::DMatrix::from_fn(k, k, |i, j| a[(i, j)] / (d[i] * d[j]));
    let bn = nalgebra::DVector::from_fn(k, |i, _| b[i] / d[i]);
    let svd = an.clone().svd(true, true);
    let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
    if smin.is_nan() || smin <= smax * 1e-12 {
        return Err(FitError::Singular(format!(
            "condition number {:.1e}: some parameters are not determined by this drive",
            smax / smin.max(1e-300)
        )));
    }
    let inv_n = svd
        .pseudo_inverse(0.0)
        .map_err(|e| FitError::Singular(e.to_string()))?;
    let xn = &inv_n * bn;
    let mut theta = Theta::zeros();
    let mut cov = Covariance::zeros();
    for i in 0..k {
        theta[act[i]] = xn[i] / d[i];
        for j in 0..k {
            cov[(act[i], act[j])] = inv_n[(i, j)] / (d[i] * d[j]);
        }
    }
    if theta.iter().any(|x| !x.is_finite()) {
        return Err(FitError::Singular("non-finite solution".into()));
    }
    Ok((theta, cov))
}

/// Why a fit failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error(transparent)]
    Series(#[from] SeriesError),
    #[error("the fit is singular: {0}")]
    Singular(String),
    #[error("the fit diverged: {0}")]
    Diverged(String),
}

#[cfg(test)]
mod tests;
