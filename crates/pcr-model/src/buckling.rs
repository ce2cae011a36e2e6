//! Stability under load: quasi-static load stepping with continuation (seed Sec. 3.7.4,
//! Fig. 3.9).
//!
//! The seed finds a buckling load by increasing a tip load in steps and solving the
//! forward problem (`F_qw`, the actuators held) at each, warm from the previous step, until
//! the solution jumps (a sudden large centroid displacement) or stops converging. Both
//! are kept here and reported as what they are: each step is one direct Newton solve from
//! the previous step's solution (no anchor, no cold restart that could land on another
//! branch and hide the event), and a jump is a step whose centroid moves more than
//! [`JUMP_FACTOR`] times what the previous step's compliance predicts.
//!
//! Newton failing is not where stability is lost, though: a symmetric structure keeps a
//! straight (unstable) solution past its critical load, and Newton happily follows it. So
//! every step also computes the structure's stiffness with the actuators held, and the
//! load at which its smallest eigenvalue crosses zero is found by bisection between the
//! last stable and the first unstable step ([`LoadPath::stability_lost_n`]). Where the
//! branch simply ends (a fold: the structure snaps through, the seed's configurations 4
//! and 5) the stiffness falls to zero at the last load that solves, which the stepper
//! closes in on by bisection; the fold is recognised by how the stiffness falls
//! (`ends_at_a_fold`) and is where stability is lost. That
//! eigenvalue is the smallest of `K = C'^-1`, `C'` the symmetric part of the base-frame
//! compliance with rotations scaled by the robot's nominal length (so that all of `K` is in
//! N/m and a pure rotation mode counts like a translation of the platform's size); its sign
//! does not depend on that scale.

use nalgebra::{Matrix6, Vector3, Vector6};

use crate::matrices::MatrixWorkspace;
use crate::robot::{Robot, RobotState};
use crate::solver::{Formulation, Solver, SolverOptions};

/// A step whose centroid moves this many times further than the previous step's
/// compliance predicts has jumped to another equilibrium branch.
pub const JUMP_FACTOR: f64 = 10.0;

/// Displacements below this (m) are never called a jump (solver tolerance level).
const JUMP_FLOOR_M: f64 = 1e-6;

/// How to step the load.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadStepping {
    /// The wrench per unit load `[F; M]`, global frame, at the end-effector centroid (N and
    /// N*m per N of load): `(0, 0, -1, 0, 0, 0)` pushes down through the centroid.
    pub direction: Vector6<f64>,
    /// The largest load, N.
    pub max_load_n: f64,
    /// The load increment, N.
    pub step_n: f64,
    /// Bisect the stability loss down to this bracket, N.
    pub refine_n: f64,
}

/// One solved step of the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadPoint {
    /// The load, N.
    pub load_n: f64,
    /// The end-effector centroid, base frame, m.
    pub centroid_m: Vector3<f64>,
    /// The smallest eigenvalue of the stiffness with the actuators held, N/m (negative:
    /// unstable; `-inf` when the compliance cannot be computed).
    pub min_stiffness_n_per_m: f64,
    /// Newton iterations of this step.
    pub iterations: usize,
}

/// Why the path ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PathEnd {
    /// Every step up to the largest load solved on one branch.
    MaxLoad,
    /// The forward solve did not converge at this load, bisected down to
    /// [`LoadStepping::refine_n`] from the last step that did (the last point is the
    /// last load that solved).
    NotConverged {
        /// The smallest load found not to solve, N.
        load_n: f64,
    },
    /// The solution jumped to another branch at this load (the last point is the jump).
    BranchJump {
        /// The load of the jump, N.
        load_n: f64,
        /// How far the centroid moved in that step, m.
        jump_m: f64,
    },
}

/// The load path and what ended it.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadPath {
    /// The solved steps, the unloaded start first.
    pub points: Vec<LoadPoint>,
    /// Why the path ended.
    pub end: PathEnd,
    /// The load at which the smallest stiffness eigenvalue crossed zero (bisected to
    /// [`LoadStepping::refine_n`]), N; `None` if it stayed positive on the path.
    pub stability_lost_n: Option<f64>,
}

/// Most halvings of a bracket: a refinement below the loads' floating-point resolution
/// stops there instead of looping.
const MAX_BISECTIONS: usize = 64;

/// Most steps a path may take (a step so small that the path would never end is refused).
pub const MAX_STEPS: f64 = 1e6;

