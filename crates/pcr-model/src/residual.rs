//! The boundary-condition residual `b(g_e, q, w, tau, gamma)` of eq. 3.18, its variables,
//! and its Jacobian with the per-rod block structure (rod `i`'s columns come from one
//! integration of rod `i` with tangents).

use nalgebra::{DMatrix, Vector6};

use crate::arrowhead::Arrowhead;
use crate::robot::{retract_pose, LegState, Quantity, Robot, RobotState};
use crate::rod::{RodState, RodTangent};

/// One scalar variable of the residual.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Var {
    /// `gamma[k]` of leg `i`.
    Gamma(usize, usize),
    /// `tau_i`.
    Tau(usize),
    /// `q_i`.
    Q(usize),
    /// Component `j` of a body-frame pose increment `[v; w]`.
    Pose(usize),
    /// Component `j` of the wrench `[F; M]`.
    Wrench(usize),
}

impl Var {
    /// The leg whose integration this variable affects, if any.
    pub fn leg(self) -> Option<usize> {
        match self {
            Var::Gamma(i, _) | Var::Tau(i) | Var::Q(i) => Some(i),
            Var::Pose(_) | Var::Wrench(_) => None,
        }
    }

    /// Physical kind of this variable.
    pub fn quantity(self, robot: &Robot) -> Quantity {
        match self {
            Var::Gamma(_, k) => robot.gamma_quantity(k),
            Var::Tau(_) => Quantity::Force,
            Var::Q(_) => Quantity::Position,
            Var::Pose(j) if j < 3 => Quantity::Position,
            Var::Pose(_) => Quantity::Angle,
            Var::Wrench(j) if j < 3 => Quantity::Force,
            Var::Wrench(_) => Quantity::Moment,
        }
    }
}

/// Number of residual rows of a robot: `rows_per_rod * n + 6`.
pub fn residual_len(robot: &Robot) -> usize {
    robot.rows_per_rod() * robot.leg_count() + 6
}

/// The residual Jacobian's bordered block-diagonal form for the unknowns `vars`, if it has
/// one: every rod's own unknowns, rod by rod and as many as its distal rows, then as many
/// shared unknowns (pose, wrench) as there are equilibrium rows. Rod `i`'s distal rows then
/// depend on its own block and the shared columns only (see [`crate::arrowhead`]).
pub fn jacobian_layout(robot: &Robot, vars: &[Var]) -> Option<Arrowhead> {
    let layout = Arrowhead {
        block: robot.rows_per_rod(),
        blocks: robot.leg_count(),
        border: 6,
    };
    let body = layout.block * layout.blocks;
    let grouped = vars.len() == layout.size()
        && (vars.iter().enumerate()).all(|(k, var)| match k < body {
            true => var.leg() == Some(k / layout.block),
            false => var.leg().is_none(),
        });
    grouped.then_some(layout)
}

/// Physical kind of residual row `r`.
pub fn row_quantity(robot: &Robot, r: usize) -> Quantity {
    let rod_rows = robot.rows_per_rod() * robot.leg_count();
    match r.checked_sub(rod_rows) {
        None => robot.distal_row_quantity(r % robot.rows_per_rod()),
        Some(j) if j < 3 => Quantity::Force,
        Some(_) => Quantity::Moment,
    }
}

/// Add `delta` to variable `var` of `state` (pose components accumulate into `twist`, which
/// the caller applies with [`retract_pose`]).
pub fn add_to_var(state: &mut RobotState, twist: &mut Vector6<f64>, var: Var, delta: f64) {
    match var {
        Var::Gamma(i, k) => state.legs[i].gamma[k] += delta,
        Var::Tau(i) => state.legs[i].tau_n += delta,
        Var::Q(i) => state.legs[i].q_m += delta,
        Var::Pose(j) => twist[j] += delta,
        Var::Wrench(j) => state.wrench[j] += delta,
    }
}

/// Integrate every rod of `state` into `tips`.
pub fn integrate_all(robot: &Robot, state: &RobotState, tips: &mut [RodState]) {
    for (i, tip) in tips.iter_mut().enumerate() {
        *tip = robot.rod_tip(i, &state.legs[i]);
    }
}

