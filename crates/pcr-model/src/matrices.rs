//! Kinetostatic matrices J, C, K, W by the B-matrix method (eq. 4.2-4.6).
//!
//! At a solved state, `db = B_gamma dgamma + B_g (g^-1 dg)^v + B_tau dtau + B_q dq + B_w dw`.
//! The B matrices are the columns of the residual's Jacobian: a rod's columns from tangents
//! integrated alongside that rod (one pass per rod, reusing nothing but the rod's own
//! start), the pose columns by central differences of the distal conditions (no
//! integration), the wrench columns exact. The seed's finite-difference procedure gives the
//! same columns up to its truncation error. Then
//! `G = -[B_gamma | B_g | B_tau]^-1 [B_q | B_w]` holds `[J C; K W]` in the rows of the pose
//! and of `tau` (eq. 4.6). This is the linearisation of `F_qw`, valid at a solution of any
//! formulation.

use nalgebra::{DMatrix, Matrix3, Matrix6, UnitQuaternion};

use crate::linalg::{lu_factor, lu_solve};
use crate::residual::{integrate_with_jacobian, residual_len, Var};
use crate::robot::{Robot, RobotState};
use crate::rod::RodState;
use crate::solver::Formulation;

/// The four kinetostatic matrices of eq. 4.1, in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct KinetostaticMatrices {
    /// Body-frame Jacobian `J` (6 x n): `[v; w]` per unit `q` (m/m and rad/m).
    pub jacobian: DMatrix<f64>,
    /// Body-frame compliance `C` (6 x 6): body twist per unit global wrench `[F; M]`.
    pub compliance: Matrix6<f64>,
    /// Input stiffness `K` (n x n): actuator force per unit `q`, N/m.
    pub input_stiffness: DMatrix<f64>,
    /// Wrench reflectivity `W` (n x 6): actuator force per unit applied wrench.
    pub wrench_reflectivity: DMatrix<f64>,
}

impl KinetostaticMatrices {
    /// Output translational stiffness `(C_vF)^-1` (3 x 3, N/m): force per tip displacement
    /// with the platform free to rotate (Sec. 3.7.2). `None` if that block is singular.
    pub fn output_stiffness(&self) -> Option<Matrix3<f64>> {
        self.compliance
            .fixed_view::<3, 3>(0, 0)
            .into_owned()
            .try_inverse()
    }

    /// Output translational stiffness with the displacement in the base frame too,
    /// `(R_e C_vF)^-1` (3 x 3, N/m; symmetric, as a conservative structure's must be). Equal
    /// to [`Self::output_stiffness`] when `R_e = I`.
    pub fn output_stiffness_in_base(
        &self,
        platform_rotation: &UnitQuaternion<f64>,
    ) -> Option<Matrix3<f64>> {
        let r = platform_rotation.to_rotation_matrix().into_inner();
        (r * self.compliance.fixed_view::<3, 3>(0, 0)).try_inverse()
    }
}

/// Buffers for computing the matrices of one robot; allocated once.
#[derive(Debug, Clone)]
pub struct MatrixWorkspace {
    robot: Robot,
    vars: Vec<Var>,
    unknown_count: usize,
    tips: Vec<RodState>,
    b_full: DMatrix<f64>,
    b_unknown: DMatrix<f64>,
    g: DMatrix<f64>,
    pivots: Vec<usize>,
    rows_scratch: Vec<f64>,
    column_scratch: Vec<f64>,
}

impl MatrixWorkspace {
    /// A workspace for `robot`.
    pub fn new(robot: Robot) -> Self {
        let n = robot.leg_count();
        let mut vars = Formulation::ForwardQW.unknowns(&robot);
        let unknown_count = vars.len();
        vars.extend((0..n).map(Var::Q));
        vars.extend((0..6).map(Var::Wrench));
        let rows = residual_len(&robot);
        let blank = robot.straight_guess(nalgebra::Isometry3::identity(), &[]);
        let tip = robot.rod_tip(0, &blank.legs[0]);
        MatrixWorkspace {
            tips: vec![tip; n],
            b_full: DMatrix::zeros(rows, vars.len()),
            b_unknown: DMatrix::zeros(rows, unknown_count),
            g: DMatrix::zeros(unknown_count, n + 6),
            pivots: vec![0; unknown_count],
            rows_scratch: vec![0.0; robot.rows_per_rod()],
            column_scratch: vec![0.0; rows],
            unknown_count,
            vars,
            robot,
        }
    }

