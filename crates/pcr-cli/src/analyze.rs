//! `pcr analyze`: the kinetostatic analysis of a configured robot at one pose (seed Sec.
//! 4.3-4.5): J, C, K, W; the sub-blocks `J_p`, `J_r`, `C_f`, `W_f` with their indices
//! `mu` and `beta`; the force-application table (Table 4.2); the output stiffness and the
//! force capacity; with `--out DIR`, the ellipsoids as an SVG figure. `--batch FILE`
//! analyses a list of poses (the JSON lines of `pcr solve --batch`, solved in order) and
//! draws their ellipsoids side by side on one scale per row, as the seed's Fig. 4.5 does.
//! Also the `--set KEY=VALUE` configuration overrides that `pcr design-study` shares.

use std::io::Write;
use std::path::{Path, PathBuf};

use pcr_analysis::pose::{analyze, Block, BlockAnalysis, PoseAnalysis};
use pcr_analysis::sensing::{
    sampled_qtau_range, wrench_bounds, InputRanges, SampledRange, WrenchBound,
};
use pcr_model::MatrixWorkspace;
use plotters::prelude::*;
use serde::Serialize;

use crate::args::{outcome_of, strain_limit_of, Request};
use crate::report::{print_human, MatricesReport, Report};
use crate::session::Session;
use crate::{CliError, Outcome};

/// Arguments of `pcr analyze`. Give the pose by its actuation (`--q-mm`, solved forward)
/// or by the end-effector pose (`--pose`, solved inverse); no tip load.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("at").required(true).args(["q_mm", "pose", "batch"])))]
pub struct AnalyzeArgs {
    /// Robot configuration file (config/*.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// Actuator displacements from home, one per leg, mm.
    #[arg(
        long = "q-mm",
        value_delimiter = ',',
        allow_hyphen_values = true,
        num_args = 1
    )]
    pub q_mm: Option<Vec<f64>>,
    /// End-effector pose `x,y,z,rx,ry,rz`: position in mm, rotation vector in deg.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
    pub pose: Option<Vec<f64>>,
    /// Override a configuration key before the file is validated, e.g.
    /// `--set robot.geometry.nominal_length_mm=400` (a TOML value; repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Print one JSON object (SI units) as the last line instead of the report.
    #[arg(long)]
    pub json: bool,
    /// Analyse every pose of this file instead: JSON lines as `pcr solve --batch` reads
    /// them (`{"q_mm": [...]}` or `{"pose": [...]}`), each solved from the previous.
    #[arg(long)]
    pub batch: Option<PathBuf>,
    /// Write the ellipsoid figure `ellipsoids.svg` into this directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The inputs' uncertainties for the force-sensing bounds.
    #[command(flatten)]
    pub sensing: SensingArgs,
}

/// The 95 % ranges of what the force-sensing formulations measure (seed Sec. 5.1).
#[derive(Debug, clap::Args)]
pub struct SensingArgs {
    /// Actuator force measurement, N.
    #[arg(long, default_value_t = 0.1)]
    pub tau_range_n: f64,
    /// Actuator position, mm.
    #[arg(long, default_value_t = 0.5)]
    pub q_range_mm: f64,
    /// End-effector position (a tracker), mm.
    #[arg(long, default_value_t = 0.2)]
    pub pose_range_mm: f64,
    /// End-effector orientation (a tracker), deg (0.2 mrad by default).
    #[arg(long, default_value_t = 0.2e-3_f64.to_degrees())]
    pub angle_range_deg: f64,
    /// Also sample `F_qtau`'s ranges: this many draws of the tau and q errors, each solved
    /// through the nonlinear model (the Monte-Carlo check of eq. 5.2); 0 for none.
    #[arg(long, default_value_t = 0)]
    pub monte_carlo: usize,
    /// Seed of the `--monte-carlo` draws (a run replays).
    #[arg(long, default_value_t = 1)]
    pub monte_carlo_seed: u64,
}

/// The most `--monte-carlo` draws.
const MAX_DRAWS: usize = 1_000_000;

/// How the sensing ranges are found: the inputs' ranges, and Monte-Carlo draws (0: none).
struct SensingPlan {
    ranges: InputRanges,
    draws: usize,
    seed: u64,
}

