//! The SITL configuration (`config/sitl.toml`): every section is a serde struct with
//! `deny_unknown_fields` and defaults, checked by [`SitlConfig::validate`], which names the bad
//! key. `--set section.key=value` on the command line patches the TOML before it is parsed
//! ([`holdfast_core::config::apply_overrides`], shared with `holdfast run`), so every key can
//! also be given as a flag.
//!
//! The SITL's forces are `[environment]` ([`EnvironmentConfig`]: the true wind and current and
//! gusts), not `[disturbance]`, which in the companion's files is the controller's *known* force
//! (`force_east`/`force_north`): one section name, one schema.

use holdfast_core::actuator::ActuatorParams;
use holdfast_core::config::{self, finite, non_negative, positive, ConfigError};
use holdfast_core::model::{GeoPoint, VesselParams};
use serde::{Deserialize, Serialize};

use crate::autopilot_params::AutopilotParams;
use crate::output::OutputParams;

/// The whole SITL configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SitlConfig {
    pub sim: SimConfig,
    /// Truth vessel parameters (may differ from the companion's model).
    pub vessel: VesselParams,
    pub actuator: ActuatorParams,
    pub environment: EnvironmentConfig,
    pub sensors: SensorConfig,
    pub autopilot: AutopilotParams,
    pub links: LinkConfig,
    /// RC input scaling, AP_MotorsUGV and SERVO output parameters (`crate::output`).
    pub output: OutputParams,
}

impl Default for SitlConfig {
    fn default() -> Self {
        SitlConfig {
            sim: SimConfig::default(),
            vessel: VesselParams::paper(),
            actuator: ActuatorParams::default(),
            environment: EnvironmentConfig::default(),
            sensors: SensorConfig::default(),
            autopilot: AutopilotParams::default(),
            links: LinkConfig::default(),
            output: OutputParams::default(),
        }
    }
}

/// `[sim]`: stepping, time, home and logging.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics rate (Hz); the autopilot runs at the same rate.
    pub rate_hz: f64,
    /// Seed of every random process (gusts, sensor noise, link faults).
    pub seed: u64,
    /// Simulated seconds per wall second; 0 runs as fast as possible.
    pub speedup: f64,
    /// Home and EKF origin (default: the Charles River basin, Boston).
    pub home_lat_deg: f64,
    pub home_lon_deg: f64,
    pub home_alt_m: f64,
    /// Initial heading, NED yaw (deg from north, clockwise).
    pub initial_yaw_deg: f64,
    /// CSV file of the truth state; empty for none.
    pub truth_log: String,
    /// Truth log rate (Hz, simulated time).
    pub truth_log_hz: f64,
    /// DataFlash log (`.bin`, as ArduPilot writes on its SD card, `crate::dataflash`); empty
    /// for none.
    pub dataflash_log: String,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            rate_hz: 100.0,
            seed: 1,
            speedup: 1.0,
            home_lat_deg: 42.3555,
            home_lon_deg: -71.0880,
            home_alt_m: 0.0,
            initial_yaw_deg: 0.0,
            truth_log: String::new(),
            truth_log_hz: 10.0,
            dataflash_log: String::new(),
        }
    }
}

/// `[environment]`: the true constant force (wind plus current, in newtons) and gusts acting on
/// the simulated boat.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentConfig {
    /// Magnitude of the constant force (N).
    pub force_n: f64,
    /// Direction the force comes FROM (deg from north, clockwise), like ArduPilot's
    /// SIM_WIND_DIR: 0 pushes the boat south.
    pub from_deg: f64,
    /// Standard deviation of the gust force on each horizontal axis (N).
    pub gust_std_n: f64,
    /// Correlation time of the gusts (s): a first-order Gauss-Markov process.
    pub gust_time_constant_s: f64,
}

impl Default for EnvironmentConfig {
    fn default() -> Self {
        EnvironmentConfig {
            force_n: 0.0,
            from_deg: 0.0,
            gust_std_n: 0.0,
            gust_time_constant_s: 5.0,
        }
    }
}

/// `[sensors]`: GPS and compass.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// GPS update rate (Hz); positions are held between fixes.
    pub gps_rate_hz: f64,
    /// GPS horizontal position noise, standard deviation per axis (m).
    pub gps_noise_m: f64,
    /// GPS velocity noise, standard deviation per axis (m/s).
    pub gps_vel_noise_m_s: f64,
    /// Compass (heading) noise, standard deviation (deg).
    pub compass_noise_deg: f64,
    /// Start with the GPS lost (no fix).
    pub gps_dropout: bool,
    /// Slow GPS error, standard deviation per horizontal axis (m): a first-order Gauss-Markov
    /// process added to every fix on top of `gps_noise_m`. 0 = none.
    pub gps_wander_m: f64,
    /// Correlation time of the slow GPS error (s).
    pub gps_wander_tc_s: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            gps_rate_hz: 5.0,
            gps_noise_m: 0.2,
            gps_vel_noise_m_s: 0.05,
            compass_noise_deg: 1.0,
            gps_dropout: false,
            gps_wander_m: 0.1,
            gps_wander_tc_s: 300.0,
        }
    }
}

