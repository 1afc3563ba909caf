//! The pre-flight audit: on every new link holdfast reads the autopilot parameters that decide
//! whether holding is safe, and refuses to engage, naming the parameter, where a value makes it
//! unsafe or impossible. `holdfast check` prints the same table.
//!
//! Read with PARAM_REQUEST_READ by name (ArduPilot answers with PARAM_VALUE, and stays silent
//! for a name it does not have: `GCS_MAVLINK::handle_param_request_read`); requests not
//! answered are sent again every second: the ones holding cannot do without (FRAME_CLASS,
//! RC_OVERRIDE_TIME, the GCS sysid) as long as the link is up, a lossy link must not make
//! them look absent; the others three times, then they count as absent.

use std::collections::BTreeMap;
use std::fmt;

use holdfast_mav::dialect::{MavMessage, PARAM_REQUEST_READ_DATA};
use holdfast_mav::{msg, Address};

use super::time::WallTime;

const RETRY_S: f64 = 1.0;
const ATTEMPTS: u32 = 3;
/// ArduPilot's FRAME_CLASS for a boat (Rover/Parameters.cpp).
const FRAME_CLASS_BOAT: f64 = 2.0;

/// What holdfast makes of a parameter.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Ok(String),
    Warn(String),
    /// Holding is refused; the text is why, for the operator.
    Refuse(&'static str),
}

/// One line of the audit.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    pub name: String,
    pub value: Option<f64>,
    pub verdict: Verdict,
}

impl fmt::Display for Line {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self
            .value
            .map(|v| format!("{v}"))
            .unwrap_or_else(|| "-".into());
        let (tag, why) = match &self.verdict {
            Verdict::Ok(w) => ("ok", w.clone()),
            Verdict::Warn(w) => ("warn", w.clone()),
            Verdict::Refuse(w) => ("refuse", (*w).to_string()),
        };
        write!(f, "{:<18} {:>8}  {:<6} {}", self.name, v, tag, why)
    }
}

#[derive(Debug, Clone)]
pub struct Audit {
    /// holdfast's own system id (the one the autopilot must take overrides from).
    sysid: u8,
    names: Vec<String>,
    values: BTreeMap<String, f64>,
    sent: Option<WallTime>,
    attempts: u32,
    done: bool,
    /// [`Audit::refusal`], kept up to date on every change (it is asked at every event).
    refusal: Option<&'static str>,
    /// Bumped on every change, for what is derived from the values.
    stamp: u64,
}

impl Audit {
    /// The parameters read for holdfast driving `steering` and `throttle` channels.
    pub fn new(sysid: u8, steering: u8, throttle: u8) -> Self {
        let mut names: Vec<String> = [
            "FRAME_CLASS",
            "SYSID_MYGCS",
            "MAV_GCS_SYSID",
            "RC_OVERRIDE_TIME",
            "FS_THR_ENABLE",
            "FS_ACTION",
            "FS_GCS_ENABLE",
            "FS_GCS_TIMEOUT",
            "FS_EKF_ACTION",
            "MANUAL_OPTIONS",
        ]
        .map(String::from)
        .to_vec();
        names.extend(super::chain::param_names(steering, throttle));
        Audit {
            sysid,
            names,
            values: BTreeMap::new(),
            sent: None,
            attempts: 0,
            done: false,
            refusal: Some("autopilot parameters not read yet"),
            stamp: 0,
        }
    }

    /// Changes with every value read and when the audit is done.
    pub fn stamp(&self) -> u64 {
        self.stamp
    }

    fn changed(&mut self) {
        self.stamp += 1;
        self.refusal = self.compute_refusal();
    }

    /// Start over (a new link).
    pub fn restart(&mut self) {
        self.values.clear();
        self.sent = None;
        self.attempts = 0;
        self.done = false;
        self.changed();
    }

    /// Every parameter answered, or asked for three times.
    pub fn done(&self) -> bool {
        self.done
    }

    pub fn value(&self, name: &str) -> Option<f64> {
        self.values.get(name).copied()
    }

