//! The problem formulations of Table 3.3 and one Newton-Broyden solver for all of them.
//!
//! A [`Solver`] owns every buffer it needs (created once in [`Solver::new`]); solving
//! allocates nothing. The unknowns are read from, and written back to, a [`RobotState`]:
//! the known variables are whatever the state holds, the unknowns start from it (warm start).
//!
//! Method: residual rows are weighted by `1 / tolerance` of their physical kind and unknowns
//! scaled by their characteristic magnitude, so the step is computed in dimensionless
//! variables and "converged" means every row is within its own tolerance (m, rad, N, N*m).
//! The Jacobian has the per-rod block structure (each rod integrated once with its tangents,
//! see [`crate::residual::jacobian`]); its (pseudo-)inverse is kept between solves and
//! refined by Broyden updates (square systems), and rebuilt when a step fails to bring the
//! iterate closer to the solution fast enough. Where every rod has as many unknowns as
//! distal rows (`F_qw`, `F_tauw`, `F_gq`, `F_gtau`) the Jacobian is an arrowhead and is
//! inverted through the Schur complement of its shared unknowns (see [`crate::arrowhead`]),
//! a dense LU otherwise or when a block is singular. A warm start is first moved by a predictor
//! along the path of the known inputs (Lagrange polynomial, up to cubic, through the last
//! solutions; each solution is refined by one more unverified step for this history, so the
//! predictor extrapolates solutions, not their convergence noise). Newton directions of
//! square systems use rod tangents on a coarser grid, the model's when those do not halve
//! the distance to the solution; the residual always uses the model's grid, so the solution
//! does not depend on it. Steps are damped by backtracking (on the residual norm, or for
//! square systems on Deuflhard's natural monotonicity test, see [`StepTest`]), then
//! Levenberg-Marquardt; failed square solves continue from the last solution (homotopy on
//! the known inputs).
//! Square systems take Newton steps, over-determined ones (e.g. `F_qtau` with `n > 6`)
//! Gauss-Newton least-squares steps, under-determined ones (e.g. `F_gw` with `n > 6`)
//! minimum-norm steps in the scaled variables, so the unknowns move as little as possible
//! from the warm start (the redundancy resolution). Rank-deficient square systems (e.g.
//! `F_tauw`, whose Jacobian has a free direction) take truncated minimum-norm steps (complete
//! orthogonal decomposition, see [`crate::linalg`]) and converge to the member of the
//! solution family nearest the warm start.

use nalgebra::{DMatrix, DVector, Vector6};

use crate::arrowhead::ArrowheadInverse;
use crate::linalg::{lu_factor, lu_solve, normal_product, Inversion, PseudoInverse};
use crate::residual::{
    add_to_var, assemble, integrate_all, jacobian_layout, jacobian_on_grid, residual_len,
    row_quantity, Var,
};
use crate::robot::{body_twist, retract_pose, Quantity, Robot, RobotState};
use crate::rod::RodState;

/// Which groups of variables a formulation solves for (the rest are its known inputs;
/// `gamma`, the rods' base values, is always unknown).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Unknowns {
    /// The end-effector pose `g_e`.
    pose: bool,
    /// The tip wrench `w`.
    wrench: bool,
    /// The actuator displacements `q`.
    q: bool,
    /// The actuator forces `tau`.
    tau: bool,
}

/// Which of `{g_e, q, w, tau}` are known (Table 3.3); `gamma` is always unknown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Formulation {
    /// Forward kinetostatics `{g_e, tau} = F_qw(q, w)`.
    ForwardQW,
    /// Inverse kinetostatics `{q, tau} = F_gw(g_e, w)`.
    InverseGW,
    /// Actuation-based wrench sensing `{g_e, w} = F_qtau(q, tau)`.
    SensingQTau,
    /// Deflection-based wrench sensing `{tau, w} = F_gq(g_e, q)`.
    DeflectionGQ,
    /// Deflection-based wrench sensing `{q, w} = F_gtau(g_e, tau)`.
    DeflectionGTau,
    /// Force-controlled forward problem `{g_e, q} = F_tauw(tau, w)`.
    ForceTauW,
}

impl Formulation {
    /// Every formulation, in Table 3.3's order of appearance in the text.
    pub const ALL: [Formulation; 6] = [
        Formulation::ForwardQW,
        Formulation::ForceTauW,
        Formulation::InverseGW,
        Formulation::DeflectionGQ,
        Formulation::DeflectionGTau,
        Formulation::SensingQTau,
    ];

    /// Which of the four groups of Table 3.3 this formulation solves for.
    fn unknown(self) -> Unknowns {
        let set = |pose, wrench, q, tau| Unknowns {
            pose,
            wrench,
            q,
            tau,
        };
        match self {
            Formulation::ForwardQW => set(true, false, false, true),
            Formulation::InverseGW => set(false, false, true, true),
            Formulation::SensingQTau => set(true, true, false, false),
            Formulation::DeflectionGQ => set(false, true, false, true),
            Formulation::DeflectionGTau => set(false, true, true, false),
            Formulation::ForceTauW => set(true, false, true, false),
        }
    }

    /// The unknown variables of this formulation for `robot`, rod by rod, then pose, wrench.
    pub fn unknowns(self, robot: &Robot) -> Vec<Var> {
        let Unknowns {
            pose,
            wrench,
            q,
            tau,
        } = self.unknown();
        let mut vars = Vec::new();
        for i in 0..robot.leg_count() {
            vars.extend((0..robot.gamma_len()).map(|k| Var::Gamma(i, k)));
            if tau {
                vars.push(Var::Tau(i));
            }
            if q {
                vars.push(Var::Q(i));
            }
        }
        if pose {
            vars.extend((0..6).map(Var::Pose));
        }
        if wrench {
            vars.extend((0..6).map(Var::Wrench));
        }
        vars
    }
}

