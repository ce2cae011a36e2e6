//! Passive stiffness control (seed Sec. 5.2): the actuator-space gain that gives the robot
//! a chosen tip compliance, whether the control loop converges with it, and the
//! simulation of seed Fig. 5.3.
//!
//! The control law is eq. 5.5, `tau = tau_d - K_p (q - q_d)`, with `q_d`, `tau_d` the
//! inverse solution at zero load. With eq. 4.1 (`dx = J dq + C dw`, `dtau = K dq + W dw`)
//! the closed loop's compliance is `C_d = J (-K_p - K)^-1 W + C` (eq. 5.10), so a desired
//! `C_d` takes `K_p = -K - [J^-1 (C_d - C) W^-1]^-1`. The seed prints eq. 5.11 with a `+`
//! before the bracket, which eq. 5.10 does not give: with it the loop settles at
//! `2C - C_d` (the wrong side of the robot's own compliance), with the `-` at `C_d`.
//!
//! The L12 actuators take positions, so the law runs solved for `q`:
//! `q = q_d - K_p^-1 (tau - tau_d)`, fed with the measured actuator forces. Iterated
//! against the robot (each new `q` moves it, which changes `tau`), the error goes as
//! `e_{k+1} = -K_p^-1 K e_k` near the fixed point, so it converges only if that matrix's
//! spectral radius is below 1. The seed needed a damping term for `C_d = 8C` (eq. 5.12,
//! `tau = alpha (...) + (1 - alpha) tau_old`); in positions the same blend is
//! `q = alpha q_law + (1 - alpha) q_old`, whose iteration matrix is
//! `(1 - alpha) I - alpha K_p^-1 K`.

use nalgebra::{DMatrix, Matrix6, Vector6};
use pcr_model::{Formulation, KinetostaticMatrices, Robot, RobotState, Solver, SolverOptions};
use serde::Serialize;

/// The gain for the desired compliance `c_d` at the pose of `m`, eq. 5.10 solved for
/// `K_p` (eq. 5.11 with its sign corrected, see the module); `None` where `J`, `W`,
/// `C_d - C` or the bracket is singular (e.g. `C_d = C`: no control at all).
pub fn gain_for_compliance(m: &KinetostaticMatrices, c_d: &Matrix6<f64>) -> Option<DMatrix<f64>> {
    let j_inv = m.jacobian.clone().try_inverse()?;
    let w_inv = m.wrench_reflectivity.clone().try_inverse()?;
    let difference = DMatrix::from_fn(6, 6, |r, k| c_d[(r, k)] - m.compliance[(r, k)]);
    let bracket = j_inv * difference * w_inv;
    let k_p = -bracket.try_inverse()? - &m.input_stiffness;
    k_p.iter().all(|x| x.is_finite()).then_some(k_p)
}

/// The closed loop's compliance with gain `k_p` (eq. 5.10), to check a gain against the
/// compliance it was made for; `None` where `-K_p - K` is singular.
pub fn closed_loop_compliance(
    m: &KinetostaticMatrices,
    k_p: &DMatrix<f64>,
) -> Option<Matrix6<f64>> {
    let inner = (-k_p - &m.input_stiffness).try_inverse()?;
    let through_q = &m.jacobian * inner * &m.wrench_reflectivity;
    Some(Matrix6::from_fn(|r, k| {
        through_q[(r, k)] + m.compliance[(r, k)]
    }))
}

/// The spectral radius of the loop's iteration matrix `(1 - alpha) I - alpha K_p^-1 K`
/// (the largest modulus of its eigenvalues); `None` where `K_p` is singular.
pub fn loop_radius(m: &KinetostaticMatrices, k_p: &DMatrix<f64>, alpha: f64) -> Option<f64> {
    let n = k_p.nrows();
    let a = k_p.clone().try_inverse()? * &m.input_stiffness;
    let iteration = DMatrix::identity(n, n) * (1.0 - alpha) - a * alpha;
    let radius = iteration
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    radius.is_finite().then_some(radius)
}

/// Damping candidates tried, from the plain law (1) down.
const ALPHA_STEPS: usize = 200;

/// The damping for gain `k_p`: 1 (the plain law of eq. 5.5) when the loop converges with
/// it, else the `alpha` in (0, 1) with the smallest loop radius; `None` when no damping
/// makes the loop converge. Returns `(alpha, radius)`.
pub fn damping_for(m: &KinetostaticMatrices, k_p: &DMatrix<f64>) -> Option<(f64, f64)> {
    let plain = loop_radius(m, k_p, 1.0)?;
    if plain < 1.0 {
        return Some((1.0, plain));
    }
    (1..ALPHA_STEPS)
        .filter_map(|k| {
            let alpha = k as f64 / ALPHA_STEPS as f64;
            loop_radius(m, k_p, alpha).map(|radius| (alpha, radius))
        })
        .filter(|(_, radius)| *radius < 1.0)
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// One step of the simulated loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LoopStep {
    /// The end effector's displacement from the unloaded pose, global frame, m.
    pub displacement_m: [f64; 3],
    /// The largest actuator force magnitude, N.
    pub max_actuator_force_n: f64,
}

