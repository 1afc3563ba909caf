//! `holdfast.toml`: the controller sections shared with `holdfast simulate` (`[vessel]`,
//! `[lqr]`, `[mcc]`, `[limits]`, `[predictor]`, `[disturbance]`), the `[actuator]` section
//! shared with the SITL, and the companion's own `[link]`, `[rc]`, `[engage]`, `[estimator]`,
//! `[compensation]`, `[heading]`, `[log]` and `[security]`.
//!
//! The file is parsed once, by [`holdfast_core::control::parse_with_controller`], the same
//! function `holdfast simulate` uses: the controller sections go to [`ControllerConfig`] (with
//! its defaults policy: `[vessel]` is required, `[lqr]` and `[mcc]` default to the paper's
//! values), the rest to the companion's own sections. Every section refuses unknown keys, an
//! unknown section is refused by name, and errors name the offending key
//! (`engage.stale_limit_s`, ...). The companion's own sections take their defaults when absent.
//!
//! [`CompanionConfig::from_toml_with_overrides`] is the one constructor of a file's
//! configuration (with `--set section.key=value` overrides); it validates everything once, so
//! a config it returns needs no further [`CompanionConfig::validate`].

use std::path::{Path, PathBuf};

use anyhow::Context;

use holdfast_core::actuator::ActuatorParams;
use holdfast_core::config::{finite, positive, ConfigError};
use holdfast_core::control::{
    parse_with_controller, CompensationParams, ControllerConfig, HeadingParams,
};
use holdfast_core::estimator::EstimatorParams;
use holdfast_mav::RoverMode;
use serde::{Deserialize, Serialize};

pub use super::excitation::IdentifyConfig;

/// `[link]`: how to reach the autopilot and who holdfast is on the link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// `tcpout:host:port`, `udpin:host:port`, `udpout:host:port` or `serial:/dev/ttyX:baud`.
    pub address: String,
    /// The system id holdfast sends with. ArduPilot accepts RC_CHANNELS_OVERRIDE only from its
    /// `SYSID_MYGCS` (default 255), so this must equal that parameter.
    pub sysid: u8,
    /// holdfast's component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER).
    pub compid: u8,
    /// The autopilot's system id; 0 = the first autopilot heard.
    pub target_sysid: u8,
    /// The autopilot's component id.
    pub target_compid: u8,
    /// Rate (Hz, autopilot time) asked for GLOBAL_POSITION_INT and ATTITUDE.
    pub telemetry_hz: f64,
    /// Rate (Hz) asked for RC_CHANNELS.
    pub rc_channels_hz: f64,
    /// Rate (Hz) asked for the autopilot's HEARTBEAT on this link, so that an operator's mode
    /// change is seen within a control step (ArduPilot streams HEARTBEAT at 1 Hz by default).
    pub heartbeat_hz: f64,
    /// Rate (Hz) asked for GPS_RAW_INT and EKF_STATUS_REPORT, which say whether the position
    /// can be trusted: a fix loss is noticed within one period plus a tick.
    pub health_hz: f64,
    /// No HEARTBEAT from the autopilot for this long (s, autopilot time): the link is lost.
    pub timeout_s: f64,
    /// Wait between reconnection attempts (s, wall clock).
    pub reconnect_s: f64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            address: "tcpout:127.0.0.1:5760".into(),
            sysid: 255,
            compid: 191,
            target_sysid: 0,
            target_compid: 1,
            telemetry_hz: 10.0,
            rc_channels_hz: 5.0,
            heartbeat_hz: 10.0,
            health_hz: 5.0,
            timeout_s: 3.0,
            reconnect_s: 1.0,
        }
    }
}