/// Convergence tolerances (per residual row kind) and iteration limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverOptions {
    /// Tolerance on position rows, m.
    pub tolerance_position_m: f64,
    /// Tolerance on angle rows, rad.
    pub tolerance_angle_rad: f64,
    /// Tolerance on force rows, N.
    pub tolerance_force_n: f64,
    /// Tolerance on moment rows, N*m.
    pub tolerance_moment_nm: f64,
    /// Cap on Newton iterations per solve (per continuation step when a failed direct
    /// solve continues from the anchor).
    pub max_iterations: usize,
    /// Smallest fraction of the way from the anchor a continuation step may take before
    /// the solve gives up (halved from 1/2 after each failed step). 1/1024 by default; a
    /// caller with a deadline (teleoperation: a failed one-tick step is best answered at
    /// once) sets it coarser.
    pub min_continuation_step: f64,
}

/// The default [`SolverOptions::min_continuation_step`].
pub const DEFAULT_MIN_CONTINUATION_STEP: f64 = 1.0 / 1024.0;

impl Default for SolverOptions {
    /// Tight tolerances: poses accurate to well below 1e-9 m / 1e-9 rad on the seed robots.
    fn default() -> Self {
        SolverOptions {
            tolerance_position_m: 1e-12,
            tolerance_angle_rad: 1e-12,
            tolerance_force_n: 1e-10,
            tolerance_moment_nm: 1e-12,
            max_iterations: 60,
            min_continuation_step: DEFAULT_MIN_CONTINUATION_STEP,
        }
    }
}

impl SolverOptions {
    /// Tolerance for a row of this kind.
    pub fn tolerance(&self, quantity: Quantity) -> f64 {
        match quantity {
            Quantity::Position => self.tolerance_position_m,
            Quantity::Angle => self.tolerance_angle_rad,
            Quantity::Force => self.tolerance_force_n,
            Quantity::Moment => self.tolerance_moment_nm,
        }
    }
}

/// Largest residual of each physical kind.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ResidualSummary {
    /// Largest leg-tip position error, m.
    pub position_m: f64,
    /// Largest tip angle error, rad.
    pub angle_rad: f64,
    /// Largest force imbalance component, N.
    pub force_n: f64,
    /// Largest moment imbalance component (incl. joint moment conditions), N*m.
    pub moment_nm: f64,
}

/// Statistics of a solve. For an over-determined formulation fed inconsistent data the solve
/// ends at the least-squares point and `residual_norm` exceeds 1 (it measures the
/// inconsistency); otherwise success means `residual_norm <= 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveStats {
    /// Newton iterations taken.
    pub iterations: usize,
    /// Residual rows' largest `|b_k| / tolerance_k` (converged when <= 1).
    pub residual_norm: f64,
    /// Per-kind largest residuals.
    pub residual: ResidualSummary,
    /// Finite-difference Jacobians built during this solve.
    pub jacobian_builds: usize,
}

/// Why a solve failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureKind {
    /// The iteration cap was reached.
    MaxIterations,
    /// NaN or infinity in the residual (e.g. a leg with no free length).
    Diverged,
    /// No step came closer to the solution even with a fresh Jacobian and backtracking.
    Stalled,
    /// No step could be computed: the Jacobian of the unknowns is not finite, or a
    /// non-square system is rank-deficient. (Rank-deficient square systems such as `F_tauw`
    /// are solved with minimum-norm steps instead; see the module docs.)
    Singular,
    /// The state does not match the robot (wrong number of legs, non-finite values).
    InvalidInput,
}

/// A failed solve: the kind and the statistics at the best point reached. The state passed
/// to [`Solver::solve`] is left unchanged.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("solve failed ({kind:?}) after {} iterations, residual norm {}", stats.iterations, stats.residual_norm)]
pub struct SolveError {
    /// What went wrong.
    pub kind: FailureKind,
    /// Statistics at the best point reached.
    pub stats: SolveStats,
}

/// Solver workspace for one robot and one formulation. Every buffer is allocated in
/// [`Solver::new`]; a solve only writes into them.
#[derive(Debug, Clone)]
pub struct Solver {
    // The problem.
    robot: Robot,
    formulation: Formulation,
    options: SolverOptions,
    /// The unknowns, rod by rod, then pose and wrench ([`Formulation::unknowns`]).
    vars: Vec<Var>,
    /// Each unknown's characteristic size: the solver works in unknowns divided by it.
    column_scale: Vec<f64>,
    /// Each residual row's 1/tolerance: converged when every weighted row is within 1.
    row_weight: Vec<f64>,
    /// Each residual row's physical kind.
    row_kind: Vec<Quantity>,

    // The iterate and the trial point of the line search.
    /// Rod tip states at the iterate, from the last integration.
    tips: Vec<RodState>,
    /// Rod tip states at the trial point.
    trial_tips: Vec<RodState>,
    /// Residual at the iterate.
    residual: DVector<f64>,
    /// Residual at the trial point.
    trial_residual: DVector<f64>,
    /// The trial point.
    trial: RobotState,
    /// The warm start, restored when a solve fails.
    backup: RobotState,

    // The Newton(-Broyden) direction.
    /// Scaled Jacobian of the residual.
    jacobian: DMatrix<f64>,
    /// Its (pseudo-)inverse, Broyden-updated between builds.
    inverse: DMatrix<f64>,
    /// What `inverse` holds.
    inverse_state: InverseState,
    /// Whether this solve may still build its Jacobian on the coarse grid.
    grid_policy: GridPolicy,
    /// The grid the stored Jacobian was built on.
    jacobian_grid: Grid,
    /// Factorisation workspace of the minimum-norm inverse.
    pseudo_inverse: PseudoInverse,
    /// The inverse through the border's Schur complement, when the Jacobian is an
    /// arrowhead (see [`jacobian_layout`]); tried before `pseudo_inverse`.
    arrowhead: Option<ArrowheadInverse>,
    /// The step in scaled unknowns.
    step: DVector<f64>,
    /// The simplified Newton correction `H b(trial)` of the line search's natural test.
    simplified_step: DVector<f64>,
    /// Broyden scratch: `H y`, `y` and `s^T H`.
    h_times_y: DVector<f64>,
    residual_change: DVector<f64>,
    s_times_h: DVector<f64>,
    /// Jacobian-building scratch: one rod's rows, one column.
    rows_scratch: Vec<f64>,
    column_scratch: Vec<f64>,
    /// Levenberg-Marquardt scratch: `J^T J`, its damped copy and pivots, `J^T b`.
    normal_matrix: DMatrix<f64>,
    damped_matrix: DMatrix<f64>,
    damped_pivots: Vec<usize>,
    gradient: DVector<f64>,

