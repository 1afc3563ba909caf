//! The MAVLink companion (`holdfast run`): it holds position and heading with the paper's
//! LQR + MCC when the autopilot is put in HOLD.
//!
//! The sans-IO core, [`Companion`], and its named parts:
//! - [`liveness`]: which node is the autopilot, link timeout.
//! - [`streams`]: the message intervals holdfast asks for.
//! - [`params`]: the parameter server and its table (ranges, units).
//! - [`audit`]: the autopilot parameters that decide whether holding is safe; [`chain`]: its
//!   MANUAL output chain, inverted, so the commanded thrust is the one the boat gets.
//! - [`commands`]: the command server (DO_REPOSITION, engage / disengage).
//! - [`sticks`]: pilot stick input; [`rival`]: another source of overrides (a joystick).
//! - [`control`]: the control step; [`report`]: STATUSTEXT, NAMED_VALUE_FLOAT, flight log.
//! - [`staleness`]: when telemetry is too old to steer on; [`health`]: whether the autopilot's
//!   position can be trusted (GPS fix, EKF) and whether one of its failsafes is in force.
//! - [`engage`]: when holdfast takes and gives back control (pure state machine).
//! - [`excitation`] and [`guided`]: the guided identification run (`holdfast identify --run`,
//!   MAV_CMD_USER_2): a designed manoeuvre driven through the same engage machine.
//! - [`telemetry`]: the state estimate of eq (5) from GLOBAL_POSITION_INT and ATTITUDE.
//! - [`time`]: the injected wall time and the autopilot's clock as seen from here.
//!
//! Around it: [`config`] (`holdfast.toml`), [`link`] (the MAVLink connection), [`shell`]
//! (the async loop: [`spawn`], [`run_until`]) and [`cli`] (`holdfast run`).
//!
//! In-process use (tests, `holdfast demo`):
//!
//! ```no_run
//! # async fn demo() -> anyhow::Result<()> {
//! use holdfast::companion::{spawn, CompanionConfig, PhaseKind};
//! let mut cfg = CompanionConfig::shipped()?;
//! cfg.link.address = "tcpout:127.0.0.1:5760".into();
//! let holdfast = spawn(cfg)?;
//! // ... holdfast.status().phase == PhaseKind::Engaged once HOLD was pressed ...
//! holdfast.stop().await?;
//! # Ok(()) }
//! ```

pub mod audit;
pub mod chain;
pub mod cli;
pub mod commanders;
pub mod commands;
pub mod config;
pub mod control;
pub mod dispatch;
pub mod engage;
pub mod excitation;
pub mod flightlog;
pub mod guided;
pub mod health;
pub mod link;
pub mod liveness;
pub mod params;
pub mod report;
pub mod rival;
pub mod shell;
pub mod staleness;
pub mod station;
pub mod sticks;
pub mod streams;
pub mod telemetry;
pub mod time;

pub use config::CompanionConfig;
pub use dispatch::{Companion, CompanionStatus, PhaseKind};
pub use shell::{run_until, spawn, CompanionHandle};
pub use time::WallTime;