impl SensingArgs {
    /// The ranges in SI and the draws, checked.
    fn plan(&self) -> Result<SensingPlan, CliError> {
        if self.monte_carlo > MAX_DRAWS {
            return Err(CliError::Usage(format!(
                "--monte-carlo {}: at most {MAX_DRAWS} draws",
                self.monte_carlo
            )));
        }
        Ok(SensingPlan {
            ranges: self.ranges()?,
            draws: self.monte_carlo,
            seed: self.monte_carlo_seed,
        })
    }

    /// The ranges in SI; each must be finite and positive.
    fn ranges(&self) -> Result<InputRanges, CliError> {
        for (flag, value) in [
            ("--tau-range-n", self.tau_range_n),
            ("--q-range-mm", self.q_range_mm),
            ("--pose-range-mm", self.pose_range_mm),
            ("--angle-range-deg", self.angle_range_deg),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(CliError::Usage(format!(
                    "{flag} {value}: a range must be a positive number"
                )));
            }
        }
        Ok(InputRanges {
            tau_n: self.tau_range_n,
            q_m: self.q_range_mm * 1e-3,
            position_m: self.pose_range_mm * 1e-3,
            angle_rad: self.angle_range_deg.to_radians(),
        })
    }
}

/// What `pcr analyze --json` prints.
#[derive(Debug, Serialize)]
struct AnalyzeReport<'a> {
    /// The solve at the pose, as `pcr solve --json` prints it (with J, C, K, W).
    solve: &'a Report,
    /// The analysis; `null` when the solve failed or `C_f` is singular.
    analysis: Option<&'a PoseAnalysis>,
    /// The 95 % wrench error range of each sensing formulation (Sec. 5.1).
    sensing: &'a [WrenchBound],
    /// `F_qtau`'s ranges sampled through the nonlinear model (`--monte-carlo`), or null.
    sensing_sampled: Option<&'a SampledRange>,
    /// Figures written (`--out`).
    figures: Vec<String>,
}

/// Runs `pcr analyze`.
pub fn run(args: &AnalyzeArgs) -> Result<Outcome, CliError> {
    let config = load_config(&args.config, &args.set)?;
    let mut session = Session::new(config.robot.params.clone(), strain_limit_of(&config))?;
    let plan = args.sensing.plan()?;
    if let Some(batch) = &args.batch {
        return run_batch(args, &config.robot.name, &mut session, &plan, batch);
    }
    let request = Request::from_edge_units(args.q_mm.as_deref(), args.pose.as_deref(), None, None)
        .map_err(|e| CliError::Usage(e.for_flags()))?;
    let pose = analyze_request(&mut session, &request, &plan)
        .map_err(|e| CliError::Usage(e.for_flags()))?;
    let mut figures = Vec::new();
    if let (Some(dir), Some(analysis)) = (&args.out, &pose.analysis) {
        std::fs::create_dir_all(dir)?;
        let path = dir.join("ellipsoids.svg");
        plot_ellipsoids(&path, &config.robot.name, &request_label(args), analysis)?;
        figures.push(path.display().to_string());
    }
    let mut out = std::io::stdout().lock();
    match args.json {
        true => writeln!(out, "{}", to_json(&pose, figures))?,
        false => print_analysis(&mut out, &config.robot.name, &pose, &plan.ranges)?,
    }
    Ok(pose.outcome())
}

/// A solved and analysed pose.
struct PoseResult {
    /// The solve.
    report: Report,
    /// The analysis; `None` when the solve failed or `C_f` is singular.
    analysis: Option<PoseAnalysis>,
    /// The sensing bounds of Sec. 5.1 (empty when the solve failed).
    sensing: Vec<WrenchBound>,
    /// `F_qtau`'s sampled ranges, when asked for and the solve converged.
    sampled: Option<SampledRange>,
}

impl PoseResult {
    fn outcome(&self) -> Outcome {
        match self.analysis {
            Some(_) => outcome_of(&self.report),
            None => Outcome::Unsuccessful,
        }
    }
}

/// Solves `request` and analyses the solution, the sensing bounds as `plan` says.
fn analyze_request(
    session: &mut Session,
    request: &Request,
    plan: &SensingPlan,
) -> Result<PoseResult, crate::args::RequestError> {
    let report = session.solve(request)?;
    let sampled = match (report.converged, session.state(), plan.draws) {
        (true, Some(state), draws) if draws > 0 => Some(sampled_qtau_range(
            session.robot(),
            state,
            &plan.ranges,
            draws,
            plan.seed,
        )),
        _ => None,
    };
    let matrices = match (report.converged, session.state()) {
        (true, Some(state)) => MatrixWorkspace::new(session.robot().clone())
            .compute(state)
            .map(|m| (m, state.pose.rotation)),
        _ => None,
    };
    Ok(PoseResult {
        report,
        analysis: matrices
            .as_ref()
            .and_then(|(m, rotation)| analyze(m, rotation).ok()),
        sensing: matrices.map_or_else(Vec::new, |(m, _)| wrench_bounds(&m, &plan.ranges)),
        sampled,
    })
}