/// Why the loop could not be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoopError {
    /// The forward solve of the loaded robot did not converge at step `step`.
    #[error("the loaded robot's forward solve did not converge at step {step}")]
    Plant {
        /// The step.
        step: usize,
    },
    /// `K_p` is singular: the law cannot be solved for `q`.
    #[error("K_p is singular: the control law cannot be solved for q")]
    SingularGain,
}

/// Simulates the loop as the seed's Fig. 5.3 does: the robot (the forward model under tip
/// wrench `load`) starts at the unloaded inverse solution `desired` (`q_d`, `tau_d`), and
/// each of `steps` steps reads its actuator forces and commands
/// `q = alpha (q_d - K_p^-1 (tau - tau_d)) + (1 - alpha) q`. Returns the displacement and
/// the largest actuator force at each step, the first at `q_d`.
pub fn simulate_loop(
    robot: &Robot,
    desired: &RobotState,
    k_p: &DMatrix<f64>,
    alpha: f64,
    load: &Vector6<f64>,
    steps: usize,
) -> Result<Vec<LoopStep>, LoopError> {
    let k_p_inv = k_p.clone().try_inverse().ok_or(LoopError::SingularGain)?;
    let q_d = leg_vector(desired, |leg| leg.q_m);
    let tau_d = leg_vector(desired, |leg| leg.tau_n);
    let mut plant = Solver::new(
        robot.clone(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    );
    let mut state = desired.clone();
    state.wrench = *load;
    let mut trace = Vec::with_capacity(steps);
    for step in 0..steps {
        plant
            .solve(&mut state)
            .map_err(|_| LoopError::Plant { step })?;
        let offset = state.pose.translation.vector - desired.pose.translation.vector;
        let tau = leg_vector(&state, |leg| leg.tau_n);
        trace.push(LoopStep {
            displacement_m: offset.into(),
            max_actuator_force_n: tau.amax(),
        });
        let q_law = &q_d - &k_p_inv * (tau - &tau_d);
        for (leg, law) in state.legs.iter_mut().zip(q_law.iter()) {
            leg.q_m = alpha * law + (1.0 - alpha) * leg.q_m;
        }
    }
    Ok(trace)
}

/// One per-leg variable of `state` as a vector.
fn leg_vector(
    state: &RobotState,
    value: impl Fn(&pcr_model::LegState) -> f64,
) -> nalgebra::DVector<f64> {
    nalgebra::DVector::from_iterator(state.legs.len(), state.legs.iter().map(value))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_matrices::diagonal;

    #[test]
    fn the_gain_of_eq_5_11_gives_the_compliance_it_was_made_for() {
        // Scalars: c_d = c + j w / (-k_p - k), so k_p = -k - j w / (c_d - c).
        let m = diagonal(2.0, 0.5, 3.0, 4.0);
        let c_d = Matrix6::identity() * 6.0;
        let k_p = gain_for_compliance(&m, &c_d).unwrap_or_else(|| DMatrix::zeros(6, 6));
        let expected = -3.0 - 4.0 * 0.5 / (6.0 - 2.0);
        assert!((k_p[(0, 0)] - expected).abs() < 1e-12, "{k_p}");
        assert!(k_p[(0, 1)].abs() < 1e-12);
        let back = closed_loop_compliance(&m, &k_p).unwrap_or_else(Matrix6::zeros);
        assert!((back - c_d).norm() < 1e-12, "{back}");
        assert!(
            gain_for_compliance(&m, &m.compliance).is_none(),
            "C_d = C: no gain"
        );
    }

    #[test]
    fn damping_is_taken_only_when_the_plain_loop_would_diverge() {
        // Scalars: the iteration factor is 1 - alpha (1 + k / k_p), here with k = 3.
        let m = diagonal(2.0, 0.5, 3.0, 4.0);
        let converging = DMatrix::identity(6, 6) * 6.0; // plain: 1 - 1.5 = -0.5
        assert_eq!(damping_for(&m, &converging), Some((1.0, 0.5)));
        let diverging = DMatrix::identity(6, 6) * 2.0; // plain: -1.5; alpha 0.4 gives 0
        let (alpha, radius) = damping_for(&m, &diverging).unwrap_or((f64::NAN, f64::NAN));
        assert!(
            (alpha - 0.4).abs() < 1e-12 && radius < 1e-9,
            "{alpha} {radius}"
        );
        let hopeless = DMatrix::identity(6, 6) * -2.0; // 1 + 0.5 alpha > 1 for any alpha
        assert_eq!(damping_for(&m, &hopeless), None);
        assert!((loop_radius(&m, &hopeless, 0.5).unwrap_or(0.0) - 1.25).abs() < 1e-12);
    }
}
