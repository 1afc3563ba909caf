//! Controller configuration: the `[vessel]`, `[lqr]`, `[mcc]`, `[limits]`, `[predictor]` and
//! `[disturbance]` sections shared by `holdfast simulate`, `holdfast run` and the benchmarks.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::config::{
    apply_overrides, from_table, parse_table, positive, take_section, ConfigError,
};
use crate::model::vessel::{Disturbance, VesselParams};

use super::lqr::LqrWeights;

/// MCC parameters of Section 4: time constant `T_V` of `c_v = -V/T_V` and the hysteresis
/// thresholds of Figure 4 (off below `z2_tol1`, on above `z2_tol2`).
///
/// "The time constant `T_V` need not be constant as long as `T_V(t) > 0`" (Section 4): with
/// `t_v_min < t_v`, `T_V = max(t_v_min, t_v z2_tol2 / |z2_inf|)` beyond `z2_tol2`
/// ([`MccParams::t_v_at`]): a large offset (a fast press, a weathervane turn) is closed at
/// `t_v_min` while near the manifold the MCC is gentle (small heading swings on noise, gusts
/// and GPS wander). Without `t_v_min`, `T_V = t_v`: the paper's constant.
///
/// `near_max` caps `|tau_MC|` (eq 8 units, Euclidean, direction kept) in an MCC run that stayed
/// within `|z2_inf| <= 2 z2_tol2`; a run that began or went further out is the paper's law.
/// Near a degenerate gradient the pseudoinverse of eq (24) asks for several times what the
/// thruster gives (measured: `tau_MC = (3.6, -0.9)` for a 0.3 m offset at rest), and the
/// saturated kick swings the heading by 10 deg; capped, the MCC takes longer instead. Without
/// it, no cap: the paper's law.
///
/// `on_steps` debounces Figure 4's switch-on: the MCC starts only after that many consecutive
/// control steps with `|z2_inf| > z2_tol2`, or at once beyond `2 z2_tol2` (see
/// [`super::mcc::Hysteresis`]). With a 0.7 m GPS and a 3 deg compass, 5 steps (0.5 s at
/// 10 Hz) took the MCC's switch-ons in 180 s from 6, 5, 6 to 2, 3, 4 (seeds 1-3,
/// `tests/scenario_wind.rs`). Without it, 1: the paper's law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MccParams {
    pub t_v: f64,
    pub z2_tol1: f64,
    pub z2_tol2: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_v_min: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub near_max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub on_steps: Option<u32>,
}

impl MccParams {
    pub fn paper() -> Self {
        MccParams {
            t_v: 5.0,
            z2_tol1: 0.1,
            z2_tol2: 0.2,
            t_v_min: None,
            near_max: None,
            on_steps: None,
        }
    }

    /// `T_V` at a prediction `z2_inf` (see the type's documentation).
    pub fn t_v_at(&self, z2_inf: f64) -> f64 {
        match self.t_v_min {
            Some(min) if z2_inf.abs() > self.z2_tol2 => {
                (self.t_v * self.z2_tol2 / z2_inf.abs()).max(min)
            }
            _ => self.t_v,
        }
    }

    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        positive(&format!("{section}.t_v"), self.t_v)?;
        positive(&format!("{section}.z2_tol1"), self.z2_tol1)?;
        positive(&format!("{section}.z2_tol2"), self.z2_tol2)?;
        if let Some(max) = self.near_max {
            positive(&format!("{section}.near_max"), max)?;
        }
        if let Some(n) = self.on_steps {
            if !(1..=100).contains(&n) {
                return Err(ConfigError::invalid(
                    format!("{section}.on_steps"),
                    "must be 1..100 control steps",
                ));
            }
        }
        if let Some(min) = self.t_v_min {
            positive(&format!("{section}.t_v_min"), min)?;
            if min > self.t_v {
                return Err(ConfigError::invalid(
                    format!("{section}.t_v_min"),
                    format!("must be <= t_v ({})", self.t_v),
                ));
            }
        }
        if self.z2_tol2 < self.z2_tol1 {
            return Err(ConfigError::invalid(
                format!("{section}.z2_tol2"),
                format!("must be >= z2_tol1 ({})", self.z2_tol1),
            ));
        }
        Ok(())
    }
}

/// Saturation of the command, in the units of `tau` (eq 8). The paper gives none; these
/// defaults reproduce its Figures 5-7 (see the README).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TauLimits {
    pub tau_x_max: f64,
    pub tau_x_min: f64,
    pub tau_y_max: f64,
}

impl Default for TauLimits {
    fn default() -> Self {
        TauLimits {
            tau_x_max: 1.0,
            tau_x_min: -1.0,
            tau_y_max: 1.0,
        }
    }
}

impl TauLimits {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        positive(&format!("{section}.tau_x_max"), self.tau_x_max)?;
        positive(&format!("{section}.tau_y_max"), self.tau_y_max)?;
        crate::config::finite(&format!("{section}.tau_x_min"), self.tau_x_min)?;
        if self.tau_x_min > 0.0 {
            return Err(ConfigError::invalid(
                format!("{section}.tau_x_min"),
                "must be <= 0 (0 means no reverse thrust)",
            ));
        }
        Ok(())
    }
}

