//! The forward problems started far from their solution, solved through the inverse one.
//!
//! The gripper PCR's platform twists softly (its compliance about z is fifty times that
//! about x): 0.1 mm on three legs turns it 10 deg (seed Sec. 3.8.4). In the forward
//! problem `F_qw` (legs given, pose unknown) that soft mode makes Newton's basin small: from
//! a state 0.2-2 mm off, such as the inverse solution `F_gw` of a nearby pose, the full
//! step overshoots along the twist even with the exact Jacobian, and the solve stops at its
//! iteration cap. The inverse problem (pose given, legs unknown) has no such mode: it
//! converges from millimetres away.
//!
//! So [`ThroughInverse`] solves a forward problem as an outer Newton iteration over the
//! pose (and, for `F_qtau`, the wrench), each iterate an inverse solve `F_gw`:
//!
//! - the inverse solve at the iterate gives its legs `q` and their forces `tau`;
//! - the residual is the given legs (and forces) less those;
//! - the kinetostatic matrices there (eq. 4.1, [`crate::MatrixWorkspace`]) turn it into
//!   the step: `dx = J dq` for `F_qw`; for `F_qtau`, `dw = W^-1 (dtau - K dq)` and
//!   `dx = J dq + C dw`, after the legs alone have been matched with the wrench held
//!   (from legs far off, the joint step is dominated by a large, wrong wrench);
//! - a step is at most [`MAX_STEP_M`] and [`MAX_STEP_RAD`] (a trust region in the pose),
//!   and halved while the inverse solve fails there or the residual grows.
//!
//! The iteration converges quadratically once close (measured on the gripper from 0.8 mm
//! off: leg errors 1.4e-4, 2.3e-5, 2.7e-9 m); within [`POLISH_Q_M`] of the legs the
//! formulation's own solver takes over, so the answer meets its tolerances exactly. The
//! matrices allocate, so this is the start of a forward solve, not the solver's hot loop.

use nalgebra::{DVector, Isometry3, Vector6};

use crate::matrices::{KinetostaticMatrices, MatrixWorkspace};
use crate::robot::{retract_pose, Quantity, Robot, RobotState};
use crate::solver::{FailureKind, Formulation, SolveError, SolveStats, Solver, SolverOptions};

/// Largest translation of one outer step, m.
pub const MAX_STEP_M: f64 = 0.5e-3;

/// Largest rotation of one outer step, rad (about 3 deg).
pub const MAX_STEP_RAD: f64 = 0.05;

/// Leg error under which the formulation's own solver finishes, m: well inside its basin
/// (from a solution, a 10 um leg step converges in 5 iterations).
pub const POLISH_Q_M: f64 = 1e-7;

/// Leg force error under which the formulation's own solver finishes, N.
pub const POLISH_TAU_N: f64 = 1e-5;

/// At most this many outer steps.
const MAX_OUTER: usize = 40;

/// At most this many halvings of one outer step.
const MAX_HALVINGS: usize = 8;

/// How a solve through the inverse went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ThroughInverseStats {
    /// Outer steps taken.
    pub outer_steps: usize,
    /// Newton iterations of the inverse solves.
    pub inverse_iterations: usize,
    /// Newton iterations of the formulation's own solver at the end.
    pub polish_iterations: usize,
}

/// What is given of a forward problem.
#[derive(Debug, Clone, Copy)]
enum Knowns<'a> {
    /// `F_qw`: the legs (the wrench is the state's).
    Legs(&'a [f64]),
    /// `F_qtau`: the legs and their forces.
    LegsAndForces(&'a [f64], &'a [f64]),
}

/// Workspaces for forward problems (`F_qw`, `F_qtau`) solved through inverse solves.
#[derive(Debug, Clone)]
pub struct ThroughInverse {
    inverse: Solver,
    forward: Solver,
    sensing: Solver,
    matrices: MatrixWorkspace,
}

impl ThroughInverse {
    /// Workspaces for `robot` with `options` (the inverse solves' and the final solve's).
    pub fn new(robot: Robot, options: SolverOptions) -> Self {
        let solver = |formulation| {
            let mut solver = Solver::new(robot.clone(), formulation, options);
            solver.set_predictor(false);
            solver
        };
        Self {
            inverse: solver(Formulation::InverseGW),
            forward: solver(Formulation::ForwardQW),
            sensing: solver(Formulation::SensingQTau),
            matrices: MatrixWorkspace::new(robot),
        }
    }

