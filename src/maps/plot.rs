//! The PNGs of `holdfast maps`: grey-scale maps in the paper's Figure 2 projection (white: every
//! sampled start converges), the contraction check beside the simulated region, and the
//! manifold slices with their zero contour and the trivial line.

use std::path::{Path, PathBuf};

use anyhow::Result;
use holdfast_core::maps::manifold::{zero_contour, ManifoldGrid, TRIVIAL_LINE};
use holdfast_core::maps::roc::RocGrid;
use holdfast_core::maps::Axis;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::plots::{err, register_font, FAMILY};

use super::Maps;

/// Cells not computed (Ctrl-C).
const MISSING: RGBColor = RGBColor(255, 200, 200);

fn grey(f: f64) -> RGBColor {
    let g = (255.0 * f.clamp(0.0, 1.0)).round() as u8;
    RGBColor(g, g, g)
}

fn range(a: &Axis) -> std::ops::Range<f64> {
    let h = a.half_step();
    (a.min - h)..(a.max + h)
}

/// One grey-scale panel over the `(v, z2)` cells.
fn fraction_panel(
    area: &DrawingArea<BitMapBackend, Shift>,
    title: &str,
    g: &RocGrid,
    cells: &[Option<f64>],
) -> Result<()> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FAMILY, 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(range(&g.v), range(&g.z2))
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("v, sway velocity [m/s]")
        .y_desc("z2, transverse offset [m]")
        .label_style((FAMILY, 14))
        .draw()
        .map_err(err)?;
    let (hv, hz) = (g.v.half_step(), g.z2.half_step());
    let rects = g.cells().into_iter().zip(cells).map(|((v, z), f)| {
        let c = f.map(grey).unwrap_or(MISSING);
        Rectangle::new([(v - hv, z - hz), (v + hv, z + hz)], c.filled())
    });
    chart.draw_series(rects).map_err(err)?;
    Ok(())
}

/// A vertical grey-scale bar from 0 (black) to 1 (white).
fn grey_bar(area: &DrawingArea<BitMapBackend, Shift>, label: &str) -> Result<()> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(40)
        .margin_bottom(50)
        .margin_right(10)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .y_labels(6)
        .label_style((FAMILY, 13))
        .draw()
        .map_err(err)?;
    chart
        .draw_series((0..100).map(|i| {
            let f = i as f64 / 100.0;
            Rectangle::new([(0.0, f), (1.0, f + 0.01)], grey(f + 0.005).filled())
        }))
        .map_err(err)?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(0.0, 0.0), (1.0, 1.0)],
            BLACK.stroke_width(1),
        )))
        .map_err(err)?;
    Ok(())
}

fn roc_png(
    path: &Path,
    g: &RocGrid,
    panels: &[(&str, Vec<Option<f64>>)],
    title: &str,
) -> Result<()> {
    let w = 560 * panels.len() as u32 + 110;
    let root = BitMapBackend::new(path, (w, 620)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, (FAMILY, 20)).map_err(err)?;
    let (maps, bar) = root.split_horizontally(w - 110);
    let areas = maps.split_evenly((1, panels.len()));
    for (a, (t, cells)) in areas.iter().zip(panels) {
        fraction_panel(a, t, g, cells)?;
    }
    grey_bar(&bar, "share of sampled starts")?;
    root.present().map_err(err)?;
    Ok(())
}

/// Diverging colours for z2_inf: blue below zero, red above, white at zero, saturating at `s`.
fn diverging(z: f64, s: f64) -> RGBColor {
    let t = (z / s).clamp(-1.0, 1.0);
    let k = |a: f64| (255.0 * (1.0 - a.abs() * 0.85)).round() as u8;
    if t < 0.0 {
        RGBColor(k(t), k(t), 255)
    } else {
        RGBColor(255, k(t), k(t))
    }
}