    /// Requests due now: every unanswered name, once a second, three times.
    pub fn poll(&mut self, now: WallTime, ap: Address, out: &mut Vec<MavMessage>) {
        if self.done || self.sent.is_some_and(|s| now.since(s) < RETRY_S) {
            return;
        }
        let essentials_read = self.essentials_read();
        let missing: Vec<&String> = self
            .names
            .iter()
            .filter(|n| !self.values.contains_key(*n))
            .filter(|n| self.attempts < ATTEMPTS || (!essentials_read && is_essential(n)))
            .collect();
        if missing.is_empty() {
            self.done = true;
            self.changed();
            return;
        }
        self.attempts += 1;
        self.sent = Some(now);
        for n in missing {
            out.push(MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: -1,
                target_system: ap.system,
                target_component: ap.component,
                param_id: n.as_str().into(),
            }));
        }
    }

    /// A PARAM_VALUE from the autopilot.
    pub fn on_value(&mut self, m: &holdfast_mav::dialect::PARAM_VALUE_DATA) {
        let name = msg::text(&m.param_id);
        let value = m.param_value as f64;
        // A ground station's parameter download passes ~1000 of these: only a new value of an
        // audited parameter changes the verdict (and the stamp the MANUAL chain follows).
        if !self.names.contains(&name)
            || !value.is_finite()
            || self.values.get(&name) == Some(&value)
        {
            return;
        }
        self.values.insert(name, value);
        if self.names.iter().all(|n| self.values.contains_key(n)) {
            self.done = true;
        }
        self.changed();
    }

    /// The operator's GCS failsafe holdfast takes over: FS_GCS_TIMEOUT when FS_GCS_ENABLE is
    /// set (holdfast's own HEARTBEATs and overrides keep the autopilot's from firing).
    pub fn gcs_failsafe_timeout(&self) -> Option<f64> {
        let enabled = self.value("FS_GCS_ENABLE").is_some_and(|v| v != 0.0);
        enabled.then(|| self.value("FS_GCS_TIMEOUT").unwrap_or(5.0))
    }

    /// The parameters holding cannot do without have been answered (or given up on): the
    /// rest only inform, and holdfast need not wait for them.
    pub fn essentials_read(&self) -> bool {
        self.value("FRAME_CLASS").is_some()
            && self.value("RC_OVERRIDE_TIME").is_some()
            && (self.value("SYSID_MYGCS").is_some() || self.value("MAV_GCS_SYSID").is_some())
    }

    /// Why holding is refused, if it is: the first refusing line.
    pub fn refusal(&self) -> Option<&'static str> {
        self.refusal
    }

    fn compute_refusal(&self) -> Option<&'static str> {
        if !self.essentials_read() {
            return Some("autopilot parameters not read yet");
        }
        self.lines().into_iter().find_map(|l| match l.verdict {
            Verdict::Refuse(w) => Some(w),
            _ => None,
        })
    }

    /// The audit, a line per parameter that was asked for.
    pub fn lines(&self) -> Vec<Line> {
        let mut out = Vec::new();
        let gcs_id = self.value("MAV_GCS_SYSID").or(self.value("SYSID_MYGCS"));
        for name in &self.names {
            let value = self.value(name);
            let verdict = match (name.as_str(), value) {
                ("SYSID_MYGCS" | "MAV_GCS_SYSID", None) if gcs_id.is_some() => {
                    Verdict::Ok("(the other name is used)".into())
                }
                (_, None) if !self.done => Verdict::Warn("not read yet".into()),
                ("SYSID_MYGCS" | "MAV_GCS_SYSID", None) => {
                    Verdict::Refuse("the autopilot's GCS sysid is unknown (SYSID_MYGCS)")
                }
                ("SYSID_MYGCS" | "MAV_GCS_SYSID", Some(v)) if v as i64 != self.sysid as i64 => {
                    Verdict::Refuse("SYSID_MYGCS is not holdfast's sysid: overrides ignored")
                }
                ("FRAME_CLASS", Some(v)) if v != FRAME_CLASS_BOAT => {
                    Verdict::Refuse("FRAME_CLASS is not a boat (2)")
                }
                ("FRAME_CLASS", None) => Verdict::Refuse("FRAME_CLASS not reported"),
                ("RC_OVERRIDE_TIME", Some(0.0)) => {
                    Verdict::Refuse("RC_OVERRIDE_TIME 0 disables RC overrides")
                }
                ("RC_OVERRIDE_TIME", Some(v)) if v < 0.0 => {
                    Verdict::Refuse("RC_OVERRIDE_TIME -1: overrides never lapse after a crash")
                }
                ("RC_OVERRIDE_TIME", None) => Verdict::Refuse("RC_OVERRIDE_TIME not reported"),
                ("FS_THR_ENABLE", Some(0.0)) => Verdict::Warn(
                    "radio failsafe off: without a receiver nothing stops the boat if holdfast dies"
                        .into(),
                ),
                ("FS_GCS_ENABLE", Some(v)) if v != 0.0 => Verdict::Ok(format!(
                    "holdfast lets go if the ground station is silent for {} s",
                    self.gcs_failsafe_timeout().unwrap_or(5.0)
                )),
                ("MOT_THR_MIN", Some(v)) if v > 0.0 => {
                    Verdict::Warn(format!("{v} % minimum throttle: small thrusts are larger"))
                }
                ("MOT_SLEWRATE", Some(v)) if v > 0.0 && v < 50.0 => {
                    Verdict::Warn(format!("{v} %/s throttle slew is slow for holding"))
                }
                (_, None) => Verdict::Warn("not reported".into()),
                (_, Some(_)) => Verdict::Ok(String::new()),
            };
            out.push(Line {
                name: name.clone(),
                value,
                verdict,
            });
        }
        out
    }
}