/// `[rc]`: which RC channels holdfast drives and watches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RcConfig {
    /// Steering channel (ArduPilot RCMAP_ROLL default 1).
    pub steering_channel: u8,
    /// Throttle channel (ArduPilot RCMAP_THROTTLE default 3).
    pub throttle_channel: u8,
    /// Channels of RC_CHANNELS watched for pilot stick input while holdfast controls.
    pub watch_channels: Vec<u8>,
    /// A watched channel further than this (us) from its trim is pilot input (holdfast's own
    /// channels, which show the override in force, are left to the other-source check,
    /// [`crate::companion::rival`]).
    pub deadband_pwm: u16,
    /// Seconds within which an override holdfast sent may still be what the autopilot's
    /// RC_CHANNELS reports (its lag: a round trip and a sample period); a steering or
    /// throttle value none of them explains is another source of overrides
    /// ([`crate::companion::rival`]).
    pub echo_window_s: f64,
}

impl Default for RcConfig {
    fn default() -> Self {
        RcConfig {
            steering_channel: 1,
            throttle_channel: 3,
            watch_channels: vec![1, 3],
            deadband_pwm: 50,
            echo_window_s: 0.5,
        }
    }
}

/// `[engage]`: when holdfast takes and gives back control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EngageConfig {
    /// The mode holdfast switches the autopilot to so that its RC overrides drive the thruster
    /// (Rover MANUAL = 0).
    pub takeover_mode: u32,
    /// The mode that triggers holdfast (Rover HOLD = 4); also the mode holdfast leaves the boat
    /// in when it lets go with nobody at the sticks.
    pub trigger_mode: u32,
    /// Position or attitude older than this (s, autopilot time) is stale: holdfast lets go.
    pub stale_limit_s: f64,
    /// Controller rate (Hz, autopilot time). Steps are taken on telemetry arrival.
    pub control_rate_hz: f64,
    /// A DO_REPOSITION further than this (m) from the boat is refused.
    pub max_reposition_m: f64,
    /// Take over the autopilot's GCS failsafe: when the autopilot has FS_GCS_ENABLE set and
    /// the operator's ground-station HEARTBEAT is silent for its FS_GCS_TIMEOUT while holdfast
    /// drives, let go and leave the boat in HOLD (holdfast's own traffic keeps the
    /// autopilot's GCS failsafe from firing).
    pub gcs_failsafe: bool,
    /// On every release holdfast sends trim on its channels for this long (s, autopilot time),
    /// then 0: on a boat without an RC receiver a bare 0 would leave the last command applied.
    pub release_neutral_s: f64,
    /// How long to wait (s, autopilot time) for the autopilot to confirm a mode change before
    /// retrying; after 3 attempts holdfast gives up.
    pub mode_timeout_s: f64,
}

impl Default for EngageConfig {
    fn default() -> Self {
        EngageConfig {
            takeover_mode: RoverMode::Manual.number(),
            trigger_mode: RoverMode::Hold.number(),
            stale_limit_s: 1.0,
            control_rate_hz: 10.0,
            mode_timeout_s: 1.5,
            release_neutral_s: 0.5,
            gcs_failsafe: true,
            max_reposition_m: 100.0,
        }
    }
}

/// `[log]`: what holdfast records and reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// CSV flight log, one row per control step; empty = none.
    pub csv: Option<PathBuf>,
    /// NAMED_VALUE_FLOAT rate (Hz, autopilot time) while controlling; 0 = every step.
    pub named_value_hz: f64,
}

/// `[security]`: MAVLink 2 signing on the link, and who may command holdfast.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SecurityConfig {
    /// The signing key: a file of 32 raw bytes or 64 hex digits, not readable by group or
    /// others. With a key every frame sent is signed; the last timestamp used is kept in
    /// `<file>.timestamp`. None: nothing is signed.
    pub signing_key_file: Option<PathBuf>,
    /// The link id put in our signatures (MAVLink's per-link stream id).
    pub link_id: u8,
    /// Ignore unsigned frames (but RADIO_STATUS / RADIO, as ArduPilot) and frames with a bad
    /// signature or a replayed timestamp, counting them. Needs `signing_key_file`.
    pub require_signed: bool,
    /// Who may command holdfast: `"sysid"` or `"sysid/compid"` entries. Empty: the
    /// ground-station sysid the autopilot accepts.
    pub commanders: Vec<String>,
}

