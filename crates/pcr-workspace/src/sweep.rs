//! The sweep itself: blocks of the walk ([`crate::order`]) solved on rayon workers, each
//! sample from a neighbour on the equilibrium branch connected to home, in smaller steps
//! where the grid's step jumps to another branch.
//!
//! **Staying on one branch.** A Newton solve started one grid step away can converge to
//! another equilibrium of the same actuation (a collapsed branch of the rods, strains of
//! 10 % and more) or fail. Each step is therefore checked: the end effector may move at
//! most [`JUMP_GAIN_FACTOR`] times as far as the robot's largest single-leg gain at home
//! (translation and rotation separately, from the kinetostatic Jacobian `J`) allows for
//! the actuation change. A step that fails the check is retried in 2, 4, then 8 equal
//! pieces, each checked alike (a step that does not converge is not: the solver's own
//! continuation has already halved it down to its smallest step). A sample still not
//! reached is tried along the straight line from home in pieces of half a grid step; one
//! not reached even so is reported (`branch_jump`, or the solver's reason) and its
//! subtree starts from the last state that was reached. A sample reached at an
//! equilibrium that is not stable with the actuators held is tried along the line from
//! home too, and a stable result found there is kept instead.
//!
//! Because every step is checked, the walk's solver takes the natural step test
//! ([`StepTest::Natural`]), which the gripper's ill-conditioned twist does not fool but
//! which may let a large step end on another branch.

use nalgebra::{Vector3, Vector6};
use pcr_model::scenario::benchmark_options;
use pcr_model::{
    FailureKind, Formulation, MatrixWorkspace, Robot, RobotState, Solver, SolverOptions, StepTest,
};
use rayon::prelude::*;

use crate::order::{Grid, Move, Shard, Slot, Walk};
use crate::summary::{failure_name, Summary};

/// How many times the home gain a step may move the end effector before it counts as a
/// jump to another branch.
pub const JUMP_GAIN_FACTOR: f64 = 2.0;

/// The piece counts a step is tried in, in order.
const PIECES: [u32; 4] = [1, 2, 4, 8];

/// The finest voxel edge a sweep states its volumes at, m: the solver's position
/// tolerance (1 um). A finer voxel would count the solver's error, not the workspace; and
/// at this edge a pose within a kilometre of the base has voxel coordinates well inside
/// the `i32` the summary keeps them in.
pub const MIN_VOXEL_EDGE_M: f64 = 1e-6;

/// What to sweep and how.
#[derive(Debug, Clone)]
pub struct SweepSpec {
    /// The robot's name (recorded in part files, checked on merge).
    pub name: String,
    /// The robot.
    pub robot: Robot,
    /// Positions per leg over its stroke (at least 2).
    pub per_leg: usize,
    /// Constant applied tip wrench `[F; M]`, global frame, N and N*m.
    pub wrench: Vector6<f64>,
    /// Solver tolerances.
    pub options: SolverOptions,
    /// Stated voxel edge of the volumes, m.
    pub voxel_edge_m: f64,
}

/// How one sample's solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseStatus {
    /// Converged in one step from its neighbour.
    Converged,
    /// Converged in `pieces` smaller steps (the single step failed or jumped).
    Subdivided {
        /// How many pieces the step took.
        pieces: u32,
    },
    /// Not reached from its neighbour, but along the straight line from home in `pieces`
    /// pieces (each checked like a step).
    FromHome {
        /// How many pieces the line took.
        pieces: u32,
    },
    /// Every piece size converged only on another branch (or the solve failed in some and
    /// jumped in the others): not reached on the branch connected to home.
    BranchJump,
    /// No piece size converged.
    Failed(FailureKind),
}

