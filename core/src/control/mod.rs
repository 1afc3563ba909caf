//! The controller of the paper: LQR state feedback (Section 3), the `z2_inf` predictor
//! (Section 3.4), the manifold convergence controller (Section 4) and their combination.

pub mod closed_loop;
pub mod config;
pub mod dp;
pub mod lqr;
pub mod mcc;
pub mod predictor;

pub use config::{
    parse_with_controller, ControllerConfig, MccParams, PredictorParams, TauLimits,
    CONTROLLER_SECTIONS,
};
pub use dp::{DpController, DpStep, Fallback};
pub use lqr::{lqr_gain, Gain, LqrError, LqrWeights};
pub use predictor::{PredictError, Prediction, Predictor};
