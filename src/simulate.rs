//! `holdfast simulate` (an offline run of the paper's controller on the vessel model, with CSV
//! and plots) and `holdfast lqr` (the gain of a configuration).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use holdfast_core::config::ConfigError;
use holdfast_core::control::{parse_with_controller, ControllerConfig, DpController};
use holdfast_core::model::Pose;
use holdfast_core::sim::{simulate, Sample, Scenario};
use serde::Deserialize;

#[cfg(feature = "sim")]
use crate::plots::{self, TrackPoint};

/// A simulation file's own sections (after the controller's): an optional `[scenario]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SimulateFile {
    #[serde(default)]
    scenario: Scenario,
}

/// Load a controller config (and scenario) from a TOML file, validated. The controller
/// sections are parsed by [`parse_with_controller`], as for `holdfast run` (`[vessel]` is
/// required); the error names the file and keeps its source.
pub fn load(path: &Path) -> Result<(ControllerConfig, Scenario)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read config {}", path.display()))?;
    let parse = || -> Result<(ControllerConfig, Scenario), ConfigError> {
        let (cfg, f): (ControllerConfig, SimulateFile) = parse_with_controller(&text, &[])?;
        f.scenario.validate("scenario")?;
        Ok((cfg, f.scenario))
    };
    parse().with_context(|| format!("config {}", path.display()))
}

fn parse_pose(s: &str) -> Result<Pose, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|e| format!("`{p}`: {e}")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, psi] if v.iter().all(|a| a.is_finite()) => Ok(Pose::new(*x, *y, *psi)),
        _ => Err(format!(
            "expected X,Y,PSI (three finite numbers: metres east, north, radians), got `{s}`"
        )),
    }
}

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Controller config (and optional `[scenario]`).
    #[arg(long, default_value = "config/paper.toml")]
    pub config: PathBuf,
    /// Write one CSV row per controller step.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write trajectory.png, inputs.png and lyapunov.png into this directory (needs the `sim`
    /// feature, on by default).
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Start pose X,Y,PSI (paper frame: m east, m north, rad from east counter-clockwise).
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pub start: Option<Pose>,
    /// Goal pose X,Y,PSI.
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pub goal: Option<Pose>,
    /// Simulated duration, s.
    #[arg(long)]
    pub duration: Option<f64>,
}

#[derive(Debug, clap::Args)]
pub struct LqrArgs {
    #[arg(long, default_value = "config/paper.toml")]
    pub config: PathBuf,
    /// Print `{"k": [[...6], [...6]]}`, the 2x6 gain over x = [u, v, r, z1, z2, psi].
    #[arg(long)]
    pub json: bool,
}

pub const CSV_HEADER: &str = "t,x,y,psi,u,v,r,tau_x,tau_y,z2_inf,lyapunov_v,mcc_on";

/// Write the run as CSV with [`CSV_HEADER`] (empty `z2_inf`/`lyapunov_v` where the predictor
/// did not converge).
pub fn write_csv(path: &Path, run: &[Sample]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create directory {}", dir.display()))?;
    }
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(w, "{CSV_HEADER}")?;
    let opt = |v: Option<f64>| v.map(|v| format!("{v:.9}")).unwrap_or_default();
    for s in run {
        writeln!(
            w,
            "{:.3},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{},{}",
            s.t,
            s.pose.x,
            s.pose.y,
            s.pose.psi,
            s.nu[0],
            s.nu[1],
            s.nu[2],
            s.step.tau[0],
            s.step.tau[1],
            opt(s.step.z2_inf),
            opt(s.step.lyapunov_v),
            u8::from(s.step.mcc_on)
        )?;
    }
    w.flush()?;
    Ok(())
}