/// One pose of a `--batch`: its line and its result.
struct Analysed {
    line: usize,
    pose: PoseResult,
}

impl Analysed {
    /// Its analysis's block `row`, if analysed.
    fn block(&self, row: usize) -> Option<&BlockAnalysis> {
        self.pose.analysis.as_ref().and_then(|a| a.blocks.get(row))
    }
}

/// `pcr analyze --batch`: every pose of `path` in order, then the figure of them all;
/// exits with the worst pose's code.
fn run_batch(
    args: &AnalyzeArgs,
    robot: &str,
    session: &mut Session,
    plan: &SensingPlan,
    path: &Path,
) -> Result<Outcome, CliError> {
    let mut poses = Vec::new();
    crate::args::for_each_batch_line(path, |line, request| {
        let pose = analyze_request(session, &request, plan)
            .map_err(|e| crate::args::batch_line_error(path, line, e.for_batch()))?;
        poses.push(Analysed { line, pose });
        Ok(())
    })?;
    if poses.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: no pose in the file",
            path.display()
        )));
    }
    let mut figures = Vec::new();
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir)?;
        let figure = dir.join("ellipsoids.svg");
        plot_ellipsoid_columns(&figure, robot, &poses)?;
        figures.push(figure.display().to_string());
    }
    let mut out = std::io::stdout().lock();
    for p in &poses {
        match args.json {
            true => writeln!(out, "{}", to_json(&p.pose, figures.clone()))?,
            false => {
                writeln!(out, "== {} line {}", path.display(), p.line)?;
                print_analysis(&mut out, robot, &p.pose, &plan.ranges)?;
            }
        }
    }
    Ok(poses
        .iter()
        .map(|p| p.pose.outcome())
        .fold(Outcome::Success, Outcome::max))
}

fn to_json(pose: &PoseResult, figures: Vec<String>) -> String {
    let whole = AnalyzeReport {
        solve: &pose.report,
        analysis: pose.analysis.as_ref(),
        sensing: &pose.sensing,
        sensing_sampled: pose.sampled.as_ref(),
        figures,
    };
    // Plain numbers and strings always serialise; NaN would become null.
    serde_json::to_string(&whole).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
}

/// The pose as given on the command line, for figure titles.
fn request_label(args: &AnalyzeArgs) -> String {
    let join = |v: &[f64]| v.iter().map(f64::to_string).collect::<Vec<_>>().join(",");
    match (&args.q_mm, &args.pose) {
        (Some(q), _) => format!("q = [{}] mm", join(q)),
        (_, Some(p)) => format!("pose = [{}] mm, deg", join(p)),
        _ => String::new(),
    }
}

/// Reads configuration `path`, applies `--set KEY=VALUE` overrides to its text, then
/// loads it the normal way so that every check runs on the values used. A key that does
/// not exist, or a value that is not TOML, is bad input naming the key.
pub fn load_config(path: &Path, sets: &[String]) -> Result<pcr_config::Config, CliError> {
    let text = pcr_config::read_text(path)?;
    if sets.is_empty() {
        return Ok(pcr_config::parse(path, &text)?);
    }
    let edited = apply_overrides(path, &text, sets)?;
    pcr_config::parse(path, &edited)
        .map_err(|e| CliError::Usage(format!("{e} (with --set {})", sets.join(" --set "))))
}

/// `text` with each `KEY=VALUE` of `sets` written in (formatting and comments kept).
fn apply_overrides(path: &Path, text: &str, sets: &[String]) -> Result<String, CliError> {
    let file = path.display();
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e| CliError::Usage(format!("{file}: {e}")))?;
    for set in sets {
        let (key, value) = set
            .split_once('=')
            .ok_or_else(|| CliError::Usage(format!("--set {set}: expected KEY=VALUE")))?;
        let key = key.trim();
        let value: toml_edit::Value = value.trim().parse().map_err(|_| {
            CliError::Usage(format!(
                "--set {key}: `{}` is not a TOML value (a number, [array], true/false or \
                 \"quoted string\")",
                value.trim()
            ))
        })?;
        let unknown = || CliError::Usage(format!("--set {key}: no such key in {file}"));
        let mut item = doc.as_item_mut();
        for part in key.split('.') {
            // toml_edit answers a missing key of a table with an empty item.
            item = item
                .get_mut(part)
                .filter(|i| !i.is_none())
                .ok_or_else(unknown)?;
        }
        match item.as_value_mut() {
            Some(slot) => {
                let decor = slot.decor().clone();
                *slot = value;
                *slot.decor_mut() = decor;
            }
            None => {
                return Err(CliError::Usage(format!(
                    "--set {key}: is a table in {file}, not a value"
                )))
            }
        }
    }
    Ok(doc.to_string())
}

