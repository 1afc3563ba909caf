//! `holdfast demo`: the whole system on one machine, as on a boat. holdfast-sitl (in-process,
//! real loopback TCP), the holdfast companion (in-process, its own MAVLink connection) and a
//! scripted operator (a third MAVLink connection, the ground station 255/190) that arms,
//! drives the boat away in MANUAL, presses HOLD, waits, and reports the hold error judged on
//! the SITL's truth with the scenario statistics of [`crate::lockstep::metrics`]. Writes the
//! trajectory plot and the truth CSV. Prints a progress line and a summary; the logs are there
//! with `RUST_LOG=info`.

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use holdfast_core::model::frames::{GeoPoint, LocalFrame, Pose};
use holdfast_mav::gcs::Gcs;
use holdfast_mav::RoverMode;
use holdfast_sitl::physics::Truth;
use holdfast_sitl::{Sitl, SitlConfig, SitlHandle};

use crate::companion::{self, CompanionConfig, CompanionHandle, PhaseKind};
use crate::lockstep::metrics::{error, hold_metrics, HoldMetrics};
use crate::plots::{self, TrackPoint};

/// The embedded simulator defaults: the repository's `config/sitl.toml` (holdfast's own are
/// [`companion::config::SHIPPED_TOML`]).
pub const SITL_TOML: &str = include_str!("../config/sitl.toml");

/// Seconds of driving in MANUAL before the press, and the sticks (steering, throttle PWM).
const DRIVE_S: f64 = 12.0;
const DRIVE_PWM: (u16, u16) = (1620, 1800);
/// The hold the demo promises, over the judged window.
const TOLERANCE: (f64, f64) = (0.5, 5.0);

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
    /// Simulated time HOLD was pressed.
    pub t_press: f64,
    /// The statistics over the judged window (the last 30 s of the hold, or its last half),
    /// with the settle time searched from the press.
    pub metrics: HoldMetrics,
    /// Final distance (m) and heading error (deg).
    pub last: (f64, f64),
    pub plot: PathBuf,
    pub csv: PathBuf,
}

impl DemoReport {
    pub fn held(&self) -> bool {
        self.metrics.max_position_m <= TOLERANCE.0 && self.metrics.max_heading_deg <= TOLERANCE.1
    }
}

