//! `pcr buckle`: quasi-static load stepping at an actuation (seed Sec. 3.7.4, Fig. 3.9):
//! where the structure loses stability, and where the forward solve jumps or stops.

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::{Vector3, Vector6};
use pcr_model::buckling::{step_load, LoadPath, LoadStepping, PathEnd};
use pcr_model::scenario::cold_forward;
use pcr_model::{Robot, RobotState};
use plotters::prelude::*;
use serde::Serialize;

use crate::{CliError, Outcome};

/// Arguments of `pcr buckle`.
#[derive(Debug, clap::Args)]
pub struct BuckleArgs {
    /// Robot configuration file (config/*.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// Actuator displacements from home, one per leg, mm (held while the load grows).
    /// Home when absent.
    #[arg(
        long = "q-mm",
        value_delimiter = ',',
        allow_hyphen_values = true,
        num_args = 1
    )]
    pub q_mm: Option<Vec<f64>>,
    /// Direction of the force through the end-effector centroid, `x,y,z` (any length;
    /// normalised), global frame. Default straight down, as in the seed.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        num_args = 1,
        default_value = "0,0,-1"
    )]
    pub direction: Vec<f64>,
    /// The largest load, N.
    #[arg(
        long = "max-load-n",
        default_value_t = 50.0,
        allow_negative_numbers = true
    )]
    pub max_load_n: f64,
    /// The load increment, N.
    #[arg(long = "step-n", default_value_t = 0.1, allow_negative_numbers = true)]
    pub step_n: f64,
    /// Print one JSON object (SI units) as the last line instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write `buckle.csv` (the path) and `buckle.svg` (centroid displacement against
    /// load) into this directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// What `--json` prints.
#[derive(Debug, Serialize)]
struct BuckleReport {
    robot: String,
    q_m: Vec<f64>,
    direction: [f64; 3],
    /// Where the smallest stiffness eigenvalue crossed zero, N.
    stability_lost_n: Option<f64>,
    /// `max_load`, `not_converged` or `branch_jump`.
    end: &'static str,
    /// The load of the failed or jumping step, N.
    end_load_n: Option<f64>,
    /// The centroid's move in the jumping step, m.
    jump_m: Option<f64>,
    points: Vec<PointReport>,
}

#[derive(Debug, Serialize)]
struct PointReport {
    load_n: f64,
    displacement_m: [f64; 3],
    min_stiffness_n_per_m: f64,
    iterations: usize,
}

/// Runs `pcr buckle`.
pub fn run(args: &BuckleArgs) -> Result<Outcome, CliError> {
    let config = pcr_config::load(&args.config)?;
    let stepping = stepping(args)?;
    let robot = Robot::new(config.robot.params)
        .map_err(|e| CliError::Usage(format!("{}: {e}", args.config.display())))?;
    let q_m = actuation(args, robot.leg_count())?;
    let start = forward(&robot, &q_m)?;
    let path = step_load(&robot, &start, &stepping).map_err(|e| CliError::Usage(e.to_string()))?;
    let report = report(&config.robot.name, q_m, &stepping, &path);
    if let Some(dir) = &args.out {
        write_outputs(dir, &report)?;
    }
    crate::print_report(args.json, &report, print_table)?;
    Ok(Outcome::Success)
}

fn stepping(args: &BuckleArgs) -> Result<LoadStepping, CliError> {
    let usage = |m: &str| CliError::Usage(m.to_string());
    let [x, y, z] = <[f64; 3]>::try_from(args.direction.as_slice())
        .map_err(|_| usage("--direction: expected 3 comma-separated numbers"))?;
    let d = Vector3::new(x, y, z);
    if !d.iter().all(|v| v.is_finite()) || d.norm() < 1e-12 {
        return Err(usage("--direction: a finite, non-zero vector"));
    }
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !positive(args.max_load_n) || args.max_load_n > 1e6 {
        return Err(usage("--max-load-n: a load in (0, 1e6] N"));
    }
    if !positive(args.step_n) || args.max_load_n / args.step_n > 1e5 {
        return Err(usage(
            "--step-n: a positive increment, at most 100000 steps to --max-load-n",
        ));
    }
    let d = d.normalize();
    Ok(LoadStepping {
        direction: Vector6::new(d.x, d.y, d.z, 0.0, 0.0, 0.0),
        max_load_n: args.max_load_n,
        step_n: args.step_n,
        refine_n: args.step_n * 1e-3,
    })
}

fn actuation(args: &BuckleArgs, legs: usize) -> Result<Vec<f64>, CliError> {
    let Some(q_mm) = &args.q_mm else {
        return Ok(vec![0.0; legs]);
    };
    if q_mm.len() != legs || !q_mm.iter().all(|q| q.is_finite()) {
        return Err(CliError::Usage(format!(
            "--q-mm: expected {legs} finite comma-separated numbers"
        )));
    }
    Ok(q_mm.iter().map(|q| q * 1e-3).collect())
}