    // Warm starts and continuation.
    /// The solutions converged to: the continuation's anchor, the predictor's history.
    solutions: Solutions,
    /// The predictor's scratch: scaled changes of the known inputs between solutions.
    known_deltas: [Vec<f64>; HISTORY],
    /// Continuation: the point reached and the next step's trial.
    path: RobotState,
    path_trial: RobotState,
    /// Whether warm starts are moved by the predictor first (see [`Solver::set_predictor`]).
    predictor: bool,
    /// How the line search accepts a step (see [`Solver::set_step_test`]).
    step_test: StepTest,
}

/// How a square system's line search decides that a trial point is closer to the solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StepTest {
    /// The weighted residual norm must fall (the default). Conservative: a solve stays
    /// near the equilibrium of its warm start, because no accepted step lets the residual
    /// grow, but on an ill-conditioned system it rejects Newton steps that head to the
    /// solution while the residual first grows (the gripper's soft platform twist: a
    /// 0.1 mm leg step from home then converges only linearly).
    #[default]
    Residual,
    /// Deuflhard's natural (affine-invariant) restricted monotonicity test: the simplified
    /// Newton correction at the trial, `|H b(trial)|` with the same inverse `H`, must be
    /// below `(1 - scale / 4)` times the step's `|H b|`. It does not depend on how rows and
    /// unknowns are scaled, so ill conditioning does not fool it; but since the residual
    /// may grow on the way, a large step can end at another equilibrium than the warm
    /// start's. For callers that check every solve for a jump themselves (the workspace
    /// sweep).
    Natural,
}

/// The solutions a solver has converged to, newest first: the anchor (the newest as
/// returned, where a continuation starts) and the history the predictor extrapolates
/// from (each refined by one more step). Buffers are allocated once and reused.
#[derive(Debug, Clone)]
struct Solutions {
    /// The newest solution as returned.
    anchor: RobotState,
    /// The newest solutions refined, newest first.
    history: [RobotState; HISTORY],
    /// Entries of `history` that hold solutions: 0 until the first (no anchor then).
    len: usize,
}

impl Solutions {
    fn new(blank: &RobotState) -> Self {
        Self {
            anchor: blank.clone(),
            history: std::array::from_fn(|_| blank.clone()),
            len: 0,
        }
    }

    /// The anchor, once a solution is known.
    fn anchor(&self) -> Option<&RobotState> {
        (self.len > 0).then_some(&self.anchor)
    }

    /// Forgets every solution.
    fn forget(&mut self) {
        self.len = 0;
    }

    /// Makes `solved` the only solution known.
    fn restart_at(&mut self, solved: &RobotState) {
        self.anchor.clone_from(solved);
        self.history[0].clone_from(solved);
        self.len = 1;
    }

    /// Makes `solved` the newest solution (the anchor); returns the history slot for its
    /// refined copy, which the caller writes.
    fn push(&mut self, solved: &RobotState) -> &mut RobotState {
        self.history.rotate_right(1);
        self.len = (self.len + 1).min(HISTORY);
        self.anchor.clone_from(solved);
        &mut self.history[0]
    }
}

/// What the solver's stored (scaled) inverse Jacobian holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum InverseState {
    /// Nothing usable: the next iteration builds the Jacobian afresh.
    Stale,
    /// A full-rank (pseudo-)inverse, Broyden-updated between builds.
    Exact,
    /// A rank-truncated minimum-norm inverse: used for one step, never Broyden-updated
    /// (the update would mix the free directions back in).
    Truncated,
}

/// Where a square system's Jacobian may be built in the current solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GridPolicy {
    /// On the coarse grid ([`newton_grid_steps`]) until it fails to give a good step.
    CoarseFirst,
    /// On the model's grid for the rest of the solve.
    ModelOnly,
}

/// The integration grid a Jacobian was built on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Grid {
    /// [`newton_grid_steps`] of the model's steps.
    Coarse,
    /// The model's own `integration_steps`.
    Model,
}

/// Largest scaled Gauss-Newton step at which a non-square problem counts as solved in the
/// least-squares sense (the residual cannot be reduced further).
const LEAST_SQUARES_STATIONARY: f64 = 1e-12;

/// Solutions the predictor extrapolates from (so at most a cubic). With a cubic through the
/// refined solutions about 60% of the published benchmark's solves converge at the
/// predicted point without any Newton step; with a quadratic about 1% do.
const HISTORY: usize = 4;

/// Integration steps of the rod tangents behind the solver's Newton directions (square
/// systems): a third of the model's grid. The coarse derivative costs a third as much and
/// only changes the convergence rate by the coarse grid's relative truncation error.
fn newton_grid_steps(model_steps: usize) -> usize {
    model_steps.div_ceil(3)
}

/// A state with no legs (allocates nothing), used to move buffers around.
fn empty_state() -> RobotState {
    RobotState {
        pose: nalgebra::Isometry3::identity(),
        wrench: Vector6::zeros(),
        legs: Vec::new(),
    }
}

