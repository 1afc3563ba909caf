//! The MAVLink companion: link, telemetry, engage state machine, parameters.

pub mod cli;
