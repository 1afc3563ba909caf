//! The vessel: dynamics of the paper's Section 2 and every frame conversion.

pub mod frames;
pub mod vessel;

pub use frames::{GeoPoint, LocalFrame, Pose};
pub use vessel::{Disturbance, State, VesselParams};