/// `[links]`: the MAVLink servers and their fault injection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// TCP server address (several clients); empty disables. Port 0 picks a free port.
    pub tcp: String,
    /// UDP server address (answers every peer that has sent to it); empty disables.
    pub udp: String,
    /// Probability of dropping each packet, both directions, on TCP clients.
    pub tcp_loss: f64,
    /// Latency added to packets sent to TCP clients (ms, simulated time).
    pub tcp_latency_ms: f64,
    /// Probability of dropping each packet, both directions, on UDP peers.
    pub udp_loss: f64,
    /// Latency added to packets sent to UDP peers (ms, simulated time).
    pub udp_latency_ms: f64,
    /// Default interval of every telemetry stream (Hz), like ArduPilot's SRx_ defaults.
    pub default_stream_hz: f64,
    /// All peers on one MAVLink channel (as behind mavlink-router on one serial port): stream
    /// rates are the channel's, so one peer's REQUEST_DATA_STREAM changes what all get.
    pub shared_channel: bool,
    /// Routing table size (MAVLink_routing.cpp MAVLINK_MAX_ROUTES); the least recently heard
    /// route is evicted when full.
    pub max_routes: usize,
    /// UDP peers served at once; a new source address evicts the longest idle one.
    pub udp_max_peers: usize,
    /// A UDP peer silent this long (s, wall time) is dropped; 0 = never.
    pub udp_peer_timeout_s: f64,
    /// MAVLink 2 signing key file (32 raw bytes or 64 hex digits, mode 600; the last
    /// timestamp is kept in `<file>.timestamp`). Empty: no key until a SETUP_SIGNING sets
    /// one. With a key, every link refuses unsigned frames but RADIO_STATUS / RADIO.
    pub signing_key_file: String,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            tcp: "127.0.0.1:5760".into(),
            udp: "127.0.0.1:14550".into(),
            tcp_loss: 0.0,
            tcp_latency_ms: 0.0,
            udp_loss: 0.0,
            udp_latency_ms: 0.0,
            default_stream_hz: 1.0,
            shared_channel: false,
            max_routes: 20,
            udp_max_peers: 16,
            udp_peer_timeout_s: 10.0,
            signing_key_file: String::new(),
        }
    }
}

fn probability(key: &str, v: f64) -> Result<(), ConfigError> {
    finite(key, v)?;
    if !(0.0..=1.0).contains(&v) {
        return Err(ConfigError::invalid(
            key,
            format!("must be within 0..1, got {v}"),
        ));
    }
    Ok(())
}

fn address(key: &str, v: &str) -> Result<(), ConfigError> {
    if v.is_empty() || v.parse::<std::net::SocketAddr>().is_ok() {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            format!("must be host:port (an IP address) or empty, got {v:?}"),
        ))
    }
}