/// Why a [`LoadStepping`] cannot be stepped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SteppingError {
    /// The direction is not finite and non-zero.
    #[error("the load direction must be finite and non-zero")]
    Direction,
    /// The largest load, the step or the refinement is not a positive finite number, or
    /// the path would take more than [`MAX_STEPS`] steps.
    #[error("the load, its step and its refinement must be positive and finite, at most {MAX_STEPS} steps")]
    Steps,
}

impl LoadStepping {
    /// Checks that the path is finite: a finite non-zero direction, a positive finite
    /// largest load, step and refinement, and at most [`MAX_STEPS`] steps.
    pub fn validate(&self) -> Result<(), SteppingError> {
        let d = self.direction;
        if !d.iter().all(|v| v.is_finite()) || d.norm() == 0.0 {
            return Err(SteppingError::Direction);
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let steps = self.max_load_n / self.step_n;
        match positive(self.max_load_n)
            && positive(self.step_n)
            && positive(self.refine_n)
            && steps <= MAX_STEPS
        {
            true => Ok(()),
            false => Err(SteppingError::Steps),
        }
    }
}

/// Steps the load on `robot` from the solved forward state `start` (its actuation held)
/// along `stepping`; refuses a stepping that would not end ([`LoadStepping::validate`]).
pub fn step_load(
    robot: &Robot,
    start: &RobotState,
    stepping: &LoadStepping,
) -> Result<LoadPath, SteppingError> {
    stepping.validate()?;
    let mut stepper = Stepper {
        solver: Solver::new(
            robot.clone(),
            Formulation::ForwardQW,
            SolverOptions::default(),
        ),
        matrices: MatrixWorkspace::new(robot.clone()),
        length_m: robot.params().nominal_length_m,
        direction: stepping.direction,
    };
    let mut state = start.clone();
    state.wrench = Vector6::zeros();
    let mut points = vec![stepper.point(&state, 0.0, 0)];
    let mut compliance = stepper.compliance(&state);
    let mut end = PathEnd::MaxLoad;
    let mut stability_lost_n = None;
    let steps = (stepping.max_load_n / stepping.step_n).ceil() as usize;
    for k in 1..=steps {
        let load_n = (k as f64 * stepping.step_n).min(stepping.max_load_n);
        let previous = points[points.len() - 1];
        let mut next = state.clone();
        next.wrench = stepping.direction * load_n;
        let Ok(stats) = stepper.solver.solve(&mut next) else {
            // Close in on the last load that solves, warm from the last solved state, so
            // the report says where the branch ends rather than where the step landed.
            let (last, failed_n) = stepper.last_solved(&state, previous.load_n, load_n, stepping);
            if let Some(point) = last {
                if stability_lost_n.is_none() && point.min_stiffness_n_per_m <= 0.0 {
                    let crossing = stepper.bisect(&state, previous.load_n, point.load_n, stepping);
                    stability_lost_n = Some(crossing);
                }
                points.push(point);
            }
            if stability_lost_n.is_none() && ends_at_a_fold(&points, failed_n) {
                stability_lost_n = Some(failed_n);
            }
            end = PathEnd::NotConverged { load_n: failed_n };
            break;
        };
        let point = stepper.point(&next, load_n, stats.iterations);
        if stability_lost_n.is_none() && point.min_stiffness_n_per_m <= 0.0 {
            stability_lost_n = Some(stepper.bisect(&state, previous.load_n, load_n, stepping));
        }
        let moved = point.centroid_m - previous.centroid_m;
        let predicted = compliance.map(|c| {
            (c * stepping.direction * (load_n - previous.load_n))
                .fixed_rows::<3>(0)
                .into_owned()
        });
        points.push(point);
        if let Some(predicted) = predicted {
            let jump_m = moved.norm();
            if jump_m > JUMP_FLOOR_M && jump_m > JUMP_FACTOR * predicted.norm() {
                end = PathEnd::BranchJump { load_n, jump_m };
                break;
            }
        }
        compliance = stepper.compliance(&next);
        state = next;
    }
    Ok(LoadPath {
        points,
        end,
        stability_lost_n,
    })
}

/// Whether the branch ends at a limit point (a fold, where the structure snaps through):
/// near a fold the smallest stiffness goes as the square root of the load left,
/// `k^2 = a (P_f - P)`, so the last two solved points predict the fold load; it is the
/// fold when that prediction lands on the first load that failed (within ten times the
/// last bisection bracket, or 2 % of the last step).
fn ends_at_a_fold(points: &[LoadPoint], failed_n: f64) -> bool {
    let [.., a, b] = points else {
        return false;
    };
    let (ka, kb) = (a.min_stiffness_n_per_m, b.min_stiffness_n_per_m);
    if !(kb > 0.0 && ka > kb) {
        return false;
    }
    let fold_n = b.load_n + kb * kb * (b.load_n - a.load_n) / (ka * ka - kb * kb);
    let tolerance = (10.0 * (failed_n - b.load_n)).max(0.02 * (b.load_n - a.load_n));
    (fold_n - failed_n).abs() <= tolerance
}

struct Stepper {
    solver: Solver,
    matrices: MatrixWorkspace,
    length_m: f64,
    direction: Vector6<f64>,
}

impl Stepper {
    fn point(&mut self, state: &RobotState, load_n: f64, iterations: usize) -> LoadPoint {
        LoadPoint {
            load_n,
            centroid_m: state.pose.translation.vector,
            min_stiffness_n_per_m: self.min_stiffness(state),
            iterations,
        }
    }

