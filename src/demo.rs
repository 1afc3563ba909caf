//! `holdfast demo`: the whole system on one machine, as on a boat. holdfast-sitl (in-process,
//! real loopback TCP), the holdfast companion (in-process, its own MAVLink connection) and a
//! scripted operator (a third MAVLink connection, sysid 255) that arms, drives the boat away in
//! MANUAL, presses HOLD, waits, and reports the hold error. Writes the trajectory plot and CSV.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use holdfast_core::model::frames::{wrap_pi, LocalFrame};
use holdfast_sitl::{Sitl, SitlConfig, SitlHandle};
use mavlink::dialects::ardupilotmega::MavResult;

use crate::companion::{self, CompanionConfig};
use crate::plots::{self, TrackPoint};
use holdfast_mav::gcs::Gcs;
use holdfast_mav::RoverMode;

/// The embedded simulator defaults: the repository's `config/sitl.toml` (holdfast's own are
/// [`companion::config::SHIPPED_TOML`]).
pub const SITL_TOML: &str = include_str!("../config/sitl.toml");

#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// Simulated seconds per wall second.
    #[arg(long, default_value_t = 10.0)]
    pub speedup: f64,
    /// Where the plot and CSV go.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Simulated seconds to hold after HOLD is pressed.
    #[arg(long, default_value_t = 90.0)]
    pub hold_seconds: f64,
    /// A steady wind/current force on the boat, N (coming from the north-east).
    #[arg(long, default_value_t = 0.0)]
    pub wind: f64,
    /// Seed of the SITL's sensor noise and gusts.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also write holdfast's own CSV flight log (state, target, tau, PWM, z2_inf per step).
    #[arg(long)]
    pub flight_log: Option<PathBuf>,
}

impl Default for DemoArgs {
    fn default() -> Self {
        DemoArgs {
            speedup: 10.0,
            out: "out/demo".into(),
            hold_seconds: 90.0,
            wind: 0.0,
            seed: 1,
            flight_log: None,
        }
    }
}

/// What the operator measured, from the simulator's truth.
#[derive(Debug, Clone)]
pub struct DemoReport {
    /// Simulated time HOLD was pressed, and the time from which it stayed within 0.5 m and 5 deg.
    pub t_press: f64,
    pub t_within: Option<f64>,
    /// Worst distance (m) and heading error (deg) over the last `settled_window` of the hold.
    pub settled_max: (f64, f64),
    /// Final distance (m) and heading error (deg).
    pub last: (f64, f64),
    pub plot: PathBuf,
    pub csv: PathBuf,
}

/// The end of the hold over which the demo judges it: the last 30 s, or the last half if shorter.
fn settled_window(args: &DemoArgs) -> f64 {
    (args.hold_seconds / 2.0).min(30.0)
}

pub fn run(args: DemoArgs) -> Result<()> {
    if !(args.speedup.is_finite() && args.speedup > 0.0) {
        bail!("--speedup must be a positive number, got {}", args.speedup);
    }
    if !(args.hold_seconds.is_finite() && args.hold_seconds >= 10.0) {
        bail!(
            "--hold-seconds must be at least 10, got {}",
            args.hold_seconds
        );
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let r = rt.block_on(demo(&args))?;
    println!(
        "HOLD pressed at t = {:.1} s; within 0.5 m / 5 deg for good {}; over the last {:.0} s: worst {:.2} m / {:.1} deg; final {:.2} m / {:.1} deg",
        r.t_press,
        r.t_within.map(|t| format!("{:.1} s later", t - r.t_press)).unwrap_or_else(|| "never".into()),
        settled_window(&args),
        r.settled_max.0,
        r.settled_max.1,
        r.last.0,
        r.last.1
    );
    println!("trajectory plot: {}", r.plot.display());
    println!("truth CSV: {}", r.csv.display());
    if r.settled_max.0 > 0.5 || r.settled_max.1 > 5.0 {
        bail!(
            "the hold was not achieved (worst settled error {:.2} m / {:.1} deg)",
            r.settled_max.0,
            r.settled_max.1
        );
    }
    Ok(())
}

/// Who keeps the boat in place once the operator presses the button.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keeper {
    /// The operator presses HOLD and holdfast takes over.
    Holdfast,
    /// The operator presses LOITER: the SITL's imitation of ArduPilot's boat loiter, no holdfast.
    Loiter,
}