/// One `[security] commanders` entry: a system, and a component (`None` = any).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Commander {
    pub sysid: u8,
    pub compid: Option<u8>,
}

impl Commander {
    /// Parse `"sysid"` or `"sysid/compid"` (each 1..=255).
    pub fn parse(text: &str) -> Result<Commander, ConfigError> {
        let bad = || {
            ConfigError::invalid(
                "security.commanders",
                format!("{text:?}: expected \"sysid\" or \"sysid/compid\", each 1..=255"),
            )
        };
        let id = |t: &str| match t.trim().parse::<u8>() {
            Ok(v) if v != 0 => Ok(v),
            _ => Err(bad()),
        };
        match text.split_once('/') {
            None => Ok(Commander {
                sysid: id(text)?,
                compid: None,
            }),
            Some((s, c)) => Ok(Commander {
                sysid: id(s)?,
                compid: Some(id(c)?),
            }),
        }
    }
}

impl SecurityConfig {
    /// The parsed `commanders` (validated by the config's constructor).
    pub fn commanders(&self) -> Result<Vec<Commander>, ConfigError> {
        self.commanders
            .iter()
            .map(|c| Commander::parse(c))
            .collect()
    }

    fn validate(&self) -> Result<(), ConfigError> {
        if self.require_signed && self.signing_key_file.is_none() {
            return Err(ConfigError::invalid(
                "security.require_signed",
                "needs security.signing_key_file",
            ));
        }
        if let Some(p) = &self.signing_key_file {
            if p.as_os_str().is_empty() {
                return Err(ConfigError::invalid(
                    "security.signing_key_file",
                    "empty path (leave the key out for no signing)",
                ));
            }
        }
        self.commanders().map(|_| ())
    }
}

/// The companion's own sections of the file (the controller's are taken out first).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct OwnSections {
    #[serde(default)]
    actuator: ActuatorParams,
    #[serde(default)]
    link: LinkConfig,
    #[serde(default)]
    rc: RcConfig,
    #[serde(default)]
    engage: EngageConfig,
    #[serde(default)]
    estimator: EstimatorParams,
    #[serde(default)]
    compensation: CompensationParams,
    #[serde(default)]
    heading: HeadingParams,
    #[serde(default)]
    log: LogConfig,
    #[serde(default)]
    security: SecurityConfig,
    #[serde(default)]
    identify: IdentifyConfig,
}

/// Everything `holdfast run` needs.
///
/// [`Default`] is the paper's controller with the default sections, for in-process tests; a
/// file always gives its own `[vessel]`.
#[derive(Debug, Clone, PartialEq)]
pub struct CompanionConfig {
    pub controller: ControllerConfig,
    pub actuator: ActuatorParams,
    pub link: LinkConfig,
    pub rc: RcConfig,
    pub engage: EngageConfig,
    /// `[estimator]`: the state and disturbance filter's noise model
    /// ([`holdfast_core::estimator`]).
    pub estimator: EstimatorParams,
    /// `[compensation]`: feed-forward and integral action on the estimated force.
    pub compensation: CompensationParams,
    /// `[heading]`: hold, weathervane or auto ([`holdfast_core::control::heading`]).
    pub heading: HeadingParams,
    pub log: LogConfig,
    pub security: SecurityConfig,
    pub identify: IdentifyConfig,
}

impl Default for CompanionConfig {
    fn default() -> Self {
        CompanionConfig {
            controller: ControllerConfig::paper(),
            actuator: ActuatorParams::default(),
            link: LinkConfig::default(),
            rc: RcConfig::default(),
            engage: EngageConfig::default(),
            estimator: EstimatorParams::default(),
            compensation: CompensationParams::default(),
            heading: HeadingParams::default(),
            log: LogConfig {
                csv: None,
                named_value_hz: 2.0,
            },
            security: SecurityConfig::default(),
            identify: IdentifyConfig::default(),
        }
    }
}