fn is_essential(name: &str) -> bool {
    matches!(
        name,
        "FRAME_CLASS" | "RC_OVERRIDE_TIME" | "SYSID_MYGCS" | "MAV_GCS_SYSID"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use holdfast_mav::dialect::{MavParamType, PARAM_VALUE_DATA};

    fn value(name: &str, v: f32) -> PARAM_VALUE_DATA {
        PARAM_VALUE_DATA {
            param_value: v,
            param_count: 1,
            param_index: 0,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }
    }

    fn answered(pairs: &[(&str, f32)]) -> Audit {
        let mut a = Audit::new(255, 1, 3);
        let mut out = Vec::new();
        for i in 0..4 {
            a.poll(WallTime(i as f64 * 1.1), Address::AUTOPILOT, &mut out);
            for (n, v) in pairs {
                a.on_value(&value(n, *v));
            }
        }
        assert!(a.done());
        a
    }

    const GOOD: &[(&str, f32)] = &[
        ("FRAME_CLASS", 2.0),
        ("SYSID_MYGCS", 255.0),
        ("RC_OVERRIDE_TIME", 3.0),
        ("FS_THR_ENABLE", 1.0),
        ("FS_GCS_ENABLE", 1.0),
        ("FS_GCS_TIMEOUT", 5.0),
    ];

    #[test]
    fn asks_for_each_name_three_times_at_most() {
        let mut a = Audit::new(255, 1, 3);
        let mut out = Vec::new();
        a.poll(WallTime(0.0), Address::AUTOPILOT, &mut out);
        let n = out.len();
        assert!(n > 20, "{n}");
        a.poll(WallTime(0.5), Address::AUTOPILOT, &mut out);
        assert_eq!(out.len(), n, "not before a second");
        a.on_value(&value("FRAME_CLASS", 2.0));
        a.poll(WallTime(1.1), Address::AUTOPILOT, &mut out);
        assert_eq!(out.len(), 2 * n - 1, "only the unanswered");
        a.poll(WallTime(2.2), Address::AUTOPILOT, &mut out);
        assert!(!a.done());
        let before = out.len();
        a.poll(WallTime(3.3), Address::AUTOPILOT, &mut out);
        assert_eq!(
            out.len() - before,
            3,
            "after three, only the essentials go on"
        );
        assert!(!a.done());
        assert_eq!(a.refusal(), Some("autopilot parameters not read yet"));
        a.on_value(&value("RC_OVERRIDE_TIME", 3.0));
        a.on_value(&value("SYSID_MYGCS", 255.0));
        a.poll(WallTime(4.4), Address::AUTOPILOT, &mut out);
        assert!(a.done(), "the rest were given up on");
        assert_eq!(a.refusal(), None);
    }

    #[test]
    fn verdicts_name_the_parameter() {
        let a = answered(GOOD);
        assert_eq!(a.refusal(), None, "{:#?}", a.lines());
        assert_eq!(a.gcs_failsafe_timeout(), Some(5.0));
        for (name, v, why) in [
            ("RC_OVERRIDE_TIME", 0.0, "RC_OVERRIDE_TIME 0"),
            ("RC_OVERRIDE_TIME", -1.0, "RC_OVERRIDE_TIME -1"),
            ("SYSID_MYGCS", 254.0, "SYSID_MYGCS"),
            ("FRAME_CLASS", 1.0, "FRAME_CLASS"),
        ] {
            let mut pairs = GOOD.to_vec();
            pairs.retain(|(n, _)| *n != name);
            pairs.push((name, v));
            let a = answered(&pairs);
            assert!(
                a.refusal().is_some_and(|r| r.contains(why)),
                "{name}={v}: {:?}",
                a.refusal()
            );
        }
        let mut pairs = GOOD.to_vec();
        pairs.push(("FS_THR_ENABLE", 0.0));
        let a = answered(&pairs);
        let l = a
            .lines()
            .into_iter()
            .find(|l| l.name == "FS_THR_ENABLE")
            .unwrap();
        assert!(matches!(l.verdict, Verdict::Warn(_)));
        assert!(l.to_string().contains("warn"), "{l}");
        // ArduPilot 4.7's name instead of SYSID_MYGCS.
        let mut pairs = GOOD.to_vec();
        pairs.retain(|(n, _)| *n != "SYSID_MYGCS");
        pairs.push(("MAV_GCS_SYSID", 255.0));
        assert_eq!(answered(&pairs).refusal(), None);
    }
}