/// Evaluate the residual from already integrated `tips` into `out`.
pub fn assemble(robot: &Robot, state: &RobotState, tips: &[RodState], out: &mut [f64]) {
    let rows = robot.rows_per_rod();
    let mut load = -state.wrench;
    for (i, tip) in tips.iter().enumerate() {
        robot.distal_residual(i, tip, &state.pose, &mut out[i * rows..(i + 1) * rows]);
        load += Robot::tip_load(tip, &state.pose);
    }
    let eq = rows * tips.len();
    out[eq..eq + 6].copy_from_slice(load.as_slice());
}

/// Finite-difference increment for a variable of this kind: `1e-6` of its characteristic
/// magnitude (used for central differences of algebraic maps only).
pub fn increment(robot: &Robot, var: Var) -> f64 {
    1e-6 * robot.characteristic(var.quantity(robot))
}

/// Most variables one rod can have (5 gamma entries, tau, q).
const MAX_ROD_VARS: usize = 7;

/// `leg` with `var` moved by `delta`.
fn moved(mut leg: LegState, var: Var, delta: f64) -> LegState {
    match var {
        Var::Gamma(_, k) => leg.gamma[k] += delta,
        Var::Tau(_) => leg.tau_n += delta,
        Var::Q(_) => leg.q_m += delta,
        Var::Pose(_) | Var::Wrench(_) => {}
    }
    leg
}

/// Tip tangents of rod `i` for its variables `cols`: start tangents from central differences
/// of the (algebraic) proximal conditions, propagated through the integrator (see
/// [`crate::rod::RodModel::integrate_with_tangents`]), plus the tip derivative times the
/// change of free length.
///
/// `tip` is the rod's integrated tip; `None` takes it from the tangent pass itself (which
/// then must run on the model's grid, so that it equals [`Robot::rod_tip`]). Returns the tip.
fn rod_tip_tangents(
    robot: &Robot,
    i: usize,
    leg: &LegState,
    tip: Option<&RodState>,
    cols: &[(usize, Var)],
    steps: usize,
    tangents: &mut [RodTangent; MAX_ROD_VARS],
) -> RodState {
    let (start, length) = robot.rod_start(i, leg);
    let mut dlength = [0.0; MAX_ROD_VARS];
    for (t, &(_, var)) in cols.iter().enumerate() {
        let h = increment(robot, var);
        let (plus, l_plus) = robot.rod_start(i, &moved(*leg, var, h));
        let (minus, l_minus) = robot.rod_start(i, &moved(*leg, var, -h));
        let direction = RodState::zero()
            .add_scaled(&plus, 0.5 / h)
            .add_scaled(&minus, -0.5 / h);
        tangents[t] = RodTangent::from_direction(&start, &direction);
        dlength[t] = (l_plus - l_minus) / (2.0 * h);
    }
    // Propagate only the tangents that start non-zero (e.g. q with a base plate and
    // torsionless joints moves only the length).
    let mut moving = [RodTangent::zero(); MAX_ROD_VARS];
    let mut owner = [0; MAX_ROD_VARS];
    let mut count = 0;
    for (t, tangent) in tangents.iter().enumerate().take(cols.len()) {
        if *tangent != RodTangent::zero() {
            moving[count] = *tangent;
            owner[count] = t;
            count += 1;
        }
    }
    let model = robot.rod_model();
    macro_rules! propagate {
        ($n:literal) => {
            match moving.first_chunk_mut::<$n>() {
                Some(first) => {
                    model.integrate_with_tangents(&start, first, length, steps, |_, _| {})
                }
                None => robot.rod_tip(i, leg),
            }
        };
    }
    // No tangent to move, or no free length (a NaN tip, see `Robot::rod_tip`): no pass.
    let pass_tip = match count {
        _ if count == 0 || length.is_nan() || length <= 0.0 => match tip {
            Some(tip) => *tip,
            None => robot.rod_tip(i, leg),
        },
        1 => propagate!(1),
        2 => propagate!(2),
        3 => propagate!(3),
        4 => propagate!(4),
        5 => propagate!(5),
        6 => propagate!(6),
        _ => propagate!(7),
    };
    for (tangent, &t) in moving.iter().zip(&owner).take(count) {
        tangents[t] = *tangent;
    }
    let tip = tip.copied().unwrap_or(pass_tip);
    let tip_rate = model.derivative_as_tangent(&tip);
    for (tangent, dl) in tangents.iter_mut().zip(dlength).take(cols.len()) {
        *tangent = tangent.add_scaled(&tip_rate, dl);
    }
    tip
}