impl Solver {
    /// A workspace for `formulation` on `robot` (all buffers allocated here).
    pub fn new(robot: Robot, formulation: Formulation, options: SolverOptions) -> Self {
        let vars = formulation.unknowns(&robot);
        let rows = residual_len(&robot);
        let cols = vars.len();
        let row_kind: Vec<Quantity> = (0..rows).map(|r| row_quantity(&robot, r)).collect();
        let row_weight = row_kind
            .iter()
            .map(|&q| 1.0 / options.tolerance(q))
            .collect();
        let column_scale = vars
            .iter()
            .map(|v| robot.characteristic(v.quantity(&robot)))
            .collect();
        let n = robot.leg_count();
        let blank = robot.straight_guess(nalgebra::Isometry3::identity(), &[]);
        let tip = robot.rod_tip(0, &blank.legs[0]);
        Solver {
            formulation,
            options,
            column_scale,
            row_weight,
            row_kind,
            tips: vec![tip; n],
            trial_tips: vec![tip; n],
            residual: DVector::zeros(rows),
            trial_residual: DVector::zeros(rows),
            jacobian: DMatrix::zeros(rows, cols),
            inverse: DMatrix::zeros(cols, rows),
            inverse_state: InverseState::Stale,
            grid_policy: GridPolicy::CoarseFirst,
            jacobian_grid: Grid::Model,
            pseudo_inverse: PseudoInverse::new(rows, cols),
            arrowhead: jacobian_layout(&robot, &vars).map(ArrowheadInverse::new),
            step: DVector::zeros(cols),
            simplified_step: DVector::zeros(cols),
            h_times_y: DVector::zeros(cols),
            residual_change: DVector::zeros(rows),
            s_times_h: DVector::zeros(rows),
            rows_scratch: vec![0.0; robot.rows_per_rod()],
            column_scratch: vec![0.0; rows],
            normal_matrix: DMatrix::zeros(cols, cols),
            damped_matrix: DMatrix::zeros(cols, cols),
            damped_pivots: vec![0; cols],
            gradient: DVector::zeros(cols),
            trial: blank.clone(),
            backup: blank.clone(),
            solutions: Solutions::new(&blank),
            known_deltas: std::array::from_fn(|_| Vec::with_capacity(12 + 2 * n)),
            path: blank.clone(),
            path_trial: blank,
            predictor: true,
            step_test: StepTest::default(),
            vars,
            robot,
        }
    }

    /// The robot this workspace solves.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The formulation this workspace solves.
    pub fn formulation(&self) -> Formulation {
        self.formulation
    }

    /// Number of unknowns and of residual equations.
    pub fn dimensions(&self) -> (usize, usize) {
        (self.vars.len(), self.residual.len())
    }

    /// Switch the predictor on (the default) or off. Off, a warm start is solved from
    /// exactly the state it is given (the previous solution, say): how solvers without a
    /// predictor start, for like-for-like benchmarks. The stored Jacobian is kept either
    /// way.
    pub fn set_predictor(&mut self, on: bool) {
        self.predictor = on;
    }

    /// Choose how the line search accepts a step ([`StepTest::Residual`] by default).
    pub fn set_step_test(&mut self, test: StepTest) {
        self.step_test = test;
    }

    /// Forget the stored Jacobian (the next solve builds a fresh one).
    pub fn reset_jacobian(&mut self) {
        self.inverse_state = InverseState::Stale;
    }

    /// Solve from scratch (no warm start) for the known inputs held by `knowns` (its unknown
    /// fields are ignored). Forgets all warm-start information first and allocates the
    /// returned state. Homotopy, for `F_qw` and `F_gw`: solve the reference problem (no
    /// load; `q = 0` for `F_qw`, less each rod's [`crate::LegGeometry::length_offset_m`] so
    /// that every free length is nominal; the platform at [`Robot::reference_pose`] for
    /// `F_gw`) from straight legs, then continue to the requested knowns. The other formulations start
    /// directly from straight legs.
    pub fn solve_cold(
        &mut self,
        knowns: &RobotState,
    ) -> Result<(RobotState, SolveStats), SolveError> {
        self.reset();
        let robot = &self.robot;
        let n = robot.leg_count();
        if knowns.legs.len() != n {
            return Err(SolveError {
                kind: FailureKind::InvalidInput,
                stats: SolveStats {
                    iterations: 0,
                    residual_norm: f64::INFINITY,
                    residual: ResidualSummary::default(),
                    jacobian_builds: 0,
                },
            });
        }
        let Unknowns {
            pose: pose_unknown,
            wrench: wrench_unknown,
            q: q_unknown,
            tau: tau_unknown,
        } = self.formulation.unknown();
        let homotopy = matches!(
            self.formulation,
            Formulation::ForwardQW | Formulation::InverseGW
        );
        let start_pose = if pose_unknown || homotopy {
            robot.reference_pose()
        } else {
            knowns.pose
        };
        let q: Vec<f64> = (0..n)
            .map(|i| match (q_unknown, homotopy) {
                (true, _) => robot.straight_leg_actuation(&start_pose, i),
                // The reference robot's rods all have the nominal free length (a rod
                // offset longer starts pulled back by as much), so straight legs fit it.
                (false, true) => -robot.params().legs[i].length_offset_m,
                (false, false) => knowns.legs[i].q_m,
            })
            .collect();
        let mut state = robot.straight_guess(start_pose, &q);
        for (leg, known) in state.legs.iter_mut().zip(&knowns.legs) {
            if !tau_unknown {
                leg.tau_n = known.tau_n;
            }
        }
        if !wrench_unknown && !homotopy {
            state.wrench = knowns.wrench;
        }
        let mut total = self.solve(&mut state)?;
        if homotopy {
            if !pose_unknown {
                state.pose = knowns.pose;
            }
            if !wrench_unknown {
                state.wrench = knowns.wrench;
            }
            for (leg, known) in state.legs.iter_mut().zip(&knowns.legs) {
                if !q_unknown {
                    leg.q_m = known.q_m;
                }
            }
            let stats = self.solve(&mut state)?;
            total.iterations += stats.iterations;
            total.jacobian_builds += stats.jacobian_builds;
            total.residual_norm = stats.residual_norm;
            total.residual = stats.residual;
        }
        Ok((state, total))
    }

    /// Forget all warm-start information: the stored Jacobian and the continuation anchor.
    pub fn reset(&mut self) {
        self.inverse_state = InverseState::Stale;
        self.solutions.forget();
    }