    /// `F_qw` with the legs at `q_m` and the tip wrench `state.wrench`, from `state`: a
    /// solution of any formulation (its pose is the first iterate). On success `state` is
    /// the forward solution; on failure it is unchanged.
    pub fn solve_forward(
        &mut self,
        state: &mut RobotState,
        q_m: &[f64],
    ) -> Result<ThroughInverseStats, SolveError> {
        self.solve(state, Knowns::Legs(q_m))
    }

    /// `F_qtau` with the legs at `q_m` carrying `tau_n`, from `state` (a solution of any
    /// formulation: its pose and wrench are the first iterate). On success `state` is the
    /// sensing solution; on failure it is unchanged.
    pub fn solve_sensing(
        &mut self,
        state: &mut RobotState,
        q_m: &[f64],
        tau_n: &[f64],
    ) -> Result<ThroughInverseStats, SolveError> {
        self.solve(state, Knowns::LegsAndForces(q_m, tau_n))
    }

    fn solve(
        &mut self,
        state: &mut RobotState,
        knowns: Knowns,
    ) -> Result<ThroughInverseStats, SolveError> {
        let legs = state.legs.len();
        let given = match knowns {
            Knowns::Legs(q) => q.len() == legs,
            Knowns::LegsAndForces(q, tau) => q.len() == legs && tau.len() == legs,
        };
        if !given || legs != self.inverse.robot().leg_count() {
            return Err(failure(FailureKind::InvalidInput, 0));
        }
        let mut stats = ThroughInverseStats::default();
        let mut current = state.clone();
        self.inverse.reset();
        let (pose, wrench) = (current.pose, current.wrench);
        stats.inverse_iterations += self.inverse_at(&mut current, pose, wrench)?;
        // The legs first, the wrench held: the step to given forces from legs far off is
        // as nonlinear as the legs' own (the soft twist) and much larger in the wrench.
        if let Knowns::LegsAndForces(q, _) = knowns {
            self.iterate(&mut current, Knowns::Legs(q), &mut stats)?;
        }
        self.iterate(&mut current, knowns, &mut stats)?;
        stats.polish_iterations = self.polish(&mut current, knowns)?;
        *state = current;
        Ok(stats)
    }

    /// Outer Newton steps from `current` (an inverse solution, which it holds after)
    /// until its error against `knowns` is within the polish's reach.
    fn iterate(
        &mut self,
        current: &mut RobotState,
        knowns: Knowns,
        stats: &mut ThroughInverseStats,
    ) -> Result<(), SolveError> {
        let mut error = residual(current, knowns);
        while !within_polish(&error, knowns) {
            if stats.outer_steps == MAX_OUTER {
                return Err(failure(
                    FailureKind::MaxIterations,
                    stats.inverse_iterations,
                ));
            }
            stats.outer_steps += 1;
            let m = self
                .matrices
                .compute(current)
                .ok_or_else(|| failure(FailureKind::Singular, stats.inverse_iterations))?;
            let (dx, dw) = newton_step(&m, &error, knowns)
                .ok_or_else(|| failure(FailureKind::Singular, stats.inverse_iterations))?;
            let (next, next_error, iterations) = self.take_step(current, &error, dx, dw, knowns)?;
            stats.inverse_iterations += iterations;
            (*current, error) = (next, next_error);
        }
        Ok(())
    }

    /// The inverse solve with the platform at `pose` under `wrench`, from `state` (which
    /// holds the solution after): its Newton iterations.
    fn inverse_at(
        &mut self,
        state: &mut RobotState,
        pose: Isometry3<f64>,
        wrench: Vector6<f64>,
    ) -> Result<usize, SolveError> {
        let mut trial = state.clone();
        trial.pose = pose;
        trial.wrench = wrench;
        let stats = self.inverse.solve(&mut trial)?;
        *state = trial;
        Ok(stats.iterations)
    }

    /// One outer step `(dx, dw)` from `current`, scaled into the trust region and halved
    /// while the inverse solve fails there or the error grows: the new iterate, its error
    /// and the inverse iterations spent.
    fn take_step(
        &mut self,
        current: &RobotState,
        error: &DVector<f64>,
        dx: Vector6<f64>,
        dw: Vector6<f64>,
        knowns: Knowns,
    ) -> Result<(RobotState, DVector<f64>, usize), SolveError> {
        let translation = dx.fixed_rows::<3>(0).norm() / MAX_STEP_M;
        let rotation = dx.fixed_rows::<3>(3).norm() / MAX_STEP_RAD;
        let mut scale = 1.0 / translation.max(rotation).max(1.0);
        let mut spent = 0;
        for _ in 0..=MAX_HALVINGS {
            let mut next = current.clone();
            let pose = retract_pose(&current.pose, &(dx * scale));
            let wrench = current.wrench + dw * scale;
            match self.inverse_at(&mut next, pose, wrench) {
                Ok(iterations) => {
                    spent += iterations;
                    let next_error = residual(&next, knowns);
                    if self.merit(&next_error) < self.merit(error) {
                        return Ok((next, next_error, spent));
                    }
                }
                Err(e) => spent += e.stats.iterations,
            }
            scale /= 2.0;
        }
        Err(failure(FailureKind::MaxIterations, spent))
    }

