//! Holds in wind and current: the boat is driven in MANUAL, HOLD (holdfast) or LOITER (the
//! SITL's imitation of ArduPilot's) is pressed, and the force is set to come from a given
//! angle relative to the heading at the press. The tests of issue 11 and the
//! `hold_vs_loiter` benchmark run through [`WindCase::run`].

use holdfast_core::model::frames::{wrap_pi, Pose};
use holdfast_mav::RoverMode;

use super::metrics::{hold_metrics, HoldMetrics};
use super::scenario::{Op, Outcome, Scenario};

/// The press, after 12 s of driving (s of simulated time).
pub const PRESS_S: f64 = 14.0;
/// Statistics from this long after the press (s).
pub const JUDGE_AFTER_S: f64 = 60.0;
/// Length of the hold (s).
pub const HOLD_S: f64 = 180.0;

/// One hold: the scenario to start from (its sensors, truth hull, companion configuration),
/// the force and who keeps the boat.
#[derive(Debug, Clone)]
pub struct WindCase {
    pub base: Scenario,
    pub force_n: f64,
    /// Where the force comes from, relative to the heading at the press (deg, clockwise).
    pub from_rel_deg: f64,
    /// Gusts' standard deviation (N): 1 N on a steady force, none in still water.
    pub gust_std_n: f64,
    pub keeper: RoverMode,
}

/// What a hold gave, judged on the truth over `[press + 60 s, press + 180 s]`.
#[derive(Debug, Clone)]
pub struct WindResult {
    pub metrics: HoldMetrics,
    /// The compass direction (deg NED) the force came from.
    pub from_deg: f64,
    /// Mean heading error to the force direction over the window (deg, signed) and its RMS.
    pub mean_off_force_deg: f64,
    pub rms_off_force_deg: f64,
    /// Throttle effort: mean |d thrust / dt| over the window (tau units per s).
    pub throttle_activity: f64,
    /// Times holdfast's MCC switched on during the hold.
    pub mcc_switch_ons: u32,
    pub outcome: Outcome,
}

impl WindCase {
    /// `base` is usually `Scenario::quiet(seed).with_noise()`.
    pub fn new(base: Scenario, force_n: f64, from_rel_deg: f64, keeper: RoverMode) -> Self {
        WindCase {
            base,
            force_n,
            from_rel_deg,
            gust_std_n: if force_n == 0.0 { 0.0 } else { 1.0 },
            keeper,
        }
    }

    pub fn run(&self) -> anyhow::Result<WindResult> {
        // The boat starts facing north and drives straight: the force comes from roughly the
        // right side from the start and is set exactly at the press.
        let mut s = self
            .base
            .clone()
            .with_wind(self.force_n, self.from_rel_deg, self.gust_std_n)
            .with_duration(PRESS_S + HOLD_S);
        s.sitl.sim.initial_yaw_deg = 0.0;
        s.script = vec![
            (1.0, Op::Arm),
            (1.2, Op::Mode(RoverMode::Manual)),
            (
                1.5,
                Op::Drive {
                    steering: 1500,
                    throttle: 1750,
                },
            ),
            (PRESS_S - 0.5, Op::StopDriving),
        ];
        let mut session = s.start()?;
        session.run_until(PRESS_S);
        let at_press = session.h.truth();
        let from_deg = (at_press.yaw().to_degrees() + self.from_rel_deg).rem_euclid(360.0);
        session.op(Op::SetVehicleParam("SIM_DIST_DIR", from_deg as f32));
        session.op(Op::Mode(self.keeper));
        session.run_until(PRESS_S + HOLD_S);
        let out = session.finish();
        let target = match self.keeper {
            RoverMode::Hold => out
                .target()
                .ok_or_else(|| anyhow::anyhow!("holdfast did not engage: {:?}", out.texts))?,
            _ => Pose::new(at_press.eta[0], at_press.eta[1], at_press.eta[2]),
        };
        let (from, to) = (PRESS_S + JUDGE_AFTER_S, PRESS_S + HOLD_S);
        let metrics = hold_metrics(&out.truth, &target, from, to, PRESS_S, (0.5, 5.0));
        let window: Vec<_> = out
            .truth
            .iter()
            .filter(|t| t.t >= from && t.t <= to)
            .collect();
        let off: Vec<f64> = window
            .iter()
            .map(|t| wrap_pi(t.yaw() - from_deg.to_radians()).to_degrees())
            .collect();
        let n = off.len().max(1) as f64;
        let activity = window
            .windows(2)
            .map(|w| (w[1].thrust - w[0].thrust).abs())
            .sum::<f64>()
            / (to - from);
        Ok(WindResult {
            metrics,
            from_deg,
            mean_off_force_deg: off.iter().sum::<f64>() / n,
            rms_off_force_deg: (off.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
            throttle_activity: activity,
            mcc_switch_ons: out.status.mcc_switch_ons,
            outcome: out,
        })
    }
}
