//! The parameter table type: one entry per parameter with its MAVLink name, documentation,
//! units, range and type beside the accessors, as ArduPilot's `@Param/@Range/@Units` tables
//! (AP_Param). One table drives the parameter protocol, the validation of PARAM_SET and the
//! documentation, in the companion and in the SITL alike.

use mavlink::dialects::ardupilotmega::{MavMessage, MavParamType};

use crate::addr::Address;
use crate::msg;

/// One parameter of a table over the settings `T`.
pub struct ParamDef<T: 'static> {
    /// At most 16 characters (PARAM_VALUE.param_id).
    pub name: &'static str,
    pub doc: &'static str,
    /// `s`, `m`, `m/s`, `N`, `PWM`, `%`, `deg`, or empty for a plain number.
    pub units: &'static str,
    /// Inclusive range of the values PARAM_SET may give.
    pub min: f64,
    pub max: f64,
    /// The type the value goes out as; integer types refuse fractions.
    pub ty: MavParamType,
    pub get: fn(&T) -> f64,
    pub set: fn(&mut T, f64),
}

/// A [`ParamDef`] over the settings `$T` from its name, type, range, units, doc and the
/// bodies of its getter and setter: `param_def!(Settings; "NAME", ty, min, max, "units",
/// "doc", |s| get, |s, v| set)`.
#[macro_export]
macro_rules! param_def {
    ($T:ty; $name:literal, $ty:expr, $min:expr, $max:expr, $units:literal, $doc:literal,
     |$s:ident| $get:expr, |$t:ident, $v:ident| $set:expr) => {
        $crate::param::ParamDef {
            name: $name,
            doc: $doc,
            units: $units,
            min: $min,
            max: $max,
            ty: $ty,
            get: |$s: &$T| $get,
            set: |$t: &mut $T, $v: f64| $set,
        }
    };
}

/// Why a value cannot be set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter {0}")]
    Unknown(String),
    #[error("{name}: {value} is not a finite number")]
    NotFinite { name: &'static str, value: f64 },
    #[error("{name}: {value} is outside {min}..{max}{units}")]
    OutOfRange {
        name: &'static str,
        value: f64,
        min: f64,
        max: f64,
        units: &'static str,
    },
    #[error("{name}: {value} is not a whole number")]
    NotInteger { name: &'static str, value: f64 },
    #[error("{name}: {reason}")]
    Invalid { name: &'static str, reason: String },
}

/// A request of the parameter protocol addressed to one component.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamRequest {
    List,
    Read(usize),
    Set { index: usize, value: f64 },
}

impl<T> ParamDef<T> {
    fn is_integer(&self) -> bool {
        !matches!(
            self.ty,
            MavParamType::MAV_PARAM_TYPE_REAL32 | MavParamType::MAV_PARAM_TYPE_REAL64
        )
    }

    /// Check `value` against the range and type.
    pub fn check(&self, value: f64) -> Result<(), ParamError> {
        if !value.is_finite() {
            return Err(ParamError::NotFinite {
                name: self.name,
                value,
            });
        }
        if value < self.min || value > self.max {
            return Err(ParamError::OutOfRange {
                name: self.name,
                value,
                min: self.min,
                max: self.max,
                units: if self.units.is_empty() {
                    ""
                } else {
                    self.units
                },
            });
        }
        if self.is_integer() && value.fract() != 0.0 {
            return Err(ParamError::NotInteger {
                name: self.name,
                value,
            });
        }
        Ok(())
    }
}

/// A table of parameters, in PARAM_VALUE index order.
pub struct ParamTable<T: 'static>(pub &'static [ParamDef<T>]);

