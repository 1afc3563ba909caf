//! The parameter server: holdfast's tuning as MAVLink parameters of its own component
//! (compid 191), so a ground station can read and change them in flight. One table
//! ([`TABLE`]) gives each parameter's range, units and meaning; a PARAM_SET outside the range
//! or refused by the controller's own validation is answered with the old value. A change of a
//! controller parameter re-solves the LQR (eq 14) through `DpController::reconfigure`.

use holdfast_core::control::{ControllerConfig, DpController, HeadingMode, HeadingParams};
use holdfast_mav::dialect::{MavMessage, MavParamType, MavSeverity};
use holdfast_mav::param::{ParamError, ParamRequest, ParamTable};
use holdfast_mav::Address;

/// What the parameters change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tunables {
    pub controller: ControllerConfig,
    /// `[engage] stale_limit_s`.
    pub stale_limit_s: f64,
    /// `[rc] deadband_pwm`.
    pub rc_deadband_pwm: f64,
    /// What the thruster can give (from `[actuator]`): a tau limit beyond it is refused.
    pub reach: Reach,
    /// `[heading]`.
    pub heading: HeadingParams,
}

/// The command the thruster can produce (eq 8 units): `tau_x` from full reverse to full
/// forward thrust, `|tau_y|` up to full thrust at full azimuth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    pub tau_x_max: f64,
    pub tau_x_min: f64,
    pub tau_y_max: f64,
}

impl Reach {
    pub fn of(a: &holdfast_core::actuator::ActuatorParams) -> Reach {
        Reach {
            tau_x_max: a.thrust_forward_max,
            tau_x_min: -a.thrust_reverse_max,
            tau_y_max: a.thrust_forward_max * a.azimuth_max_deg.to_radians().sin().abs(),
        }
    }
}

const REAL: MavParamType = MavParamType::MAV_PARAM_TYPE_REAL32;

/// A REAL32 parameter that is the field `$field` of [`Tunables`].
macro_rules! p {
    ($name:literal, $units:literal, $min:expr, $max:expr, $doc:literal, |$t:ident| $field:expr) => {
        holdfast_mav::param_def!(Tunables; $name, REAL, $min, $max, $units, $doc, |$t| $field, |$t, v| $field = v)
    };
}

/// Every parameter, in PARAM_VALUE index order.
#[rustfmt::skip]
pub static TABLE: ParamTable<Tunables> = ParamTable(&[
    p!("HF_T_V", "s", 0.5, 120.0, "MCC time constant T_V, eq 24", |t| t.controller.mcc.t_v),
    p!("HF_Z2_TOL1", "m", 0.01, 10.0, "MCC off below |z2_inf|, Fig. 4", |t| t.controller.mcc.z2_tol1),
    p!("HF_Z2_TOL2", "m", 0.01, 10.0, "MCC on above |z2_inf|, Fig. 4", |t| t.controller.mcc.z2_tol2),
    p!("HF_Q_U", "", 0.0, 1e4, "LQR Q5 weight on u, eq 14", |t| t.controller.lqr.q[0]),
    p!("HF_Q_V", "", 0.0, 1e4, "LQR Q5 weight on v, eq 14", |t| t.controller.lqr.q[1]),
    p!("HF_Q_R", "", 0.0, 1e4, "LQR Q5 weight on r, eq 14", |t| t.controller.lqr.q[2]),
    p!("HF_Q_Z1", "", 0.0, 1e4, "LQR Q5 weight on z1, eq 14", |t| t.controller.lqr.q[3]),
    p!("HF_Q_PSI", "", 0.0, 1e4, "LQR Q5 weight on psi, eq 14", |t| t.controller.lqr.q[4]),
    p!("HF_R_X", "", 1e-3, 1e4, "LQR R weight on tau_x, eq 14", |t| t.controller.lqr.r[0]),
    p!("HF_R_Y", "", 1e-3, 1e4, "LQR R weight on tau_y, eq 14", |t| t.controller.lqr.r[1]),
    p!("HF_TAUX_MAX", "", 0.01, 10.0, "tau_x upper limit, eq 8 units", |t| t.controller.limits.tau_x_max),
    p!("HF_TAUX_MIN", "", -10.0, 0.0, "tau_x lower limit, eq 8 units", |t| t.controller.limits.tau_x_min),
    p!("HF_TAUY_MAX", "", 0.01, 10.0, "|tau_y| limit, eq 8 units", |t| t.controller.limits.tau_y_max),
    p!("HF_DIST_E", "N", -200.0, 200.0, "known force towards east in the predictor", |t| t.controller.disturbance.force_east),
    p!("HF_DIST_N", "N", -200.0, 200.0, "known force towards north in the predictor", |t| t.controller.disturbance.force_north),
    p!("HF_STALE_S", "s", 0.05, 10.0, "telemetry older than this: let go", |t| t.stale_limit_s),
    p!("HF_RC_DZ", "PWM", 1.0, 500.0, "RC stick deadband", |t| t.rc_deadband_pwm),
    holdfast_mav::param_def!(Tunables; "HF_HDG_MODE", REAL, 0.0, 2.0, "", "heading: 0 hold, 1 weathervane, 2 auto", |t| t.heading.mode.number(), |t, v| {
        if let Some(m) = HeadingMode::from_number(v) {
            t.heading.mode = m;
        }
    }),
    p!("HF_HDG_SIDE_N", "N", 0.1, 100.0, "auto: weathervane above this force across", |t| t.heading.auto_side_force_n),
]);