impl PoseStatus {
    /// The status as written in the per-pose CSV and in the summary's failures.
    pub fn name(self) -> &'static str {
        match self {
            PoseStatus::Converged => "converged",
            PoseStatus::Subdivided { .. } => "subdivided",
            PoseStatus::FromHome { .. } => "from_home",
            PoseStatus::BranchJump => "branch_jump",
            PoseStatus::Failed(kind) => failure_name(kind),
        }
    }

    /// Whether the sample was reached on the branch connected to home.
    pub fn reached(self) -> bool {
        matches!(
            self,
            PoseStatus::Converged | PoseStatus::Subdivided { .. } | PoseStatus::FromHome { .. }
        )
    }
}

/// One solved sample, kept when the caller asks for them (e.g. for the per-pose CSV).
#[derive(Debug, Clone, PartialEq)]
pub struct PoseRecord {
    /// Index of the sample in the grid (`sum_j d_j n^j`).
    pub sample: u64,
    /// Actuation of each leg, m.
    pub q_m: Vec<f64>,
    /// How the solve ended.
    pub status: PoseStatus,
    /// End-effector position, m (NaN when not reached).
    pub position_m: Vector3<f64>,
    /// End-effector orientation as a rotation vector, rad (NaN when not reached).
    pub rotation_vector_rad: Vector3<f64>,
    /// Maximum bending strain of each leg (empty when not reached).
    pub strain: Vec<f64>,
    /// Actuator force of each leg, N (empty when not reached).
    pub tau_n: Vec<f64>,
    /// Whether the equilibrium is stable with the actuators held (false when not
    /// reached): see [`pcr_model::stability_margin`].
    pub stable: bool,
}

impl PoseRecord {
    /// Largest leg strain (NaN when not reached).
    pub fn max_strain(&self) -> f64 {
        self.strain
            .iter()
            .copied()
            .reduce(f64::max)
            .unwrap_or(f64::NAN)
    }
}

/// The result of sweeping a shard.
#[derive(Debug, Clone)]
pub struct SweepOutput {
    /// The shard swept.
    pub shard: Shard,
    /// Blocks swept, a range of `0..Grid::blocks()`.
    pub blocks: std::ops::Range<u64>,
    /// The mergeable summary.
    pub summary: Summary,
    /// Every sample, by sample index, if asked for.
    pub records: Vec<PoseRecord>,
}

/// Why a sweep cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SweepError {
    /// Fewer than two positions per leg, or more samples than a `u64` counts.
    #[error("{per_leg} positions per leg over {legs} legs is not a grid a sweep can walk")]
    Grid {
        /// Positions per leg asked for.
        per_leg: usize,
        /// Legs of the robot.
        legs: usize,
    },
    /// The home pose (`q = 0`, under the sweep's wrench) did not converge.
    #[error("the robot's home (q = 0) does not converge under the sweep's wrench: {0:?}")]
    Home(FailureKind),
    /// The kinetostatic matrices at home are not defined (a singular home).
    #[error("the kinetostatic Jacobian at home is not defined (a singular home)")]
    HomeJacobian,
    /// The voxel edge is not a length of at least [`MIN_VOXEL_EDGE_M`].
    #[error(
        "a voxel edge of {} mm is not a length of at least {} mm (the solver's position \
         tolerance)",
        .edge_m * 1e3,
        MIN_VOXEL_EDGE_M * 1e3
    )]
    VoxelEdge {
        /// The edge asked for, m.
        edge_m: f64,
    },
}

/// `Ok` if `edge_m` is a voxel edge a sweep can state its volumes at (finite, at least
/// [`MIN_VOXEL_EDGE_M`]).
pub fn check_voxel_edge(edge_m: f64) -> Result<(), SweepError> {
    if edge_m.is_finite() && edge_m >= MIN_VOXEL_EDGE_M {
        Ok(())
    } else {
        Err(SweepError::VoxelEdge { edge_m })
    }
}

/// What the branch check allows: end-effector motion per unit actuation, from the
/// largest single-leg gain at home times [`JUMP_GAIN_FACTOR`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct JumpBounds {
    /// Translation, m per m of actuation (summed over legs).
    translation: f64,
    /// Rotation, rad per m of actuation (summed over legs).
    rotation_per_m: f64,
    /// Translation allowed on top, m: ten times the solver's position tolerance (a step of
    /// no actuation may still move by its convergence error).
    floor_m: f64,
    /// Rotation allowed on top, rad: ten times the solver's angle tolerance.
    floor_rad: f64,
}

