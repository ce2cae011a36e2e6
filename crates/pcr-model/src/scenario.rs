//! Benchmark scenarios, defined once for the criterion benches and for `pcr bench`.
//!
//! Each scenario is a deterministic sequence of inverse (`F_gw`) solves with a warm start.
//! Nothing here measures time: the caller times [`Scenario::step`] or [`Scenario::run`].

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::params::{ParamError, RobotParams};
use crate::robot::{Robot, RobotState};
use crate::solver::{Formulation, SolveError, SolveStats, Solver, SolverOptions};

/// Tolerances of the published benchmark: leg-tip position error <= 1 um and platform force
/// balance <= 1e-6 N. The benchmark says nothing of the other rows; they get tolerances of
/// the same mechanical weight: moments 1e-7 N*m (1e-6 N on a 0.1 m arm) and tip angles
/// 5e-6 rad (a misalignment whose bending reaction, about `EI/L^2` per radian, is 1e-6 N on
/// prototype-406: `EI/L^2 = 0.18 N`).
pub fn benchmark_options() -> SolverOptions {
    SolverOptions {
        tolerance_position_m: 1e-6,
        tolerance_angle_rad: 5e-6,
        tolerance_force_n: 1e-6,
        tolerance_moment_nm: 1e-7,
        max_iterations: 60,
        min_continuation_step: crate::solver::DEFAULT_MIN_CONTINUATION_STEP,
    }
}

/// Target pose of solve `k` (0-based) of the published benchmark: start at
/// `p = (0, 20, 480) mm`, `R = I`; each solve moves the target by `(0, +1, +1) mm` for 100
/// solves, then by `(0, -1, -1) mm` for the next 100, repeated.
pub fn published_ik_target(k: usize) -> Isometry3<f64> {
    let phase = (k + 1) % 200;
    let offset_mm = if phase <= 100 { phase } else { 200 - phase } as f64;
    Isometry3::from_parts(
        Translation3::new(0.0, 0.020 + offset_mm * 1e-3, 0.480 + offset_mm * 1e-3),
        UnitQuaternion::identity(),
    )
}

/// Start pose of the published benchmark.
pub fn published_ik_start() -> Isometry3<f64> {
    Isometry3::translation(0.0, 0.020, 0.480)
}

/// Number of solves in the published benchmark.
pub const PUBLISHED_IK_SOLVES: usize = 50_000;

/// Target pose of tick `k` of the gripper teleoperation scenario: relative to `home`, per
/// 40 ms tick 0.2 mm of translation and 0.4 deg of rotation, in four 20-tick legs of a loop
/// (+x with +theta_y, back, +y with -theta_x, back), repeated.
pub fn teleop_target(home: &Isometry3<f64>, k: usize) -> Isometry3<f64> {
    let tick = (k + 1) % 80;
    let (leg, within) = (tick / 20, (tick % 20) as f64);
    let out = match leg {
        0 => within,
        1 => 20.0 - within,
        2 => within,
        _ => 20.0 - within,
    };
    let (along_x, along_y) = if leg < 2 { (out, 0.0) } else { (0.0, out) };
    let translation = Vector3::new(along_x, along_y, 0.0) * 0.2e-3;
    // Bending: the platform tilts towards the direction it moves.
    let rotation = Vector3::new(-along_y, along_x, 0.0) * 0.4_f64.to_radians();
    Isometry3::from_parts(
        Translation3::from(home.translation.vector + translation),
        home.rotation * UnitQuaternion::from_scaled_axis(rotation),
    )
}

/// Worst residuals and counts over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunSummary {
    /// Solves attempted.
    pub solves: usize,
    /// Solves that failed (their targets are skipped, the warm start is kept).
    pub failures: usize,
    /// Largest leg-tip position error reached by a converged solve, m.
    pub worst_tip_error_m: f64,
    /// Largest platform force imbalance reached by a converged solve, N.
    pub worst_force_balance_n: f64,
    /// Newton iterations summed over all solves.
    pub iterations: usize,
}

/// Which target sequence a scenario follows.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Path {
    PublishedIk,
    Teleop(Isometry3<f64>),
}

/// A warm-started inverse-kinetostatics sequence with its solver workspace.
#[derive(Debug, Clone)]
pub struct Scenario {
    solver: Solver,
    state: RobotState,
    path: Path,
    next: usize,
}

