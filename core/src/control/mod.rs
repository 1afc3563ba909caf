//! The controller of the paper: LQR state feedback (Section 3), the `z2_inf` predictor
//! (Section 3.4), the manifold convergence controller (Section 4) and their combination; the
//! compensation of an estimated environment and the heading policy that makes it holdable.

pub mod closed_loop;
pub mod compensation;
pub mod config;
pub mod dp;
pub mod heading;
pub mod lean;
pub mod lqr;
pub mod mcc;
pub mod predictor;

pub use compensation::{cap, feed_forward, CompensationParams, Integral};
pub use config::{
    parse_with_controller, ControllerConfig, MccParams, PredictorParams, TauLimits,
    CONTROLLER_SECTIONS,
};
pub use dp::{DpController, DpStep, Fallback};
pub use heading::{HeadingChange, HeadingMode, HeadingParams, HeadingPolicy};
pub use lqr::{lqr_gain, Gain, LqrError, LqrWeights};
pub use predictor::{PredictError, Prediction, Predictor};