/// `config/holdfast.toml` as shipped, embedded in the binary.
pub const SHIPPED_TOML: &str = include_str!("../../config/holdfast.toml");

impl CompanionConfig {
    /// The shipped configuration ([`SHIPPED_TOML`]): what `holdfast run` and `holdfast demo`
    /// use without a file.
    pub fn shipped() -> Result<Self, ConfigError> {
        Self::from_toml(SHIPPED_TOML)
    }

    /// Parse and validate TOML text: [`Self::from_toml_with_overrides`] without overrides.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        Self::from_toml_with_overrides(text, &[])
    }

    /// The constructor: parse TOML text, apply `section.key=value` overrides (`--set`, see
    /// [`holdfast_core::config::apply_overrides`]), and validate every section once. Errors
    /// name the section or key and keep the TOML error as their source.
    pub fn from_toml_with_overrides(text: &str, sets: &[String]) -> Result<Self, ConfigError> {
        let (controller, own): (ControllerConfig, OwnSections) = parse_with_controller(text, sets)?;
        let cfg = CompanionConfig {
            controller,
            actuator: own.actuator,
            link: own.link,
            rc: own.rc,
            engage: own.engage,
            estimator: own.estimator,
            compensation: own.compensation,
            heading: own.heading,
            log: own.log,
            security: own.security,
            identify: own.identify,
        };
        // The controller sections were validated when they were taken out of the file.
        cfg.validate_own()?;
        Ok(cfg)
    }

    /// Read, parse and validate a file; the error names the file.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        Self::load_with_overrides(path, &[])
    }

    /// Read a file, then [`Self::from_toml_with_overrides`]; the error names the file.
    pub fn load_with_overrides(path: &Path, sets: &[String]) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        Self::from_toml_with_overrides(&text, sets)
            .with_context(|| format!("config {}", path.display()))
    }

    /// Check a configuration assembled or changed in code (a file's is checked by its
    /// constructor): the controller sections, then the companion's own.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.controller.validate()?;
        self.validate_own()
    }

    /// The companion's own sections: `[actuator]`, `[link]`, `[rc]`, `[engage]`,
    /// `[estimator]`, `[compensation]`, `[heading]`, `[log]`.
    fn validate_own(&self) -> Result<(), ConfigError> {
        self.actuator.validate("actuator")?;
        self.security.validate()?;
        self.identify.validate()?;
        validate_address(&self.link.address)?;
        if self.link.sysid == 0 {
            return Err(ConfigError::invalid("link.sysid", "must be 1..=255"));
        }
        if self.link.compid == 0 {
            return Err(ConfigError::invalid("link.compid", "must be 1..=255"));
        }
        if self.link.target_compid == 0 {
            return Err(ConfigError::invalid(
                "link.target_compid",
                "must be 1..=255",
            ));
        }
        rate("link.telemetry_hz", self.link.telemetry_hz)?;
        rate("link.rc_channels_hz", self.link.rc_channels_hz)?;
        rate("link.heartbeat_hz", self.link.heartbeat_hz)?;
        rate("link.health_hz", self.link.health_hz)?;
        positive("link.timeout_s", self.link.timeout_s)?;
        positive("link.reconnect_s", self.link.reconnect_s)?;
        for (key, ch) in [
            ("rc.steering_channel", self.rc.steering_channel),
            ("rc.throttle_channel", self.rc.throttle_channel),
        ] {
            if !(1..=8).contains(&ch) {
                return Err(ConfigError::invalid(
                    key,
                    format!("must be 1..=8, got {ch}"),
                ));
            }
        }
        if self.rc.steering_channel == self.rc.throttle_channel {
            return Err(ConfigError::invalid(
                "rc.throttle_channel",
                "must differ from rc.steering_channel",
            ));
        }
        for ch in &self.rc.watch_channels {
            if !(1..=18).contains(ch) {
                return Err(ConfigError::invalid(
                    "rc.watch_channels",
                    format!("channels are 1..=18, got {ch}"),
                ));
            }
        }
        if self.rc.deadband_pwm == 0 || self.rc.deadband_pwm > 500 {
            return Err(ConfigError::invalid(
                "rc.deadband_pwm",
                "must be 1..=500 us",
            ));
        }
        positive("rc.echo_window_s", self.rc.echo_window_s)?;
        for (key, m) in [
            ("engage.takeover_mode", self.engage.takeover_mode),
            ("engage.trigger_mode", self.engage.trigger_mode),
        ] {
            if RoverMode::from_number(m).is_none() {
                return Err(ConfigError::invalid(
                    key,
                    format!("{m} is not an ArduPilot Rover mode number"),
                ));
            }
        }
        if self.engage.takeover_mode == self.engage.trigger_mode {
            return Err(ConfigError::invalid(
                "engage.takeover_mode",
                "must differ from engage.trigger_mode",
            ));
        }
        positive("engage.stale_limit_s", self.engage.stale_limit_s)?;
        rate("engage.control_rate_hz", self.engage.control_rate_hz)?;
        positive("engage.mode_timeout_s", self.engage.mode_timeout_s)?;
        positive("engage.release_neutral_s", self.engage.release_neutral_s)?;
        positive("engage.max_reposition_m", self.engage.max_reposition_m)?;
        // A limit beyond what the thruster gives is not an error in a file (the controller then
        // saturates where the thruster does), but a PARAM_SET beyond it is refused.
        let reach = super::params::Reach::of(&self.actuator);
        let l = &self.controller.limits;
        for (key, beyond, r) in [
            (
                "limits.tau_x_max",
                l.tau_x_max > reach.tau_x_max + 1e-9,
                reach.tau_x_max,
            ),
            (
                "limits.tau_x_min",
                l.tau_x_min < reach.tau_x_min - 1e-9,
                reach.tau_x_min,
            ),
            (
                "limits.tau_y_max",
                l.tau_y_max > reach.tau_y_max + 1e-9,
                reach.tau_y_max,
            ),
        ] {
            if beyond {
                tracing::warn!("{key} is beyond what [actuator] gives ({r:.3})");
            }
        }
        if self.engage.release_neutral_s > 5.0 {
            return Err(ConfigError::invalid(
                "engage.release_neutral_s",
                "must be <= 5 s (the thruster is held at neutral that long)",
            ));
        }
        self.estimator.validate("estimator")?;
        self.compensation.validate("compensation")?;
        self.heading.validate("heading")?;
        finite("log.named_value_hz", self.log.named_value_hz)?;
        if self.log.named_value_hz < 0.0 {
            return Err(ConfigError::invalid("log.named_value_hz", "must be >= 0"));
        }
        Ok(())
    }

    /// Controller period (s).
    pub fn control_period(&self) -> f64 {
        1.0 / self.engage.control_rate_hz
    }
}

