//! `pcr design-study`: the non-dimensional compliance study of seed Sec. 4.4. At the
//! nominal configuration, `Pi_3 = C_xx EI / L^3` over the angular offset (0-30 deg) and the
//! aspect ratio `r/L` (0.0625-0.4) of the seed's hexapod pattern, on the rod, length and
//! joints of the given configuration; a least-squares surrogate of it with its `R^2` and
//! largest error; with `--out DIR`, a figure of `Pi_3` against the offset per `r/L`.

use std::io::Write;
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use pcr_analysis::design::{seed_equation_4_12, sweep, Score, StudyGrid, StudyPoint, Surrogate};
use plotters::prelude::*;
use serde::Serialize;

use crate::analyze::{load_config, plot_error};
use crate::{CliError, Outcome};

/// The seed's fit (Sec. 4.4, eq. 4.12): `R^2` and largest error against its own sweep.
const SEED_R_SQUARED: f64 = 0.966;
/// See [`SEED_R_SQUARED`], percent.
const SEED_MAX_PERCENT_ERROR: f64 = 25.4;

/// Arguments of `pcr design-study`.
#[derive(Debug, clap::Args)]
pub struct DesignStudyArgs {
    /// Robot configuration file (six legs; its rod, length, base and joints are used).
    #[arg(long)]
    pub config: PathBuf,
    /// Override a configuration key before the file is validated (as `pcr analyze`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Angular offsets, equally spaced over 0-30 deg (61: every 0.5 deg).
    #[arg(long, default_value_t = 61, value_parser = clap::value_parser!(u16).range(2..=1000))]
    pub offsets: u16,
    /// Aspect ratios, equally spaced over 0.0625-0.4.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u16).range(2..=200))]
    pub aspects: u16,
    /// Print one JSON object (SI units) as the last line instead of the report.
    #[arg(long)]
    pub json: bool,
    /// Write the figure `design-study.svg` into this directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// What `pcr design-study --json` prints.
#[derive(Debug, Serialize)]
struct StudyReport {
    robot: String,
    grid: StudyGrid,
    /// Every design that solved.
    points: Vec<StudyPoint>,
    /// Designs whose nominal configuration did not solve, as `[offset_deg, r/L]`.
    failed: Vec<[f64; 2]>,
    /// The surrogate; `null` with too few points.
    fit: Option<Surrogate>,
    /// The seed's own eq. 4.12 (its coefficients, theta in rad) against this sweep.
    seed_equation_on_this_sweep: Score,
    /// What the seed reports for eq. 4.12 against its own sweep.
    seed_r_squared: f64,
    /// See `seed_r_squared`, percent.
    seed_max_percent_error: f64,
    figures: Vec<String>,
}

/// Runs `pcr design-study`.
pub fn run(args: &DesignStudyArgs) -> Result<Outcome, CliError> {
    let config = load_config(&args.config, &args.set)?;
    let params = &config.robot.params;
    if params.legs.len() != 6 {
        return Err(CliError::Usage(format!(
            "{}: the Sec. 4.4 study uses the seed's six-leg pattern; this robot has {} legs",
            args.config.display(),
            params.legs.len()
        )));
    }
    let grid = StudyGrid::seed_ranges(args.offsets.into(), args.aspects.into());
    let count = grid.offsets_deg.len() * grid.aspect_ratios.len();
    let bar = ProgressBar::new(count as u64);
    if let Ok(style) = ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} designs {eta}") {
        bar.set_style(style);
    }
    bar.set_message("Sec. 4.4 sweep");
    let results = sweep(params, &grid, &|| bar.inc(1));
    bar.finish_and_clear();
    let mut points = Vec::new();
    let mut failed = Vec::new();
    for (k, result) in results.into_iter().enumerate() {
        match result {
            Ok(point) => points.push(point),
            Err(_) => failed.push(grid_point(&grid, k)),
        }
    }
    let fit = Surrogate::fit(&points);
    let mut figures = Vec::new();
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir)?;
        let path = dir.join("design-study.svg");
        plot_study(&path, &config.robot.name, &grid, &points, fit.as_ref())?;
        figures.push(path.display().to_string());
    }
    let report = StudyReport {
        robot: config.robot.name.clone(),
        grid,
        failed,
        seed_equation_on_this_sweep: Score::of(&points, seed_equation_4_12),
        fit,
        seed_r_squared: SEED_R_SQUARED,
        seed_max_percent_error: SEED_MAX_PERCENT_ERROR,
        figures,
        points,
    };
    let mut out = std::io::stdout().lock();
    match args.json {
        true => writeln!(
            out,
            "{}",
            serde_json::to_string(&report).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
        )?,
        false => print_study(&mut out, &report)?,
    }
    Ok(match report.failed.is_empty() && report.fit.is_some() {
        true => Outcome::Success,
        false => Outcome::Unsuccessful,
    })
}

