//! holdfast: dynamic positioning for underactuated boats, as a MAVLink companion.
//!
//! - [`companion`]: the MAVLink companion (`holdfast run`).
//! - [`simulate`]: offline runs of the paper's controller (`holdfast simulate`, `holdfast lqr`).
//! - [`demo`]: SITL + companion + scripted operator (`holdfast demo`).
//!
//! The control math lives in the pure crate `holdfast-core`, the simulator in `holdfast-sitl`.

pub mod companion;
pub mod demo;
pub mod logging;
pub mod plots;
pub mod simulate;
