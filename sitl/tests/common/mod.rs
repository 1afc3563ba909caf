//! Helpers for the SITL's integration tests; the ground station is holdfast-mav's [`Gcs`].
#![allow(dead_code, unused_imports)]

use std::time::Duration;

pub use holdfast_mav::gcs::{ne_between, Gcs};
pub use holdfast_mav::msg::{self, RcOverride};
pub use holdfast_mav::{frames, Address, RoverMode};
use holdfast_sitl::{Sitl, SitlConfig, SitlHandle};
use mavlink::dialects::ardupilotmega::MavMessage;
pub use mavlink::MessageData;

/// Wall-clock bound of a wait outside the [`Gcs`]: generous for a loaded 2-core CI machine.
pub const WALL_TIMEOUT: Duration = Duration::from_secs(60);

/// A quiet config (no sensor noise, no disturbance) on loopback port 0, sped up.
pub fn quiet_config(speedup: f64) -> SitlConfig {
    let mut c = SitlConfig::for_tests();
    c.sim.speedup = speedup;
    c.sensors.gps_noise_m = 0.0;
    c.sensors.gps_vel_noise_m_s = 0.0;
    c.sensors.compass_noise_deg = 0.0;
    c
}

pub async fn spawn(c: SitlConfig) -> SitlHandle {
    Sitl::spawn(c).await.expect("SITL starts")
}

/// RC_CHANNELS_OVERRIDE of steering (ch1) and throttle (ch3) to the autopilot.
pub fn rc(steering: u16, throttle: u16) -> MavMessage {
    RcOverride::new(Address::AUTOPILOT)
        .set(1, steering)
        .set(3, throttle)
        .build()
}