    /// The base-frame compliance (twist `[dp; dtheta]` per global wrench) at `state`.
    fn compliance(&mut self, state: &RobotState) -> Option<Matrix6<f64>> {
        let body = self.matrices.compliance(state)?;
        let r = state.pose.rotation.to_rotation_matrix().into_inner();
        let mut global = body;
        for block in [0, 3] {
            let rows = r * body.fixed_view::<3, 6>(block, 0);
            global.fixed_view_mut::<3, 6>(block, 0).copy_from(&rows);
        }
        Some(global)
    }

    fn min_stiffness(&mut self, state: &RobotState) -> f64 {
        let Some(c) = self.compliance(state) else {
            return f64::NEG_INFINITY;
        };
        let mut scale = Vector6::repeat(1.0);
        scale.fixed_rows_mut::<3>(3).fill(self.length_m);
        let scaled = Matrix6::from_diagonal(&scale) * c * Matrix6::from_diagonal(&scale);
        let symmetric = (scaled + scaled.transpose()) * 0.5;
        match symmetric.try_inverse() {
            Some(k) => k.symmetric_eigenvalues().min(),
            None => 0.0,
        }
    }

    /// Bisects `(solved_n, failed_n]` down to [`LoadStepping::refine_n`], each trial warm
    /// from the last one that solved: the last solved point beyond `solved_n` (if any) and
    /// the smallest load found not to solve.
    fn last_solved(
        &mut self,
        solved: &RobotState,
        mut solved_n: f64,
        mut failed_n: f64,
        stepping: &LoadStepping,
    ) -> (Option<LoadPoint>, f64) {
        let mut from = solved.clone();
        let mut last = None;
        for _ in 0..MAX_BISECTIONS {
            if failed_n - solved_n <= stepping.refine_n {
                break;
            }
            let mid = 0.5 * (solved_n + failed_n);
            let mut trial = from.clone();
            trial.wrench = self.direction * mid;
            match self.solver.solve(&mut trial) {
                Ok(stats) => {
                    last = Some(self.point(&trial, mid, stats.iterations));
                    solved_n = mid;
                    from = trial;
                }
                Err(_) => failed_n = mid,
            }
        }
        (last, failed_n)
    }

    /// The load in `(stable_n, unstable_n]` at which the smallest stiffness crosses zero,
    /// each trial solved warm from the last stable state.
    fn bisect(
        &mut self,
        stable: &RobotState,
        mut stable_n: f64,
        mut unstable_n: f64,
        stepping: &LoadStepping,
    ) -> f64 {
        let mut from = stable.clone();
        for _ in 0..MAX_BISECTIONS {
            if unstable_n - stable_n <= stepping.refine_n {
                break;
            }
            let mid = 0.5 * (stable_n + unstable_n);
            let mut trial = from.clone();
            trial.wrench = self.direction * mid;
            let stable_there =
                self.solver.solve(&mut trial).is_ok() && self.min_stiffness(&trial) > 0.0;
            if stable_there {
                stable_n = mid;
                from = trial;
            } else {
                unstable_n = mid;
            }
        }
        0.5 * (stable_n + unstable_n)
    }
}