/// The unloaded forward solution at `q_m` (cold: straight legs, then continuation).
fn forward(robot: &Robot, q_m: &[f64]) -> Result<RobotState, CliError> {
    cold_forward(robot, q_m)
        .map(|(state, _)| state)
        .map_err(|e| {
            CliError::Usage(format!(
                "--q-mm: the unloaded robot does not solve there ({:?})",
                e.kind
            ))
        })
}

fn report(robot: &str, q_m: Vec<f64>, stepping: &LoadStepping, path: &LoadPath) -> BuckleReport {
    let origin = path.points[0].centroid_m;
    let (end, end_load_n, jump_m) = match path.end {
        PathEnd::MaxLoad => ("max_load", None, None),
        PathEnd::NotConverged { load_n } => ("not_converged", Some(load_n), None),
        PathEnd::BranchJump { load_n, jump_m } => ("branch_jump", Some(load_n), Some(jump_m)),
    };
    BuckleReport {
        robot: robot.to_string(),
        q_m,
        direction: [
            stepping.direction[0],
            stepping.direction[1],
            stepping.direction[2],
        ],
        stability_lost_n: path.stability_lost_n,
        end,
        end_load_n,
        jump_m,
        points: path
            .points
            .iter()
            .map(|p| PointReport {
                load_n: p.load_n,
                displacement_m: (p.centroid_m - origin).into(),
                min_stiffness_n_per_m: p.min_stiffness_n_per_m,
                iterations: p.iterations,
            })
            .collect(),
    }
}

fn print_table(out: &mut impl Write, r: &BuckleReport) -> std::io::Result<()> {
    writeln!(
        out,
        "{}: load stepping, direction {:?}",
        r.robot, r.direction
    )?;
    writeln!(
        out,
        "  load [N]   dx [mm]   dy [mm]   dz [mm]   min stiffness [N/mm]"
    )?;
    let every = (r.points.len() / 25).max(1);
    for (i, p) in r.points.iter().enumerate() {
        if i % every == 0 || i + 1 == r.points.len() {
            let [dx, dy, dz] = p.displacement_m.map(|v| v * 1e3);
            let k = p.min_stiffness_n_per_m * 1e-3;
            writeln!(out, "{:10.3} {dx:9.3} {dy:9.3} {dz:9.3} {k:14.4}", p.load_n)?;
        }
    }
    match r.stability_lost_n {
        Some(n) => writeln!(
            out,
            "stability lost at {n:.3} N (the smallest stiffness with the actuators held crosses zero)"
        )?,
        None => writeln!(out, "stable along the whole path")?,
    }
    match (r.end, r.end_load_n, r.jump_m) {
        ("not_converged", Some(n), _) => {
            writeln!(out, "the forward solve stopped converging at {n:.3} N")
        }
        ("branch_jump", Some(n), Some(j)) => writeln!(
            out,
            "the solution jumped to another branch at {n:.3} N (the centroid moved {:.2} mm in one step)",
            j * 1e3
        ),
        _ => writeln!(out, "solved on one branch up to the largest load"),
    }
}

fn write_outputs(dir: &Path, r: &BuckleReport) -> Result<(), CliError> {
    let io = |path: &Path, source: std::io::Error| CliError::Read {
        path: path.display().to_string(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let csv_path = dir.join("buckle.csv");
    let mut csv = String::from("load_n,dx_m,dy_m,dz_m,min_stiffness_n_per_m,iterations\n");
    for p in &r.points {
        let [dx, dy, dz] = p.displacement_m;
        csv.push_str(&format!(
            "{},{dx},{dy},{dz},{},{}\n",
            p.load_n, p.min_stiffness_n_per_m, p.iterations
        ));
    }
    std::fs::write(&csv_path, csv).map_err(|e| io(&csv_path, e))?;
    let svg_path = dir.join("buckle.svg");
    plot(&svg_path, r).map_err(|e| CliError::Usage(format!("{}: {e}", svg_path.display())))
}

/// Centroid displacement (mm) against load (N), one line per axis, with the stability
/// loss marked.
fn plot(path: &Path, r: &BuckleReport) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let max_load = r.points.last().map_or(1.0, |p| p.load_n).max(1e-9);
    let mm = |p: &PointReport, axis: usize| p.displacement_m[axis] * 1e3;
    let extent = r
        .points
        .iter()
        .flat_map(|p| (0..3).map(move |a| mm(p, a).abs()))
        .fold(1e-3, f64::max);
    let title = format!("{}: centroid displacement under load", r.robot);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..max_load, -extent..extent)?;
    chart
        .configure_mesh()
        .x_desc("load [N]")
        .y_desc("displacement [mm]")
        .draw()?;
    for (axis, (name, colour)) in [("x", RED), ("y", GREEN), ("z", BLUE)]
        .into_iter()
        .enumerate()
    {
        chart
            .draw_series(LineSeries::new(
                r.points.iter().map(|p| (p.load_n, mm(p, axis))),
                colour.stroke_width(2),
            ))?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour));
    }
    if let Some(n) = r.stability_lost_n {
        chart
            .draw_series(LineSeries::new(
                [(n, -extent), (n, extent)],
                BLACK.stroke_width(1),
            ))?
            .label(format!("stability lost, {n:.2} N"))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
