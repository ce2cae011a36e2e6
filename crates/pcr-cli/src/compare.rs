//! `pcr compare-models`: what each approximate inverse model of seed Sec. 4.2.1 costs
//! against the Cosserat model, along test paths from home.
//!
//! Every model (the Cosserat inverse `F_gw` too, as the reference) gives the legs for
//! each target of the paths; the Cosserat forward solve of those legs (`F_qw`,
//! warm-started along the path) is where the robot would go, and its distance from the
//! target is the model's pose error. The time per solve is the model's alone (the
//! Cosserat inverse's for the reference), single-threaded.
//!
//! Paths, each from home in [`STEPS`] equal steps (translations scaled to the robot):
//! translation along x, y and z to [`TRANSLATION_FRACTION`] of the nominal length; tilts
//! about x and y and a twist about z of [`ROTATION_DEG`] each.

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pcr_model::approximate::{ApproximateKind, ApproximateModel};
use pcr_model::scenario::{benchmark_options, cold_inverse};
use pcr_model::{Formulation, Robot, RobotState, Solver};
use serde::Serialize;

use crate::{CliError, Outcome};

/// Steps along each path.
pub const STEPS: usize = 20;

/// Length of the translation paths, as a fraction of the nominal leg length.
pub const TRANSLATION_FRACTION: f64 = 0.07;

/// Angle of the rotation paths, deg.
pub const ROTATION_DEG: f64 = 10.0;

/// Least wall time over which an approximate model's solves are timed.
const TIMING_WINDOW: Duration = Duration::from_millis(50);

/// Arguments of `pcr compare-models`.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Robot configuration file.
    #[arg(long)]
    pub config: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// One model's figures over all paths.
#[derive(Debug, Clone, Serialize)]
pub struct ModelReport {
    /// The model (`cosserat`, `rigid_6`, `rigid_18`, `constant_jacobian`).
    pub model: &'static str,
    /// Targets solved.
    pub solves: usize,
    /// Targets whose Cosserat forward solve (or, for the reference, inverse) failed;
    /// they are left out of the errors.
    pub failures: usize,
    /// Mean distance of the reached end-effector position from the target, mm.
    pub mean_position_error_mm: f64,
    /// Largest such distance, mm.
    pub max_position_error_mm: f64,
    /// Mean angle between the reached and the target rotation, deg.
    pub mean_angle_error_deg: f64,
    /// Largest such angle, deg.
    pub max_angle_error_deg: f64,
    /// Wall time per solve of the model alone, microseconds.
    pub microseconds_per_solve: f64,
}

/// A model that cannot be built for this robot, and why.
#[derive(Debug, Clone, Serialize)]
pub struct Unavailable {
    /// The model.
    pub model: &'static str,
    /// Why not.
    pub reason: String,
}

/// What `--json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct CompareReport {
    /// The robot's name.
    pub robot: String,
    /// The test paths, in words.
    pub paths: Vec<String>,
    /// The Cosserat reference first, then each approximate model.
    pub models: Vec<ModelReport>,
    /// Approximate models this robot cannot have.
    pub unavailable: Vec<Unavailable>,
}

/// A test path: its description and its end pose relative to home (body frame).
struct TestPath {
    name: String,
    end: Isometry3<f64>,
}

fn test_paths(nominal_length_m: f64) -> Vec<TestPath> {
    let d = TRANSLATION_FRACTION * nominal_length_m;
    let a = ROTATION_DEG.to_radians();
    let shift = |v: Vector3<f64>, axis: &str| TestPath {
        name: format!("translation {:.2} mm along {axis}", d * 1e3),
        end: Isometry3::from_parts(Translation3::from(v * d), UnitQuaternion::identity()),
    };
    let turn = |v: Vector3<f64>, what: &str| TestPath {
        name: format!("{what} {ROTATION_DEG} deg"),
        end: Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_scaled_axis(v * a),
        ),
    };
    vec![
        shift(Vector3::x(), "x"),
        shift(Vector3::y(), "y"),
        shift(Vector3::z(), "z"),
        turn(Vector3::x(), "tilt about x"),
        turn(Vector3::y(), "tilt about y"),
        turn(Vector3::z(), "twist about z"),
    ]
}