/// `tunables` with `name` set to `value`: the table's range, then the controller's own
/// validation. The LQR is not solved here.
pub fn with_value(tunables: &Tunables, name: &str, value: f64) -> Result<Tunables, ParamError> {
    let mut next = *tunables;
    let i = TABLE.set(&mut next, name, value)?;
    let (r, l) = (next.reach, next.controller.limits);
    let beyond = match name {
        "HF_TAUX_MAX" => (l.tau_x_max > r.tau_x_max + 1e-9).then_some(r.tau_x_max),
        "HF_TAUX_MIN" => (l.tau_x_min < r.tau_x_min - 1e-9).then_some(r.tau_x_min),
        "HF_TAUY_MAX" => (l.tau_y_max > r.tau_y_max + 1e-9).then_some(r.tau_y_max),
        _ => None,
    };
    if let Some(reach) = beyond {
        return Err(ParamError::Invalid {
            name: TABLE.defs()[i].name,
            reason: format!("{value} is beyond what the thruster gives ({reach:.3})"),
        });
    }
    next.controller
        .validate()
        .map_err(|e| ParamError::Invalid {
            name: TABLE.defs()[i].name,
            reason: e.to_string(),
        })?;
    Ok(next)
}

/// The answer to one request: the PARAM_VALUEs and a STATUSTEXT for the operator.
#[derive(Debug, Default)]
pub struct Answer {
    pub values: Vec<MavMessage>,
    pub text: Option<(MavSeverity, String)>,
    /// A PARAM_SET from a sender who may not set: answered with the value kept.
    pub refused_set: bool,
}