    /// Predictor: when `state` warm-starts from the last solution (its unknowns are the
    /// anchor's) and its known inputs lie on the line of the previous solves' inputs,
    /// extrapolate the unknowns along that line with the Lagrange polynomial through the
    /// refined history (up to [`HISTORY`] solutions, newest first, as long as they lie on the
    /// line in order): cubic on a long straight path, linear (secant) right after a turn.
    fn predict(&mut self, state: &mut RobotState) {
        if !(self.predictor && self.solutions.len >= 2 && self.unknowns_match_anchor(state)) {
            return;
        }
        let mut deltas = std::mem::take(&mut self.known_deltas);
        let [new, last, rest @ ..] = &mut deltas;
        let history = &self.solutions.history;
        self.known_delta(&history[0], state, new);
        self.known_delta(&history[1], &history[0], last);
        let Some(c) = along_line(new, last) else {
            self.known_deltas = deltas;
            return;
        };
        // Line parameters of the history: newest at 0, the one before at -1, then further back.
        let mut nodes = [0.0; HISTORY];
        nodes[1] = -1.0;
        let mut count = 2;
        for (j, before) in rest.iter_mut().enumerate().take(self.solutions.len - 2) {
            self.known_delta(&history[j + 2], &history[j + 1], before);
            match along_line(before, last) {
                Some(spacing) if spacing > 0.0 => {
                    nodes[count] = nodes[count - 1] - spacing;
                    count += 1;
                }
                _ => break,
            }
        }
        self.known_deltas = deltas;
        let weights = lagrange_weights(&nodes[..count], c);
        self.blend_history(&weights[..count], state);
    }

    /// Set the unknowns of `state` to the history combined with `weights` (one per entry,
    /// newest first; poses combined as body twists from the newest).
    fn blend_history(&self, weights: &[f64], state: &mut RobotState) {
        let Unknowns {
            pose,
            wrench,
            q,
            tau,
        } = self.formulation.unknown();
        let history = &self.solutions.history[..weights.len()];
        let blend = |value: &dyn Fn(&RobotState) -> f64| -> f64 {
            history.iter().zip(weights).map(|(h, w)| w * value(h)).sum()
        };
        for (i, s) in state.legs.iter_mut().enumerate() {
            for k in 0..s.gamma.len() {
                s.gamma[k] = blend(&|h| h.legs[i].gamma[k]);
            }
            if q {
                s.q_m = blend(&|h| h.legs[i].q_m);
            }
            if tau {
                s.tau_n = blend(&|h| h.legs[i].tau_n);
            }
        }
        let newest = &history[0];
        if pose {
            let mut twist = Vector6::zeros();
            for (h, w) in history.iter().zip(weights).skip(1) {
                twist += body_twist(&newest.pose, &h.pose) * *w;
            }
            state.pose = retract_pose(&newest.pose, &twist);
        }
        if wrench {
            state.wrench = history
                .iter()
                .zip(weights)
                .fold(Vector6::zeros(), |sum, (h, w)| sum + h.wrench * *w);
        }
    }

    /// Record a new solution (the state just returned, whose residual is in
    /// `self.residual`): it becomes the anchor and the newest history entry. The history
    /// entry is refined by one more step with the current inverse (no integration), which
    /// removes most of the error a loose tolerance leaves, so the predictor extrapolates
    /// solutions rather than their convergence noise.
    fn record_solution(&mut self, solved: &RobotState) {
        let refine = self.inverse_state != InverseState::Stale;
        if refine {
            self.inverse.mul_to(&self.residual, &mut self.step);
            self.step.neg_mut();
        }
        let newest = self.solutions.push(solved);
        match refine {
            true => add_step(
                &self.vars,
                &self.column_scale,
                &self.step,
                1.0,
                solved,
                newest,
            ),
            false => newest.clone_from(solved),
        }
    }

    /// Scaled change of the known inputs from `from` to `to`, into `out` (no allocation:
    /// `out` keeps its capacity).
    fn known_delta(&self, from: &RobotState, to: &RobotState, out: &mut Vec<f64>) {
        out.clear();
        let Unknowns {
            pose,
            wrench,
            q,
            tau,
        } = self.formulation.unknown();
        let l = self.robot.characteristic(Quantity::Position);
        let f = self.robot.characteristic(Quantity::Force);
        let m = self.robot.characteristic(Quantity::Moment);
        if !pose {
            // Translation in the base frame (a straight-line path stays on a line even while
            // the platform turns), rotation as the body-frame rotation vector.
            let dp = to.pose.translation.vector - from.pose.translation.vector;
            let w = (from.pose.rotation.inverse() * to.pose.rotation).scaled_axis();
            out.extend(dp.iter().map(|x| x / l).chain(w.iter().copied()));
        }
        if !wrench {
            let d = to.wrench - from.wrench;
            out.extend((0..6).map(|j| d[j] / if j < 3 { f } else { m }));
        }
        for (a, b) in from.legs.iter().zip(&to.legs) {
            if !q {
                out.push((b.q_m - a.q_m) / l);
            }
            if !tau {
                out.push((b.tau_n - a.tau_n) / f);
            }
        }
    }

    /// Whether the unknowns of `state` are exactly the anchor's (a warm start from it).
    fn unknowns_match_anchor(&self, state: &RobotState) -> bool {
        let Unknowns {
            pose,
            wrench,
            q,
            tau,
        } = self.formulation.unknown();
        let a = &self.solutions.anchor;
        (!pose || state.pose == a.pose)
            && (!wrench || state.wrench == a.wrench)
            && state.legs.len() == a.legs.len()
            && state.legs.iter().zip(&a.legs).all(|(s, b)| {
                s.gamma == b.gamma && (!q || s.q_m == b.q_m) && (!tau || s.tau_n == b.tau_n)
            })
    }

    /// Declare `solved` a solution of this formulation: the start of the continuation path
    /// used when a direct solve fails (set automatically after every successful solve).
    pub fn set_anchor(&mut self, solved: &RobotState) {
        if solved.legs.len() == self.robot.leg_count() {
            self.solutions.restart_at(solved);
        }
    }