/// The three figures of the paper's Section 5 for a run.
#[cfg(feature = "sim")]
pub fn write_plots(dir: &Path, run: &[Sample], goal: &Pose) -> Result<Vec<PathBuf>> {
    let track: Vec<TrackPoint> = run
        .iter()
        .map(|s| TrackPoint {
            t: s.t,
            x: s.pose.x,
            y: s.pose.y,
            psi: s.pose.psi,
        })
        .collect();
    let p1 = plots::in_dir(dir, "trajectory.png")?;
    plots::trajectory(
        &p1,
        "Trajectory (arrows: heading every 2 s)",
        &track,
        (goal.x, goal.y, goal.psi),
        2.0,
        None,
    )?;
    let p2 = plots::in_dir(dir, "inputs.png")?;
    plots::series(
        &p2,
        "Control inputs",
        "tau",
        &[
            ("tau_x", run.iter().map(|s| (s.t, s.step.tau[0])).collect()),
            ("tau_y", run.iter().map(|s| (s.t, s.step.tau[1])).collect()),
            (
                "MCC on",
                run.iter()
                    .map(|s| (s.t, if s.step.mcc_on { 0.5 } else { 0.0 }))
                    .collect(),
            ),
        ],
        false,
    )?;
    let p3 = plots::in_dir(dir, "lyapunov.png")?;
    plots::series(
        &p3,
        "Lyapunov function V = z2_inf^2 / 2",
        "V [m^2]",
        &[(
            "V",
            run.iter()
                .filter_map(|s| s.step.lyapunov_v.map(|v| (s.t, v)))
                .collect(),
        )],
        true,
    )?;
    Ok(vec![p1, p2, p3])
}

pub fn run(args: SimulateArgs) -> Result<()> {
    #[cfg(not(feature = "sim"))]
    if args.plots.is_some() {
        anyhow::bail!(
            "--plots: holdfast was built without the sim feature (no plotters); \
             rebuild with the default features or drop --plots"
        );
    }
    let (cfg, mut scenario) = load(&args.config)?;
    if let Some(p) = args.start {
        scenario.start = p;
    }
    if let Some(p) = args.goal {
        scenario.goal = p;
    }
    if let Some(d) = args.duration {
        scenario.duration = d;
    }
    let _span = tracing::info_span!("simulate", config = %args.config.display()).entered();
    let out = simulate(&cfg, &scenario).context("simulation")?;
    let last = out.last().context("empty run")?;
    let switches: Vec<String> = out
        .windows(2)
        .filter(|w| w[0].step.mcc_on != w[1].step.mcc_on)
        .map(|w| {
            format!(
                "{} at {:.1} s",
                if w[1].step.mcc_on { "on" } else { "off" },
                w[1].t
            )
        })
        .collect();
    let fallbacks = out.iter().filter(|s| s.step.fallback.is_some()).count();
    println!(
        "t = {:.1} s: X = {:.4} m, Y = {:.4} m, psi = {:.4} rad; goal ({:.3}, {:.3}, {:.3}); MCC {}; {} step(s) without prediction",
        last.t,
        last.pose.x,
        last.pose.y,
        last.pose.psi,
        scenario.goal.x,
        scenario.goal.y,
        scenario.goal.psi,
        if out[0].step.mcc_on { format!("on at 0 s, {}", switches.join(", ")) } else { switches.join(", ") },
        fallbacks
    );
    if let Some(csv) = &args.csv {
        write_csv(csv, &out)?;
        println!("CSV: {}", csv.display());
    }
    #[cfg(feature = "sim")]
    if let Some(dir) = &args.plots {
        for p in write_plots(dir, &out, &scenario.goal)? {
            println!("plot: {}", p.display());
        }
    }
    Ok(())
}

pub fn lqr(args: LqrArgs) -> Result<()> {
    let (cfg, _) = load(&args.config)?;
    let dp = DpController::new(&cfg).context("LQR")?;
    let k = dp.gain().k6();
    let rows: Vec<Vec<f64>> = (0..2)
        .map(|i| (0..6).map(|j| k[(i, j)]).collect())
        .collect();
    if args.json {
        println!("{}", serde_json::json!({ "k": rows }));
    } else {
        println!("K over x = [u, v, r, z1, z2, psi] (tau = -K x, eq 14):");
        for (name, r) in ["tau_x", "tau_y"].iter().zip(&rows) {
            let cells: Vec<String> = r.iter().map(|v| format!("{v:10.5}")).collect();
            println!("{name}: {}", cells.join(" "));
        }
    }
    Ok(())
}
