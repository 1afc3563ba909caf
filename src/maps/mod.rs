//! `holdfast maps`: the paper's region of convergence (Figure 2), the contraction check of
//! eq (16) beside it, and the manifold `z2_inf = 0` (Figure 3), for the vessel, gains, limits
//! and known disturbance of a config file. The sweeps are `holdfast_core::maps`; this module
//! runs their cells on all cores, shows progress, stops on Ctrl-C with what is done, and
//! writes CSV and PNG.

pub mod grid;
pub mod plot;
pub mod sweep;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use holdfast_core::control::{ControllerConfig, DpController, Predictor};
use holdfast_core::maps::contraction::{contraction_cell, lyapunov_metric, ContractionCell};
use holdfast_core::maps::manifold::{z2_inf_at_rest, ManifoldGrid};
use holdfast_core::maps::roc::{roc_cell, RocCell, RocGrid};

use grid::{parse_grid, parse_slices, GridArg};
use sweep::{pool, sweep, Swept};

#[derive(Debug, clap::Args)]
pub struct MapsArgs {
    /// Controller config: vessel, gains, limits, predictor and the known disturbance.
    #[arg(long, default_value = "config/paper.toml")]
    pub config: PathBuf,
    /// Output directory for roc.csv/png, contraction.csv/png, manifold.csv/png.
    #[arg(long, default_value = "out/maps")]
    pub out: PathBuf,
    /// An axis NAME=MIN:MAX:N (or NAME=VALUE): v (m/s) and z2 (m) are the plotted cells of the
    /// region of convergence, u (m/s), r (rad/s), z1 (m), psi (rad) the samples of each cell;
    /// x, y (m) the manifold's slices. Repeat for several axes.
    #[arg(long = "grid", value_parser = parse_grid, allow_hyphen_values = true)]
    pub grid: Vec<GridArg>,
    /// Headings of the manifold slices, degrees, comma-separated.
    #[arg(long, value_parser = parse_slices, allow_hyphen_values = true)]
    pub slices_deg: Option<grid::Slices>,
    /// Simulated time a start has to converge in, s (the paper: 200 s); default the config's
    /// `predictor.horizon`.
    #[arg(long, allow_hyphen_values = true)]
    pub horizon: Option<f64>,
    /// Which maps: any of roc, manifold (the contraction check comes with roc).
    #[arg(long, value_delimiter = ',', default_value = "roc,manifold")]
    pub only: Vec<Which>,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Skip the PNGs (CSV only).
    #[arg(long)]
    pub no_plots: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Which {
    Roc,
    Manifold,
}

/// What to compute: the controller and the grids, validated.
#[derive(Debug, Clone)]
pub struct Job {
    pub cfg: ControllerConfig,
    pub roc: Option<RocGrid>,
    pub manifold: Option<ManifoldGrid>,
}

impl Job {
    /// The config with `horizon` applied, the default grids with `grid` applied.
    pub fn new(
        mut cfg: ControllerConfig,
        grid: &[GridArg],
        slices: Option<Vec<f64>>,
        horizon: Option<f64>,
        which: &[Which],
    ) -> Result<Job> {
        if let Some(h) = horizon {
            cfg.predictor.horizon = h;
            cfg.predictor.validate("predictor").context("--horizon")?;
        }
        let (mut roc, mut manifold) = (RocGrid::default(), ManifoldGrid::default());
        grid::apply(grid, &mut roc, &mut manifold);
        if let Some(s) = slices {
            manifold.psi = s;
        }
        roc.validate("grid").context("--grid")?;
        manifold.validate("grid").context("--grid / --slices-deg")?;
        Ok(Job {
            cfg,
            roc: which.contains(&Which::Roc).then_some(roc),
            manifold: which.contains(&Which::Manifold).then_some(manifold),
        })
    }
}

/// The computed maps.
#[derive(Debug)]
pub struct Maps {
    pub roc: Option<(RocGrid, Swept<(RocCell, ContractionCell)>)>,
    pub manifold: Option<(ManifoldGrid, Swept<Option<f64>>)>,
    pub horizon: f64,
}

impl Maps {
    pub fn cancelled(&self) -> bool {
        self.roc.as_ref().is_some_and(|r| r.1.cancelled)
            || self.manifold.as_ref().is_some_and(|m| m.1.cancelled)
    }
}

fn predictor(cfg: &ControllerConfig) -> Result<(DpController, Predictor)> {
    let dp = DpController::new(cfg).context("controller")?;
    let p = *dp.predictor();
    Ok((dp, p))
}

/// Compute the maps of `job` on `threads` workers (0: all cores).
pub fn compute(job: &Job, threads: usize, progress: bool, cancel: &AtomicBool) -> Result<Maps> {
    let (dp, pred) = predictor(&job.cfg)?;
    let metric = lyapunov_metric(&job.cfg.vessel, dp.gain())
        .context("the linearised closed loop has no Lyapunov metric (not Hurwitz)")?;
    let pool = pool(threads)?;
    let roc = job.roc.map(|g| {
        let (cells, samples) = (g.cells(), g.samples());
        let s = sweep(&pool, cells.len(), "roc", progress, cancel, |i| {
            let (v, z2) = cells[i];
            (
                roc_cell(&pred, v, z2, &samples),
                contraction_cell(&pred.cl, &metric, v, z2, &samples),
            )
        });
        (g, s)
    });
    let manifold = match &job.manifold {
        Some(g) if !roc.as_ref().is_some_and(|r| r.1.cancelled) => {
            let pts = g.points();
            let s = sweep(&pool, pts.len(), "manifold", progress, cancel, |i| {
                let (psi, x, y) = pts[i];
                z2_inf_at_rest(&pred, x, y, psi)
            });
            Some((g.clone(), s))
        }
        _ => None,
    };
    Ok(Maps {
        roc,
        manifold,
        horizon: job.cfg.predictor.horizon,
    })
}

fn create(path: &Path) -> Result<std::io::BufWriter<std::fs::File>> {
    let f =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    Ok(std::io::BufWriter::new(f))
}

/// Write the CSVs (cells not computed are left out) into `dir`; returns their paths.
pub fn write_csv(dir: &Path, maps: &Maps) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut out = vec![];
    if let Some((_, s)) = &maps.roc {
        let (p1, p2) = (dir.join("roc.csv"), dir.join("contraction.csv"));
        let (mut a, mut b) = (create(&p1)?, create(&p2)?);
        writeln!(a, "v,z2,converged,total,fraction")?;
        writeln!(b, "v,z2,holds,total,fraction")?;
        for (r, c) in s.cells.iter().flatten() {
            writeln!(
                a,
                "{},{},{},{},{:.6}",
                r.v,
                r.z2,
                r.converged,
                r.total,
                r.fraction()
            )?;
            writeln!(
                b,
                "{},{},{},{},{:.6}",
                c.v,
                c.z2,
                c.holds,
                c.total,
                c.fraction()
            )?;
        }
        a.flush()?;
        b.flush()?;
        out.extend([p1, p2]);
    }
    if let Some((g, s)) = &maps.manifold {
        let p = dir.join("manifold.csv");
        let mut w = create(&p)?;
        writeln!(w, "psi_deg,x,y,z2_inf")?;
        for ((psi, x, y), z) in g.points().iter().zip(&s.cells) {
            if let Some(z) = z {
                let z = z.map(|z| format!("{z:.6}")).unwrap_or_default();
                writeln!(w, "{:.3},{x},{y},{z}", psi.to_degrees())?;
            }
        }
        w.flush()?;
        out.push(p);
    }
    Ok(out)
}

