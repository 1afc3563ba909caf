//! PNG plots of the held-out fit (feature `sim`, with `crate::plots`): measured against
//! simulated body velocities, yaw rate, position and heading, each window of the held-out
//! part simulated from its measured start.

use std::path::{Path, PathBuf};

use crate::plots::{in_dir, series};

use super::log::DriveLog;
use super::{fit, Identified, IdentifyOptions};

type Line = Vec<(f64, f64)>;

/// Write the plots into `dir`; returns the files written.
pub fn write(
    log: &DriveLog,
    opts: &IdentifyOptions,
    id: &Identified,
    dir: &Path,
) -> anyhow::Result<Vec<PathBuf>> {
    let windows = fit::held_out_windows(log, opts, id);
    if windows.is_empty() {
        anyhow::bail!("nothing held out to plot (--holdout 0?)");
    }
    // Measured and simulated, with a break (NaN-free: a new line per window is not needed,
    // the jump at each window start shows where the simulation restarts).
    let mut m: [Line; 6] = Default::default();
    let mut s: [Line; 6] = Default::default();
    for (w, sim) in &windows {
        for (i, x) in sim.sim.iter().enumerate() {
            let t = w.t[i];
            let meas = [
                w.nu[i][0], w.nu[i][1], w.nu[i][2], w.east[i], w.north[i], w.psi[i],
            ];
            for k in 0..6 {
                let deg = if k == 2 || k == 5 {
                    180.0 / std::f64::consts::PI
                } else {
                    1.0
                };
                m[k].push((t, meas[k] * deg));
                s[k].push((t, x[if k < 3 { k + 3 } else { k - 3 }] * deg));
            }
        }
    }
    let mut files = Vec::new();
    let take = |k: usize, m: &[Line; 6], s: &[Line; 6]| (m[k].clone(), s[k].clone());
    let plots: [(&str, &str, &str, &[usize]); 4] = [
        ("velocity.png", "held out: body velocity", "m/s", &[0, 1]),
        ("yaw_rate.png", "held out: yaw rate", "deg/s", &[2]),
        ("position.png", "held out: position", "m", &[3, 4]),
        ("heading.png", "held out: heading", "deg", &[5]),
    ];
    let names = ["u", "v", "r", "east", "north", "psi"];
    for (file, title, unit, ks) in plots {
        let mut lines: Vec<(String, Line)> = Vec::new();
        for &k in ks {
            let (a, b) = take(k, &m, &s);
            lines.push((format!("{} measured", names[k]), a));
            lines.push((format!("{} model", names[k]), b));
        }
        let refs: Vec<(&str, Line)> = lines.iter().map(|(n, l)| (n.as_str(), l.clone())).collect();
        let path = in_dir(dir, file)?;
        series(&path, title, unit, &refs, false)?;
        files.push(path);
    }
    Ok(files)
}