fn manifold_png(path: &Path, g: &ManifoldGrid, values: &[Option<Option<f64>>]) -> Result<()> {
    let per = g.x.n * g.y.n;
    let cols = g.psi.len().min(3);
    let rows = g.psi.len().div_ceil(cols);
    let (w, h) = (440 * cols as u32, 440 * rows as u32 + 110);
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(
            "Manifold z2_inf = 0 (Figure 3): z2_inf from rest at (X, Y, psi), goal (0, 0, 0)",
            (FAMILY, 20),
        )
        .map_err(err)?;
    let (panels, legend) = root.split_vertically(440 * rows as u32);
    let scale = values
        .iter()
        .flatten()
        .flatten()
        .fold(0.0f64, |m, z| m.max(z.abs()))
        .max(1e-3);
    let (hx, hy) = (g.x.half_step(), g.y.half_step());
    let pts = g.points();
    for (k, area) in panels.split_evenly((rows, cols)).iter().enumerate() {
        let Some(&psi) = g.psi.get(k) else { break };
        let vals = &values[k * per..(k + 1) * per];
        let mut chart = ChartBuilder::on(area)
            .caption(format!("psi = {:.0} deg", psi.to_degrees()), (FAMILY, 16))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(range(&g.x), range(&g.y))
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("X east [m]")
            .y_desc("Y north [m]")
            .label_style((FAMILY, 12))
            .draw()
            .map_err(err)?;
        let rects = pts[k * per..(k + 1) * per]
            .iter()
            .zip(vals)
            .map(|(&(_, x, y), z)| {
                let c = match z {
                    Some(Some(z)) => diverging(*z, scale),
                    Some(None) => RGBColor(90, 90, 90),
                    None => MISSING,
                };
                Rectangle::new([(x - hx, y - hy), (x + hx, y + hy)], c.filled())
            });
        chart.draw_series(rects).map_err(err)?;
        let flat: Vec<Option<f64>> = vals.iter().map(|z| z.flatten()).collect();
        for s in zero_contour(&g.x, &g.y, &flat) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    s.to_vec(),
                    BLACK.stroke_width(2),
                )))
                .map_err(err)?;
        }
        if (psi - TRIVIAL_LINE.1).abs() < 1e-9 {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(g.x.min, TRIVIAL_LINE.0), (g.x.max, TRIVIAL_LINE.0)],
                    RGBColor(0, 160, 0).stroke_width(3),
                )))
                .map_err(err)?;
        }
        chart
            .draw_series(std::iter::once(Circle::new((0.0, 0.0), 5, BLACK.filled())))
            .map_err(err)?;
    }
    let text = |s: String, y: i32| legend.draw(&Text::new(s, (20, y), (FAMILY, 15).into_font()));
    text(
        format!(
            "colour: z2_inf, blue < 0 < red (full colour at |z2_inf| = {scale:.1} m); grey: does not converge; black lines: z2_inf = 0"
        ),
        15,
    )
    .map_err(err)?;
    text(
        "green line (psi = 0 slice): the trivial line (X, 0, 0), z2_inf = 0 at rest; dot: the goal"
            .into(),
        40,
    )
    .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Write the PNGs of `maps` into `dir`.
pub fn write(dir: &Path, maps: &Maps) -> Result<Vec<PathBuf>> {
    register_font();
    let mut out = vec![];
    if let Some((g, s)) = &maps.roc {
        let roc: Vec<Option<f64>> = s.cells.iter().map(|c| c.map(|c| c.0.fraction())).collect();
        let con: Vec<Option<f64>> = s.cells.iter().map(|c| c.map(|c| c.1.fraction())).collect();
        let n = g.samples_per_cell();
        let p = crate::plots::in_dir(dir, "roc.png")?;
        roc_png(
            &p,
            g,
            &[(
                &format!(
                    "share of {n} sampled (u, r, z1, psi) converging in {} s",
                    maps.horizon
                ),
                roc.clone(),
            )],
            "Region of convergence, state feedback (Figure 2)",
        )?;
        out.push(p);
        let p = crate::plots::in_dir(dir, "contraction.png")?;
        roc_png(
            &p,
            g,
            &[
                (
                    &format!("simulated: {n} samples, converging in {} s", maps.horizon),
                    roc,
                ),
                ("eq (16) holds, M: A_cl^T M + M A_cl = -I (x5 block)", con),
            ],
            "Region of convergence (Figure 2) beside the contraction check of eq (16)",
        )?;
        out.push(p);
    }
    if let Some((g, s)) = &maps.manifold {
        let p = crate::plots::in_dir(dir, "manifold.png")?;
        manifold_png(&p, g, &s.cells)?;
        out.push(p);
    }
    Ok(out)
}
