//! `eamarl plot`: learning curves of run groups (see [`crate::tools::report`] for the grouping), one
//! row of panels per metric, against episodes and against wall-clock seconds: the mean over
//! seeds as a line and a quantile band over seeds, one colour per group, the legend in its own
//! strip above the panels (never over the data). PNG or SVG by the file's extension.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::Error;
use crate::run::metrics::quantile;
use crate::tools::report::{Group, display_name};

/// The band drawn around each mean curve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Band {
    /// 25–75% quantiles over seeds.
    Iqr,
    /// Minimum to maximum over seeds.
    Minmax,
    /// No band.
    None,
}

/// The x axes drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum XAxis {
    Episodes,
    Wall,
    /// Both, side by side.
    Both,
}

#[derive(Clone, Debug)]
pub struct PlotOptions {
    /// Metric columns to draw (empty: all of the first group's).
    pub metrics: Vec<String>,
    pub x: XAxis,
    pub band: Band,
    pub title: Option<String>,
    /// The curves are evaluation episodes (`eval.csv`): the default title says so.
    pub evaluation: bool,
    /// Width and height of one panel, in pixels.
    pub panel: (u32, u32),
}

/// The font every figure and frame is drawn with, registered once (plotters' ab_glyph backend
/// has no system fonts).
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let font: &'static [u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
        plotters::style::register_font("sans-serif", FontStyle::Normal, font)
            .map_err(|_| ())
            .expect("the shipped DejaVu Sans is a valid font");
    });
}

/// Colour `i` of a palette readable on white (Tableau 10).
pub fn colour(i: usize) -> RGBColor {
    const P: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = P[i % P.len()];
    RGBColor(r, g, b)
}

/// One group's curve of one metric: x (episodes or mean wall s), mean, band low and high.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    pub x: Vec<f64>,
    pub mean: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

/// The curve of metric `name` of group `g` against `x` (episodes or wall seconds).
pub fn curve(g: &Group, name: &str, wall: bool, band: Band) -> Option<Curve> {
    let m = g.runs[0].column(name)?;
    let (eps, vals, walls) = g.aligned(m);
    let mut c = Curve {
        x: vec![],
        mean: vec![],
        lo: vec![],
        hi: vec![],
    };
    for i in 0..eps.len() {
        let v = &vals[i];
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        if !mean.is_finite() {
            continue;
        }
        c.x.push(if wall {
            walls[i].iter().sum::<f64>() / walls[i].len() as f64
        } else {
            eps[i]
        });
        c.mean.push(mean);
        let (lo, hi) = match band {
            Band::Iqr => (quantile(v, 0.25), quantile(v, 0.75)),
            Band::Minmax => (quantile(v, 0.0), quantile(v, 1.0)),
            Band::None => (mean, mean),
        };
        c.lo.push(lo);
        c.hi.push(hi);
    }
    (!c.x.is_empty()).then_some(c)
}

fn draw_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.display().to_string(),
        message: format!("cannot draw: {e}"),
    }
}

/// Draw the figure of `groups` to `path` (`.png` or `.svg`), written to a temporary name and
/// renamed. Returns the image size.
pub fn plot(groups: &[Group], o: &PlotOptions, path: &Path) -> Result<(u32, u32), Error> {
    register_font();
    let metrics: Vec<String> = if o.metrics.is_empty() {
        groups[0].runs[0].columns.clone()
    } else {
        o.metrics.clone()
    };
    for m in &metrics {
        if !groups.iter().any(|g| g.runs[0].column(m).is_some()) {
            return Err(Error::Usage(format!(
                "--metric {m}: no run has such a column ({})",
                groups[0].runs[0].columns.join(", ")
            )));
        }
    }
    let xs: Vec<bool> = match o.x {
        XAxis::Episodes => vec![false],
        XAxis::Wall => vec![true],
        XAxis::Both => vec![false, true],
    };
    let legend_rows = groups.len().div_ceil(4) as u32;
    let head = 40 + 26 * legend_rows;
    let size = (
        o.panel.0 * xs.len() as u32,
        head + o.panel.1 * metrics.len() as u32,
    );
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(
        ".{}.tmp.{ext}",
        path.file_name()
            .map(|f| f.to_string_lossy())
            .unwrap_or_default()
    ));
    match ext.as_str() {
        "png" => {
            let root = BitMapBackend::new(&tmp, size).into_drawing_area();
            draw(&root, groups, &metrics, &xs, head, o).map_err(|e| draw_err(path, e))?;
            root.present().map_err(|e| draw_err(path, e))?;
        }
        "svg" => {
            let root = SVGBackend::new(&tmp, size).into_drawing_area();
            draw(&root, groups, &metrics, &xs, head, o).map_err(|e| draw_err(path, e))?;
            root.present().map_err(|e| draw_err(path, e))?;
        }
        _ => {
            return Err(Error::Usage(format!(
                "{}: the figure's name must end in .png or .svg",
                path.display()
            )));
        }
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    Ok(size)
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    groups: &[Group],
    metrics: &[String],
    xs: &[bool],
    head: u32,
    o: &PlotOptions,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (top, body) = root.split_vertically(head);
    let scenario = groups[0].runs[0].scenario.clone();
    draw_head(&top, groups, &scenario, o)?;
    let panels = body.split_evenly((metrics.len(), xs.len()));
    for (p, area) in panels.iter().enumerate() {
        let (metric, wall) = (&metrics[p / xs.len()], xs[p % xs.len()]);
        draw_panel(area, groups, &scenario, metric, wall, o)?;
    }
    Ok(())
}