pub fn run(args: MapsArgs) -> Result<()> {
    let (cfg, _) = crate::simulate::load(&args.config)?;
    let slices = args.slices_deg.map(|s| s.0);
    let job = Job::new(cfg, &args.grid, slices, args.horizon, &args.only)?;
    let cancel = sweep::ctrl_c_flag()?;
    if let Some(g) = &job.roc {
        println!(
            "region of convergence: {} (v, z2) cells x {} samples = {} closed-loop runs",
            g.v.n * g.z2.n,
            g.samples_per_cell(),
            g.runs()
        );
    }
    let t0 = std::time::Instant::now();
    let maps = compute(&job, args.threads, true, &cancel)?;
    let secs = t0.elapsed().as_secs_f64();
    let mut files = write_csv(&args.out, &maps)?;
    if !args.no_plots {
        files.extend(plot::write(&args.out, &maps)?);
    }
    for f in &files {
        println!("{}", f.display());
    }
    let count = |done: usize, all: usize| format!("{done} of {all}");
    if let Some((g, s)) = &maps.roc {
        let all: usize = s.cells.iter().flatten().map(|c| c.0.converged).sum();
        let runs: usize = s.cells.iter().flatten().map(|c| c.0.total).sum();
        println!(
            "region of convergence: {} cells, {} of {runs} starts converge within {} s ({:.1} %)",
            count(s.done(), g.v.n * g.z2.n),
            all,
            maps.horizon,
            100.0 * all as f64 / runs.max(1) as f64
        );
    }
    if let Some((g, s)) = &maps.manifold {
        println!("manifold: {} points", count(s.done(), g.points().len()));
    }
    println!("{secs:.1} s");
    if maps.cancelled() {
        anyhow::bail!("interrupted by Ctrl-C: the files above hold the cells that were done");
    }
    Ok(())
}
