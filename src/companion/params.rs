//! holdfast's tuning as MAVLink parameters, served by its own component (compid 191), so a
//! ground station can read and change them in flight. A change of a controller parameter
//! re-solves the LQR (eq 14) through `DpController::reconfigure`; a value the controller
//! refuses is answered with a PARAM_VALUE of the old value.

use holdfast_core::control::ControllerConfig;

/// What the parameters change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tunables {
    pub controller: ControllerConfig,
    /// `[engage] stale_limit_s`.
    pub stale_limit_s: f64,
    /// `[rc] deadband_pwm`.
    pub rc_deadband_pwm: f64,
}

pub struct ParamDef {
    /// At most 16 characters (PARAM_VALUE.param_id).
    pub name: &'static str,
    pub doc: &'static str,
    pub get: fn(&Tunables) -> f64,
    pub set: fn(&mut Tunables, f64),
}

macro_rules! p {
    ($name:literal, $doc:literal, |$t:ident| $field:expr) => {
        ParamDef {
            name: $name,
            doc: $doc,
            get: |$t: &Tunables| $field,
            set: |$t: &mut Tunables, v: f64| $field = v,
        }
    };
}

/// Every parameter, in PARAM_VALUE index order.
pub const PARAMS: &[ParamDef] = &[
    p!("HF_T_V", "MCC time constant T_V (s), eq 24", |t| t
        .controller
        .mcc
        .t_v),
    p!("HF_Z2_TOL1", "MCC off below |z2_inf| (m), Fig. 4", |t| t
        .controller
        .mcc
        .z2_tol1),
    p!("HF_Z2_TOL2", "MCC on above |z2_inf| (m), Fig. 4", |t| t
        .controller
        .mcc
        .z2_tol2),
    p!("HF_Q_U", "LQR Q5 weight on u", |t| t.controller.lqr.q[0]),
    p!("HF_Q_V", "LQR Q5 weight on v", |t| t.controller.lqr.q[1]),
    p!("HF_Q_R", "LQR Q5 weight on r", |t| t.controller.lqr.q[2]),
    p!("HF_Q_Z1", "LQR Q5 weight on z1", |t| t.controller.lqr.q[3]),
    p!("HF_Q_PSI", "LQR Q5 weight on psi", |t| t.controller.lqr.q
        [4]),
    p!("HF_R_X", "LQR R weight on tau_x", |t| t.controller.lqr.r[0]),
    p!("HF_R_Y", "LQR R weight on tau_y", |t| t.controller.lqr.r[1]),
    p!("HF_TAUX_MAX", "tau_x upper limit", |t| t
        .controller
        .limits
        .tau_x_max),
    p!("HF_TAUX_MIN", "tau_x lower limit (<= 0)", |t| t
        .controller
        .limits
        .tau_x_min),
    p!("HF_TAUY_MAX", "|tau_y| limit", |t| t
        .controller
        .limits
        .tau_y_max),
    p!(
        "HF_DIST_E",
        "known force towards east (N) in the predictor",
        |t| t.controller.disturbance.force_east
    ),
    p!(
        "HF_DIST_N",
        "known force towards north (N) in the predictor",
        |t| t.controller.disturbance.force_north
    ),
    p!("HF_STALE_S", "telemetry stale limit (s)", |t| t
        .stale_limit_s),
    p!("HF_RC_DZ", "RC stick deadband (us)", |t| t.rc_deadband_pwm),
];

pub fn index_of(name: &str) -> Option<usize> {
    PARAMS.iter().position(|p| p.name == name)
}

/// Why a PARAM_SET was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetError {
    #[error("unknown parameter {0}")]
    Unknown(String),
    #[error("{0}: {1}")]
    Invalid(&'static str, String),
}

/// `tunables` with `name` set to `value`, checked (the controller's own validation, plus
/// ranges of the companion's keys). The LQR is not solved here.
pub fn with_value(tunables: &Tunables, name: &str, value: f64) -> Result<Tunables, SetError> {
    let i = index_of(name).ok_or_else(|| SetError::Unknown(name.to_string()))?;
    let def = &PARAMS[i];
    if !value.is_finite() {
        return Err(SetError::Invalid(def.name, "not a finite number".into()));
    }
    let mut next = *tunables;
    (def.set)(&mut next, value);
    next.controller
        .validate()
        .map_err(|e| SetError::Invalid(def.name, e.to_string()))?;
    if !(0.05..=10.0).contains(&next.stale_limit_s) {
        return Err(SetError::Invalid(def.name, "must be 0.05..10 s".into()));
    }
    if !(1.0..=500.0).contains(&next.rc_deadband_pwm) {
        return Err(SetError::Invalid(def.name, "must be 1..500 us".into()));
    }
    Ok(next)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t() -> Tunables {
        Tunables {
            controller: ControllerConfig::paper(),
            stale_limit_s: 0.5,
            rc_deadband_pwm: 50.0,
        }
    }

    #[test]
    fn names_fit_param_id_and_are_unique() {
        for (i, p) in PARAMS.iter().enumerate() {
            assert!(p.name.len() <= 16, "{}", p.name);
            assert_eq!(index_of(p.name), Some(i));
        }
    }

    #[test]
    fn get_set_round_trip() {
        for p in PARAMS {
            let v = (p.get)(&t());
            let n = with_value(&t(), p.name, v).unwrap();
            assert_eq!((p.get)(&n), v, "{}", p.name);
        }
        let n = with_value(&t(), "HF_Q_PSI", 20.0).unwrap();
        assert_eq!(n.controller.lqr.q[4], 20.0);
        assert_eq!(n.controller.lqr.q[3], 1.0);
    }

    #[test]
    fn invalid_values_are_refused_naming_the_key() {
        let e = with_value(&t(), "HF_R_X", 0.0).unwrap_err().to_string();
        assert!(e.contains("HF_R_X") && e.contains("lqr.r[0]"), "{e}");
        let e = with_value(&t(), "HF_Z2_TOL2", 0.05)
            .unwrap_err()
            .to_string();
        assert!(e.contains("z2_tol2"), "{e}");
        assert!(with_value(&t(), "HF_T_V", f64::NAN).is_err());
        assert!(with_value(&t(), "HF_TAUX_MIN", 0.5).is_err());
        assert!(with_value(&t(), "HF_STALE_S", 0.0).is_err());
        assert_eq!(
            with_value(&t(), "NOPE", 1.0),
            Err(SetError::Unknown("NOPE".into()))
        );
    }
}
