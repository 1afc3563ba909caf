//! holdfast-sitl: the paper's vessel behind the MAVLink face of ArduPilot Rover (boat frame).
//!
//! - [`physics`]: the truth model (pure, steppable without clock or socket).
//! - [`autopilot`]: modes, arming, pilot input, boat LOITER (pure state machine), with its
//!   settings in [`autopilot_params`] and its inputs in [`sensors`].
//! - [`radio`] and [`failsafe`]: the RC receiver and channels, and Rover's radio, GCS and EKF
//!   failsafes, run by the autopilot each step.
//! - [`ekf`]: the position estimate and its health (EKF3's flags); [`output`]: the output
//!   chain (RC scaling, AP_MotorsUGV, SRV_Channel).
//! - [`dataflash`]: the DataFlash log (`.bin`) ArduPilot writes, in a buffer the runtime
//!   drains to a file.
//! - [`params`]: the parameter table (ArduPilot names, ranges and units) over [`params::Settings`].
//! - [`vehicle`]: the MAVLink behaviour (commands, parameters, telemetry streams), pure.
//! - [`channels`] (stream rates per channel), [`mission`] (missions, fence, rally) and
//!   [`version`] (AUTOPILOT_VERSION, TIMESYNC): what a ground station asks at connect.
//! - [`links`] and [`runtime`]: TCP/UDP servers, routing, fault injection and the clock;
//!   [`Sitl::spawn`] runs it all on the caller's tokio runtime.
//!
//! ```no_run
//! # async fn demo() -> Result<(), holdfast_sitl::SitlError> {
//! let mut cfg = holdfast_sitl::SitlConfig::for_tests(); // loopback, OS-chosen ports
//! cfg.sim.speedup = 20.0;
//! cfg.environment.force_n = 10.0;
//! let sitl = holdfast_sitl::Sitl::spawn(cfg).await?;
//! let tcp = sitl.tcp_addr().expect("TCP enabled"); // connect the companion here
//! let truth = sitl.truth(); // simulated time, pose, velocities, tau
//! # let _ = (tcp, truth);
//! sitl.shutdown().await;
//! # Ok(())
//! # }
//! ```

// SET_MODE and REQUEST_DATA_STREAM are deprecated but ArduPilot and ground stations use them.
#![allow(deprecated)]

pub mod autopilot;
pub mod autopilot_params;
pub mod channels;
pub mod config;
pub mod dataflash;
pub mod ekf;
pub mod failsafe;
pub mod links;
pub mod mission;
pub mod output;
pub mod params;
pub mod physics;
pub mod radio;
pub mod rng;
pub mod runtime;
pub mod sensors;
pub mod telemetry;
pub mod vehicle;
pub mod version;

pub use config::SitlConfig;
pub use runtime::{LinkStats, Sitl, SitlError, SitlHandle};
pub use vehicle::Vehicle;