/// The end of the hold over which the demo judges it: the last 30 s, or the last half if shorter.
fn judged_window(hold_s: f64) -> f64 {
    (hold_s / 2.0).min(30.0)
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
    if !(args.wind.is_finite() && args.wind >= 0.0) {
        bail!("--wind must be a force in newtons >= 0, got {}", args.wind);
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let r = rt.block_on(demo(&args))?;
    let m = &r.metrics;
    println!(
        "HOLD pressed at t = {:.1} s; within {} m / {} deg for good {}; over the last {:.0} s: \
         p95 {:.2} m, worst {:.2} m / {:.1} deg, RMS heading {:.2} deg; final {:.2} m / {:.1} deg",
        r.t_press,
        TOLERANCE.0,
        TOLERANCE.1,
        m.settled_at
            .map(|t| format!("{:.1} s later", t - r.t_press))
            .unwrap_or_else(|| "never".into()),
        m.to - m.from,
        m.p95_position_m,
        m.max_position_m,
        m.max_heading_deg,
        m.rms_heading_deg,
        r.last.0,
        r.last.1
    );
    println!("trajectory plot: {}", r.plot.display());
    println!("truth CSV: {}", r.csv.display());
    if !r.held() {
        bail!(
            "the hold was not achieved (worst judged error {:.2} m / {:.1} deg)",
            m.max_position_m,
            m.max_heading_deg
        );
    }
    Ok(())
}

/// Run the demo on the current tokio runtime.
pub async fn demo(args: &DemoArgs) -> Result<DemoReport> {
    let mut sitl_cfg = SitlConfig::from_toml(SITL_TOML).context("embedded config/sitl.toml")?;
    sitl_cfg.sim.speedup = args.speedup;
    sitl_cfg.sim.seed = args.seed;
    sitl_cfg.links.tcp = "127.0.0.1:0".into();
    sitl_cfg.links.udp = String::new();
    sitl_cfg.environment.force_n = args.wind;
    sitl_cfg.environment.from_deg = 45.0;
    let home = sitl_cfg.home();
    let sitl = Sitl::spawn(sitl_cfg)
        .await
        .context("starting holdfast-sitl")?;
    let addr = sitl.tcp_addr().context("SITL has no TCP port")?;
    let mut hf_cfg = CompanionConfig::shipped().context("embedded config/holdfast.toml")?;
    hf_cfg.link.address = format!("tcpout:{addr}");
    hf_cfg.log.csv = args.flight_log.clone();
    let holdfast = companion::spawn(hf_cfg)?;
    let (stop_rec, stopped) = tokio::sync::oneshot::channel();
    let recorder = tokio::spawn(record(sitl.truth_watch(), stopped));
    let result = operate(&sitl, &holdfast, args, home).await;
    let _ = stop_rec.send(());
    let truth = recorder.await.context("truth recorder")?;
    let _ = holdfast.stop().await;
    sitl.shutdown().await;
    let (t_press, target) = result?;
    report(args, &truth, t_press, &target)
}

/// Arm, drive away in MANUAL, press HOLD; returns the press time and holdfast's target in the
/// SITL's paper frame.
async fn operate(
    sitl: &SitlHandle,
    holdfast: &CompanionHandle,
    args: &DemoArgs,
    home: GeoPoint,
) -> Result<(f64, Pose)> {
    let mut g = Gcs::connect(sitl.tcp_addr().context("no TCP")?).await?;
    g.wait_mode(None).await?;
    g.arm_accepted().await?;
    g.set_mode(RoverMode::Manual).await?;
    progress("operator: driving away in MANUAL");
    let t_end = sitl.truth().t + DRIVE_S;
    while sitl.truth().t < t_end {
        g.rc_override(DRIVE_PWM.0, DRIVE_PWM.1).await?;
        until_sim(sitl, sitl.truth().t + 0.2).await?;
        g.drain();
    }
    g.rc_override(0, 0).await?;
    let t_press = sitl.truth().t;
    progress(&format!("operator: HOLD pressed at {t_press:.1} s"));
    g.set_mode(RoverMode::Hold).await?;
    g.wait_text("engaged")
        .await
        .context("holdfast did not engage")?;
    let status = holdfast.status();
    let geo = status
        .target_geo
        .context("holdfast engaged without a target")?;
    let psi = status.target.context("no target pose")?.psi;
    let ned = LocalFrame::new(home).to_ned(&GeoPoint::new(geo.lat_deg, geo.lon_deg, home.alt_m));
    let target = Pose::new(ned[1], ned[0], psi);
    let mut t = t_press;
    while t < t_press + args.hold_seconds {
        t = (t + 5.0).min(t_press + args.hold_seconds);
        until_sim(sitl, t).await?;
        g.drain();
        let (d, h) = error(&sitl.truth(), &target);
        progress(&format!(
            "holding: {:>3.0}/{:.0} s, {d:.2} m / {h:.1} deg from the target",
            t - t_press,
            args.hold_seconds
        ));
        if holdfast.status().phase != PhaseKind::Engaged {
            bail!("holdfast is no longer engaged: {}", holdfast.status().phase);
        }
    }
    progress_done();
    Ok((t_press, target))
}

/// One progress line on stderr, rewritten in place on a terminal.
fn progress(line: &str) {
    let mut e = std::io::stderr();
    if e.is_terminal() {
        let _ = write!(e, "\r\x1b[2K{line}");
    } else {
        let _ = writeln!(e, "{line}");
    }
    let _ = e.flush();
}

fn progress_done() {
    let mut e = std::io::stderr();
    if e.is_terminal() {
        let _ = writeln!(e);
    }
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
    mut w: tokio::sync::watch::Receiver<Truth>,
    mut stop: tokio::sync::oneshot::Receiver<()>,
) -> Vec<Truth> {
    let mut out = Vec::new();
    let mut next = 0.0;
    loop {
        let t = *w.borrow_and_update();
        if t.t >= next {
            out.push(t);
            next = (t.t / 0.1).floor() * 0.1 + 0.1;
        }
        tokio::select! {
            changed = w.changed() => if changed.is_err() { return out },
            _ = &mut stop => return out,
        }
    }
}

fn report(args: &DemoArgs, truth: &[Truth], t_press: f64, target: &Pose) -> Result<DemoReport> {
    let end = t_press + args.hold_seconds;
    let from = end - judged_window(args.hold_seconds);
    let metrics = hold_metrics(truth, target, from, end, t_press, TOLERANCE);
    let last = truth
        .last()
        .map(|t| error(t, target))
        .context("no truth samples")?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let track: Vec<TrackPoint> = truth
        .iter()
        .map(|t| TrackPoint {
            t: t.t,
            x: t.eta[0],
            y: t.eta[1],
            psi: t.eta[2],
        })
        .collect();
    let plot = plots::in_dir(&args.out, "trajectory.png")?;
    plots::trajectory(
        &plot,
        &format!("holdfast demo: HOLD pressed at {t_press:.0} s (arrows every 2 s)"),
        &track,
        (target.x, target.y, target.psi),
        2.0,
        Some((t_press, "driven in MANUAL", "held by holdfast")),
    )?;
    let csv = args.out.join("truth.csv");
    let mut text = String::from("t,x_east,y_north,psi,held\n");
    for p in &track {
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
        metrics,
        last,
        plot,
        csv,
    })
}