    /// Solve for the unknowns of the formulation, starting from `state`. On success `state`
    /// holds the solution; on failure it is unchanged.
    ///
    /// First a direct Newton solve from `state` (the warm start). If that fails, the system
    /// is square and an anchor exists (see [`Solver::set_anchor`]), the known inputs are
    /// moved from the anchor's to `state`'s along a straight path (poses by slerp) in
    /// adaptively halved steps, each solved from the previous one; `max_iterations` then
    /// applies to each step. Non-square systems are solved directly, with
    /// Levenberg-Marquardt damping when Gauss-Newton steps fail.
    pub fn solve(&mut self, state: &mut RobotState) -> Result<SolveStats, SolveError> {
        let mut stats = SolveStats {
            iterations: 0,
            residual_norm: f64::INFINITY,
            residual: ResidualSummary::default(),
            jacobian_builds: 0,
        };
        if !self.state_is_valid(state) {
            return Err(SolveError {
                kind: FailureKind::InvalidInput,
                stats,
            });
        }
        self.backup.clone_from(state);
        self.grid_policy = GridPolicy::CoarseFirst;
        self.predict(state);
        // Continuation needs consistent intermediate problems, which blended knowns of an
        // over-determined formulation are not: those are solved patiently in one go.
        let square = self.vars.len() == self.residual.len();
        let anchored = self.solutions.anchor().is_some();
        let mut result = self.iterate(state, &mut stats, !anchored || !square);
        if result.is_err() && anchored && square {
            state.clone_from(&self.backup);
            result = self.continue_from_anchor(state, &mut stats);
        }
        match result {
            Ok(()) => {
                self.record_solution(state);
                Ok(stats)
            }
            Err(kind) => {
                state.clone_from(&self.backup);
                Err(SolveError { kind, stats })
            }
        }
    }

    /// Continuation from the anchor to the known inputs of `target` (which on success
    /// becomes the solution).
    fn continue_from_anchor(
        &mut self,
        target: &mut RobotState,
        stats: &mut SolveStats,
    ) -> Result<(), FailureKind> {
        let mut current = std::mem::replace(&mut self.path, empty_state());
        let mut step = std::mem::replace(&mut self.path_trial, empty_state());
        current.clone_from(&self.solutions.anchor);
        let (mut t, mut dt) = (0.0_f64, 0.5_f64);
        let mut outcome = Ok(());
        while t < 1.0 {
            let t_next = (t + dt).min(1.0);
            step.clone_from(&current);
            self.blend_knowns(target, t_next, &mut step);
            self.inverse_state = InverseState::Stale;
            match self.iterate(&mut step, stats, false) {
                Ok(()) => {
                    std::mem::swap(&mut current, &mut step);
                    t = t_next;
                    dt = (dt * 2.0).min(0.5);
                }
                Err(kind) => {
                    dt *= 0.5;
                    if dt < self.options.min_continuation_step {
                        outcome = Err(kind);
                        break;
                    }
                }
            }
        }
        if outcome.is_ok() {
            target.clone_from(&current);
        }
        self.path = current;
        self.path_trial = step;
        outcome
    }

    /// Set the known inputs of `out` to the anchor's blended towards `target`'s by `t`.
    fn blend_knowns(&self, target: &RobotState, t: f64, out: &mut RobotState) {
        let Unknowns {
            pose,
            wrench,
            q,
            tau,
        } = self.formulation.unknown();
        // At the end of the path the knowns are the target's to the bit (a blend at
        // t = 1 rounds): a continued solve answers the problem it was asked.
        let end = t >= 1.0;
        let lerp = |a: f64, b: f64| if end { b } else { a + t * (b - a) };
        let anchor = &self.solutions.anchor;
        if !pose {
            out.pose = match end {
                true => target.pose,
                false => anchor.pose.lerp_slerp(&target.pose, t),
            };
        }
        if !wrench {
            out.wrench = match end {
                true => target.wrench,
                false => anchor.wrench.lerp(&target.wrench, t),
            };
        }
        for ((leg, from), to) in out.legs.iter_mut().zip(&anchor.legs).zip(&target.legs) {
            if !q {
                leg.q_m = lerp(from.q_m, to.q_m);
            }
            if !tau {
                leg.tau_n = lerp(from.tau_n, to.tau_n);
            }
        }
    }

    fn state_is_valid(&self, state: &RobotState) -> bool {
        state.legs.len() == self.robot.leg_count()
            && state.wrench.iter().all(|x| x.is_finite())
            && state.pose.translation.vector.iter().all(|x| x.is_finite())
            && state.pose.rotation.coords.iter().all(|x| x.is_finite())
            && state.legs.iter().all(|l| {
                l.q_m.is_finite() && l.tau_n.is_finite() && l.gamma.iter().all(|g| g.is_finite())
            })
    }

    fn evaluate(&mut self, state: &RobotState) -> f64 {
        weighted_residual(
            &self.robot,
            state,
            &mut self.tips,
            &mut self.residual,
            &self.row_weight,
        )
    }

    fn evaluate_trial(&mut self) -> f64 {
        weighted_residual(
            &self.robot,
            &self.trial,
            &mut self.trial_tips,
            &mut self.trial_residual,
            &self.row_weight,
        )
    }

    fn summarize(&self, stats: &mut SolveStats) {
        let mut summary = ResidualSummary::default();
        let mut worst = 0.0_f64;
        for ((x, w), kind) in self
            .residual
            .iter()
            .zip(&self.row_weight)
            .zip(&self.row_kind)
        {
            worst = worst.max(x.abs());
            let value = x.abs() / w;
            let slot = match kind {
                Quantity::Position => &mut summary.position_m,
                Quantity::Angle => &mut summary.angle_rad,
                Quantity::Force => &mut summary.force_n,
                Quantity::Moment => &mut summary.moment_nm,
            };
            *slot = slot.max(value);
        }
        stats.residual_norm = worst;
        stats.residual = summary;
    }