impl<T> ParamTable<T> {
    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    pub fn defs(&self) -> &'static [ParamDef<T>] {
        self.0
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.0.iter().position(|p| p.name == name)
    }

    pub fn def(&self, name: &str) -> Result<&'static ParamDef<T>, ParamError> {
        self.0
            .iter()
            .find(|p| p.name == name)
            .ok_or_else(|| ParamError::Unknown(name.to_string()))
    }

    pub fn get(&self, settings: &T, name: &str) -> Option<f64> {
        self.index_of(name).map(|i| (self.0[i].get)(settings))
    }

    /// Set `name` after checking range and type; what else must hold is the caller's check.
    pub fn set(&self, settings: &mut T, name: &str, value: f64) -> Result<usize, ParamError> {
        let i = self
            .index_of(name)
            .ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        self.0[i].check(value)?;
        (self.0[i].set)(settings, value);
        Ok(i)
    }

    /// PARAM_VALUE of parameter `index`.
    pub fn value_msg(&self, settings: &T, index: usize) -> Option<MavMessage> {
        let p = self.0.get(index)?;
        Some(msg::param_value(
            p.name,
            (p.get)(settings),
            p.ty,
            index,
            self.0.len(),
        ))
    }

    /// Every PARAM_VALUE, for PARAM_REQUEST_LIST.
    pub fn all_msgs(&self, settings: &T) -> Vec<MavMessage> {
        (0..self.0.len())
            .filter_map(|i| self.value_msg(settings, i))
            .collect()
    }

    /// The parameter-protocol request in `m`, if it is one addressed to `me` (its component
    /// exactly or broadcast as `accept_broadcast` says) naming a parameter of this table.
    pub fn request(
        &self,
        me: Address,
        accept_broadcast: bool,
        m: &MavMessage,
    ) -> Option<ParamRequest> {
        let ours = |sys: u8, comp: u8| {
            (sys == 0 || sys == me.system)
                && (comp == me.component || (accept_broadcast && comp == 0))
        };
        match m {
            MavMessage::PARAM_REQUEST_LIST(r) if ours(r.target_system, r.target_component) => {
                Some(ParamRequest::List)
            }
            MavMessage::PARAM_REQUEST_READ(r) if ours(r.target_system, r.target_component) => {
                let i = if r.param_index >= 0 {
                    Some(r.param_index as usize).filter(|i| *i < self.0.len())
                } else {
                    self.index_of(&msg::text(&r.param_id))
                };
                i.map(ParamRequest::Read)
            }
            MavMessage::PARAM_SET(s) if ours(s.target_system, s.target_component) => self
                .index_of(&msg::text(&s.param_id))
                .map(|index| ParamRequest::Set {
                    index,
                    value: s.param_value as f64,
                }),
            _ => None,
        }
    }

    /// A Markdown table of the parameters (name, range, units, meaning), for the docs.
    pub fn markdown(&self) -> String {
        let mut s = String::from("| name | range | units | meaning |\n|---|---|---|---|\n");
        for p in self.0 {
            s.push_str(&format!(
                "| {} | {} .. {} | {} | {} |\n",
                p.name, p.min, p.max, p.units, p.doc
            ));
        }
        s
    }

    /// Names fit PARAM_VALUE (16 characters), are unique, and every range is ordered; for
    /// each table's unit test.
    pub fn check_table(&self) -> Result<(), String> {
        for (i, p) in self.0.iter().enumerate() {
            if p.name.is_empty() || p.name.len() > 16 {
                return Err(format!("{}: name must be 1-16 characters", p.name));
            }
            if self.index_of(p.name) != Some(i) {
                return Err(format!("{}: listed twice", p.name));
            }
            if p.min.is_nan() || p.max.is_nan() || p.min > p.max {
                return Err(format!("{}: range {}..{}", p.name, p.min, p.max));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Default)]
    struct S {
        a: f64,
        n: f64,
    }

    static TABLE: ParamTable<S> = ParamTable(&[
        ParamDef {
            name: "A",
            doc: "a",
            units: "s",
            min: 0.0,
            max: 10.0,
            ty: MavParamType::MAV_PARAM_TYPE_REAL32,
            get: |s| s.a,
            set: |s, v| s.a = v,
        },
        ParamDef {
            name: "N",
            doc: "n",
            units: "",
            min: -1.0,
            max: 3.0,
            ty: MavParamType::MAV_PARAM_TYPE_INT8,
            get: |s| s.n,
            set: |s, v| s.n = v,
        },
    ]);

    #[test]
    fn range_type_and_protocol() {
        TABLE.check_table().unwrap();
        let mut s = S::default();
        assert_eq!(TABLE.set(&mut s, "A", 2.5), Ok(0));
        assert_eq!(s.a, 2.5);
        assert!(matches!(
            TABLE.set(&mut s, "A", 11.0),
            Err(ParamError::OutOfRange { .. })
        ));
        assert!(matches!(
            TABLE.set(&mut s, "A", f64::NAN),
            Err(ParamError::NotFinite { .. })
        ));
        assert!(matches!(
            TABLE.set(&mut s, "N", 1.5),
            Err(ParamError::NotInteger { .. })
        ));
        assert_eq!(
            TABLE.set(&mut s, "X", 1.0),
            Err(ParamError::Unknown("X".into()))
        );
        assert_eq!(s.a, 2.5, "refused values are not stored");
        let e = TABLE.set(&mut s, "A", 11.0).unwrap_err().to_string();
        assert!(e.contains("A") && e.contains("0..10s"), "{e}");
        let me = Address::new(1, 1);
        let set = msg::param_set(me, "N", 2.0);
        assert_eq!(
            TABLE.request(me, true, &set),
            Some(ParamRequest::Set {
                index: 1,
                value: 2.0
            })
        );
        assert_eq!(TABLE.request(Address::new(1, 2), false, &set), None);
        assert_eq!(TABLE.all_msgs(&s).len(), 2);
        assert!(TABLE.markdown().contains("| A | 0 .. 10 | s | a |"));
    }
}