/// `[offset_deg, r/L]` of the `k`-th point of the sweep's order (row by aspect ratio).
fn grid_point(grid: &StudyGrid, k: usize) -> [f64; 2] {
    let per_row = grid.offsets_deg.len();
    [
        grid.offsets_deg[k % per_row],
        grid.aspect_ratios[k / per_row],
    ]
}

fn print_study(out: &mut impl Write, report: &StudyReport) -> std::io::Result<()> {
    let grid = &report.grid;
    writeln!(
        out,
        "{}: Pi_3 = C_xx EI / L^3 at nominal, {} offsets over 0-30 deg x {} aspect ratios \
         over 0.0625-0.4 ({} designs, {} did not solve)",
        report.robot,
        grid.offsets_deg.len(),
        grid.aspect_ratios.len(),
        report.points.len() + report.failed.len(),
        report.failed.len()
    )?;
    let columns: Vec<f64> = (0..=6).map(|k| 5.0 * f64::from(k)).collect();
    write!(out, "  r/L \\ theta")?;
    for theta in &columns {
        write!(out, " {:>9}", format!("{theta} deg"))?;
    }
    writeln!(out)?;
    for &aspect in &grid.aspect_ratios {
        write!(out, "  {aspect:>11.4}")?;
        for &theta in &columns {
            let near = report.points.iter().find(|p| {
                (p.aspect_ratio - aspect).abs() < 1e-12 && (p.offset_deg - theta).abs() < 1e-9
            });
            match near {
                Some(p) => write!(out, " {:>9.3e}", p.pi3)?,
                None => write!(out, " {:>9}", "-")?,
            }
        }
        writeln!(out)?;
    }
    let seed = &report.seed_equation_on_this_sweep;
    writeln!(
        out,
        "the seed's eq. 4.12 (its coefficients, theta in rad) on this sweep: R^2 = {:.5}, max \
         error {:.2} % (at theta {} deg, r/L {:.4}); the seed reports R^2 = {SEED_R_SQUARED}, \
         max error {SEED_MAX_PERCENT_ERROR} % on its own sweep",
        seed.r_squared, seed.max_percent_error, seed.max_error_at[0], seed.max_error_at[1]
    )?;
    match &report.fit {
        Some(fit) => writeln!(
            out,
            "surrogate ln Pi_3 ~ 21 terms in s = x^2/(x^2 + x0^2), x = 2 (r/L) sin(30 deg - \
             theta), x0 = {:.4}, and theta/30 deg, each times (r/L)^0..2: R^2 = {:.5}, max \
             error {:.2} % (at theta {} deg, r/L {:.4})",
            fit.width,
            fit.score.r_squared,
            fit.score.max_percent_error,
            fit.score.max_error_at[0],
            fit.score.max_error_at[1]
        ),
        None => writeln!(
            out,
            "no fit: fewer solved designs than the surrogate's 21 terms"
        ),
    }
}

/// `Pi_3` against the offset, one colour per aspect ratio: the sweep as dots, the
/// surrogate as a line; log scale.
fn plot_study(
    path: &Path,
    robot: &str,
    grid: &StudyGrid,
    points: &[StudyPoint],
    fit: Option<&Surrogate>,
) -> Result<(), CliError> {
    let (low, high) = points.iter().fold((f64::INFINITY, 0f64), |(lo, hi), p| {
        (lo.min(p.pi3), hi.max(p.pi3))
    });
    let root = SVGBackend::new(path, (1000, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    let caption = match fit {
        Some(f) => format!(
            "{robot}: Pi_3 = C_xx EI / L^3 at nominal (dots: model; lines: fit, R^2 = {:.4}, \
             max error {:.1} %)",
            f.score.r_squared, f.score.max_percent_error
        ),
        None => format!("{robot}: Pi_3 = C_xx EI / L^3 at nominal (model)"),
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(0f64..30f64, (low * 0.8..high * 1.25).log_scale())
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .max_light_lines(0)
        .x_desc("angular offset theta [deg]")
        .y_desc("Pi_3 = C_xx EI / L^3 [-] (log scale)")
        .axis_desc_style(("sans-serif", 18))
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(plot_error)?;
    for (k, &aspect) in grid.aspect_ratios.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let row = points
            .iter()
            .filter(|p| (p.aspect_ratio - aspect).abs() < 1e-12);
        chart
            .draw_series(row.map(|p| Circle::new((p.offset_deg, p.pi3), 3, colour.filled())))
            .map_err(plot_error)?
            .label(format!("r/L = {aspect:.4}"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
        if let Some(fit) = fit {
            let line = (0..=300).map(|i| {
                let theta = 30.0 * f64::from(i) / 300.0;
                (theta, fit.eval(theta, aspect))
            });
            chart
                .draw_series(LineSeries::new(line, colour.stroke_width(1)))
                .map_err(plot_error)?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_error)?;
    root.present().map_err(plot_error)
}