/// Every target of the paths, in order (each path from home).
fn targets(home: &Isometry3<f64>, paths: &[TestPath]) -> Vec<(usize, Isometry3<f64>)> {
    paths
        .iter()
        .flat_map(|path| {
            (1..=STEPS).map(move |k| {
                let end = home * path.end;
                (
                    k,
                    pcr_teleop::motion::interpolate(home, &end, k as f64 / STEPS as f64),
                )
            })
        })
        .collect()
}

/// Running sums of one model's errors.
#[derive(Default)]
struct Errors {
    solves: usize,
    failures: usize,
    position_sum_m: f64,
    position_max_m: f64,
    angle_sum_rad: f64,
    angle_max_rad: f64,
}

impl Errors {
    fn add(&mut self, reached: Option<&Isometry3<f64>>, target: &Isometry3<f64>) {
        self.solves += 1;
        let Some(reached) = reached else {
            self.failures += 1;
            return;
        };
        let position = (reached.translation.vector - target.translation.vector).norm();
        let angle = target.rotation.angle_to(&reached.rotation);
        self.position_sum_m += position;
        self.position_max_m = self.position_max_m.max(position);
        self.angle_sum_rad += angle;
        self.angle_max_rad = self.angle_max_rad.max(angle);
    }

    fn report(&self, model: &'static str, seconds_per_solve: f64) -> ModelReport {
        let converged = (self.solves - self.failures).max(1) as f64;
        ModelReport {
            model,
            solves: self.solves,
            failures: self.failures,
            mean_position_error_mm: self.position_sum_m / converged * 1e3,
            max_position_error_mm: self.position_max_m * 1e3,
            mean_angle_error_deg: (self.angle_sum_rad / converged).to_degrees(),
            max_angle_error_deg: self.angle_max_rad.to_degrees(),
            microseconds_per_solve: seconds_per_solve * 1e6,
        }
    }
}

/// The Cosserat forward solves of a model's legs along the paths.
struct Forward {
    solver: Solver,
    home: RobotState,
    state: RobotState,
}

impl Forward {
    /// Where the legs `q_m` put the end effector, warm-started from the previous
    /// target (from home at a path's first step); `None` if the solve fails.
    fn reach(&mut self, step: usize, q_m: &[f64]) -> Option<Isometry3<f64>> {
        if step == 1 {
            self.state.clone_from(&self.home);
            self.solver.reset();
        }
        for (leg, q) in self.state.legs.iter_mut().zip(q_m) {
            leg.q_m = *q;
        }
        match self.solver.solve(&mut self.state) {
            Ok(stats) if stats.residual_norm <= 1.0 => Some(self.state.pose),
            _ => None,
        }
    }
}

/// The Cosserat reference: its inverse along the paths, timed, and the forward check.
fn cosserat(
    robot: &Robot,
    home: &RobotState,
    targets: &[(usize, Isometry3<f64>)],
    forward: &mut Forward,
) -> ModelReport {
    let mut inverse = Solver::new(robot.clone(), Formulation::InverseGW, benchmark_options());
    let mut state = home.clone();
    let mut errors = Errors::default();
    let mut solving = Duration::ZERO;
    for (step, target) in targets {
        if *step == 1 {
            state.clone_from(home);
            inverse.reset();
        }
        state.pose = *target;
        let started = Instant::now();
        let solved = inverse.solve(&mut state);
        solving += started.elapsed();
        let q: Vec<f64> = state.legs.iter().map(|l| l.q_m).collect();
        let reached = match solved {
            Ok(stats) if stats.residual_norm <= 1.0 => forward.reach(*step, &q),
            _ => None,
        };
        errors.add(reached.as_ref(), target);
    }
    errors.report(
        "cosserat",
        solving.as_secs_f64() / targets.len().max(1) as f64,
    )
}

