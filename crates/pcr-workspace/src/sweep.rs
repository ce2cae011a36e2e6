//! The sweep itself: blocks of the serpentine order solved on rayon workers, each sample
//! warm-started from the previous one, cold (the model's homotopy) at a block's start and
//! where the warm start fails.

use nalgebra::{Vector3, Vector6};
use pcr_model::scenario::benchmark_options;
use pcr_model::{FailureKind, Formulation, Robot, RobotState, Solver, SolverOptions};
use rayon::prelude::*;

use crate::order::{Grid, Shard};
use crate::summary::{failure_name, Summary};

/// Samples per block when not chosen otherwise: 64 blocks (64 cold solves) in the 8^6
/// sweep, enough to keep two to a few dozen workers busy.
pub const DEFAULT_BLOCK_LEN: u64 = 4096;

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
    /// Samples per block (each block starts cold).
    pub block_len: u64,
}

/// How one sample's solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseStatus {
    /// Converged from the previous sample's solution.
    Warm,
    /// Converged by a cold solve (a block's first sample, or after a failed warm start).
    Cold,
    /// Did not converge, even cold.
    Failed(FailureKind),
}

impl PoseStatus {
    /// The status as written in the per-pose CSV.
    pub fn name(self) -> &'static str {
        match self {
            PoseStatus::Warm => "converged",
            PoseStatus::Cold => "converged_cold",
            PoseStatus::Failed(kind) => failure_name(kind),
        }
    }
}

/// One solved sample, kept when the caller asks for them (e.g. for the per-pose CSV).
#[derive(Debug, Clone, PartialEq)]
pub struct PoseRecord {
    /// Index of the sample in the serpentine order.
    pub sample: u64,
    /// Actuation of each leg, m.
    pub q_m: Vec<f64>,
    /// How the solve ended.
    pub status: PoseStatus,
    /// End-effector position, m (NaN when not converged).
    pub position_m: Vector3<f64>,
    /// End-effector orientation as a rotation vector, rad (NaN when not converged).
    pub rotation_vector_rad: Vector3<f64>,
    /// Maximum bending strain of each leg (empty when not converged).
    pub strain: Vec<f64>,
    /// Actuator force of each leg, N (empty when not converged).
    pub tau_n: Vec<f64>,
}

impl PoseRecord {
    /// Largest leg strain (NaN when not converged).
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
    /// Blocks swept, a range of `0..SweepSpec::blocks()`.
    pub blocks: std::ops::Range<u64>,
    /// The mergeable summary.
    pub summary: Summary,
    /// Every sample in order, if asked for.
    pub records: Vec<PoseRecord>,
}

/// A worker's solver and reusable buffers.
struct Worker {
    solver: Solver,
    digits: Vec<usize>,
}