/// A scripted session: drive away in MANUAL, press the button, keep station.
#[derive(Debug, Clone)]
pub struct Session {
    pub keeper: Keeper,
    pub speedup: f64,
    pub seed: u64,
    /// Steady force (N) and the direction it comes from (deg from north).
    pub wind_n: f64,
    pub wind_from_deg: f64,
    pub gust_std_n: f64,
    /// Seconds of driving (steering, throttle PWM) before the press.
    pub drive_s: f64,
    pub drive_pwm: (u16, u16),
    /// Simulated seconds after the press.
    pub hold_s: f64,
    /// holdfast's CSV flight log.
    pub flight_log: Option<PathBuf>,
}

impl Session {
    pub fn demo(args: &DemoArgs) -> Self {
        Session {
            keeper: Keeper::Holdfast,
            speedup: args.speedup,
            seed: args.seed,
            wind_n: args.wind,
            wind_from_deg: 45.0,
            gust_std_n: 0.0,
            drive_s: 12.0,
            drive_pwm: (1620, 1800),
            hold_s: args.hold_seconds,
            flight_log: args.flight_log.clone(),
        }
    }
}

/// The truth track of a session, the press time and the pose to keep, all in the SITL's
/// paper frame (the holdfast target for [`Keeper::Holdfast`], the pose at the press for LOITER).
#[derive(Debug, Clone)]
pub struct SessionRun {
    pub track: Vec<TrackPoint>,
    pub t_press: f64,
    pub target: Target,
}

/// Run a session on the current tokio runtime: SITL, (holdfast), operator, all over loopback.
pub async fn run_session(s: &Session) -> Result<SessionRun> {
    let mut sitl_cfg = SitlConfig::from_toml(SITL_TOML).context("embedded config/sitl.toml")?;
    sitl_cfg.sim.speedup = s.speedup;
    sitl_cfg.sim.seed = s.seed;
    sitl_cfg.links.tcp = "127.0.0.1:0".into();
    sitl_cfg.links.udp = String::new();
    sitl_cfg.environment.force_n = s.wind_n;
    sitl_cfg.environment.from_deg = s.wind_from_deg;
    sitl_cfg.environment.gust_std_n = s.gust_std_n;
    let home = sitl_cfg.home();
    let sitl = Sitl::spawn(sitl_cfg)
        .await
        .context("starting holdfast-sitl")?;
    let addr = sitl.tcp_addr().context("SITL has no TCP port")?;
    tracing::info!(%addr, speedup = s.speedup, keeper = ?s.keeper, "SITL up");

    let holdfast = match s.keeper {
        Keeper::Holdfast => {
            let mut hf_cfg = CompanionConfig::shipped().context("embedded config/holdfast.toml")?;
            hf_cfg.link.address = format!("tcpout:{addr}");
            hf_cfg.log.csv = s.flight_log.clone();
            Some(companion::spawn(hf_cfg)?)
        }
        Keeper::Loiter => None,
    };
    let (stop_rec, stopped) = tokio::sync::oneshot::channel();
    let recorder = tokio::spawn(record(sitl.truth_watch(), stopped));
    let result = operate(&sitl, holdfast.as_ref(), s, home).await;
    let _ = stop_rec.send(());
    let track = recorder.await.context("truth recorder")?;
    if let Some(h) = holdfast {
        let _ = h.stop().await;
    }
    sitl.shutdown().await;
    let (t_press, target) = result?;
    Ok(SessionRun {
        track,
        t_press,
        target,
    })
}

/// Run the demo on the current tokio runtime.
pub async fn demo(args: &DemoArgs) -> Result<DemoReport> {
    let run = run_session(&Session::demo(args)).await?;
    report(args, &run.track, run.t_press, run.target)
}

/// The target in the SITL's paper frame: (X east, Y north, psi).
pub type Target = (f64, f64, f64);