/// Why a scenario could not be set up.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ScenarioError {
    /// The robot parameters are invalid.
    #[error(transparent)]
    Params(#[from] ParamError),
    /// The start pose could not be solved.
    #[error("start pose: {0}")]
    Start(#[from] SolveError),
}

/// Solve `F_qw` for the actuation `q_m` (no load) cold, with tight default tolerances:
/// [`Solver::solve_cold`] from straight legs (`q = 0` reference, then continuation).
pub fn cold_forward(robot: &Robot, q_m: &[f64]) -> Result<(RobotState, SolveStats), SolveError> {
    let z = robot.params().nominal_length_m;
    let knowns = robot.straight_guess(Isometry3::translation(0.0, 0.0, z), q_m);
    Solver::new(
        robot.clone(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    )
    .solve_cold(&knowns)
}

/// Solve `F_gw` for `pose` (no load) cold: [`Solver::solve_cold`] (reference pose from
/// straight legs, then continuation).
pub fn cold_inverse(
    solver: &mut Solver,
    pose: Isometry3<f64>,
) -> Result<(RobotState, SolveStats), SolveError> {
    let mut knowns = solver.robot().straight_guess(pose, &[]);
    knowns.pose = pose;
    solver.solve_cold(&knowns)
}

impl Scenario {
    /// The published benchmark (Sec. "Speed" of issue 2) on `prototype_406` parameters.
    pub fn published_ik(prototype_406: RobotParams) -> Result<Self, ScenarioError> {
        Self::start(prototype_406, published_ik_start(), Path::PublishedIk)
    }

    /// The gripper teleoperation step on `gripper_pcr` parameters, around the pose the
    /// robot takes at home (`q = 0`, no load).
    pub fn gripper_teleop(gripper_pcr: RobotParams) -> Result<Self, ScenarioError> {
        let robot = Robot::new(gripper_pcr.clone())?;
        let mut forward = Solver::new(robot.clone(), Formulation::ForwardQW, benchmark_options());
        let z = robot.params().nominal_length_m;
        let mut home = robot.straight_guess(Isometry3::translation(0.0, 0.0, z), &[]);
        forward.solve(&mut home)?;
        Self::start(gripper_pcr, home.pose, Path::Teleop(home.pose))
    }

    fn start(params: RobotParams, pose: Isometry3<f64>, path: Path) -> Result<Self, ScenarioError> {
        let robot = Robot::new(params)?;
        let mut solver = Solver::new(robot, Formulation::InverseGW, benchmark_options());
        let (state, _) = cold_inverse(&mut solver, pose)?;
        Ok(Scenario {
            solver,
            state,
            path,
            next: 0,
        })
    }

    /// The same scenario with the solver's predictor off: every solve starts from the
    /// previous solution alone, as the published code starts ([`Solver::set_predictor`]).
    pub fn without_predictor(mut self) -> Self {
        self.solver.set_predictor(false);
        self
    }

    /// The current (last converged) state.
    pub fn state(&self) -> &RobotState {
        &self.state
    }

    /// Target of the next solve.
    pub fn next_target(&self) -> Isometry3<f64> {
        match self.path {
            Path::PublishedIk => published_ik_target(self.next),
            Path::Teleop(home) => teleop_target(&home, self.next),
        }
    }

    /// One warm-started solve towards the next target.
    pub fn step(&mut self) -> Result<SolveStats, SolveError> {
        let target = self.next_target();
        self.next += 1;
        self.state.pose = target;
        self.solver.solve(&mut self.state)
    }

    /// `solves` consecutive steps, summarised.
    pub fn run(&mut self, solves: usize) -> RunSummary {
        let mut summary = RunSummary::default();
        for _ in 0..solves {
            summary.solves += 1;
            match self.step() {
                Ok(stats) => {
                    summary.iterations += stats.iterations;
                    summary.worst_tip_error_m =
                        summary.worst_tip_error_m.max(stats.residual.position_m);
                    summary.worst_force_balance_n =
                        summary.worst_force_balance_n.max(stats.residual.force_n);
                }
                Err(e) => {
                    summary.failures += 1;
                    summary.iterations += e.stats.iterations;
                }
            }
        }
        summary
    }
}