/// Rows of residual column `column` for a rod-tip tangent: central differences of the
/// (algebraic) distal conditions and tip load along it.
#[allow(clippy::too_many_arguments)]
fn tangent_rows(
    robot: &Robot,
    i: usize,
    tip: &RodState,
    tangent: &RodTangent,
    pose: &nalgebra::Isometry3<f64>,
    mut column: nalgebra::DVectorViewMut<f64>,
    plus: &mut [f64],
    minus: &mut [f64],
) {
    let l = robot.characteristic(Quantity::Position);
    let f = robot.characteristic(Quantity::Force);
    let m = robot.characteristic(Quantity::Moment);
    let size = (tangent.position_m.amax() / l)
        .max(tangent.rotation.amax())
        .max(tangent.force_n.amax() / f)
        .max(tangent.moment_nm.amax() / m);
    if size == 0.0 || !size.is_finite() {
        column.fill(if size == 0.0 { 0.0 } else { f64::NAN });
        return;
    }
    let eps = 1e-6 / size;
    let tip_plus = tip.add_tangent(tangent, eps);
    let tip_minus = tip.add_tangent(tangent, -eps);
    robot.distal_residual(i, &tip_plus, pose, plus);
    robot.distal_residual(i, &tip_minus, pose, minus);
    let rows = robot.rows_per_rod();
    for k in 0..rows {
        column[i * rows + k] = (plus[k] - minus[k]) / (2.0 * eps);
    }
    let load = (Robot::tip_load(&tip_plus, pose) - Robot::tip_load(&tip_minus, pose)) / (2.0 * eps);
    let eq = rows * robot.leg_count();
    for k in 0..6 {
        column[eq + k] = load[k];
    }
}

/// Residual rows of a pose column: central differences (no integration: tips are fixed).
fn pose_rows(
    robot: &Robot,
    state: &RobotState,
    tips: &[RodState],
    j: usize,
    mut column: nalgebra::DVectorViewMut<f64>,
    plus: &mut [f64],
    minus: &mut [f64],
) {
    let h = increment(robot, Var::Pose(j));
    let mut twist = Vector6::zeros();
    twist[j] = h;
    let pose_plus = retract_pose(&state.pose, &twist);
    let pose_minus = retract_pose(&state.pose, &(-twist));
    let rows = robot.rows_per_rod();
    let mut load = Vector6::zeros();
    for (i, tip) in tips.iter().enumerate() {
        robot.distal_residual(i, tip, &pose_plus, plus);
        robot.distal_residual(i, tip, &pose_minus, minus);
        for k in 0..rows {
            column[i * rows + k] = (plus[k] - minus[k]) / (2.0 * h);
        }
        load += Robot::tip_load(tip, &pose_plus) - Robot::tip_load(tip, &pose_minus);
    }
    let eq = rows * tips.len();
    for k in 0..6 {
        column[eq + k] = load[k] / (2.0 * h);
    }
}

/// Jacobian `db/dvar` (unscaled) at `state`, whose rods are integrated in `tips`, into the
/// columns of `out` (one per entry of `vars`). A rod's columns come from tangents integrated
/// alongside that rod only (one pass per rod; the derivative of the model to the
/// integrator's order, see [`crate::rod::RodModel::integrate_with_tangents`]); pose columns
/// from central differences of the distal conditions; wrench columns are exact.
/// `plus`/`minus` are scratch buffers of one rod's rows.
pub fn jacobian(
    robot: &Robot,
    state: &RobotState,
    tips: &[RodState],
    vars: &[Var],
    out: &mut DMatrix<f64>,
    plus: &mut [f64],
    minus: &mut [f64],
) {
    let steps = robot.params().integration_steps;
    jacobian_on_grid(robot, state, tips, vars, steps, out, plus, minus);
}