    /// The size of an error, legs and forces each in the robot's own scale (its length,
    /// `EI/L^2`), so that neither unit decides which step is better.
    fn merit(&self, error: &DVector<f64>) -> f64 {
        let robot = self.inverse.robot();
        let legs = robot.leg_count();
        let length = robot.characteristic(Quantity::Position);
        let force = robot.characteristic(Quantity::Force);
        error
            .iter()
            .enumerate()
            .map(|(i, e)| (e / if i < legs { length } else { force }).powi(2))
            .sum()
    }

    /// The formulation's own solve from `state`, with the knowns set: its iterations.
    fn polish(&mut self, state: &mut RobotState, knowns: Knowns) -> Result<usize, SolveError> {
        let mut trial = state.clone();
        let solver = match knowns {
            Knowns::Legs(q) => {
                for (leg, q) in trial.legs.iter_mut().zip(q) {
                    leg.q_m = *q;
                }
                &mut self.forward
            }
            Knowns::LegsAndForces(q, tau) => {
                for ((leg, q), tau) in trial.legs.iter_mut().zip(q).zip(tau) {
                    (leg.q_m, leg.tau_n) = (*q, *tau);
                }
                &mut self.sensing
            }
        };
        solver.reset();
        let stats = solver.solve(&mut trial)?;
        *state = trial;
        Ok(stats.iterations)
    }
}

/// The given legs (then forces) less the iterate's.
fn residual(state: &RobotState, knowns: Knowns) -> DVector<f64> {
    let q = |given: &[f64]| {
        given
            .iter()
            .zip(&state.legs)
            .map(|(g, leg)| g - leg.q_m)
            .collect::<Vec<_>>()
    };
    match knowns {
        Knowns::Legs(given) => DVector::from_vec(q(given)),
        Knowns::LegsAndForces(given, tau) => {
            let mut r = q(given);
            r.extend(tau.iter().zip(&state.legs).map(|(t, leg)| t - leg.tau_n));
            DVector::from_vec(r)
        }
    }
}

/// The error is small enough for the formulation's own solver.
fn within_polish(error: &DVector<f64>, knowns: Knowns) -> bool {
    let legs = match knowns {
        Knowns::Legs(q) | Knowns::LegsAndForces(q, _) => q.len(),
    };
    let q_ok = error.rows(0, legs).amax() <= POLISH_Q_M;
    let tau_ok = error.len() == legs || error.rows(legs, legs).amax() <= POLISH_TAU_N;
    q_ok && tau_ok
}

/// The Newton step `(dx, dw)` for `error` by the matrices `m` (eq. 4.1): the body twist of
/// the pose and the change of the wrench; None when `W` cannot be solved.
fn newton_step(
    m: &KinetostaticMatrices,
    error: &DVector<f64>,
    knowns: Knowns,
) -> Option<(Vector6<f64>, Vector6<f64>)> {
    let legs = m.jacobian.ncols();
    let dq = error.rows(0, legs).into_owned();
    let dw = match knowns {
        Knowns::Legs(_) => Vector6::zeros(),
        Knowns::LegsAndForces(..) => {
            let dtau = error.rows(legs, legs) - &m.input_stiffness * &dq;
            // Least squares: W is n x 6 (square for six legs).
            let dw = m
                .wrench_reflectivity
                .clone()
                .svd(true, true)
                .solve(&dtau, 1e-12)
                .ok()?;
            Vector6::from_iterator(dw.iter().copied())
        }
    };
    let dx = &m.jacobian * &dq + m.compliance * dw;
    Some((Vector6::from_iterator(dx.iter().copied()), dw))
}

/// A failure of `kind` after `iterations` inverse iterations.
fn failure(kind: FailureKind, iterations: usize) -> SolveError {
    SolveError {
        kind,
        stats: SolveStats {
            iterations,
            residual_norm: f64::INFINITY,
            residual: Default::default(),
            jacobian_builds: 0,
        },
    }
}
