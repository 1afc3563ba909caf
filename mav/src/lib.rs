//! One MAVLink vocabulary for the companion, the SITL, the scripted ground station and the
//! tests: ArduPilot Rover's modes ([`mode`]), (system, component) addresses ([`addr`]), the
//! messages holdfast and its peers build ([`msg`]) and the parameter table type with ranges
//! and units ([`param`]), the one frame read/write loop over any transport ([`frames`]) and
//! the scripted ground station ([`gcs`]), and the framing of ArduPilot's DataFlash logs
//! ([`dataflash`]). The dialect is ArduPilot's (`ardupilotmega`, which includes common).

pub mod addr;
pub mod dataflash;
pub mod frames;
pub mod gcs;
pub mod mode;
pub mod msg;
pub mod param;
pub mod signing;

pub use addr::Address;
pub use mavlink::dialects::ardupilotmega as dialect;
pub use mode::RoverMode;