fn rate(key: &str, hz: f64) -> Result<(), ConfigError> {
    positive(key, hz)?;
    if hz > 100.0 {
        return Err(ConfigError::invalid(
            key,
            format!("must be <= 100 Hz, got {hz}"),
        ));
    }
    Ok(())
}

/// Check a MAVLink address string without opening it: a known scheme, and a host:port (or a
/// serial device and baud rate) that parse.
pub fn validate_address(address: &str) -> Result<(), ConfigError> {
    let bad =
        |reason: String| ConfigError::invalid("link.address", format!("`{address}`: {reason}"));
    let (scheme, rest) = address
        .split_once(':')
        .ok_or_else(|| bad("expected scheme:..., e.g. tcpout:127.0.0.1:5760".into()))?;
    match scheme {
        "tcpout" | "tcpin" | "udpin" | "udpout" | "udpbcast" => {
            let (host, port) = rest
                .rsplit_once(':')
                .ok_or_else(|| bad("expected host:port".into()))?;
            if host.is_empty() {
                return Err(bad("empty host".into()));
            }
            port.parse::<u16>()
                .map_err(|_| bad(format!("port `{port}` is not a number 0..=65535")))?;
            let host_ok = host.parse::<std::net::IpAddr>().is_ok()
                || host
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.');
            if !host_ok {
                return Err(bad(format!("`{host}` is not an IP address or host name")));
            }
            Ok(())
        }
        "serial" => {
            let (dev, baud) = rest
                .rsplit_once(':')
                .ok_or_else(|| bad("expected serial:/dev/ttyX:baud".into()))?;
            if dev.is_empty() {
                return Err(bad("empty device".into()));
            }
            let b: u32 = baud
                .parse()
                .map_err(|_| bad(format!("baud rate `{baud}` is not a number")))?;
            if b == 0 {
                return Err(bad("baud rate must be > 0".into()));
            }
            Ok(())
        }
        other => Err(bad(format!(
            "unknown scheme `{other}` (use tcpout, tcpin, udpin, udpout, udpbcast or serial)"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use holdfast_core::config::with_sources;
    use holdfast_core::model::VesselParams;

    const PAPER: &str = include_str!("../../config/paper.toml");

    /// `text` after the paper's controller sections.
    fn with_paper(text: &str) -> String {
        format!("{PAPER}\n{text}")
    }

    fn err(text: &str) -> String {
        with_sources(&CompanionConfig::from_toml(&with_paper(text)).unwrap_err())
    }

    #[test]
    fn security_section() {
        let c = CompanionConfig::from_toml(PAPER).unwrap();
        assert_eq!(c.security, SecurityConfig::default());
        let c = CompanionConfig::from_toml(&with_paper(
            "[security]\nsigning_key_file = \"/etc/holdfast/key\"\nlink_id = 3\nrequire_signed = true\ncommanders = [\"255\", \"254/190\"]\n",
        ))
        .unwrap();
        assert_eq!(c.security.link_id, 3);
        assert!(c.security.require_signed);
        assert_eq!(
            c.security.commanders().unwrap(),
            vec![
                Commander {
                    sysid: 255,
                    compid: None
                },
                Commander {
                    sysid: 254,
                    compid: Some(190)
                }
            ]
        );
        let e = err("[security]\nrequire_signed = true\n");
        assert!(e.contains("security.require_signed"), "{e}");
        for bad in ["0", "256", "1/0", "x", "1/2/3", ""] {
            let e = err(&format!("[security]\ncommanders = [\"{bad}\"]\n"));
            assert!(e.contains("security.commanders"), "{bad}: {e}");
        }
        let e = err("[security]\nkey = 1\n");
        assert!(e.contains("key"), "{e}");
    }

    #[test]
    fn missing_sections_take_their_defaults_but_vessel_is_required() {
        let c = CompanionConfig::from_toml(PAPER).unwrap();
        assert_eq!(c.controller, ControllerConfig::paper());
        assert_eq!(c.link.address, "tcpout:127.0.0.1:5760");
        assert_eq!((c.link.sysid, c.link.compid), (255, 191));
        assert_eq!(c.engage.takeover_mode, 0);
        assert_eq!(c.engage.stale_limit_s, 1.0);
        for text in ["", "[link]\nsysid = 255\n"] {
            let e = with_sources(&CompanionConfig::from_toml(text).unwrap_err());
            assert!(e.contains("missing section [vessel]"), "{e}");
        }
    }

    #[test]
    fn overrides_patch_the_file_and_are_validated() {
        let sets: Vec<String> = [
            "link.address=udpin:0.0.0.0:14550",
            "engage.stale_limit_s=1",
            "vessel.m11=150",
            "log.csv=\"flight.csv\"",
        ]
        .map(String::from)
        .to_vec();
        let c = CompanionConfig::from_toml_with_overrides(SHIPPED_TOML, &sets).unwrap();
        assert_eq!(c.link.address, "udpin:0.0.0.0:14550");
        assert_eq!(c.engage.stale_limit_s, 1.0);
        assert_eq!(c.controller.vessel.m11, 150.0);
        assert_eq!(c.log.csv.as_deref(), Some(Path::new("flight.csv")));
        for (set, key) in [
            ("engage.stale_limit_s=-1", "engage.stale_limit_s"),
            ("engage.stale_limt_s=1", "stale_limt_s"),
            ("vessel.b1=0", "vessel.b1"),
            ("link.address=tcp:1:2", "link.address"),
            ("nodot=1", "nodot=1"),
        ] {
            let e =
                CompanionConfig::from_toml_with_overrides(SHIPPED_TOML, &[set.into()]).unwrap_err();
            let e = with_sources(&e);
            assert!(e.contains(key), "{set}: {e}");
        }
    }

    #[test]
    fn shipped_config_parses() {
        let c = CompanionConfig::shipped().unwrap();
        assert_eq!(c.controller.vessel, VesselParams::paper());
        // The shipped switch-on tolerance is wider than the paper's simulation (GPS noise and
        // wander, gusts; see docs), the switch-off one the paper's (the estimator smooths).
        assert!(c.controller.mcc.z2_tol2 > ControllerConfig::paper().mcc.z2_tol2);
    }

    #[test]
    fn unknown_and_bad_keys_are_named() {
        let e = err("[engage]\nstale_limit = 1.0\n");
        assert!(e.contains("stale_limit"), "{e}");
        let e = err("[engage]\nstale_limit_s = -1.0\n");
        assert!(e.contains("engage.stale_limit_s"), "{e}");
        let e = err("[rc]\nthrottle_channel = 1\n");
        assert!(e.contains("rc.throttle_channel"), "{e}");
        let e = err("[engage]\ntakeover_mode = 2\n");
        assert!(
            e.contains("engage.takeover_mode") && e.contains("Rover mode"),
            "{e}"
        );
        let e = with_sources(
            &CompanionConfig::from_toml(&PAPER.replace("t_v = 5.0", "t_v = 0.0")).unwrap_err(),
        );
        assert!(e.contains("mcc.t_v"), "{e}");
        let e = err("[actuator]\npwm_max = 1400.0\n");
        assert!(e.contains("actuator.pwm_max"), "{e}");
        let e = err("[bogus]\n");
        assert!(e.contains("bogus"), "{e}");
        // The SITL's true-force section is not the controller's known force.
        let e = err("[environment]\nforce_n = 3.0\n");
        assert!(e.contains("environment"), "{e}");
    }

    #[test]
    fn errors_keep_their_source_chain() {
        let e =
            CompanionConfig::from_toml(&with_paper("[engage]\nstale_limit = 1.0\n")).unwrap_err();
        assert!(std::error::Error::source(&e).is_some(), "{e:?}");
        let dir = holdfast_testkit::scratch_dir("config");
        let p = dir.join("bad.toml");
        std::fs::write(&p, "[link]\n").unwrap();
        let e = CompanionConfig::load(&p).unwrap_err();
        let text = format!("{e:#}");
        assert!(
            text.contains("bad.toml") && text.contains("[vessel]"),
            "{text}"
        );
        assert!(e.downcast_ref::<ConfigError>().is_some(), "{e:?}");
    }

    #[test]
    fn addresses() {
        for ok in [
            "tcpout:127.0.0.1:5760",
            "udpin:0.0.0.0:14550",
            "udpout:127.0.0.1:14551",
            "serial:/dev/ttyUSB0:57600",
            "tcpout:localhost:5760",
        ] {
            validate_address(ok).unwrap_or_else(|e| panic!("{ok}: {e}"));
        }
        for bad in [
            "127.0.0.1:5760",
            "tcp:127.0.0.1:5760",
            "tcpout:127.0.0.1",
            "tcpout:127.0.0.1:99999",
            "udpin::14550",
            "serial:/dev/ttyUSB0:fast",
            "tcpout:bad host:5760",
        ] {
            let e = validate_address(bad).unwrap_err().to_string();
            assert!(e.contains("link.address") && e.contains(bad), "{bad}: {e}");
        }
    }
}