    fn build_inverse(&mut self, state: &RobotState) -> bool {
        // Square systems only need a Newton direction: tangents on a coarser grid do (the
        // solution is set by the residual alone). The least-squares point of an
        // over-determined system depends on the Jacobian itself: the model's grid there.
        let model_steps = self.robot.params().integration_steps;
        let square = self.vars.len() == self.residual.len();
        let steps = if square && self.grid_policy == GridPolicy::CoarseFirst {
            newton_grid_steps(model_steps)
        } else {
            model_steps
        };
        self.jacobian_grid = match steps != model_steps {
            true => Grid::Coarse,
            false => Grid::Model,
        };
        jacobian_on_grid(
            &self.robot,
            state,
            &self.tips,
            &self.vars,
            steps,
            &mut self.jacobian,
            &mut self.rows_scratch,
            &mut self.column_scratch[..self.robot.rows_per_rod()],
        );
        // Scale rows by 1/tolerance and columns by the unknowns' magnitudes.
        for (c, s) in self.column_scale.iter().enumerate() {
            let mut column = self.jacobian.column_mut(c);
            for (x, w) in column.iter_mut().zip(&self.row_weight) {
                *x *= w * s;
            }
        }
        let structured =
            (self.arrowhead.as_mut()).is_some_and(|a| a.compute(&self.jacobian, &mut self.inverse));
        let inversion = match structured {
            true => Some(Inversion::Exact),
            false => (self.pseudo_inverse).compute_minimum_norm(&self.jacobian, &mut self.inverse),
        };
        self.inverse_state = match inversion {
            None => InverseState::Stale,
            Some(Inversion::Truncated { .. }) => InverseState::Truncated,
            Some(_) => InverseState::Exact,
        };
        self.inverse_state != InverseState::Stale
    }

    fn apply_step(&mut self, state: &RobotState, scale: f64) {
        add_step(
            &self.vars,
            &self.column_scale,
            &self.step,
            scale,
            state,
            &mut self.trial,
        );
    }

    /// Good Broyden update of the stored inverse: `H += (s - H y) s^T H / (s^T H y)`.
    fn broyden_update(&mut self, step_scale: f64) {
        // y = b(trial) - b, s = accepted step; all in preallocated buffers.
        self.residual_change.copy_from(&self.trial_residual);
        self.residual_change -= &self.residual;
        self.inverse
            .mul_to(&self.residual_change, &mut self.h_times_y);
        self.step *= step_scale;
        let denominator = self.step.dot(&self.h_times_y);
        if denominator.abs() < 1e-30 {
            self.inverse_state = InverseState::Stale;
            return;
        }
        self.inverse.tr_mul_to(&self.step, &mut self.s_times_h);
        // correction = (s - H y) / (s^T H y), built in place in h_times_y.
        self.h_times_y -= &self.step;
        self.h_times_y *= -1.0 / denominator;
        self.inverse.ger(1.0, &self.h_times_y, &self.s_times_h, 1.0);
    }

    /// Newton-Broyden iterations. A `patient` solve backtracks as far as needed; an impatient
    /// one gives up (`Stalled`) when a fresh Jacobian's step must be cut below a quarter,
    /// leaving the problem to continuation.
    fn iterate(
        &mut self,
        state: &mut RobotState,
        stats: &mut SolveStats,
        patient: bool,
    ) -> Result<(), FailureKind> {
        let square = self.vars.len() == self.residual.len();
        let mut iterations = 0;
        let mut norm = self.evaluate(state);
        if !norm.is_finite() {
            return Err(FailureKind::Diverged);
        }
        loop {
            self.summarize(stats);
            if stats.residual_norm <= 1.0 {
                return Ok(());
            }
            if iterations >= self.options.max_iterations {
                return Err(FailureKind::MaxIterations);
            }
            iterations += 1;
            stats.iterations += 1;
            let fresh = self.inverse_state == InverseState::Stale;
            let invertible = if fresh {
                stats.jacobian_builds += 1;
                self.build_inverse(state)
            } else {
                true
            };
            let mut accepted = None;
            if invertible {
                self.inverse.mul_to(&self.residual, &mut self.step);
                self.step.neg_mut();
                if !square && fresh && self.step.amax() < LEAST_SQUARES_STATIONARY {
                    // Over-determined and inconsistent: a least-squares point (stationary).
                    return Ok(());
                }
                accepted = self.line_search(state, norm, if fresh { 3 } else { 1 }, square);
            }
            let coarse = self.jacobian_grid == Grid::Coarse;
            if fresh && coarse && !accepted.is_some_and(|a| a.contraction <= 0.5) {
                // The coarse derivative is not good enough here (e.g. an ill-conditioned
                // system): the model's grid from now on in this solve, retry this step.
                self.grid_policy = GridPolicy::ModelOnly;
                self.inverse_state = InverseState::Stale;
                if accepted.is_none() {
                    continue;
                }
            }
            let mut damped = false;
            if accepted.is_none() && fresh && patient {
                accepted = self.levenberg_marquardt(state, norm);
                damped = true;
            }
            match accepted {
                Some(trial) => {
                    if square && !fresh {
                        self.broyden_update(trial.scale);
                    }
                    // A truncated (rank-deficient) inverse is not Broyden-updated: the
                    // update would mix the free directions back in.
                    let truncated = self.inverse_state == InverseState::Truncated;
                    if damped || truncated || (!fresh && trial.contraction > 0.5) {
                        self.inverse_state = InverseState::Stale;
                    }
                    std::mem::swap(&mut self.tips, &mut self.trial_tips);
                    std::mem::swap(&mut self.residual, &mut self.trial_residual);
                    state.clone_from(&self.trial);
                    norm = trial.residual_norm;
                }
                // Over-determined and no Gauss-Newton step of measurable size helps: the
                // least-squares point (rounding limits how small the step gets).
                None if fresh && invertible && !square && self.step.amax() < 1e-6 => return Ok(()),
                None if fresh && invertible => return Err(FailureKind::Stalled),
                None if fresh => return Err(FailureKind::Singular),
                None => self.inverse_state = InverseState::Stale,
            }
        }
    }

