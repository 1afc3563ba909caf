//! Scenarios: a scripted operator and injected faults on the lock-step harness, run to a truth
//! log and what the ground station saw. The tests, `holdfast demo`'s summary statistics, the
//! benchmarks and Monte Carlo sweeps all run through [`Scenario::run`].
//!
//! ```
//! use holdfast::lockstep::{Scenario, HoldMetrics};
//! let s = Scenario::hold_while_coasting(1).with_duration(60.0);
//! let out = s.run().unwrap();
//! let m: HoldMetrics = out.hold_metrics(30.0, (0.5, 5.0)).unwrap();
//! assert!(m.samples > 0);
//! ```

use holdfast_core::model::frames::Pose;
use holdfast_mav::dialect::{MavCmd, MavMessage, MavResult};
use holdfast_mav::{msg, Address, RoverMode};
use holdfast_sitl::physics::Truth;
use holdfast_sitl::SitlConfig;

use super::harness::{Harness, LinkFaults, Tamper};
use super::metrics::{hold_metrics, HoldMetrics};
use crate::companion::{CompanionConfig, CompanionStatus};

/// What the operator does at a given simulated time.
#[derive(Debug, Clone, PartialEq)]
pub enum Op {
    Arm,
    /// DO_SET_MODE to the autopilot (HOLD is "the press").
    Mode(RoverMode),
    /// Sticks through RC_CHANNELS_OVERRIDE (steering ch1, throttle ch3), re-sent at 5 Hz.
    Drive {
        steering: u16,
        throttle: u16,
    },
    /// Sticks released (0 on ch1 and ch3), re-sending stops.
    StopDriving,
    /// DO_REPOSITION (COMMAND_INT) to holdfast: a point `north`/`east` metres from the boat
    /// at that moment, NED yaw `yaw_deg` from the boat's.
    RepositionBy {
        north: f64,
        east: f64,
        yaw_deg: f64,
    },
    /// Any frame, as the ground station.
    Send(Box<MavMessage>),
    /// Any frame, as another sender on the ground station's link.
    SendAs(Address, Box<MavMessage>),
    /// PARAM_SET of the vehicle (e.g. SIM_TLM_STALL, SIM_GPS_DISABLE).
    SetVehicleParam(&'static str, f32),
    /// Faults on the companion's link from now on.
    Link(LinkFaults),
    /// Corrupt what reaches the companion from now on (see [`Tamper`]).
    Tamper(Tamper),
    /// The ground station stops (true) or resumes (false) its HEARTBEAT.
    GcsSilent(bool),
    /// kill -9 of the companion: it sends nothing more.
    KillCompanion,
    /// A new companion process with the scenario's configuration.
    RestartCompanion,
}

impl Op {
    /// [`Op::Send`] of `m`.
    pub fn send(m: MavMessage) -> Op {
        Op::Send(Box::new(m))
    }
}

/// A scripted run.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub sitl: SitlConfig,
    pub companion: CompanionConfig,
    /// Operator actions at simulated times, in order.
    pub script: Vec<(f64, Op)>,
    /// Simulated seconds to run.
    pub duration: f64,
    /// Truth log rate (Hz).
    pub truth_hz: f64,
}

/// What a scenario produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The truth, at the scenario's truth rate.
    pub truth: Vec<Truth>,
    /// When the operator pressed HOLD (the first `Op::Mode(Hold)`).
    pub t_press: Option<f64>,
    /// The companion's targets in the simulator's frame, from when each was first seen.
    pub targets: Vec<(f64, Pose)>,
    /// STATUSTEXT the ground station received: (time, sender, text).
    pub texts: Vec<(f64, Address, String)>,
    /// NAMED_VALUE_FLOAT names the ground station received, with their count.
    pub named: Vec<(String, usize)>,
    /// The autopilot's mode as the ground station saw it change: (time, custom_mode).
    pub modes: Vec<(f64, u32)>,
    /// COMMAND_ACKs addressed to the ground station: (time, sender, command, result).
    pub acks: Vec<(f64, Address, MavCmd, MavResult)>,
    /// The companion's status at the end.
    pub status: CompanionStatus,
}

