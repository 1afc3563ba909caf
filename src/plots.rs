//! PNG plots of a run: the trajectory with heading arrows (like the paper's Figure 5), the
//! inputs (Figure 6) and `V(t)` on a log axis (Figure 7). Fonts are embedded (DejaVu Sans Mono),
//! so no system font configuration is needed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");
pub(crate) const FAMILY: &str = "sans-serif";

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

/// One point of a trajectory in the paper's frame.
#[derive(Debug, Clone, Copy)]
pub struct TrackPoint {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub psi: f64,
}

pub(crate) fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting failed: {e:?}")
}

/// The trajectory (X east, Y north, equal axes) with heading arrows every `arrow_every` seconds
/// and the goal marked with its heading. With `split = Some((t, before, after))` the track is
/// drawn in two colours, labelled `before` and `after`, on either side of time `t`.
pub fn trajectory(
    path: &Path,
    title: &str,
    track: &[TrackPoint],
    goal: (f64, f64, f64),
    arrow_every: f64,
    split: Option<(f64, &str, &str)>,
) -> Result<()> {
    register_font();
    if track.is_empty() {
        return Err(anyhow!("nothing to plot"));
    }
    let (mut x0, mut x1, mut y0, mut y1) = (goal.0, goal.0, goal.1, goal.1);
    for p in track {
        x0 = x0.min(p.x);
        x1 = x1.max(p.x);
        y0 = y0.min(p.y);
        y1 = y1.max(p.y);
    }
    let span = (x1 - x0).max(y1 - y0).max(0.5) * 1.15;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let (x0, x1, y0, y1) = (
        cx - span / 2.0,
        cx + span / 2.0,
        cy - span / 2.0,
        cy + span / 2.0,
    );
    let arrow = span / 25.0;
    let root = BitMapBackend::new(path, (800, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FAMILY, 22))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("X east [m]")
        .y_desc("Y north [m]")
        .label_style((FAMILY, 14))
        .draw()
        .map_err(err)?;
    let (t_split, before, after) = split.unwrap_or((f64::INFINITY, "trajectory", ""));
    let parts = [
        (
            before,
            BLUE,
            track.iter().filter(|p| p.t <= t_split).collect::<Vec<_>>(),
        ),
        (
            after,
            GREEN,
            track.iter().filter(|p| p.t >= t_split).collect(),
        ),
    ];
    for (name, colour, part) in parts {
        if part.is_empty() {
            continue;
        }
        chart
            .draw_series(LineSeries::new(
                part.iter().map(|p| (p.x, p.y)),
                colour.stroke_width(2),
            ))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    let mut next = track[0].t;
    let mut arrows = Vec::new();
    for p in track {
        if p.t + 1e-9 >= next {
            arrows.push(*p);
            next += arrow_every;
        }
    }
    for p in arrows {
        let (s, c) = p.psi.sin_cos();
        let tip = (p.x + arrow * c, p.y + arrow * s);
        let l = (
            tip.0 - 0.35 * arrow * (c + 0.5 * s),
            tip.1 - 0.35 * arrow * (s - 0.5 * c),
        );
        let r = (
            tip.0 - 0.35 * arrow * (c - 0.5 * s),
            tip.1 - 0.35 * arrow * (s + 0.5 * c),
        );
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(p.x, p.y), tip, l, tip, r],
                BLACK.stroke_width(1),
            )))
            .map_err(err)?;
    }
    let (gs, gc) = goal.2.sin_cos();
    chart
        .draw_series(std::iter::once(Circle::new(
            (goal.0, goal.1),
            8,
            RED.stroke_width(2),
        )))
        .map_err(err)?
        .label("goal")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, RED.stroke_width(2)));
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![
                (goal.0, goal.1),
                (goal.0 + 2.0 * arrow * gc, goal.1 + 2.0 * arrow * gs),
            ],
            RED.stroke_width(2),
        )))
        .map_err(err)?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FAMILY, 14))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Time series on one chart; `log_y` draws a logarithmic y axis (values <= 0 are dropped).
pub fn series(
    path: &Path,
    title: &str,
    y_desc: &str,
    lines: &[(&str, Vec<(f64, f64)>)],
    log_y: bool,
) -> Result<()> {
    register_font();
    let pts = lines
        .iter()
        .flat_map(|l| l.1.iter())
        .filter(|p| !log_y || p.1 > 0.0);
    let (mut t0, mut t1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in pts {
        t0 = t0.min(p.0);
        t1 = t1.max(p.0);
        y0 = y0.min(p.1);
        y1 = y1.max(p.1);
    }
    if t0 > t1 {
        return Err(anyhow!("nothing to plot in {title}"));
    }
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let colours = [BLUE, RED, GREEN, MAGENTA, BLACK];
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(title, (FAMILY, 22))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(70);
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .y_desc(y_desc)
                .label_style((FAMILY, 14))
                .draw()
                .map_err(err)?;
            for (i, (name, data)) in lines.iter().enumerate() {
                let c = colours[i % colours.len()];
                chart
                    .draw_series(LineSeries::new(
                        data.iter().copied().filter(|p| !log_y || p.1 > 0.0),
                        c.stroke_width(2),
                    ))
                    .map_err(err)?
                    .label(*name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font((FAMILY, 14))
                .draw()
                .map_err(err)?;
        }};
    }
    if log_y {
        let (lo, hi) = (y0 * 0.5, y1 * 2.0);
        draw!(builder
            .build_cartesian_2d(t0..t1, (lo..hi).log_scale())
            .map_err(err)?);
    } else {
        let pad = ((y1 - y0) * 0.08).max(1e-3);
        draw!(builder
            .build_cartesian_2d(t0..t1, (y0 - pad)..(y1 + pad))
            .map_err(err)?);
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Create `dir` and return the path of `name` in it.
pub fn in_dir(dir: &Path, name: &str) -> Result<PathBuf> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create plot directory {}", dir.display()))?;
    Ok(dir.join(name))
}