/// Handle `m` if it is a parameter request for `me`; `None` if it is not one. Without
/// `may_set` a PARAM_SET is answered with the value kept. A PARAM_SET is
/// applied to `tunables` and `ctl` only when both accept it.
pub fn serve(
    me: Address,
    may_set: bool,
    m: &MavMessage,
    tunables: &mut Tunables,
    ctl: &mut DpController,
) -> Option<Answer> {
    // Only its component exactly: a broadcast is the autopilot's business.
    let req = TABLE.request(me, false, m)?;
    let mut a = Answer::default();
    match req {
        ParamRequest::List => a.values = TABLE.all_msgs(tunables),
        ParamRequest::Read(i) => a.values.extend(TABLE.value_msg(tunables, i)),
        ParamRequest::Set { index, .. } if !may_set => {
            a.refused_set = true;
            a.values.extend(TABLE.value_msg(tunables, index));
        }
        ParamRequest::Set { index, value } => {
            let name = TABLE.defs()[index].name;
            a.text = Some(match with_value(tunables, name, value) {
                Ok(next) => match ctl.reconfigure(&next.controller) {
                    Ok(()) => {
                        *tunables = next;
                        tracing::info!("{name} = {value}");
                        (
                            MavSeverity::MAV_SEVERITY_INFO,
                            format!("holdfast: {name} set"),
                        )
                    }
                    Err(e) => (
                        MavSeverity::MAV_SEVERITY_WARNING,
                        format!("holdfast: {name} refused: {e}"),
                    ),
                },
                Err(e) => (
                    MavSeverity::MAV_SEVERITY_WARNING,
                    format!("holdfast: refused {e}"),
                ),
            });
            a.values.extend(TABLE.value_msg(tunables, index));
        }
    }
    Some(a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use holdfast_mav::msg;

    fn t() -> Tunables {
        let mut controller = ControllerConfig::paper();
        // Within the default thruster's reach (reverse 0.8).
        controller.limits.tau_x_min = -0.8;
        Tunables {
            controller,
            stale_limit_s: 0.5,
            rc_deadband_pwm: 50.0,
            reach: Reach::of(&holdfast_core::actuator::ActuatorParams::default()),
            heading: HeadingParams::default(),
        }
    }

    #[test]
    fn the_table_is_well_formed_and_holds_the_defaults() {
        TABLE.check_table().unwrap();
        for p in TABLE.defs() {
            let v = (p.get)(&t());
            p.check(v)
                .unwrap_or_else(|e| panic!("default outside the range: {e}"));
            let n = with_value(&t(), p.name, v).unwrap();
            assert_eq!((p.get)(&n), v, "{}", p.name);
        }
        let n = with_value(&t(), "HF_Q_PSI", 20.0).unwrap();
        assert_eq!(n.controller.lqr.q[4], 20.0);
        assert_eq!(n.controller.lqr.q[3], 1.0);
    }

    #[test]
    fn the_heading_mode_is_a_parameter() {
        let n = with_value(&t(), "HF_HDG_MODE", 0.0).unwrap();
        assert_eq!(n.heading.mode, HeadingMode::Hold);
        let n = with_value(&n, "HF_HDG_MODE", 1.0).unwrap();
        assert_eq!(n.heading.mode, HeadingMode::Weathervane);
        assert!(with_value(&n, "HF_HDG_MODE", 3.0).is_err(), "out of range");
        let n = with_value(&n, "HF_HDG_SIDE_N", 4.0).unwrap();
        assert_eq!(n.heading.auto_side_force_n, 4.0);
    }

    #[test]
    fn invalid_values_are_refused_naming_the_key() {
        let e = with_value(&t(), "HF_R_X", 0.0).unwrap_err().to_string();
        assert!(e.contains("HF_R_X"), "{e}");
        let e = with_value(&t(), "HF_Z2_TOL2", 0.05)
            .unwrap_err()
            .to_string();
        assert!(e.contains("HF_Z2_TOL2") && e.contains("z2_tol2"), "{e}");
        assert!(with_value(&t(), "HF_T_V", f64::NAN).is_err());
        assert!(with_value(&t(), "HF_TAUX_MIN", 0.5).is_err());
        assert!(with_value(&t(), "HF_STALE_S", 0.0).is_err());
        assert!(
            with_value(&t(), "HF_TAUY_MAX", 1e6).is_err(),
            "beyond the range"
        );
        assert!(
            with_value(&t(), "HF_DIST_E", 1e6).is_err(),
            "beyond the range"
        );
        assert_eq!(
            with_value(&t(), "NOPE", 1.0),
            Err(ParamError::Unknown("NOPE".into()))
        );
    }

    #[test]
    fn set_re_solves_the_lqr_or_answers_the_old_value() {
        let me = Address::new(255, 191);
        let mut tun = t();
        let mut ctl = DpController::new(&tun.controller).unwrap();
        let k_before = ctl.gain().k5;
        let a = serve(
            me,
            true,
            &msg::param_set(me, "HF_Q_PSI", 20.0),
            &mut tun,
            &mut ctl,
        )
        .unwrap();
        assert_eq!(a.values.len(), 1);
        assert_ne!(ctl.gain().k5, k_before, "the LQR was solved again");
        assert_eq!(ctl.config().lqr.q[4], 20.0);
        let a = serve(
            me,
            true,
            &msg::param_set(me, "HF_R_X", -1.0),
            &mut tun,
            &mut ctl,
        )
        .unwrap();
        let MavMessage::PARAM_VALUE(v) = &a.values[0] else {
            panic!()
        };
        assert_eq!(v.param_value, 10.0, "the old value");
        assert!(a.text.is_some());
        assert_eq!(ctl.config().lqr.r[0], 10.0);
        // From a sender who may not set: the value kept, nothing changed.
        let a = serve(
            me,
            false,
            &msg::param_set(me, "HF_T_V", 9.0),
            &mut tun,
            &mut ctl,
        )
        .unwrap();
        assert!(a.refused_set && a.text.is_none());
        let MavMessage::PARAM_VALUE(v) = &a.values[0] else {
            panic!()
        };
        assert_eq!((v.param_value, ctl.config().mcc.t_v), (5.0, 5.0));
        let other = msg::param_set(Address::new(255, 1), "HF_T_V", 9.0);
        assert!(
            serve(me, true, &other, &mut tun, &mut ctl).is_none(),
            "not our component"
        );
        let list = MavMessage::PARAM_REQUEST_LIST(holdfast_mav::dialect::PARAM_REQUEST_LIST_DATA {
            target_system: 255,
            target_component: 191,
        });
        assert_eq!(
            serve(me, true, &list, &mut tun, &mut ctl)
                .unwrap()
                .values
                .len(),
            TABLE.len()
        );
    }
}