    /// Try the stored step at scales 1, 1/2, ... (`tries` of them); the first accepted by
    /// the solver's [`StepTest`] (an over-determined system's always by the residual norm,
    /// whose least-squares point it seeks).
    fn line_search(
        &mut self,
        state: &RobotState,
        norm: f64,
        tries: usize,
        square: bool,
    ) -> Option<Accepted> {
        let natural = square && self.step_test == StepTest::Natural;
        let newton_norm = self.step.norm();
        let mut scale = 1.0;
        for _ in 0..tries {
            self.apply_step(state, scale);
            let trial = self.evaluate_trial();
            let (contraction, limit) = match (natural, square) {
                (true, _) if trial.is_finite() => {
                    self.inverse
                        .mul_to(&self.trial_residual, &mut self.simplified_step);
                    let restricted = 1.0 - 0.25 * scale;
                    (self.simplified_step.norm() / newton_norm, restricted)
                }
                (true, _) => (f64::INFINITY, 0.0),
                (false, true) => (trial / norm, 1.0 - 1e-4 * scale),
                (false, false) => (trial / norm, 1.0),
            };
            if contraction < limit {
                return Some(Accepted {
                    scale,
                    residual_norm: trial,
                    contraction,
                });
            }
            scale *= 0.5;
        }
        None
    }

    /// Levenberg-Marquardt steps `-(J^T J + mu I)^-1 J^T b` on the fresh scaled Jacobian with
    /// growing `mu`, until one reduces the residual: the fallback when the Newton step is
    /// rejected (strong nonlinearity) or the Jacobian is singular (e.g. straight unloaded
    /// rods, where axial forces decouple from the shape).
    fn levenberg_marquardt(&mut self, state: &RobotState, norm: f64) -> Option<Accepted> {
        normal_product(&self.jacobian, &mut self.normal_matrix);
        self.jacobian.tr_mul_to(&self.residual, &mut self.gradient);
        let largest = self.normal_matrix.diagonal().amax();
        if !(largest.is_finite() && largest > 0.0) {
            return None;
        }
        let mut mu = 1e-9 * largest;
        for _ in 0..18 {
            self.damped_matrix.copy_from(&self.normal_matrix);
            for d in 0..self.damped_matrix.nrows() {
                self.damped_matrix[(d, d)] += mu;
            }
            if lu_factor(&mut self.damped_matrix, &mut self.damped_pivots) {
                self.step.copy_from(&self.gradient);
                self.step.neg_mut();
                lu_solve(
                    &self.damped_matrix,
                    &self.damped_pivots,
                    self.step.as_mut_slice(),
                );
                self.apply_step(state, 1.0);
                let trial = self.evaluate_trial();
                if trial < norm {
                    return Some(Accepted {
                        scale: 1.0,
                        residual_norm: trial,
                        contraction: trial / norm,
                    });
                }
            }
            mu *= 10.0;
        }
        None
    }
}

/// `out = from + scale * step`, the step being in the scaled unknowns `vars` (pose
/// components as a body twist).
fn add_step(
    vars: &[Var],
    column_scale: &[f64],
    step: &DVector<f64>,
    scale: f64,
    from: &RobotState,
    out: &mut RobotState,
) {
    out.clone_from(from);
    let mut twist = Vector6::zeros();
    for ((var, s), x) in vars.iter().zip(column_scale).zip(step.iter()) {
        add_to_var(out, &mut twist, *var, scale * s * x);
    }
    if twist != Vector6::zeros() {
        out.pose = retract_pose(&out.pose, &twist);
    }
}

/// Where `v` lies on the line through the origin along `d`: `c` with `v ~ c d`, when `v` is
/// on that line (to rounding) and not far beyond a few steps.
fn along_line(v: &[f64], d: &[f64]) -> Option<f64> {
    let dd: f64 = d.iter().map(|x| x * x).sum();
    let vd: f64 = v.iter().zip(d).map(|(x, y)| x * y).sum();
    let vv: f64 = v.iter().map(|x| x * x).sum();
    let c = vd / dd;
    let off_line = vv - 2.0 * c * vd + c * c * dd;
    (dd > 0.0 && c.abs() <= 4.0 && off_line <= 1e-6 * vv.max(dd)).then_some(c)
}

/// A trial point the line search (or Levenberg-Marquardt) accepted.
#[derive(Debug, Clone, Copy)]
struct Accepted {
    /// The fraction of the step taken.
    scale: f64,
    /// The trial's weighted residual norm.
    residual_norm: f64,
    /// How much closer to the solution the trial is, below 1 when it is: the ratio of the
    /// simplified Newton correction to the step (square systems) or of the residual norms.
    contraction: f64,
}

/// Lagrange weights of the polynomial through distinct `nodes`, evaluated at `t`.
fn lagrange_weights(nodes: &[f64], t: f64) -> [f64; HISTORY] {
    let mut weights = [0.0; HISTORY];
    for (j, (w, &tj)) in weights.iter_mut().zip(nodes).enumerate() {
        *w = nodes
            .iter()
            .enumerate()
            .filter(|&(k, _)| k != j)
            .map(|(_, &tk)| (t - tk) / (tj - tk))
            .product();
    }
    weights
}

/// Integrate all rods, assemble the residual into `out`, weight it; the weighted 2-norm
/// (infinite when anything is not finite).
fn weighted_residual(
    robot: &Robot,
    state: &RobotState,
    tips: &mut [RodState],
    out: &mut DVector<f64>,
    weights: &[f64],
) -> f64 {
    integrate_all(robot, state, tips);
    assemble(robot, state, tips, out.as_mut_slice());
    for (x, w) in out.iter_mut().zip(weights) {
        *x *= w;
    }
    let norm = out.norm();
    if norm.is_finite() {
        norm
    } else {
        f64::INFINITY
    }
}