async fn operate(
    sitl: &SitlHandle,
    holdfast: Option<&companion::CompanionHandle>,
    s: &Session,
    home: holdfast_core::model::GeoPoint,
) -> Result<(f64, Target)> {
    let mut g = Gcs::connect(sitl.tcp_addr().context("no TCP")?).await?;
    g.wait_mode(None).await?;
    g.arm_accepted().await?;
    if g.set_mode(RoverMode::Manual).await? != MavResult::MAV_RESULT_ACCEPTED {
        bail!("MANUAL refused");
    }
    tracing::info!("operator: driving away in MANUAL");
    let t_end = sitl.truth().t + s.drive_s;
    while sitl.truth().t < t_end {
        g.rc_override(s.drive_pwm.0, s.drive_pwm.1).await?;
        until_sim(sitl, sitl.truth().t + 0.2).await?;
        g.drain();
    }
    g.rc_override(0, 0).await?;
    let t_press = sitl.truth().t;
    let Some(holdfast) = holdfast else {
        tracing::info!(t = t_press, "operator: pressing LOITER");
        let pose = sitl.truth().eta;
        if g.set_mode(RoverMode::Loiter).await? != MavResult::MAV_RESULT_ACCEPTED {
            bail!("LOITER refused");
        }
        until_sim(sitl, t_press + s.hold_s).await?;
        return Ok((t_press, (pose[0], pose[1], pose[2])));
    };
    tracing::info!(t = t_press, "operator: pressing HOLD");
    if g.set_mode(RoverMode::Hold).await? != MavResult::MAV_RESULT_ACCEPTED {
        bail!("HOLD refused");
    }
    g.wait_text("engaged")
        .await
        .context("holdfast did not engage")?;
    let status = holdfast.status();
    let geo = status
        .target_geo
        .context("holdfast engaged without a target")?;
    let psi = status.target.context("no target pose")?.psi;
    let ned = LocalFrame::new(home).to_ned(&holdfast_core::model::GeoPoint::new(
        geo.lat_deg,
        geo.lon_deg,
        home.alt_m,
    ));
    until_sim(sitl, t_press + s.hold_s).await?;
    g.drain();
    if holdfast.status().phase != companion::PhaseKind::Engaged {
        bail!(
            "holdfast is no longer engaged: {:?}",
            holdfast.status().phase
        );
    }
    Ok((t_press, (ned[1], ned[0], psi)))
}

async fn until_sim(sitl: &SitlHandle, t: f64) -> Result<()> {
    let mut w = sitl.truth_watch();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(600);
    while w.borrow_and_update().t < t {
        match tokio::time::timeout_at(deadline, w.changed()).await {
            Ok(Ok(())) => {}
            Ok(Err(_)) => bail!("the SITL stopped"),
            Err(_) => bail!("timed out waiting for simulated t = {t:.1} s"),
        }
    }
    Ok(())
}

/// Sample the truth every 0.1 simulated s until told to stop.
async fn record(
    mut w: tokio::sync::watch::Receiver<holdfast_sitl::physics::Truth>,
    mut stop: tokio::sync::oneshot::Receiver<()>,
) -> Vec<TrackPoint> {
    let mut out = Vec::new();
    let mut next = 0.0;
    loop {
        let t = *w.borrow_and_update();
        if t.t >= next {
            out.push(TrackPoint {
                t: t.t,
                x: t.eta[0],
                y: t.eta[1],
                psi: t.eta[2],
            });
            next = (t.t / 0.1).floor() * 0.1 + 0.1;
        }
        tokio::select! {
            changed = w.changed() => if changed.is_err() { return out },
            _ = &mut stop => return out,
        }
    }
}

fn report(
    args: &DemoArgs,
    track: &[TrackPoint],
    t_press: f64,
    target: Target,
) -> Result<DemoReport> {
    let err = |p: &TrackPoint| {
        (
            (p.x - target.0).hypot(p.y - target.1),
            wrap_pi(p.psi - target.2).abs().to_degrees(),
        )
    };
    let after: Vec<&TrackPoint> = track.iter().filter(|p| p.t >= t_press).collect();
    // The first time after which the boat stayed within 0.5 m and 5 deg.
    let t_within = match after.iter().rposition(|p| {
        let (d, h) = err(p);
        d >= 0.5 || h >= 5.0
    }) {
        None => after.first(),
        Some(i) => after.get(i + 1),
    };
    let settled = after
        .iter()
        .filter(|p| p.t >= t_press + args.hold_seconds / 2.0);
    let settled_max = settled.fold((0.0f64, 0.0f64), |a, p| {
        let (d, h) = err(p);
        (a.0.max(d), a.1.max(h))
    });
    let last = after
        .last()
        .map(|p| err(p))
        .context("no samples after HOLD")?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let plot = plots::in_dir(&args.out, "trajectory.png")?;
    plots::trajectory(
        &plot,
        &format!("holdfast demo: HOLD pressed at {t_press:.0} s (arrows every 2 s)"),
        track,
        target,
        2.0,
        Some((t_press, "driven in MANUAL", "held by holdfast")),
    )?;
    let csv = args.out.join("truth.csv");
    let mut text = String::from("t,x_east,y_north,psi,held\n");
    for p in track {
        text.push_str(&format!(
            "{:.2},{:.4},{:.4},{:.5},{}\n",
            p.t,
            p.x,
            p.y,
            p.psi,
            u8::from(p.t >= t_press)
        ));
    }
    std::fs::write(&csv, text).with_context(|| format!("cannot write {}", csv.display()))?;
    Ok(DemoReport {
        t_press,
        t_within: t_within.map(|p| p.t),
        settled_max,
        last,
        plot,
        csv,
    })
}
