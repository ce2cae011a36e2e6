//! Point-cloud plots of a sweep (seed Fig. 3.14 a-c): the end-effector positions in three
//! orthogonal projections, coloured by the pose's maximum leg strain (or any value: the
//! dexterity map), with a colour bar. Axes in mm, strain in %. Strain clouds are drawn
//! from the highest strain to the lowest, so a projection shows the least strain reached
//! over each spot; the dexterity map the other way round.

use std::path::Path;
use std::sync::OnceLock;

use nalgebra::Vector3;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use plotters::style::{register_font, FontStyle};

/// A plot could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {message}")]
pub struct PlotError {
    /// The file.
    pub path: String,
    /// What went wrong.
    pub message: String,
}

/// Registers the embedded DejaVu Sans as plotters' `sans-serif` (once per process). With
/// plotters' `ab_glyph` text (this crate's feature, unified into every plotters user of a
/// build) no chart can draw text before it: a program drawing other plotters charts calls
/// this first.
pub fn register_fonts() -> Result<(), String> {
    fonts()
}

/// [`register_fonts`], remembered.
fn fonts() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "the embedded font is invalid".to_owned())
        })
        .clone()
}

/// The projections drawn: axis names and the coordinates they take.
const VIEWS: [(&str, &str, usize, usize); 3] =
    [("x", "y", 0, 1), ("x", "z", 0, 2), ("y", "z", 1, 2)];

/// Draws `points` (positions in m, maximum strain as a fraction) to the PNG `path`,
/// titled `title`, colours spanning `0..=strain_max`.
pub fn cloud(
    path: &Path,
    title: &str,
    points: &[(Vector3<f64>, f64)],
    strain_max: f64,
) -> Result<(), PlotError> {
    let percent: Vec<(Vector3<f64>, f64)> = points.iter().map(|(p, s)| (*p, s * 100.0)).collect();
    let scale = Scale {
        caption: "max strain",
        axis: "strain (%)",
        top: strain_max * 100.0,
        highest_on_top: false,
        dot_px: 1,
    };
    map(path, title, &percent, &scale)
}

/// What the colours of a [`map`] mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale {
    /// Above the colour bar.
    pub caption: &'static str,
    /// Along the colour bar, with the unit.
    pub axis: &'static str,
    /// The value of the brightest colour (0 is the darkest).
    pub top: f64,
    /// Draw the highest values last, so each spot shows the highest over it (else the
    /// lowest: the least strain reached there).
    pub highest_on_top: bool,
    /// Radius of a point, pixels.
    pub dot_px: u32,
}

/// Draws `points` (positions in m, each with a value in the unit of `scale.axis`) to the
/// PNG `path` in three projections with a colour bar, each spot showing the lowest value
/// over it, or the highest (`scale.highest_on_top`).
pub fn map(
    path: &Path,
    title: &str,
    points: &[(Vector3<f64>, f64)],
    scale: &Scale,
) -> Result<(), PlotError> {
    let fail = |message: String| PlotError {
        path: path.display().to_string(),
        message,
    };
    fonts().map_err(fail)?;
    let mut sorted: Vec<(Vector3<f64>, f64)> = points.iter().map(|(p, v)| (p * 1e3, *v)).collect();
    match scale.highest_on_top {
        true => sorted.sort_by(|a, b| a.1.total_cmp(&b.1)),
        false => sorted.sort_by(|a, b| b.1.total_cmp(&a.1)),
    }
    let scale = Scale {
        top: scale.top.max(1e-6),
        ..*scale
    };
    draw(path, title, &sorted, &scale).map_err(|e| fail(e.to_string()))
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn draw(path: &Path, title: &str, points_mm: &[(Vector3<f64>, f64)], scale: &Scale) -> DrawResult {
    let root = BitMapBackend::new(path, (1500, 540)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 24))?;
    let (plots, bar) = root.split_horizontally(1380);
    let panels = plots.split_evenly((1, 3));
    for (panel, view) in panels.iter().zip(VIEWS) {
        projection(panel, points_mm, view, scale)?;
    }
    colour_bar(&bar, scale)?;
    root.present()?;
    Ok(())
}

/// A square range around the points' extent on coordinates `a` and `b`, mm.
fn square_range(points_mm: &[(Vector3<f64>, f64)], a: usize, b: usize) -> [(f64, f64); 2] {
    let extent = |i: usize| {
        let (lo, hi) = points_mm
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (p, _)| {
                (lo.min(p[i]), hi.max(p[i]))
            });
        if lo.is_finite() {
            (lo, hi)
        } else {
            (-1.0, 1.0)
        }
    };
    let (ea, eb) = (extent(a), extent(b));
    let half = ((ea.1 - ea.0).max(eb.1 - eb.0) / 2.0 * 1.05).max(0.5);
    let centre = |e: (f64, f64)| (e.0 + e.1) / 2.0;
    let around = |c: f64| (c - half, c + half);
    [around(centre(ea)), around(centre(eb))]
}

fn projection<DB: DrawingBackend>(
    panel: &DrawingArea<DB, plotters::coord::Shift>,
    points_mm: &[(Vector3<f64>, f64)],
    (name_a, name_b, a, b): (&str, &str, usize, usize),
    scale: &Scale,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let [ra, rb] = square_range(points_mm, a, b);
    let mut chart = ChartBuilder::on(panel)
        .caption(format!("{name_b} against {name_a}"), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(ra.0..ra.1, rb.0..rb.1)?;
    chart
        .configure_mesh()
        .x_desc(format!("{name_a} (mm)"))
        .y_desc(format!("{name_b} (mm)"))
        .label_style(("sans-serif", 14))
        .draw()?;
    chart.draw_series(points_mm.iter().map(|(p, value)| {
        let colour = ViridisRGB::get_color_normalized(*value, 0.0, scale.top);
        Circle::new((p[a], p[b]), scale.dot_px, colour.filled())
    }))?;
    Ok(())
}

fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    scale: &Scale,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let top = scale.top;
    let mut chart = ChartBuilder::on(area)
        .caption(scale.caption, ("sans-serif", 14))
        .margin_top(40)
        .margin_bottom(50)
        .margin_right(10)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..1.0, 0.0..top)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_desc(scale.axis)
        .label_style(("sans-serif", 14))
        .draw()?;
    let steps = 100;
    chart.draw_series((0..steps).map(|i| {
        let lo = top * i as f64 / steps as f64;
        let hi = top * (i + 1) as f64 / steps as f64;
        let colour = ViridisRGB::get_color_normalized(lo, 0.0, top);
        Rectangle::new([(0.0, lo), (1.0, hi)], colour.filled())
    }))?;
    Ok(())
}