impl SitlConfig {
    /// Parse TOML text (missing keys take their defaults) and validate it.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let c: SitlConfig = config::parse_toml(text)?;
        c.validate()?;
        Ok(c)
    }

    /// A config for in-process tests: both servers on loopback with OS-chosen ports.
    pub fn for_tests() -> Self {
        let mut c = SitlConfig::default();
        c.links.tcp = "127.0.0.1:0".into();
        c.links.udp = "127.0.0.1:0".into();
        c
    }

    pub fn home(&self) -> GeoPoint {
        GeoPoint::new(
            self.sim.home_lat_deg,
            self.sim.home_lon_deg,
            self.sim.home_alt_m,
        )
    }

    /// Check every value, naming the bad key (`section.key`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let s = &self.sim;
        positive("sim.rate_hz", s.rate_hz)?;
        if s.rate_hz > 10_000.0 {
            return Err(ConfigError::invalid("sim.rate_hz", "must be <= 10000"));
        }
        non_negative("sim.speedup", s.speedup)?;
        finite("sim.home_lat_deg", s.home_lat_deg)?;
        if s.home_lat_deg.abs() > 89.0 {
            return Err(ConfigError::invalid(
                "sim.home_lat_deg",
                "must be within -89..89",
            ));
        }
        finite("sim.home_lon_deg", s.home_lon_deg)?;
        if s.home_lon_deg.abs() > 180.0 {
            return Err(ConfigError::invalid(
                "sim.home_lon_deg",
                "must be within -180..180",
            ));
        }
        finite("sim.home_alt_m", s.home_alt_m)?;
        finite("sim.initial_yaw_deg", s.initial_yaw_deg)?;
        positive("sim.truth_log_hz", s.truth_log_hz)?;
        self.vessel.validate("vessel")?;
        self.actuator.validate("actuator")?;
        let d = &self.environment;
        non_negative("environment.force_n", d.force_n)?;
        finite("environment.from_deg", d.from_deg)?;
        non_negative("environment.gust_std_n", d.gust_std_n)?;
        positive("environment.gust_time_constant_s", d.gust_time_constant_s)?;
        let n = &self.sensors;
        positive("sensors.gps_rate_hz", n.gps_rate_hz)?;
        non_negative("sensors.gps_noise_m", n.gps_noise_m)?;
        non_negative("sensors.gps_vel_noise_m_s", n.gps_vel_noise_m_s)?;
        non_negative("sensors.compass_noise_deg", n.compass_noise_deg)?;
        non_negative("sensors.gps_wander_m", n.gps_wander_m)?;
        positive("sensors.gps_wander_tc_s", n.gps_wander_tc_s)?;
        self.autopilot.validate("autopilot")?;
        self.output.validate("output")?;
        let l = &self.links;
        address("links.tcp", &l.tcp)?;
        address("links.udp", &l.udp)?;
        probability("links.tcp_loss", l.tcp_loss)?;
        probability("links.udp_loss", l.udp_loss)?;
        non_negative("links.tcp_latency_ms", l.tcp_latency_ms)?;
        non_negative("links.udp_latency_ms", l.udp_latency_ms)?;
        positive("links.default_stream_hz", l.default_stream_hz)?;
        if l.max_routes == 0 {
            return Err(ConfigError::invalid("links.max_routes", "must be >= 1"));
        }
        if l.udp_max_peers == 0 {
            return Err(ConfigError::invalid("links.udp_max_peers", "must be >= 1"));
        }
        non_negative("links.udp_peer_timeout_s", l.udp_peer_timeout_s)?;
        Ok(())
    }
}

/// Lay TOML text over the defaults, then apply `section.key=value` overrides
/// ([`holdfast_core::config::apply_overrides`]); returns TOML text with every key present (so
/// a partial `[vessel]` section or a lone `--set vessel.m11=200` works).
pub fn apply_overrides(text: &str, sets: &[String]) -> Result<String, ConfigError> {
    let mut root = toml::Table::try_from(SitlConfig::default())
        .expect("the default SITL config serializes to a TOML table");
    config::overlay(&mut root, config::parse_table(text)?);
    config::apply_overrides(&mut root, sets)?;
    Ok(toml::to_string(&root).expect("a TOML table serializes"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_errors_name_keys() {
        SitlConfig::default().validate().unwrap();
        let e = SitlConfig::from_toml("[sim]\nrate_hz = -1").unwrap_err();
        assert!(e.to_string().contains("sim.rate_hz"), "{e}");
        let e = SitlConfig::from_toml("[links]\ntcp_loss = 2.0").unwrap_err();
        assert!(e.to_string().contains("links.tcp_loss"), "{e}");
        let e = SitlConfig::from_toml("[sim]\nspeeed = 1").unwrap_err();
        let e = config::with_sources(&e);
        assert!(e.contains("speeed"), "{e}");
        // The true forces are [environment]; [disturbance] is the controller's section.
        let e = SitlConfig::from_toml("[disturbance]\nforce_n = 1").unwrap_err();
        assert!(config::with_sources(&e).contains("disturbance"), "{e}");
        let e = SitlConfig::from_toml("[links]\ntcp = \"localhost:x\"").unwrap_err();
        assert!(e.to_string().contains("links.tcp"), "{e}");
    }

    #[test]
    fn shipped_config_is_the_defaults() {
        let c = SitlConfig::from_toml(include_str!("../../config/sitl.toml")).unwrap();
        assert_eq!(c, SitlConfig::default());
    }

    #[test]
    fn overrides_patch_keys() {
        let t = apply_overrides(
            "[sim]\nseed = 3\n",
            &["sim.speedup=20".into(), "links.tcp=".into()],
        )
        .unwrap();
        let c = SitlConfig::from_toml(&t).unwrap();
        assert_eq!(c.sim.seed, 3);
        assert_eq!(c.sim.speedup, 20.0);
        assert_eq!(c.links.tcp, "");
        let t = apply_overrides("", &["vessel.m11=abc".into()]).unwrap();
        let e = SitlConfig::from_toml(&t).unwrap_err();
        let e = config::with_sources(&e);
        assert!(e.contains("m11"), "{e}");
        let e = apply_overrides("", &["nodot=1".into()]).unwrap_err();
        assert!(e.to_string().contains("nodot=1"), "{e}");
        let t = apply_overrides("", &["environment.force_n=20".into()]).unwrap();
        assert_eq!(SitlConfig::from_toml(&t).unwrap().environment.force_n, 20.0);
    }
}
