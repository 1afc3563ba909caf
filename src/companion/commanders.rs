//! Who may command holdfast: COMMAND_LONG, COMMAND_INT and PARAM_SET to its component are
//! obeyed only from the configured senders (`[security] commanders`: `"sysid"` or
//! `"sysid/compid"`; empty = the ground-station sysid the autopilot takes overrides from, any
//! component). holdfast's own addresses never count: a frame "from holdfast" arriving is a
//! loop or an impostor.

use holdfast_mav::Address;

use super::config::Commander;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Commanders {
    allowed: Vec<Commander>,
    /// Commands refused so far.
    pub refused: u64,
}

impl Commanders {
    /// From `[security] commanders` (parsed by [`Commander::parse`]); `gcs_sysid`, any
    /// component, when there are none.
    pub fn new(entries: &[Commander], gcs_sysid: u8) -> Commanders {
        let mut allowed = entries.to_vec();
        if allowed.is_empty() {
            allowed.push(Commander {
                sysid: gcs_sysid,
                compid: None,
            });
        }
        Commanders {
            allowed,
            refused: 0,
        }
    }

    /// Whether `from` may command holdfast, whose own addresses are `own`.
    pub fn allows(&self, from: Address, own: &[Address]) -> bool {
        !own.contains(&from)
            && self
                .allowed
                .iter()
                .any(|c| c.sysid == from.system && c.compid.is_none_or(|id| id == from.component))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_and_the_default() {
        for bad in ["", "0", "256", "255/", "a/b", "1/2/3"] {
            assert!(Commander::parse(bad).is_err(), "{bad}");
        }
        let own = [Address::new(1, 191), Address::new(255, 191)];
        let d = Commanders::new(&[], 255);
        assert!(d.allows(Address::GCS, &own));
        assert!(
            d.allows(Address::new(255, 1), &own),
            "any component of the GCS sysid"
        );
        assert!(
            !d.allows(Address::new(255, 191), &own),
            "not holdfast itself"
        );
        assert!(!d.allows(Address::new(42, 190), &own));
        assert!(!d.allows(Address::AUTOPILOT, &own));
        let entries = [
            Commander::parse("255/190").unwrap(),
            Commander::parse("7").unwrap(),
        ];
        let c = Commanders::new(&entries, 255);
        assert!(c.allows(Address::GCS, &own) && c.allows(Address::new(7, 3), &own));
        assert!(!c.allows(Address::new(255, 1), &own));
    }
}