impl SweepSpec {
    /// A sweep of `robot` at `per_leg` positions per leg, unloaded, at the published
    /// benchmark's tolerances (tip position 1 um, force balance 1e-6 N), with a voxel edge
    /// of 1/40 of the nominal length (1.05 mm on gripper-pcr) and
    /// [`DEFAULT_BLOCK_LEN`]-sample blocks.
    pub fn new(name: impl Into<String>, robot: Robot, per_leg: usize) -> Self {
        let voxel_edge_m = robot.params().nominal_length_m / 40.0;
        SweepSpec {
            name: name.into(),
            robot,
            per_leg,
            wrench: Vector6::zeros(),
            options: benchmark_options(),
            voxel_edge_m,
            block_len: DEFAULT_BLOCK_LEN,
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

    /// Number of blocks of the order (the last one may be short).
    pub fn blocks(&self) -> u64 {
        self.samples().unwrap_or(0).div_ceil(self.block_len.max(1))
    }

    /// Actuation of leg `leg` at grid position `index`: equally spaced over the stroke,
    /// both ends included, m.
    pub fn actuation_m(&self, leg: usize, index: usize) -> f64 {
        let stroke = self.robot.params().legs[leg].stroke;
        let t = index as f64 / (self.per_leg - 1) as f64;
        stroke.min_m + t * (stroke.max_m - stroke.min_m)
    }

    /// Sweeps the blocks of `shard` in parallel; `progress` is called with the number of
    /// samples finished since its last call. Keeps every sample's record if
    /// `keep_records`. Needs `per_leg >= 2` and a grid that fits in a `u64` (the caller
    /// checks: this panics otherwise, a programming error).
    pub fn run(
        &self,
        shard: Shard,
        keep_records: bool,
        progress: &(dyn Fn(u64) + Sync),
    ) -> SweepOutput {
        assert!(
            self.per_leg >= 2 && self.samples().is_some(),
            "invalid grid"
        );
        let blocks = shard.blocks(self.blocks());
        let parts: Vec<(Summary, Vec<PoseRecord>)> = blocks
            .clone()
            .into_par_iter()
            .map_init(
                || self.worker(),
                |worker, block| self.sweep_block(worker, block, keep_records, progress),
            )
            .collect();
        let mut summary = self.empty_summary();
        let mut records = Vec::new();
        for (part, part_records) in parts {
            summary.merge(&part);
            records.extend(part_records);
        }
        SweepOutput {
            shard,
            blocks,
            summary,
            records,
        }
    }

    /// An empty summary at this sweep's voxel edge.
    pub fn empty_summary(&self) -> Summary {
        Summary::new(self.voxel_edge_m / 2.0, self.robot.leg_count())
    }

    fn worker(&self) -> Worker {
        Worker {
            solver: Solver::new(self.robot.clone(), Formulation::ForwardQW, self.options),
            digits: vec![0; self.robot.leg_count()],
        }
    }

    /// Solves block `block` from a cold start along the order.
    fn sweep_block(
        &self,
        worker: &mut Worker,
        block: u64,
        keep_records: bool,
        progress: &(dyn Fn(u64) + Sync),
    ) -> (Summary, Vec<PoseRecord>) {
        let total = self.samples().unwrap_or(0);
        let start = block * self.block_len;
        let end = (start + self.block_len).min(total);
        let mut summary = self.empty_summary();
        let mut records = Vec::new();
        let robot = &self.robot;
        let mut state = robot.straight_guess(robot.reference_pose(), &vec![0.0; robot.leg_count()]);
        state.wrench = self.wrench;
        let mut solved_once = false;
        let mut reported = start;
        for k in start..end {
            self.grid().digits(k, &mut worker.digits);
            for (leg, (state_leg, &index)) in state.legs.iter_mut().zip(&worker.digits).enumerate()
            {
                state_leg.q_m = self.actuation_m(leg, index);
            }
            let status = if solved_once {
                match worker.solver.solve(&mut state) {
                    Ok(_) => PoseStatus::Warm,
                    Err(_) => solve_cold(&mut worker.solver, &mut state),
                }
            } else {
                solve_cold(&mut worker.solver, &mut state)
            };
            solved_once |= !matches!(status, PoseStatus::Failed(_));
            self.count(&mut summary, &state, status);
            if keep_records {
                records.push(self.record(k, &state, status));
            }
            if k + 1 - reported >= 256 || k + 1 == end {
                progress(k + 1 - reported);
                reported = k + 1;
            }
        }
        (summary, records)
    }

    /// Adds one sample to the summary without allocating.
    fn count(&self, summary: &mut Summary, state: &RobotState, status: PoseStatus) {
        if let PoseStatus::Failed(kind) = status {
            summary.add_failure(kind);
            return;
        }
        let max_strain = (0..self.robot.leg_count())
            .map(|i| self.robot.leg_strain(i, &state.legs[i], None))
            .fold(0.0, f64::max);
        let taus = state.legs.iter().map(|leg| leg.tau_n);
        let position = state.pose.translation.vector;
        summary.add_converged(&position, max_strain, taus, status == PoseStatus::Cold);
    }

    fn record(&self, sample: u64, state: &RobotState, status: PoseStatus) -> PoseRecord {
        let q_m = state.legs.iter().map(|leg| leg.q_m).collect();
        if let PoseStatus::Failed(_) = status {
            return PoseRecord {
                sample,
                q_m,
                status,
                position_m: Vector3::repeat(f64::NAN),
                rotation_vector_rad: Vector3::repeat(f64::NAN),
                strain: Vec::new(),
                tau_n: Vec::new(),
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
        }
    }
}

/// A cold solve for the knowns in `state`; on success `state` holds the solution.
fn solve_cold(solver: &mut Solver, state: &mut RobotState) -> PoseStatus {
    match solver.solve_cold(state) {
        Ok((solved, _)) => {
            *state = solved;
            PoseStatus::Cold
        }
        Err(error) => PoseStatus::Failed(error.kind),
    }
}
