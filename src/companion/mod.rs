//! The MAVLink companion (`holdfast run`): it holds position and heading with the paper's
//! LQR + MCC when the autopilot is put in HOLD.
//!
//! - [`config`] — `holdfast.toml`.
//! - [`link`] — the MAVLink connection.
//! - [`clock`] — the autopilot's clock (`time_boot_ms`) as seen from here.
//! - [`telemetry`] — the state estimate of eq (5) from GLOBAL_POSITION_INT and ATTITUDE.
//! - [`engage`] — when holdfast takes and gives back control (pure state machine).
//! - [`params`] — the parameter protocol for the tuning.
//! - [`messages`] — the MAVLink messages it sends.
//! - [`flightlog`] — the CSV flight log.
//! - [`runner`] — the loop; [`spawn`] and [`run_until`] run it in-process.
//!
//! In-process use (tests, `holdfast demo`):
//!
//! ```no_run
//! # async fn demo() -> anyhow::Result<()> {
//! use holdfast::companion::{spawn, CompanionConfig};
//! let mut cfg = CompanionConfig::default();
//! cfg.link.address = "tcpout:127.0.0.1:5760".into();
//! let holdfast = spawn(cfg)?;
//! // ... holdfast.status().phase == "engaged" once HOLD was pressed ...
//! holdfast.stop().await?;
//! # Ok(()) }
//! ```

pub mod cli;
pub mod clock;
pub mod config;
pub mod engage;
pub mod flightlog;
pub mod link;
pub mod messages;
pub mod params;
pub mod runner;
pub mod telemetry;

pub use config::CompanionConfig;
pub use runner::{run_until, spawn, CompanionHandle, CompanionStatus};
