//! Configuration errors and validation helpers shared by every config section.
//!
//! Sections are plain serde structs with `deny_unknown_fields`; `toml`'s own messages already
//! name a missing, unknown or mistyped key. What serde cannot check (finite numbers, signs,
//! ranges) is checked by each section's `validate`, which names the offending key with its
//! section path, e.g. `vessel.b1`.

use serde::de::DeserializeOwned;
use thiserror::Error;

/// A configuration that cannot be used.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ConfigError {
    /// The file is not valid TOML for the expected schema (missing, unknown or mistyped key).
    #[error("{0}")]
    Parse(String),
    /// A key has a value outside what the model or controller can use.
    #[error("invalid value for `{key}`: {reason}")]
    Invalid { key: String, reason: String },
}

impl ConfigError {
    pub fn invalid(key: impl Into<String>, reason: impl Into<String>) -> Self {
        ConfigError::Invalid {
            key: key.into(),
            reason: reason.into(),
        }
    }
}

/// Parse TOML text into a config section tree, mapping `toml` errors to [`ConfigError::Parse`].
pub fn parse_toml<T: DeserializeOwned>(text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))
}

/// `key` must be a finite number.
pub fn finite(key: &str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ConfigError::invalid(
            key,
            format!("must be a finite number, got {value}"),
        ))
    }
}

/// `key` must be finite and strictly positive.
pub fn positive(key: &str, value: f64) -> Result<f64, ConfigError> {
    finite(key, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(ConfigError::invalid(
            key,
            format!("must be > 0, got {value}"),
        ))
    }
}

/// `key` must be finite and not negative.
pub fn non_negative(key: &str, value: f64) -> Result<f64, ConfigError> {
    finite(key, value)?;
    if value >= 0.0 {
        Ok(value)
    } else {
        Err(ConfigError::invalid(
            key,
            format!("must be >= 0, got {value}"),
        ))
    }
}

/// `key` must be finite and non-zero.
pub fn non_zero(key: &str, value: f64) -> Result<f64, ConfigError> {
    finite(key, value)?;
    if value != 0.0 {
        Ok(value)
    } else {
        Err(ConfigError::invalid(key, "must be non-zero"))
    }
}