impl Scenario {
    /// The SITL's shipped configuration with exact sensors (no noise, no GPS wander) and no
    /// wind, and the companion's
    /// shipped configuration; nothing scripted.
    pub fn quiet(seed: u64) -> Scenario {
        let mut sitl = SitlConfig::from_toml(crate::demo::SITL_TOML).expect("shipped sitl.toml");
        sitl.sim.seed = seed;
        sitl.sensors.gps_noise_m = 0.0;
        sitl.sensors.gps_vel_noise_m_s = 0.0;
        sitl.sensors.compass_noise_deg = 0.0;
        sitl.sensors.gps_wander_m = 0.0;
        Scenario {
            sitl,
            companion: CompanionConfig::shipped().expect("shipped holdfast.toml"),
            script: Vec::new(),
            duration: 60.0,
            truth_hz: 10.0,
        }
    }

    /// The operator arms, drives away in MANUAL for 8 s, lets the sticks go and presses HOLD
    /// while the boat coasts (at 10 s); the run ends 120 s after the press.
    pub fn hold_while_coasting(seed: u64) -> Scenario {
        let mut s = Scenario::quiet(seed);
        s.script = vec![
            (1.0, Op::Arm),
            (1.2, Op::Mode(RoverMode::Manual)),
            (
                1.5,
                Op::Drive {
                    steering: 1560,
                    throttle: 1750,
                },
            ),
            (9.5, Op::StopDriving),
            (10.0, Op::Mode(RoverMode::Hold)),
        ];
        s.duration = 130.0;
        s
    }

    /// The operator arms, drives a little in MANUAL (3 s at 1700 us) and presses HOLD at 5 s.
    pub fn short_drive_then_hold(mut self) -> Scenario {
        self.script = vec![
            (1.0, Op::Arm),
            (1.2, Op::Mode(RoverMode::Manual)),
            (
                1.5,
                Op::Drive {
                    steering: 1500,
                    throttle: 1700,
                },
            ),
            (4.5, Op::StopDriving),
            (5.0, Op::Mode(RoverMode::Hold)),
        ];
        self
    }

    /// [`Scenario::short_drive_then_hold`], run until 8 s: holdfast must be engaged and
    /// driving in MANUAL by then. The start of the tests that break something mid-hold.
    pub fn start_engaged(self) -> anyhow::Result<Session> {
        let mut s = self.short_drive_then_hold().start()?;
        s.run_until(8.0);
        let o = s.outcome();
        if o.status.phase != crate::companion::PhaseKind::Engaged
            || !s.overriding()
            || o.last_mode() != Some(RoverMode::Manual.number())
        {
            anyhow::bail!("not engaged at 8 s: {:?}, texts {:?}", o.status, o.texts);
        }
        Ok(s)
    }

    /// With the SITL's shipped sensor noise (GPS noise and wander, compass) instead of exact
    /// sensors.
    pub fn with_noise(mut self) -> Scenario {
        let d = SitlConfig::from_toml(crate::demo::SITL_TOML).expect("shipped sitl.toml");
        self.sitl.sensors = d.sensors;
        self
    }

    pub fn with_duration(mut self, s: f64) -> Scenario {
        self.duration = s;
        self
    }

    /// A steady force of `force_n` newtons coming from `from_deg` (NED), with gusts.
    pub fn with_wind(mut self, force_n: f64, from_deg: f64, gust_std_n: f64) -> Scenario {
        self.sitl.environment.force_n = force_n;
        self.sitl.environment.from_deg = from_deg;
        self.sitl.environment.gust_std_n = gust_std_n;
        self
    }

    pub fn then(mut self, t: f64, op: Op) -> Scenario {
        self.script.push((t, op));
        self.script.sort_by(|a, b| a.0.total_cmp(&b.0));
        self
    }

    /// Build the harness this scenario runs on.
    pub fn harness(&self) -> anyhow::Result<Harness> {
        Harness::new(&self.sitl, self.companion.clone())
    }

    /// Run it.
    pub fn run(&self) -> anyhow::Result<Outcome> {
        let mut s = self.start()?;
        s.run_until(self.duration);
        Ok(s.finish())
    }

    /// Start it, to be stepped by the caller (for tests that act on what they see).
    pub fn start(&self) -> anyhow::Result<Session> {
        let mut script = self.script.clone();
        script.reverse();
        Ok(Session {
            h: self.harness()?,
            r: Runner::default(),
            script,
            truth_dt: 1.0 / self.truth_hz,
            next_truth: 0.0,
        })
    }
}

