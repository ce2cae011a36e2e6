//! Point-cloud plots of a sweep (seed Fig. 3.14 a-c): the end-effector positions in three
//! orthogonal projections, coloured by the pose's maximum leg strain, with a colour bar.
//! Axes in mm, strain in %. Points are drawn from the highest strain to the lowest, so a
//! projection shows the least strain reached over each spot.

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

/// Registers the embedded DejaVu Sans as plotters' `sans-serif` (once).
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
    let fail = |message: String| PlotError {
        path: path.display().to_string(),
        message,
    };
    fonts().map_err(fail)?;
    let mut sorted: Vec<(Vector3<f64>, f64)> =
        points.iter().map(|(p, s)| (p * 1e3, s * 100.0)).collect();
    sorted.sort_by(|a, b| b.1.total_cmp(&a.1));
    let top = (strain_max * 100.0).max(1e-6);
    draw(path, title, &sorted, top).map_err(|e| fail(e.to_string()))
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn draw(path: &Path, title: &str, points_mm: &[(Vector3<f64>, f64)], top: f64) -> DrawResult {
    let root = BitMapBackend::new(path, (1500, 540)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 24))?;
    let (plots, bar) = root.split_horizontally(1380);
    let panels = plots.split_evenly((1, 3));
    for (panel, view) in panels.iter().zip(VIEWS) {
        projection(panel, points_mm, view, top)?;
    }
    colour_bar(&bar, top)?;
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
    top: f64,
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
    chart.draw_series(points_mm.iter().map(|(p, strain)| {
        let colour = ViridisRGB::get_color_normalized(*strain, 0.0, top);
        Circle::new((p[a], p[b]), 1, colour.filled())
    }))?;
    Ok(())
}

fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    top: f64,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(area)
        .caption("max strain", ("sans-serif", 14))
        .margin_top(40)
        .margin_bottom(50)
        .margin_right(10)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..1.0, 0.0..top)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_desc("strain (%)")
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