/// Forward simulation settings of the `z2_inf` predictor (Section 3.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictorParams {
    /// Integration step, s.
    pub dt: f64,
    /// Hard cap on simulated time, s; past it the prediction is "did not converge".
    pub horizon: f64,
    /// Convergence tolerance on the regulated rates `|x5_dot|` before the linear tail is used.
    pub tol: f64,
}

impl Default for PredictorParams {
    fn default() -> Self {
        PredictorParams {
            dt: 0.5,
            horizon: 200.0,
            tol: 3e-3,
        }
    }
}

impl PredictorParams {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        positive(&format!("{section}.dt"), self.dt)?;
        positive(&format!("{section}.horizon"), self.horizon)?;
        positive(&format!("{section}.tol"), self.tol)?;
        if self.horizon < self.dt {
            return Err(ConfigError::invalid(
                format!("{section}.horizon"),
                "must be >= dt",
            ));
        }
        Ok(())
    }
}

/// The six controller sections, in the order they are taken out of a file.
pub const CONTROLLER_SECTIONS: [&str; 6] =
    ["vessel", "lqr", "mcc", "limits", "predictor", "disturbance"];

/// Everything the DP controller needs: the `[vessel]`, `[lqr]`, `[mcc]`, `[limits]`,
/// `[predictor]` and `[disturbance]` sections of a file.
///
/// The defaults policy, the same for `holdfast run` and `holdfast simulate`:
/// - `[vessel]` is required: a boat's file without its own vessel parameters is an error, not
///   the paper's kayak (`config/paper.toml` spells the kayak out);
/// - `[lqr]` and `[mcc]` default to the paper's Section 5 values ([`LqrWeights::paper`],
///   [`MccParams::paper`]);
/// - `[limits]`, `[predictor]` and `[disturbance]` default to [`TauLimits::default`] (the box
///   that reproduces Figures 5-7), [`PredictorParams::default`] and no known force.
///
/// Files are parsed by [`parse_with_controller`] (or [`ControllerConfig::from_toml`] for a file
/// of controller sections only), which also validates; there is no other parsing path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ControllerConfig {
    pub vessel: VesselParams,
    pub lqr: LqrWeights,
    pub mcc: MccParams,
    pub limits: TauLimits,
    pub predictor: PredictorParams,
    /// The known constant disturbance force the predictor includes (Section 3.4).
    pub disturbance: Disturbance,
}

impl ControllerConfig {
    pub fn paper() -> Self {
        ControllerConfig {
            vessel: VesselParams::paper(),
            lqr: LqrWeights::paper(),
            mcc: MccParams::paper(),
            limits: TauLimits::default(),
            predictor: PredictorParams::default(),
            disturbance: Disturbance::default(),
        }
    }

    /// Take the six controller sections out of a file's table (leaving the program's own
    /// sections), apply the defaults policy above and validate. Errors name the section or key.
    pub fn take_from(table: &mut toml::Table) -> Result<Self, ConfigError> {
        let vessel = take_section(table, "vessel")?.ok_or_else(|| ConfigError::MissingSection {
            section: "vessel".into(),
            reason: "the vessel's parameters (a_ij, b_i, m_ii) are required; \
                     config/paper.toml has the paper's kayak"
                .into(),
        })?;
        let cfg = ControllerConfig {
            vessel,
            lqr: take_section(table, "lqr")?.unwrap_or_else(LqrWeights::paper),
            mcc: take_section(table, "mcc")?.unwrap_or_else(MccParams::paper),
            limits: take_section(table, "limits")?.unwrap_or_default(),
            predictor: take_section(table, "predictor")?.unwrap_or_default(),
            disturbance: take_section(table, "disturbance")?.unwrap_or_default(),
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// A file of controller sections only (such as `config/paper.toml` without `[scenario]`).
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Nothing {}
        parse_with_controller::<Nothing>(text, &[]).map(|(c, _)| c)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.vessel.validate("vessel")?;
        self.lqr.validate("lqr")?;
        self.mcc.validate("mcc")?;
        self.limits.validate("limits")?;
        self.predictor.validate("predictor")?;
        self.disturbance.validate("disturbance")?;
        Ok(())
    }
}

/// Parse a program's configuration file, for `holdfast run` and `holdfast simulate` alike:
/// the TOML text is parsed into a table, the `--set section.key=value` overrides are applied
/// to it ([`apply_overrides`]), the six controller sections are taken out and validated
/// ([`ControllerConfig::take_from`]), and the rest is deserialized into the program's own `T`
/// ([`from_table`]). `T` should have `#[serde(deny_unknown_fields)]`, so that an unknown
/// section is an error naming it; `T` validates its own sections.
pub fn parse_with_controller<T: DeserializeOwned>(
    text: &str,
    sets: &[String],
) -> Result<(ControllerConfig, T), ConfigError> {
    let mut table = parse_table(text)?;
    apply_overrides(&mut table, sets)?;
    let controller = ControllerConfig::take_from(&mut table)?;
    let rest = from_table(table)?;
    Ok((controller, rest))
}
