//! Configuration files: errors, TOML handling and validation helpers shared by every section.
//!
//! Sections are plain serde structs with `deny_unknown_fields`. A program's file is parsed once
//! into a [`toml::Table`]; `--set section.key=value` overrides are applied to that table
//! ([`apply_overrides`]); the controller sections are taken out of it
//! ([`crate::control::parse_with_controller`]) and the rest is deserialized into the program's
//! own struct ([`from_table`]), so an unknown section or key is an error naming it. What serde
//! cannot check (finite numbers, signs, ranges) is checked by each section's `validate`, which
//! names the offending key with its section path, e.g. `vessel.b1`.

use serde::de::DeserializeOwned;
use thiserror::Error;

/// A configuration that cannot be used.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ConfigError {
    /// The text is not TOML.
    #[error("not valid TOML")]
    Syntax(#[source] toml::de::Error),
    /// A section (or the top level) does not fit its schema: a missing, unknown or mistyped key.
    #[error("{place} does not fit the schema")]
    Schema {
        /// `section [vessel]` or `the top level`.
        place: String,
        #[source]
        source: toml::de::Error,
    },
    /// A required section is absent.
    #[error("missing section [{section}]: {reason}")]
    MissingSection { section: String, reason: String },
    /// A `--set section.key=value` override that cannot be applied.
    #[error("--set `{set}`: {reason}")]
    Override { set: String, reason: String },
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

/// An error and its sources, `: `-separated (what `anyhow`'s `{:#}` prints), for messages and
/// tests that want the whole chain from a plain error.
pub fn with_sources(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cur = c.source();
    }
    s
}

/// Parse TOML text straight into a section struct (a whole file of one schema).
pub fn parse_toml<T: DeserializeOwned>(text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|source| ConfigError::Schema {
        place: "the file".into(),
        source,
    })
}

/// Parse TOML text into a table, without any schema yet.
pub fn parse_table(text: &str) -> Result<toml::Table, ConfigError> {
    text.parse::<toml::Table>().map_err(ConfigError::Syntax)
}

/// Deserialize what is left of a file's top-level table into the program's own struct (which
/// should have `deny_unknown_fields`, so an unknown section is an error naming it).
pub fn from_table<T: DeserializeOwned>(table: toml::Table) -> Result<T, ConfigError> {
    table.try_into().map_err(|source| ConfigError::Schema {
        place: "the top level".into(),
        source,
    })
}

/// Take section `name` out of `table` and deserialize it; `None` if it is absent.
pub fn take_section<T: DeserializeOwned>(
    table: &mut toml::Table,
    name: &str,
) -> Result<Option<T>, ConfigError> {
    let Some(value) = table.remove(name) else {
        return Ok(None);
    };
    let schema = |source| ConfigError::Schema {
        place: format!("section [{name}]"),
        source,
    };
    match value {
        toml::Value::Table(t) => t.try_into().map(Some).map_err(schema),
        other => Err(ConfigError::invalid(
            name,
            format!("must be a section [{name}], got a {}", other.type_str()),
        )),
    }
}

/// Lay `top` over `base` section by section: keys of a section in `top` replace the same keys
/// of `base` and keep the others (so a partial section over complete defaults is complete).
pub fn overlay(base: &mut toml::Table, top: toml::Table) {
    for (section, value) in top {
        match (base.get_mut(&section), value) {
            (Some(toml::Value::Table(dst)), toml::Value::Table(src)) => dst.extend(src),
            (_, value) => {
                base.insert(section, value);
            }
        }
    }
}