/// How a block is shown: the seed's display units (mm, deg, N) and axis names.
struct Display {
    scale: f64,
    units: &'static str,
    axes: [&'static str; 3],
    what: &'static str,
}

fn display(block: Block) -> Display {
    match block {
        Block::PositionJacobian => Display {
            scale: 1.0,
            units: "mm/mm",
            axes: ["v_x", "v_y", "v_z"],
            what: "position: body velocity per unit actuator velocity",
        },
        Block::RotationJacobian => Display {
            scale: Block::RotationJacobian.table_scale(),
            units: "deg/mm",
            axes: ["w_x", "w_y", "w_z"],
            what: "rotation: body angular velocity per unit actuator velocity",
        },
        Block::ForceCompliance => Display {
            scale: 1e3,
            units: "mm/N",
            axes: ["dp_x", "dp_y", "dp_z"],
            what: "compliance C_f: displacement per unit tip force",
        },
        Block::ForceReflectivity => Display {
            scale: 1.0,
            units: "N/N",
            axes: ["f_x", "f_y", "f_z"],
            what: "force reflectivity W_f: actuator force per unit tip force",
        },
    }
}

/// The human-readable report: the solve, the matrices, then the analysis (mm, deg, N).
fn print_analysis(
    out: &mut impl Write,
    robot: &str,
    pose: &PoseResult,
    ranges: &InputRanges,
) -> std::io::Result<()> {
    print_human(out, robot, &pose.report)?;
    if let Some(m) = &pose.report.matrices {
        print_matrices(out, m)?;
    }
    print_sensing(out, &pose.sensing, pose.sampled.as_ref(), ranges)?;
    let Some(analysis) = &pose.analysis else {
        return writeln!(out, "no analysis: the solve failed or C_f is singular");
    };
    writeln!(
        out,
        "sub-blocks (seed Sec. 4.3), with the indices of Table 4.1:"
    )?;
    for block in &analysis.blocks {
        print_block(out, block)?;
    }
    writeln!(
        out,
        "force application (Table 4.2): force [N] giving 1 mm along the end-effector axis \
         (end-effector frame)"
    )?;
    for (axis, force) in ["x", "y", "z"].iter().zip(&analysis.force_table_n_per_mm) {
        writeln!(
            out,
            "  {axis} = 1 mm: [{:>9.4} {:>9.4} {:>9.4}] N",
            force[0], force[1], force[2]
        )?;
    }
    writeln!(
        out,
        "output stiffness (C_f R)^-1 [N/mm], end-effector frame:"
    )?;
    for row in &analysis.output_stiffness_n_per_m {
        writeln!(out, "  {}", format_row(row, 1e-3, 10, 4))?;
    }
    let c = &analysis.force_capacity;
    writeln!(
        out,
        "force capacity (min singular value of the output stiffness): {:.4} N/mm along \
         [{:.3} {:.3} {:.3}]; stiffest {:.4} N/mm along [{:.3} {:.3} {:.3}]",
        c.min_n_per_m * 1e-3,
        c.min_direction[0],
        c.min_direction[1],
        c.min_direction[2],
        c.max_n_per_m * 1e-3,
        c.max_direction[0],
        c.max_direction[1],
        c.max_direction[2]
    )
}

/// The sensing bounds: one row per formulation, forces in N, moments in N mm.
fn print_sensing(
    out: &mut impl Write,
    bounds: &[WrenchBound],
    sampled: Option<&SampledRange>,
    r: &InputRanges,
) -> std::io::Result<()> {
    if bounds.is_empty() {
        return Ok(());
    }
    writeln!(
        out,
        "force sensing (seed Sec. 5.1, eq. 5.1-5.3): 95 % wrench error ranges from tau {} N, \
         q {} mm, pose {} mm / {:.4} deg",
        r.tau_n,
        r.q_m * 1e3,
        r.position_m * 1e3,
        r.angle_rad.to_degrees()
    )?;
    writeln!(
        out,
        "            Fx [N]     Fy [N]     Fz [N]   Mx [N mm]  My [N mm]  Mz [N mm]"
    )?;
    let cells = |range: &[f64; 6]| -> String {
        let cells: Vec<String> = (0..6)
            .map(|k| format!("{:>10.4e}", range[k] * if k < 3 { 1.0 } else { 1e3 }))
            .collect();
        cells.join(" ")
    };
    for b in bounds {
        writeln!(out, "  {:<7} {}", b.sensing.symbol(), cells(&b.range))?;
    }
    if let Some(s) = sampled {
        writeln!(out, "  {:<7} {}", "sampled", cells(&s.range))?;
        writeln!(
            out,
            "  (F_qtau through the nonlinear model: {} draws, {} not converged)",
            s.samples, s.failed
        )?;
    }
    Ok(())
}

fn print_matrices(out: &mut impl Write, m: &MatricesReport) -> std::io::Result<()> {
    let sections: [(&str, &Vec<Vec<f64>>); 4] = [
        ("J (6 x n, body frame): rows v [m/m], then w [rad/m]", &m.J),
        (
            "C (6 x 6, body twist per global wrench): rows v, w; columns F [N], M [N m]",
            &m.C,
        ),
        ("K (n x n, input stiffness) [N/m]", &m.K),
        (
            "W (n x 6, actuator force per wrench): columns F [N/N], M [N/(N m)]",
            &m.W,
        ),
    ];
    for (title, rows) in sections {
        writeln!(out, "{title}")?;
        for row in rows {
            writeln!(out, "  {}", format_row(row, 1.0, 11, 3))?;
        }
    }
    Ok(())
}

fn print_block(out: &mut impl Write, block: &BlockAnalysis) -> std::io::Result<()> {
    let shown = display(block.block);
    writeln!(
        out,
        "  {} ({}) [{}]:",
        block.symbol, shown.what, shown.units
    )?;
    for row in &block.matrix_si {
        writeln!(out, "    {}", format_row(row, shown.scale, 10, 4))?;
    }
    writeln!(
        out,
        "    mu = {:.4e} ({})^3 in SI, {:.4e} ({})^3 in Table 4.1 units; beta = {:.4}",
        block.mu_si, block.units_si, block.mu_table, block.units_table, block.beta
    )
}

fn format_row(row: &[f64], scale: f64, width: usize, precision: usize) -> String {
    row.iter()
        .map(|v| format!("{:>width$.precision$e}", v * scale))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Coordinate planes of the projections: x-y, x-z, y-z.
const PLANES: [(usize, usize); 3] = [(0, 1), (0, 2), (1, 2)];

/// The four ellipsoids, each in three projections, as one SVG figure.
fn plot_ellipsoids(
    path: &Path,
    robot: &str,
    at: &str,
    analysis: &PoseAnalysis,
) -> Result<(), CliError> {
    let root = SVGBackend::new(path, (1200, 1560)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    let root = root
        .titled(
            &format!("{robot} at {at}: kinetostatic ellipsoids"),
            ("sans-serif", 26),
        )
        .and_then(|area| {
            area.titled(
                "radii = singular values, axes = singular vectors (black); scale factor 1: \
                 drawn in the units on each axis",
                ("sans-serif", 18),
            )
        })
        .map_err(plot_error)?;
    let panels = root.split_evenly((analysis.blocks.len(), PLANES.len()));
    for (row, block) in analysis.blocks.iter().enumerate() {
        let Some(ellipsoid) = &block.ellipsoid_si else {
            continue;
        };
        let shown = display(block.block);
        let reach = 1.1 * ellipsoid.radii[0] * shown.scale;
        for (col, plane) in PLANES.iter().enumerate() {
            let caption = format!("{} {}", block.symbol, shown.what);
            let area = &panels[row * PLANES.len() + col];
            draw_cell(area, &caption, &shown, reach, ellipsoid, *plane)?;
        }
    }
    root.present().map_err(plot_error)
}

/// The ellipsoids of every pose of a batch side by side, a column pair (x-y, x-z) per
/// pose and a row per block, each row on one scale so that sizes compare across poses
/// (the seed's Fig. 4.5 does the same with one scale factor per row).
fn plot_ellipsoid_columns(path: &Path, robot: &str, poses: &[Analysed]) -> Result<(), CliError> {
    const SHOWN: [(usize, usize); 2] = [(0, 1), (0, 2)];
    let columns = poses.len() * SHOWN.len();
    let width = u32::try_from(340 * columns).unwrap_or(u32::MAX).max(700);
    let root = SVGBackend::new(path, (width, 1400)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    let root = root
        .titled(
            &format!("{robot}: kinetostatic ellipsoids at {} poses", poses.len()),
            ("sans-serif", 26),
        )
        .and_then(|area| {
            area.titled(
                "a column pair (x-y, x-z) per batch line; one scale per row, so sizes compare \
                 across poses; radii = singular values, axes = singular vectors (black)",
                ("sans-serif", 18),
            )
        })
        .map_err(plot_error)?;
    let rows = poses
        .iter()
        .filter_map(|p| p.pose.analysis.as_ref().map(|a| a.blocks.len()))
        .max()
        .unwrap_or(0);
    let panels = root.split_evenly((rows.max(1), columns));
    for row in 0..rows {
        let reach = poses
            .iter()
            .filter_map(|p| {
                let block = p.block(row)?;
                let radius = block.ellipsoid_si.as_ref()?.radii[0];
                Some(1.1 * radius * display(block.block).scale)
            })
            .fold(0.0, f64::max);
        for (k, pose) in poses.iter().enumerate() {
            let Some(block) = pose.block(row) else {
                continue;
            };
            let Some(ellipsoid) = &block.ellipsoid_si else {
                continue;
            };
            let shown = display(block.block);
            for (j, plane) in SHOWN.iter().enumerate() {
                let caption = format!("line {}: {}", pose.line, block.symbol);
                let area = &panels[row * columns + k * SHOWN.len() + j];
                draw_cell(area, &caption, &shown, reach, ellipsoid, *plane)?;
            }
        }
    }
    root.present().map_err(plot_error)
}

/// One projection of one ellipsoid on `area`, axes to +-`reach` in the display units.
fn draw_cell(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    caption: &str,
    shown: &Display,
    reach: f64,
    ellipsoid: &pcr_analysis::indices::Ellipsoid,
    plane: (usize, usize),
) -> Result<(), CliError> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 17))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-reach..reach, -reach..reach)
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .max_light_lines(0)
        .x_desc(format!("{} [{}]", shown.axes[plane.0], shown.units))
        .y_desc(format!("{} [{}]", shown.axes[plane.1], shown.units))
        .x_labels(5)
        .y_labels(5)
        .axis_desc_style(("sans-serif", 16))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(plot_error)?;
    let scaled = |p: [f64; 2]| (p[0] * shown.scale, p[1] * shown.scale);
    let outline = ellipsoid.outline(plane, 90).into_iter().map(scaled);
    chart
        .draw_series(LineSeries::new(outline, BLUE.stroke_width(2)))
        .map_err(plot_error)?;
    for tip in ellipsoid.projected_axes(plane) {
        chart
            .draw_series(LineSeries::new([(0.0, 0.0), scaled(tip)], &BLACK))
            .map_err(plot_error)?;
    }
    Ok(())
}