/// The figure's head: its title (the scenario, the seeds, the band) and the legend, in its own
/// strip, 4 entries a row.
fn draw_head<DB: DrawingBackend>(
    top: &DrawingArea<DB, Shift>,
    groups: &[Group],
    scenario: &str,
    o: &PlotOptions,
) -> DrawResult<DB> {
    let title = o.title.clone().unwrap_or_else(|| {
        let seeds: Vec<usize> = groups.iter().map(|g| g.runs.len()).collect();
        let (lo, hi) = (
            seeds.iter().min().copied().unwrap_or(0),
            seeds.iter().max().copied().unwrap_or(0),
        );
        let episodes = if o.evaluation {
            " (evaluation episodes)"
        } else {
            ""
        };
        let seeds = if lo == hi {
            lo.to_string()
        } else {
            format!("{lo}–{hi}")
        };
        let band = match o.band {
            Band::Iqr => "25–75%",
            Band::Minmax => "min–max",
            Band::None => "none",
        };
        format!("{scenario}{episodes}: mean over {seeds} seeds, band {band}")
    });
    let font = |size| ("sans-serif", size).into_font().color(&BLACK);
    top.draw(&Text::new(title, (12, 8), font(20)))?;
    let w = top.dim_in_pixel().0 as i32;
    for (i, g) in groups.iter().enumerate() {
        let (col, row) = ((i % 4) as i32, (i / 4) as i32);
        let x = 16 + col * (w - 16) / 4;
        let y = 40 + row * 26 + 8;
        let c = colour(i);
        top.draw(&Rectangle::new([(x, y - 2), (x + 28, y + 4)], c.filled()))?;
        let label = format!("{} ({} seeds)", g.label, g.runs.len());
        top.draw(&Text::new(label, (x + 36, y - 7), font(15)))?;
    }
    Ok(())
}

/// One panel: `metric` of every group against episodes (or wall seconds), each group's mean
/// curve and its band.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    groups: &[Group],
    scenario: &str,
    metric: &str,
    wall: bool,
    o: &PlotOptions,
) -> DrawResult<DB> {
    let curves: Vec<(usize, Curve)> = groups
        .iter()
        .enumerate()
        .filter_map(|(i, g)| curve(g, metric, wall, o.band).map(|c| (i, c)))
        .collect();
    let all_y = curves
        .iter()
        .flat_map(|(_, c)| c.lo.iter().chain(&c.hi).chain(&c.mean))
        .copied()
        .filter(|y| y.is_finite());
    let (ymin, ymax) = all_y.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
        (a.min(y), b.max(y))
    });
    let xmax = curves
        .iter()
        .flat_map(|(_, c)| c.x.iter())
        .copied()
        .fold(0.0f64, f64::max)
        .max(1.0);
    let pad = ((ymax - ymin) * 0.05).max(1e-9);
    let (ymin, ymax) = if ymin.is_finite() {
        (ymin - pad, ymax + pad)
    } else {
        (0.0, 1.0)
    };
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .margin_right(24)
        .x_label_area_size(44)
        .y_label_area_size(72)
        .build_cartesian_2d(0.0..xmax, ymin..ymax)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.08))
        .x_desc(if wall {
            "wall-clock time (s, mean over seeds)"
        } else {
            "episodes"
        })
        .y_desc(display_name(scenario, metric))
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&|x| {
            if *x == 0.0 {
                "0".to_string()
            } else if xmax >= 10_000.0 {
                format!("{:.0}k", x / 1000.0)
            } else {
                format!("{x:.0}")
            }
        })
        .y_label_formatter(&|y| format_tick(*y, ymax - ymin))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .draw()?;
    for (i, c) in &curves {
        let col = colour(*i);
        if o.band != Band::None && c.x.len() > 1 {
            let upper = c.x.iter().zip(&c.hi).map(|(&x, &y)| (x, y));
            let lower = c.x.iter().zip(&c.lo).rev().map(|(&x, &y)| (x, y));
            let poly: Vec<(f64, f64)> = upper.chain(lower).collect();
            chart.draw_series(std::iter::once(Polygon::new(poly, col.mix(0.18).filled())))?;
        }
        chart.draw_series(LineSeries::new(
            c.x.iter().copied().zip(c.mean.iter().copied()),
            col.stroke_width(2),
        ))?;
    }
    Ok(())
}

/// A tick label with as many decimals as the axis span needs.
fn format_tick(y: f64, span: f64) -> String {
    let decimals = if span >= 50.0 {
        0
    } else if span >= 5.0 {
        1
    } else if span >= 0.5 {
        2
    } else {
        3
    };
    format!("{y:.decimals$}")
}
