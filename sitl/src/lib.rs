//! holdfast-sitl: the paper's vessel behind the MAVLink face of ArduPilot Rover (boat frame).
#![allow(deprecated)] // SET_MODE and REQUEST_DATA_STREAM are deprecated but ArduPilot and GCSs still use them.
//!
//! - [`physics`]: the truth model (pure, steppable without clock or socket).
//! - [`autopilot`]: modes, arming, pilot input, boat LOITER (pure state machine).
//! - [`vehicle`]: the MAVLink behaviour (commands, parameters, telemetry streams), pure.
//! - [`links`] and [`runtime`]: TCP/UDP servers, routing, fault injection and the clock;
//!   [`Sitl::spawn`] runs it all on the caller's tokio runtime.

pub mod autopilot;
pub mod config;
pub mod links;
pub mod physics;
pub mod rng;
pub mod runtime;

pub use config::SitlConfig;
pub mod params;
pub mod telemetry;
pub mod vehicle;

pub use runtime::{Sitl, SitlError, SitlHandle};
pub use vehicle::Vehicle;
