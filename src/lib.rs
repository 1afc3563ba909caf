//! holdfast: dynamic positioning for underactuated boats, as a MAVLink companion.
//!
//! - [`companion`]: the MAVLink companion (`holdfast run`).
//! - [`identify`]: the vessel model fitted from a drive's log (`holdfast identify`).
//! - [`simulate`]: offline runs of the paper's controller (`holdfast simulate`, `holdfast lqr`).
//! - `demo`: SITL + companion + scripted operator (`holdfast demo`), with `plots` and the
//!   lock-step harness `lockstep`: only with the default-on feature `sim`, which a deployed
//!   companion leaves out (`--no-default-features`: no SITL, no plotters in the binary).
//!
//! - `maps`: the region of convergence, contraction check and manifold (`holdfast maps`), with
//!   feature `maps` (default-on; rayon, indicatif, plotters).
//!
//! The control math lives in the pure crate `holdfast-core`, the simulator in `holdfast-sitl`.

pub mod companion;
pub mod identify;
pub mod logging;
pub mod simulate;

// The simulator side, behind the `sim` feature (one `cfg` per module).
#[cfg(feature = "sim")]
pub mod demo;
#[cfg(feature = "sim")]
pub mod lockstep;
#[cfg(feature = "maps")]
pub mod maps;
#[cfg(any(feature = "sim", feature = "maps"))]
pub mod plots;