/// A plotting failure (the figure file could not be written).
pub fn plot_error(error: impl std::fmt::Display) -> CliError {
    CliError::Write(std::io::Error::other(format!("plot: {error}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_override_replaces_a_value_and_keeps_the_comment() {
        let text = "[robot.geometry]\nbase_radius_mm = 87.0   # seed\n";
        let out = apply_overrides(
            Path::new("f.toml"),
            text,
            &["robot.geometry.base_radius_mm=40".into()],
        )
        .unwrap_or_default();
        assert!(out.contains("base_radius_mm = 40   # seed"), "{out}");
    }

    #[test]
    fn a_missing_key_or_a_bad_value_names_the_key() {
        let text = "[robot.geometry]\nbase_radius_mm = 87.0\n";
        for (set, expected) in [
            (
                "robot.geometry.radius_mm=4",
                "--set robot.geometry.radius_mm: no such key",
            ),
            (
                "robot.geometry.base_radius_mm=4 mm",
                "--set robot.geometry.base_radius_mm: `4 mm`",
            ),
            ("robot.geometry=4", "--set robot.geometry: is a table"),
            ("robot.geometry.base_radius_mm", "expected KEY=VALUE"),
        ] {
            let error = apply_overrides(Path::new("f.toml"), text, &[set.into()]);
            let message = error.err().map(|e| e.to_string()).unwrap_or_default();
            assert!(message.contains(expected), "{set}: {message}");
        }
    }
}