/// A scenario being run: the harness, the operator and what was recorded so far.
pub struct Session {
    pub h: Harness,
    r: Runner,
    /// The rest of the script, last first.
    script: Vec<(f64, Op)>,
    truth_dt: f64,
    next_truth: f64,
}

impl Session {
    pub fn t(&self) -> f64 {
        self.h.t()
    }

    /// holdfast is sending overrides (not releasing).
    pub fn overriding(&self) -> bool {
        self.h.companion.status().pwm.is_some()
    }

    /// The operator does `op` now.
    pub fn op(&mut self, op: Op) {
        self.r.apply(&mut self.h, &op);
    }

    /// One step of the harness with the operator's script and the recording.
    pub fn step(&mut self) {
        while self.script.last().is_some_and(|(t, _)| *t <= self.h.t()) {
            let (_, op) = self.script.pop().expect("checked");
            self.r.apply(&mut self.h, &op);
        }
        self.r.keep_driving(&mut self.h);
        self.h.step();
        self.r.observe(&mut self.h);
        if self.h.t() + 1e-9 >= self.next_truth {
            self.next_truth += self.truth_dt;
            self.r.truth.push(self.h.truth());
        }
    }

    pub fn run_until(&mut self, t: f64) {
        let dt = self.h.vehicle.physics.dt();
        while self.h.t() + 0.5 * dt < t {
            self.step();
        }
    }

    /// Step until `done` holds (the time) or `t_max` passes (`None`).
    pub fn run_until_cond(
        &mut self,
        t_max: f64,
        mut done: impl FnMut(&Session) -> bool,
    ) -> Option<f64> {
        let dt = self.h.vehicle.physics.dt();
        while self.h.t() + 0.5 * dt < t_max {
            self.step();
            if done(self) {
                return Some(self.h.t());
            }
        }
        None
    }

    /// What was recorded so far (the session can go on).
    pub fn outcome(&self) -> Outcome {
        self.r
            .clone()
            .into_outcome(self.h.companion.status().clone())
    }

    pub fn finish(self) -> Outcome {
        self.r.into_outcome(self.h.companion.status().clone())
    }
}

/// The operator's side of a run.
#[derive(Default, Clone)]
struct Runner {
    truth: Vec<Truth>,
    t_press: Option<f64>,
    targets: Vec<(f64, Pose)>,
    texts: Vec<(f64, Address, String)>,
    named: std::collections::BTreeMap<String, usize>,
    modes: Vec<(f64, u32)>,
    acks: Vec<(f64, Address, MavCmd, MavResult)>,
    driving: Option<(u16, u16)>,
    next_drive: f64,
}

impl Runner {
    fn into_outcome(self, status: CompanionStatus) -> Outcome {
        Outcome {
            truth: self.truth,
            t_press: self.t_press,
            targets: self.targets,
            texts: self.texts,
            // A BTreeMap: in name order.
            named: self.named.into_iter().collect(),
            modes: self.modes,
            acks: self.acks,
            status,
        }
    }

    fn apply(&mut self, h: &mut Harness, op: &Op) {
        let ap = Address::AUTOPILOT;
        match op {
            Op::Arm => h.gcs_send(msg::arm(ap, true)),
            Op::Mode(m) => {
                if *m == RoverMode::Hold && self.t_press.is_none() {
                    self.t_press = Some(h.t());
                }
                h.gcs_send(msg::set_mode(ap, *m));
            }
            Op::Drive { steering, throttle } => {
                self.driving = Some((*steering, *throttle));
                self.next_drive = h.t();
            }
            Op::StopDriving => {
                self.driving = None;
                h.gcs_send(msg::RcOverride::new(ap).release(1).release(3).build());
            }
            Op::RepositionBy {
                north,
                east,
                yaw_deg,
            } => {
                let t = h.truth();
                let geo = h.geo_at(t.north() + north, t.east() + east);
                let (lat, lon, _) = geo.to_e7();
                let yaw = (t.yaw().to_degrees() + yaw_deg) as f32;
                let me = h.companion.address();
                h.gcs_send(msg::command_int(
                    me,
                    MavCmd::MAV_CMD_DO_REPOSITION,
                    [-1.0, 0.0, 0.0, yaw],
                    lat,
                    lon,
                    0.0,
                ));
            }
            Op::Send(m) => h.gcs_send((**m).clone()),
            Op::SendAs(from, m) => h.send_as(*from, (**m).clone()),
            Op::SetVehicleParam(name, v) => h.gcs_send(msg::param_set(ap, name, *v)),
            Op::Link(f) => h.faults = *f,
            Op::GcsSilent(silent) => h.gcs_heartbeats = !silent,
            Op::KillCompanion => h.kill_companion(),
            Op::RestartCompanion => {
                let cfg = h.companion.config().clone();
                if let Err(e) = h.restart_companion(cfg) {
                    tracing::error!("restarting the companion: {e:#}");
                }
            }
            Op::Tamper(tp) => h.tamper(*tp),
        }
    }

