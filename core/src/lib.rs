//! Pure control core of holdfast.
//!
//! Everything here is deterministic math over plain data: no sockets, no clock, no async
//! runtime. The companion (`holdfast`) and the simulator (`holdfast-sitl`) both depend on this
//! crate, so the vessel model, the frame conversions and the actuator mapping exist once.
//!
//! Equation numbers refer to `shared/paper.md` ("Exponentially Stable Underactuated Dynamic
//! Positioning of Marine Vehicle").

pub mod actuator;
pub mod config;
pub mod control;
pub mod estimator;
pub mod ident;
pub mod maps;
pub mod model;
pub mod sim;

pub use config::ConfigError;