/// [`jacobian`] with the rod tangents integrated on a grid of `steps` steps instead of the
/// model's: tangents on a coarser grid, which differ from the model's by that grid's
/// truncation error. Good enough for Newton directions at a fraction of the cost
/// (the solver's use); use [`jacobian`] where the derivative itself is the result.
#[allow(clippy::too_many_arguments)]
pub fn jacobian_on_grid(
    robot: &Robot,
    state: &RobotState,
    tips: &[RodState],
    vars: &[Var],
    steps: usize,
    out: &mut DMatrix<f64>,
    plus: &mut [f64],
    minus: &mut [f64],
) {
    out.fill(0.0);
    shared_columns(robot, state, tips, vars, out, plus, minus);
    for (i, tip) in tips.iter().enumerate() {
        rod_columns(robot, state, i, Some(tip), vars, steps, out, plus, minus);
    }
}

/// [`jacobian`] of a state whose rods are not integrated yet: each rod's tip (written to
/// `tips`, identical to [`integrate_all`]'s) comes out of its tangent pass, which saves one
/// integration per rod.
pub fn integrate_with_jacobian(
    robot: &Robot,
    state: &RobotState,
    tips: &mut [RodState],
    vars: &[Var],
    out: &mut DMatrix<f64>,
    plus: &mut [f64],
    minus: &mut [f64],
) {
    out.fill(0.0);
    let steps = robot.params().integration_steps;
    for (i, tip) in tips.iter_mut().enumerate() {
        *tip = rod_columns(robot, state, i, None, vars, steps, out, plus, minus);
    }
    shared_columns(robot, state, tips, vars, out, plus, minus);
}

/// The wrench (exact) and pose (central differences, no integration) columns.
fn shared_columns(
    robot: &Robot,
    state: &RobotState,
    tips: &[RodState],
    vars: &[Var],
    out: &mut DMatrix<f64>,
    plus: &mut [f64],
    minus: &mut [f64],
) {
    let eq = robot.rows_per_rod() * tips.len();
    for (c, &var) in vars.iter().enumerate() {
        match var {
            Var::Wrench(j) => out[(eq + j, c)] = -1.0,
            Var::Pose(j) => pose_rows(robot, state, tips, j, out.column_mut(c), plus, minus),
            Var::Gamma(..) | Var::Tau(_) | Var::Q(_) => {}
        }
    }
}

/// The columns of rod `i`'s variables, from one tangent pass on `steps` steps; `tip` as in
/// [`rod_tip_tangents`], whose tip it returns.
#[allow(clippy::too_many_arguments)]
fn rod_columns(
    robot: &Robot,
    state: &RobotState,
    i: usize,
    tip: Option<&RodState>,
    vars: &[Var],
    steps: usize,
    out: &mut DMatrix<f64>,
    plus: &mut [f64],
    minus: &mut [f64],
) -> RodState {
    let mut cols = [(0, Var::Pose(0)); MAX_ROD_VARS];
    let mut count = 0;
    for (c, &var) in vars.iter().enumerate() {
        if var.leg() == Some(i) && count < MAX_ROD_VARS {
            cols[count] = (c, var);
            count += 1;
        }
    }
    let cols = &cols[..count];
    let mut tangents = [RodTangent::zero(); MAX_ROD_VARS];
    let tip = rod_tip_tangents(robot, i, &state.legs[i], tip, cols, steps, &mut tangents);
    for (&(c, _), tangent) in cols.iter().zip(&tangents) {
        tangent_rows(
            robot,
            i,
            &tip,
            tangent,
            &state.pose,
            out.column_mut(c),
            plus,
            minus,
        );
    }
    tip
}