    fn keep_driving(&mut self, h: &mut Harness) {
        if let Some((s, t)) = self.driving {
            if h.t() >= self.next_drive {
                self.next_drive = h.t() + 0.2;
                h.gcs_send(
                    msg::RcOverride::new(Address::AUTOPILOT)
                        .set(1, s)
                        .set(3, t)
                        .build(),
                );
            }
        }
    }

    fn observe(&mut self, h: &mut Harness) {
        let t = h.t();
        for (hd, m) in h.gcs_take() {
            match m {
                MavMessage::STATUSTEXT(s) => {
                    self.texts
                        .push((t, Address::of_sender(&hd), msg::text(&s.text)))
                }
                MavMessage::NAMED_VALUE_FLOAT(n) => {
                    *self.named.entry(msg::text(&n.name)).or_default() += 1
                }
                MavMessage::COMMAND_ACK(a)
                    if Address::new(a.target_system, a.target_component) == h.gcs() =>
                {
                    self.acks
                        .push((t, Address::of_sender(&hd), a.command, a.result))
                }
                MavMessage::HEARTBEAT(hb)
                    if Address::of_sender(&hd) == Address::AUTOPILOT
                        && self.modes.last().is_none_or(|(_, m)| *m != hb.custom_mode) =>
                {
                    self.modes.push((t, hb.custom_mode));
                }
                _ => {}
            }
        }
        if let Some(p) = h.target() {
            if self.targets.last().is_none_or(|(_, q)| q != &p) {
                self.targets.push((t, p));
            }
        }
    }
}

impl Outcome {
    /// The last target holdfast held, if it ever engaged.
    pub fn target(&self) -> Option<Pose> {
        self.targets.last().map(|(_, p)| *p)
    }

    /// Hold statistics against the last target, over the run from `after` seconds after the
    /// press to the end, with the settle time for `tol` (m, deg) searched from the press.
    pub fn hold_metrics(&self, after: f64, tol: (f64, f64)) -> Option<HoldMetrics> {
        let target = self.target()?;
        let t0 = self.t_press.or(self.targets.first().map(|(t, _)| *t))?;
        let end = self.truth.last()?.t;
        Some(hold_metrics(&self.truth, &target, t0 + after, end, t0, tol))
    }

    /// Whether holdfast's component sent a STATUSTEXT containing `needle`.
    pub fn saw_text(&self, needle: &str) -> bool {
        self.texts.iter().any(|(_, a, t)| {
            a.component == holdfast_mav::addr::COMPID_COMPANION && t.contains(needle)
        })
    }

    /// The first time holdfast said `needle`.
    pub fn text_time(&self, needle: &str) -> Option<f64> {
        self.texts
            .iter()
            .find(|(_, a, t)| {
                a.component == holdfast_mav::addr::COMPID_COMPANION && t.contains(needle)
            })
            .map(|(t, _, _)| *t)
    }

    /// The result of the last ACK of `command` from `from`.
    pub fn ack(&self, from: Address, command: MavCmd) -> Option<MavResult> {
        self.acks
            .iter()
            .rev()
            .find(|(_, a, c, _)| *a == from && *c == command)
            .map(|(_, _, _, r)| *r)
    }

    /// The mode the autopilot was last seen in.
    pub fn last_mode(&self) -> Option<u32> {
        self.modes.last().map(|(_, m)| *m)
    }
}