/// `s` as a TOML string literal (quoted, escaped): the value of a `section.key=value`
/// override ([`apply_overrides`]) that must stay a string whatever it holds.
pub fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// Apply `section.key=value` overrides (as given to `--set`) to a file's table. The value is
/// parsed as a TOML value (number, boolean, quoted string, array); anything else is taken as a
/// string, so `--set link.address=tcpout:127.0.0.1:5760` needs no quotes. Pure: the schema is
/// checked afterwards, when the table is deserialized, so a misspelt key is still refused.
pub fn apply_overrides(root: &mut toml::Table, sets: &[String]) -> Result<(), ConfigError> {
    for set in sets {
        let bad = |reason: &str| ConfigError::Override {
            set: set.clone(),
            reason: reason.into(),
        };
        let (key, value) = set
            .split_once('=')
            .ok_or_else(|| bad("expected section.key=value"))?;
        let key = key.trim();
        let (section, name) = key
            .split_once('.')
            .ok_or_else(|| bad("expected section.key=value"))?;
        if section.is_empty() || name.is_empty() || name.contains('.') {
            return Err(bad("expected section.key=value"));
        }
        let value = value.trim();
        let parsed: toml::Value = format!("v = {value}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.to_string()));
        let entry = root
            .entry(section.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let table = entry
            .as_table_mut()
            .ok_or_else(|| bad(&format!("`{section}` is not a section")))?;
        table.insert(name.to_string(), parsed);
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{parse_with_controller, ControllerConfig};
    use crate::model::VesselParams;
    use serde::Deserialize;

    const PAPER: &str = include_str!("../../config/paper.toml");

    #[derive(Debug, Deserialize, PartialEq, Default)]
    #[serde(deny_unknown_fields)]
    struct Prog {
        #[serde(default)]
        own: Own,
    }

    #[derive(Debug, Deserialize, PartialEq, Default)]
    #[serde(deny_unknown_fields, default)]
    struct Own {
        speed: f64,
        name: String,
    }

    fn err(text: &str, sets: &[&str]) -> String {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let e = parse_with_controller::<Prog>(text, &sets).unwrap_err();
        with_sources(&e)
    }

    #[test]
    fn controller_sections_and_the_rest_are_parsed_once() {
        let text = format!("{PAPER}\n[own]\nspeed = 2.5\n");
        let (c, p) = parse_with_controller::<Prog>(&text, &[]).unwrap();
        assert_eq!(c, ControllerConfig::paper());
        assert_eq!(p.own.speed, 2.5);
    }

    #[test]
    fn missing_vessel_is_an_error_naming_it() {
        let e = err("[own]\nspeed = 1.0\n", &[]);
        assert!(e.contains("missing section [vessel]"), "{e}");
        let e = err("", &[]);
        assert!(e.contains("[vessel]"), "{e}");
    }

    #[test]
    fn lqr_and_mcc_default_to_the_paper() {
        let vessel_only = &PAPER[..PAPER.find("[lqr]").unwrap()];
        let (c, _) = parse_with_controller::<Prog>(vessel_only, &[]).unwrap();
        assert_eq!(c, ControllerConfig::paper());
    }

    #[test]
    fn unknown_sections_and_keys_are_named() {
        let e = err(&format!("{PAPER}\n[bogus]\nx = 1\n"), &[]);
        assert!(e.contains("bogus"), "{e}");
        let e = err(&format!("{PAPER}\n[own]\nspede = 1\n"), &[]);
        assert!(e.contains("spede"), "{e}");
        let e = err(&PAPER.replace("t_v = 5.0", "t_v = 5.0\nt_w = 1.0"), &[]);
        assert!(e.contains("section [mcc]") && e.contains("t_w"), "{e}");
        let e = err(&PAPER.replace("m22 = 209.0\n", ""), &[]);
        assert!(e.contains("section [vessel]") && e.contains("m22"), "{e}");
        let e = err(&PAPER.replace("b1 = 0.20", "b1 = 0.0"), &[]);
        assert!(e.contains("vessel.b1"), "{e}");
        let e = err("vessel = 3\n", &[]);
        assert!(e.contains("vessel"), "{e}");
        let e = err("[vessel\n", &[]);
        assert!(e.contains("not valid TOML"), "{e}");
    }

    #[test]
    fn errors_keep_their_source() {
        let e =
            parse_with_controller::<Prog>(&PAPER.replace("m22 = 209.0\n", ""), &[]).unwrap_err();
        let source = std::error::Error::source(&e).expect("the toml error is the source");
        assert!(source.to_string().contains("m22"), "{source}");
        assert!(!e.to_string().contains("m22"), "not repeated: {e}");
    }

    /// A string that TOML would read as something else (a number, an array, a quote) stays
    /// the same string through an override.
    #[test]
    fn a_quoted_override_is_the_string_it_was() {
        for name in ["5760", "[1, 2]", r#"C:\logs\"run" 1.csv"#, "true", ""] {
            let sets = vec![format!("own.name={}", toml_string(name))];
            let (_, p) = parse_with_controller::<Prog>(PAPER, &sets).unwrap();
            assert_eq!(p.own.name, name);
        }
    }

    #[test]
    fn overrides_patch_keys_in_any_section() {
        let sets: Vec<String> = [
            "vessel.m11=200",
            "own.speed = 3",
            "own.name=tcpout:127.0.0.1:5760",
            "mcc.t_v=7.5",
        ]
        .map(String::from)
        .to_vec();
        let (c, p) = parse_with_controller::<Prog>(PAPER, &sets).unwrap();
        assert_eq!(c.vessel.m11, 200.0);
        assert_eq!(c.mcc.t_v, 7.5);
        assert_eq!(p.own.speed, 3.0);
        assert_eq!(p.own.name, "tcpout:127.0.0.1:5760");
        // A lone override of the controller's values still validates them, naming the key.
        let e = err(PAPER, &["vessel.b1=0"]);
        assert!(e.contains("vessel.b1"), "{e}");
        // A misspelt key is refused by the schema, a malformed override by the parser.
        let e = err(PAPER, &["own.sped=1"]);
        assert!(e.contains("sped"), "{e}");
        let e = err(PAPER, &["vessel.m11=heavy"]);
        assert!(e.contains("m11"), "{e}");
        for bad in ["nodot=1", "noequals", ".x=1", "own.=1", "a.b.c=1"] {
            let e = err(PAPER, &[bad]);
            assert!(e.contains(bad) && e.contains("section.key=value"), "{e}");
        }
        let mut t = parse_table("x = 1\n").unwrap();
        let e = apply_overrides(&mut t, &["x.y=2".into()]).unwrap_err();
        assert!(e.to_string().contains("`x` is not a section"), "{e}");
    }

    #[test]
    fn overlay_keeps_the_keys_it_does_not_replace() {
        let mut base = toml::Table::try_from(VesselParams::paper()).unwrap();
        let mut root = toml::Table::new();
        root.insert(
            "vessel".into(),
            toml::Value::Table(std::mem::take(&mut base)),
        );
        overlay(&mut root, parse_table("[vessel]\nm11 = 300.0\n").unwrap());
        let v: VesselParams = root["vessel"].clone().try_into().unwrap();
        assert_eq!(v.m11, 300.0);
        assert_eq!(v.m22, VesselParams::paper().m22);
    }
}