    /// J, C, K, W at a solved `state` (of any formulation). `None` if `[B_gamma|B_g|B_tau]` is
    /// singular or the state does not fit the robot.
    pub fn compute(&mut self, state: &RobotState) -> Option<KinetostaticMatrices> {
        let n = self.robot.leg_count();
        self.linearise(state, 0..n + 6)?;
        let k = self.unknown_count;
        let g = &self.g;
        let row_of = |var: Var| self.vars[..k].iter().position(|v| *v == var);
        let mut matrices = KinetostaticMatrices {
            jacobian: DMatrix::zeros(6, n),
            compliance: Matrix6::zeros(),
            input_stiffness: DMatrix::zeros(n, n),
            wrench_reflectivity: DMatrix::zeros(n, 6),
        };
        for j in 0..6 {
            let r = row_of(Var::Pose(j))?;
            for c in 0..n {
                matrices.jacobian[(j, c)] = -g[(r, c)];
            }
            for c in 0..6 {
                matrices.compliance[(j, c)] = -g[(r, n + c)];
            }
        }
        for i in 0..n {
            let r = row_of(Var::Tau(i))?;
            for c in 0..n {
                matrices.input_stiffness[(i, c)] = -g[(r, c)];
            }
            for c in 0..6 {
                matrices.wrench_reflectivity[(i, c)] = -g[(r, n + c)];
            }
        }
        Some(matrices)
    }

    /// [`stability_margin`] at a solved `state`, m/N, with no allocation: infinite when the
    /// equilibrium is not stable with the actuators held or its compliance cannot be
    /// computed (the gate, the referee and the workspace tools all read it so).
    pub fn stability_margin(&mut self, state: &RobotState) -> f64 {
        self.compliance(state).map_or(f64::INFINITY, |c| {
            stability_margin(&c, &state.pose.rotation)
        })
    }

    /// The compliance `C` alone at a solved `state` (as in [`Self::compute`]), with no
    /// allocation: what the teleoperation gate needs on every candidate step.
    pub fn compliance(&mut self, state: &RobotState) -> Option<Matrix6<f64>> {
        let n = self.robot.leg_count();
        self.linearise(state, n..n + 6)?;
        let k = self.unknown_count;
        let mut compliance = Matrix6::zeros();
        for j in 0..6 {
            let r = self.vars[..k].iter().position(|v| *v == Var::Pose(j))?;
            for c in 0..6 {
                compliance[(j, c)] = -self.g[(r, n + c)];
            }
        }
        Some(compliance)
    }

    /// Fills the columns `columns` of `G = -[B_gamma|B_g|B_tau]^-1 [B_q | B_w]` (0..n the
    /// actuators, n..n + 6 the wrench) at `state`; `None` if the state does not fit the
    /// robot, the square block is singular or a column is not finite.
    fn linearise(&mut self, state: &RobotState, columns: std::ops::Range<usize>) -> Option<()> {
        if state.legs.len() != self.robot.leg_count() {
            return None;
        }
        integrate_with_jacobian(
            &self.robot,
            state,
            &mut self.tips,
            &self.vars,
            &mut self.b_full,
            &mut self.rows_scratch,
            &mut self.column_scratch[..self.robot.rows_per_rod()],
        );
        let k = self.unknown_count;
        // [B_gamma | B_g | B_tau] is square (F_qw has as many unknowns as equations): factor
        // it once and solve for the columns asked of [B_q | B_w].
        self.b_unknown.copy_from(&self.b_full.columns(0, k));
        if !lu_factor(&mut self.b_unknown, &mut self.pivots) {
            return None;
        }
        for c in columns {
            let mut column = self.g.column_mut(c);
            column.copy_from(&self.b_full.column(k + c));
            lu_solve(&self.b_unknown, &self.pivots, column.as_mut_slice());
            if column.iter().any(|x| !x.is_finite()) {
                return None;
            }
        }
        Some(())
    }
}

/// How far an equilibrium is from losing its stability with the actuators held: the
/// largest translational compliance of the end effector (m/N, the softest direction's
/// displacement per newton, base frame), infinite when the equilibrium is not stable.
///
/// With the actuators held, a stable equilibrium of the conservative rod structure has a
/// positive definite compliance: expressed in the base frame (`diag(R, R) C`, twist and
/// wrench both global) its symmetric part is. Approaching a limit point (an elastic
/// snap-through, seed Sec. 3.7.4) one eigenvalue grows without bound, and past it the
/// matrix is indefinite: the robot would jump to another branch on its own. The check
/// is unit-free (Cholesky of the whole 6 x 6), the margin is in m/N.
pub fn stability_margin(compliance: &Matrix6<f64>, platform_rotation: &UnitQuaternion<f64>) -> f64 {
    let r = platform_rotation.to_rotation_matrix().into_inner();
    let mut global = *compliance;
    for block in [0, 3] {
        let rows = r * compliance.fixed_view::<3, 6>(block, 0);
        global.fixed_view_mut::<3, 6>(block, 0).copy_from(&rows);
    }
    let symmetric = (global + global.transpose()) * 0.5;
    if !symmetric.iter().all(|x| x.is_finite()) || symmetric.cholesky().is_none() {
        return f64::INFINITY;
    }
    let translational = symmetric.fixed_view::<3, 3>(0, 0).into_owned();
    translational.symmetric_eigenvalues().max()
}