impl JumpBounds {
    /// Whether a step from `from` to `to` moved the end effector no more than a step of
    /// its actuation change can on the branch it started on.
    fn allow(&self, from: &RobotState, to: &RobotState) -> bool {
        let dq: f64 = (from.legs.iter().zip(&to.legs))
            .map(|(a, b)| (b.q_m - a.q_m).abs())
            .sum();
        let dp = (to.pose.translation.vector - from.pose.translation.vector).norm();
        let dtheta = from.pose.rotation.angle_to(&to.pose.rotation);
        dp <= self.translation * dq + self.floor_m
            && dtheta <= self.rotation_per_m * dq + self.floor_rad
    }
}

/// Home solved once per sweep: the start of every block, and the bounds of its check.
#[derive(Debug, Clone)]
struct Home {
    state: RobotState,
    bounds: JumpBounds,
}

/// A worker's solver and the states of the walk's slots.
struct Worker {
    solver: Solver,
    /// For the compliance of each reached pose (its stability).
    matrices: MatrixWorkspace,
    slots: Vec<RobotState>,
    /// The branch check.
    bounds: JumpBounds,
    /// Scratch: the start of a step, the end of its last piece, the piece before, and an
    /// unstable equilibrium held while a stable one is looked for.
    start: RobotState,
    piece: RobotState,
    before: RobotState,
    unstable: RobotState,
    /// The slot whose state the solver's continuation anchor and predictor history end
    /// at, if any.
    anchored: Option<Slot>,
}

impl SweepSpec {
    /// A sweep of `robot` at `per_leg` positions per leg, unloaded, at the published
    /// benchmark's tolerances (tip position 1 um, force balance 1e-6 N), with a voxel edge
    /// of 1/40 of the nominal length (1.05 mm on gripper-pcr).
    pub fn new(name: impl Into<String>, robot: Robot, per_leg: usize) -> Self {
        let voxel_edge_m = robot.params().nominal_length_m / 40.0;
        SweepSpec {
            name: name.into(),
            robot,
            per_leg,
            wrench: Vector6::zeros(),
            options: benchmark_options(),
            voxel_edge_m,
        }
    }

    /// The sample grid.
    pub fn grid(&self) -> Grid {
        Grid {
            per_leg: self.per_leg,
            legs: self.robot.leg_count(),
        }
    }

    /// Number of samples; `None` if the grid does not fit in a `u64`.
    pub fn samples(&self) -> Option<u64> {
        self.grid().len()
    }

    /// Number of samples in `blocks` of the walk.
    pub fn samples_in(&self, blocks: &std::ops::Range<u64>) -> u64 {
        (blocks.end - blocks.start) * self.grid().block_len()
    }

    /// Actuation of leg `leg` at grid position `index`: equally spaced over the stroke,
    /// both ends included, m.
    pub fn actuation_m(&self, leg: usize, index: usize) -> f64 {
        let stroke = self.robot.params().legs[leg].stroke;
        let t = index as f64 / (self.per_leg - 1) as f64;
        stroke.min_m + t * (stroke.max_m - stroke.min_m)
    }

    /// The walk of this sweep's grid, rooted at the positions nearest `q = 0`.
    pub fn walk(&self) -> Walk {
        let home = (0..self.robot.leg_count())
            .map(|leg| {
                (0..self.per_leg)
                    .min_by(|&a, &b| {
                        let (qa, qb) = (self.actuation_m(leg, a), self.actuation_m(leg, b));
                        qa.abs().total_cmp(&qb.abs())
                    })
                    .unwrap_or(0)
            })
            .collect();
        Walk {
            grid: self.grid(),
            home,
        }
    }