/// One approximate model along the paths: its errors, then its time per solve.
fn approximate(
    model: &mut ApproximateModel,
    targets: &[(usize, Isometry3<f64>)],
    forward: &mut Forward,
) -> ModelReport {
    let mut q = vec![0.0; forward.home.legs.len()];
    let mut errors = Errors::default();
    for (step, target) in targets {
        model.inverse(target, &mut q);
        let reached = forward.reach(*step, &q);
        errors.add(reached.as_ref(), target);
    }
    let started = Instant::now();
    let mut solves = 0_usize;
    while started.elapsed() < TIMING_WINDOW {
        for (_, target) in targets {
            model.inverse(std::hint::black_box(target), &mut q);
        }
        solves += targets.len();
    }
    let seconds = started.elapsed().as_secs_f64() / solves.max(1) as f64;
    errors.report(model.kind().name(), seconds)
}

/// Runs `pcr compare-models`.
pub fn run(args: &CompareArgs) -> Result<Outcome, CliError> {
    let config = pcr_config::load(&args.config)?;
    let robot = Robot::new(config.robot.params).map_err(|e| CliError::Usage(e.to_string()))?;
    let home = solve_home(&robot)?;
    let paths = test_paths(robot.params().nominal_length_m);
    let targets = targets(&home.pose, &paths);
    let mut forward = Forward {
        solver: Solver::new(robot.clone(), Formulation::ForwardQW, benchmark_options()),
        state: home.clone(),
        home: home.clone(),
    };
    let mut report = CompareReport {
        robot: config.robot.name,
        paths: paths.into_iter().map(|p| p.name).collect(),
        models: vec![cosserat(&robot, &home, &targets, &mut forward)],
        unavailable: Vec::new(),
    };
    for kind in ApproximateKind::ALL {
        match ApproximateModel::new(kind, &robot, &home) {
            Ok(mut model) => report
                .models
                .push(approximate(&mut model, &targets, &mut forward)),
            Err(e) => report.unavailable.push(Unavailable {
                model: kind.name(),
                reason: e.to_string(),
            }),
        }
    }
    print(&report, args.json)?;
    let failed = report.models.iter().any(|m| m.failures > 0);
    Ok(if failed {
        Outcome::Unsuccessful
    } else {
        Outcome::Success
    })
}

/// The solved home state (`q = 0`, no load) as both formulations see it.
fn solve_home(robot: &Robot) -> Result<RobotState, CliError> {
    let failed = |e: pcr_model::SolveError| CliError::Usage(format!("home pose: {e}"));
    let mut forward = Solver::new(robot.clone(), Formulation::ForwardQW, benchmark_options());
    let legs = vec![0.0; robot.leg_count()];
    let (home, _) = forward
        .solve_cold(&robot.straight_guess(robot.reference_pose(), &legs))
        .map_err(failed)?;
    let mut inverse = Solver::new(robot.clone(), Formulation::InverseGW, benchmark_options());
    let (home, _) = cold_inverse(&mut inverse, home.pose).map_err(failed)?;
    Ok(home)
}

fn print(report: &CompareReport, json: bool) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    if json {
        writeln!(out, "{}", serde_json::to_string(report).unwrap_or_default())?;
        return Ok(());
    }
    writeln!(
        out,
        "{}: {} paths from home, {STEPS} steps each:",
        report.robot,
        report.paths.len()
    )?;
    for path in &report.paths {
        writeln!(out, "  {path}")?;
    }
    writeln!(
        out,
        "{:<18} {:>6} {:>8} {:>13} {:>12} {:>13} {:>12} {:>10}",
        "model",
        "solves",
        "failures",
        "mean pos mm",
        "max pos mm",
        "mean ang deg",
        "max ang deg",
        "us/solve"
    )?;
    for m in &report.models {
        writeln!(
            out,
            "{:<18} {:>6} {:>8} {:>13.4} {:>12.4} {:>13.4} {:>12.4} {:>10.2}",
            m.model,
            m.solves,
            m.failures,
            m.mean_position_error_mm,
            m.max_position_error_mm,
            m.mean_angle_error_deg,
            m.max_angle_error_deg,
            m.microseconds_per_solve
        )?;
    }
    for u in &report.unavailable {
        writeln!(out, "{:<18} unavailable: {}", u.model, u.reason)?;
    }
    Ok(())
}