    /// Sweeps the blocks of `shard` in parallel; `progress` is called with the number of
    /// samples finished since its last call. Keeps every sample's record if
    /// `keep_records`.
    pub fn run(
        &self,
        shard: Shard,
        keep_records: bool,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<SweepOutput, SweepError> {
        let grid = self.grid();
        if self.per_leg < 2 || grid.len().is_none() {
            return Err(SweepError::Grid {
                per_leg: self.per_leg,
                legs: grid.legs,
            });
        }
        check_voxel_edge(self.voxel_edge_m)?;
        let home = self.home()?;
        let walk = self.walk();
        let blocks = shard.blocks(grid.blocks());
        let parts: Vec<(Summary, Vec<PoseRecord>)> = blocks
            .clone()
            .into_par_iter()
            .map_init(
                || self.worker(&home),
                |worker, block| self.sweep_block(worker, &walk, block, keep_records, progress),
            )
            .collect();
        let mut summary = self.empty_summary();
        let mut records = Vec::new();
        for (part, part_records) in parts {
            summary.merge(&part);
            records.extend(part_records);
        }
        records.sort_unstable_by_key(|r| r.sample);
        Ok(SweepOutput {
            shard,
            blocks,
            summary,
            records,
        })
    }

    /// An empty summary at this sweep's voxel edge.
    pub fn empty_summary(&self) -> Summary {
        Summary::new(self.voxel_edge_m / 2.0, self.robot.leg_count())
    }

    /// The solved home under the sweep's wrench and the branch check's bounds there.
    fn home(&self) -> Result<Home, SweepError> {
        let robot = &self.robot;
        let mut knowns =
            robot.straight_guess(robot.reference_pose(), &vec![0.0; robot.leg_count()]);
        knowns.wrench = self.wrench;
        let mut solver = Solver::new(robot.clone(), Formulation::ForwardQW, self.options);
        let (state, _) = solver
            .solve_cold(&knowns)
            .map_err(|e| SweepError::Home(e.kind))?;
        let matrices = MatrixWorkspace::new(robot.clone())
            .compute(&state)
            .ok_or(SweepError::HomeJacobian)?;
        let j = &matrices.jacobian;
        let largest = |rows: std::ops::Range<usize>| {
            (0..j.ncols())
                .map(|c| j.view((rows.start, c), (rows.len(), 1)).norm())
                .fold(0.0, f64::max)
        };
        let bounds = JumpBounds {
            translation: JUMP_GAIN_FACTOR * largest(0..3),
            rotation_per_m: JUMP_GAIN_FACTOR * largest(3..6),
            floor_m: 10.0 * self.options.tolerance_position_m,
            floor_rad: 10.0 * self.options.tolerance_angle_rad,
        };
        Ok(Home { state, bounds })
    }

    fn worker(&self, home: &Home) -> Worker {
        let legs = self.robot.leg_count();
        let slots = vec![home.state.clone(); legs + 2];
        // Every step is checked for a jump (`JumpBounds`), so the walk's solves may take
        // the natural step test, which the soft twist of the gripper does not fool.
        let mut solver = Solver::new(self.robot.clone(), Formulation::ForwardQW, self.options);
        solver.set_step_test(StepTest::Natural);
        Worker {
            solver,
            matrices: MatrixWorkspace::new(self.robot.clone()),
            slots,
            bounds: home.bounds,
            start: home.state.clone(),
            piece: home.state.clone(),
            before: home.state.clone(),
            unstable: home.state.clone(),
            anchored: None,
        }
    }

    /// Walks block `block` from home.
    fn sweep_block(
        &self,
        worker: &mut Worker,
        walk: &Walk,
        block: u64,
        keep_records: bool,
        progress: &(dyn Fn(u64) + Sync),
    ) -> (Summary, Vec<PoseRecord>) {
        let mut summary = self.empty_summary();
        let mut records = Vec::new();
        let mut digits = vec![0; self.robot.leg_count()];
        let mut unreported = 0;
        worker.anchored = None;
        // Each slot's last status and stability; a slot is recorded only after a step
        // has solved into it, so the initial value is never read.
        let mut statuses = vec![(PoseStatus::Converged, true); self.robot.leg_count() + 2];
        for step in walk.block_moves(block) {
            let (sample, slot, (status, stable)) = match step {
                Move::Solve {
                    sample,
                    from,
                    to,
                    record,
                } => {
                    self.grid().digits(sample, &mut digits);
                    statuses[to] = self.step(worker, &digits, from, to);
                    if !record {
                        continue;
                    }
                    (sample, to, statuses[to])
                }
                Move::Record { sample, slot } => (sample, slot, statuses[slot]),
            };
            let state = &worker.slots[slot];
            self.count(&mut summary, state, status, stable);
            if keep_records {
                records.push(self.record(sample, state, status, stable));
            }
            unreported += 1;
            if unreported == 256 {
                progress(unreported);
                unreported = 0;
            }
        }
        progress(unreported);
        (summary, records)
    }

    /// Solves the sample of `digits` from the state in slot `from` into slot `to`, in one
    /// step or in smaller pieces, else along the straight line from home; when nothing
    /// reaches it on the branch, slot `to` keeps (a copy of) the start, so what lies
    /// beyond starts from the last state reached. An equilibrium that is not stable with
    /// the actuators held (one the robot would leave) is kept only if the line from home
    /// does not reach a stable one. Returns the status and whether the pose is stable.
    fn step(
        &self,
        worker: &mut Worker,
        digits: &[usize],
        from: Slot,
        to: Slot,
    ) -> (PoseStatus, bool) {
        worker.start.clone_from(&worker.slots[from]);
        let mut outcome = PoseStatus::Failed(FailureKind::Stalled);
        let mut jumped = false;
        for pieces in PIECES {
            if worker.anchored != Some(from) || pieces > 1 {
                worker.solver.set_anchor(&worker.start);
            }
            worker.anchored = None;
            outcome = self.pieces(worker, digits, pieces);
            jumped |= outcome == PoseStatus::BranchJump;
            if outcome.reached() || !jumped {
                // A step that does not converge is not cut here: the solver's own
                // continuation has already halved it down to its smallest step.
                break;
            }
        }
        let mut stable = outcome.reached() && is_stable(&mut worker.matrices, &worker.piece);
        if !stable {
            (outcome, stable) = self.retry_from_home_unless_stable(worker, digits, outcome);
            jumped |= outcome == PoseStatus::BranchJump;
        }
        if outcome.reached() {
            worker.slots[to].clone_from(&worker.piece);
            worker.anchored = Some(to);
            return (outcome, stable);
        }
        worker.start.clone_from(&worker.slots[from]);
        worker.slots[to].clone_from(&worker.start);
        match jumped {
            true => (PoseStatus::BranchJump, false),
            false => (outcome, false),
        }
    }

    /// What a step that did not reach its sample (`outcome`), or reached it at an unstable
    /// equilibrium (in `worker.piece`), ends with: the line from home's result when that
    /// reaches the sample and is stable, or when the step had not reached it at all; else
    /// the step's, back in `worker.piece` (and the solver's anchor). With its stability.
    fn retry_from_home_unless_stable(
        &self,
        worker: &mut Worker,
        digits: &[usize],
        outcome: PoseStatus,
    ) -> (PoseStatus, bool) {
        if outcome.reached() {
            worker.unstable.clone_from(&worker.piece);
        }
        let retried = self.along_line_from_home(worker, digits);
        let stable = retried.reached() && is_stable(&mut worker.matrices, &worker.piece);
        if stable || !outcome.reached() {
            return (retried, stable);
        }
        worker.piece.clone_from(&worker.unstable);
        worker.solver.set_anchor(&worker.piece);
        (outcome, false)
    }

    /// The fallback of a step that did not reach its sample, or reached it unstable: the
    /// straight line from home to it, in pieces of half a grid step of the leg that moves
    /// farthest, each checked.
    fn along_line_from_home(&self, worker: &mut Worker, digits: &[usize]) -> PoseStatus {
        worker.start.clone_from(&worker.slots[self.grid().legs + 1]);
        worker.solver.set_anchor(&worker.start);
        let steps = (digits.iter().enumerate())
            .map(|(leg, &index)| {
                let grid_step = self.actuation_m(leg, 1) - self.actuation_m(leg, 0);
                (self.actuation_m(leg, index) / grid_step).abs()
            })
            .fold(0.0, f64::max);
        let pieces = (2.0 * steps).ceil().max(1.0) as u32;
        match self.pieces(worker, digits, pieces) {
            PoseStatus::Converged | PoseStatus::Subdivided { .. } => {
                PoseStatus::FromHome { pieces }
            }
            other => other,
        }
    }

    /// One try at a step in `pieces` equal pieces of the actuation change from
    /// `worker.start` to `digits`; the end state in `worker.piece`.
    fn pieces(&self, worker: &mut Worker, digits: &[usize], pieces: u32) -> PoseStatus {
        worker.piece.clone_from(&worker.start);
        for k in 1..=pieces {
            worker.before.clone_from(&worker.piece);
            let t = f64::from(k) / f64::from(pieces);
            for (leg, (state, &index)) in worker.piece.legs.iter_mut().zip(digits).enumerate() {
                let from = worker.start.legs[leg].q_m;
                let to = self.actuation_m(leg, index);
                state.q_m = if k == pieces {
                    to
                } else {
                    from + t * (to - from)
                };
            }
            if let Err(error) = worker.solver.solve(&mut worker.piece) {
                return PoseStatus::Failed(error.kind);
            }
            if !worker.bounds.allow(&worker.before, &worker.piece) {
                return PoseStatus::BranchJump;
            }
        }
        match pieces {
            1 => PoseStatus::Converged,
            _ => PoseStatus::Subdivided { pieces },
        }
    }

    /// Adds one sample to the summary without allocating.
    fn count(&self, summary: &mut Summary, state: &RobotState, status: PoseStatus, stable: bool) {
        if !status.reached() {
            summary.add_failure(status.name());
            return;
        }
        let max_strain = (0..self.robot.leg_count())
            .map(|i| self.robot.leg_strain(i, &state.legs[i], None))
            .fold(0.0, f64::max);
        let taus = state.legs.iter().map(|leg| leg.tau_n);
        let position = state.pose.translation.vector;
        let subdivided = !matches!(status, PoseStatus::Converged);
        summary.add_converged(&position, max_strain, taus, subdivided);
        summary.unstable += u64::from(!stable);
    }

    /// The record of sample `sample`, reached (`state` its solution) or not.
    fn record(
        &self,
        sample: u64,
        state: &RobotState,
        status: PoseStatus,
        stable: bool,
    ) -> PoseRecord {
        let mut digits = vec![0; self.robot.leg_count()];
        self.grid().digits(sample, &mut digits);
        let q_m = (digits.iter().enumerate())
            .map(|(leg, &index)| self.actuation_m(leg, index))
            .collect();
        if !status.reached() {
            return PoseRecord {
                sample,
                q_m,
                status,
                position_m: Vector3::repeat(f64::NAN),
                rotation_vector_rad: Vector3::repeat(f64::NAN),
                strain: Vec::new(),
                tau_n: Vec::new(),
                stable: false,
            };
        }
        PoseRecord {
            sample,
            q_m,
            status,
            position_m: state.pose.translation.vector,
            rotation_vector_rad: state.pose.rotation.scaled_axis(),
            strain: self.robot.strains(state),
            tau_n: state.legs.iter().map(|leg| leg.tau_n).collect(),
            stable,
        }
    }
}

/// Whether the solved `state` is a stable equilibrium with the actuators held (its
/// compliance positive definite); a compliance that cannot be computed counts as not.
fn is_stable(matrices: &mut MatrixWorkspace, state: &RobotState) -> bool {
    matrices.stability_margin(state).is_finite()
}
