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

use nalgebra::{Complex, DMatrix, DVector, Matrix6, Schur, Vector6};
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
/// (the largest modulus of its eigenvalues); `None` where `K_p` is singular. The forces
/// are read unfiltered, as in the seed's simulation.
pub fn loop_radius(m: &KinetostaticMatrices, k_p: &DMatrix<f64>, alpha: f64) -> Option<f64> {
    loop_radius_filtered(m, k_p, alpha, &SampledFilter::passthrough())
}

/// A linear filter sampled once a control step, in state space:
/// `x' = A x + B u`, `y = C x + D u` (scalar input and output, one copy per leg).
#[derive(Debug, Clone, PartialEq)]
pub struct SampledFilter {
    a: DMatrix<f64>,
    b: DVector<f64>,
    c: DVector<f64>,
    d: f64,
}

impl SampledFilter {
    /// No filter: the reading as it is (no state, `D = 1`).
    pub fn passthrough() -> Self {
        Self {
            a: DMatrix::zeros(0, 0),
            b: DVector::zeros(0),
            c: DVector::zeros(0),
            d: 1.0,
        }
    }

    /// A cascade of biquad sections, each `[b0, b1, b2, a1, a2]` with
    /// `y = b0 x + b1 x' + b2 x'' - a1 y' - a2 y''` (e.g. the daemon's Butterworth,
    /// `pcr_teleop::sensing::LowPass::sections`), in cascade order. Each section is
    /// realised in transposed direct form II: states `s1 = y - b0 x` and `s2`,
    /// `s1' = (b1 - a1 b0) x - a1 s1 + s2`, `s2' = (b2 - a2 b0) x - a2 s1`.
    pub fn from_sections(sections: &[[f64; 5]]) -> Self {
        sections
            .iter()
            .fold(Self::passthrough(), |filter, &[b0, b1, b2, a1, a2]| {
                let section = Self {
                    a: DMatrix::from_row_slice(2, 2, &[-a1, 1.0, -a2, 0.0]),
                    b: DVector::from_vec(vec![b1 - a1 * b0, b2 - a2 * b0]),
                    c: DVector::from_vec(vec![1.0, 0.0]),
                    d: b0,
                };
                filter.then(&section)
            })
    }

    /// This filter followed by `next` (its output is `next`'s input).
    fn then(&self, next: &Self) -> Self {
        let (m1, m2) = (self.b.len(), next.b.len());
        let mut a = DMatrix::zeros(m1 + m2, m1 + m2);
        a.view_mut((0, 0), (m1, m1)).copy_from(&self.a);
        a.view_mut((m1, m1), (m2, m2)).copy_from(&next.a);
        a.view_mut((m1, 0), (m2, m1))
            .copy_from(&(&next.b * self.c.transpose()));
        let mut b = DVector::zeros(m1 + m2);
        b.rows_mut(0, m1).copy_from(&self.b);
        b.rows_mut(m1, m2).copy_from(&(&next.b * self.d));
        let mut c = DVector::zeros(m1 + m2);
        c.rows_mut(0, m1).copy_from(&(&self.c * next.d));
        c.rows_mut(m1, m2).copy_from(&next.c);
        Self {
            a,
            b,
            c,
            d: self.d * next.d,
        }
    }

    /// The number of states.
    pub fn order(&self) -> usize {
        self.b.len()
    }
}

/// The spectral radius of the loop with the forces read through `filter` (one copy per
/// leg), the plant being the linearised robot at the control rate: the legs reach each
/// step's setpoint before the next reading, where `tau - tau* = K (q - q*)`. With `s` the
/// setpoint's deviation from the fixed point and `x` the filters' states scaled by
/// `K_p^-1`, one step is `s' = ((1 - alpha) I - alpha D G) s - alpha (C (x) I) x` and
/// `x' = (B (x) I) G s + (A (x) I) x`, `G = K_p^-1 K`. In a basis that makes `G`
/// triangular (Schur) the step is block-triangular, so its eigenvalues are those of the
/// scalar loops `[[1 - alpha - alpha D g, -alpha C], [g B, A]]` over the eigenvalues `g`
/// of `G`. The loop converges when the radius is below 1; without a filter it is
/// [`loop_radius`]'s. `None` where `K_p` is singular or an eigenvalue problem does not
/// converge.
pub fn loop_radius_filtered(
    m: &KinetostaticMatrices,
    k_p: &DMatrix<f64>,
    alpha: f64,
    filter: &SampledFilter,
) -> Option<f64> {
    let g = k_p.clone().try_inverse()? * &m.input_stiffness;
    let mut radius: f64 = 0.0;
    for eigenvalue in eigenvalues(g)?.iter() {
        radius = radius.max(spectral_radius(scalar_loop(filter, alpha, *eigenvalue))?);
    }
    radius.is_finite().then_some(radius)
}

/// The scalar loop of one eigenvalue `g` of `K_p^-1 K` as a real matrix: itself when `g`
/// is real, else the real form `[[Re, -Im], [Im, Re]]` of the complex one (the same
/// eigenvalues and their conjugates). The loop is affine in `g`: `M0 + g M1`.
fn scalar_loop(filter: &SampledFilter, alpha: f64, g: Complex<f64>) -> DMatrix<f64> {
    let (constant, per_g) = scalar_loop_parts(filter, alpha);
    if g.im.abs() <= 1e-12 * g.norm().max(1.0) {
        return constant + per_g * g.re;
    }
    let real = &constant + &per_g * g.re;
    let imaginary = per_g * g.im;
    let size = real.nrows();
    let mut form = DMatrix::zeros(2 * size, 2 * size);
    form.view_mut((0, 0), (size, size)).copy_from(&real);
    form.view_mut((size, size), (size, size)).copy_from(&real);
    form.view_mut((0, size), (size, size))
        .copy_from(&(-&imaginary));
    form.view_mut((size, 0), (size, size)).copy_from(&imaginary);
    form
}

/// `M0 = [[1 - alpha, -alpha C], [0, A]]` and `M1 = [[-alpha D, 0], [B, 0]]`, the parts
/// of the scalar loop `M0 + g M1`.
fn scalar_loop_parts(filter: &SampledFilter, alpha: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let states = filter.order();
    let mut constant = DMatrix::zeros(1 + states, 1 + states);
    let mut per_g = DMatrix::zeros(1 + states, 1 + states);
    constant[(0, 0)] = 1.0 - alpha;
    per_g[(0, 0)] = -alpha * filter.d;
    constant
        .view_mut((0, 1), (1, states))
        .copy_from(&(filter.c.transpose() * -alpha));
    constant
        .view_mut((1, 1), (states, states))
        .copy_from(&filter.a);
    per_g.view_mut((1, 0), (states, 1)).copy_from(&filter.b);
    (constant, per_g)
}

/// Iterations the Schur decomposition may take (a matrix that needs more is refused
/// rather than waited for).
const SCHUR_ITERATIONS: usize = 10_000;

/// The eigenvalues of a real square matrix, `None` when the decomposition does not
/// converge.
fn eigenvalues(matrix: DMatrix<f64>) -> Option<DVector<Complex<f64>>> {
    Some(Schur::try_new(matrix, f64::EPSILON, SCHUR_ITERATIONS)?.complex_eigenvalues())
}

/// The largest modulus of the eigenvalues of a real square matrix.
fn spectral_radius(matrix: DMatrix<f64>) -> Option<f64> {
    Some(
        eigenvalues(matrix)?
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max),
    )
}

/// Damping candidates tried, from the plain law (1) down.
const ALPHA_STEPS: usize = 200;

/// The damping for gain `k_p`: 1 (the plain law of eq. 5.5) when the loop converges with
/// it, else the `alpha` in (0, 1) with the smallest loop radius; `None` when no damping
/// makes the loop converge. Returns `(alpha, radius)`.
pub fn damping_for(m: &KinetostaticMatrices, k_p: &DMatrix<f64>) -> Option<(f64, f64)> {
    damping_for_filtered(m, k_p, &SampledFilter::passthrough())
}

/// [`damping_for`] with the forces read through `filter` ([`loop_radius_filtered`]):
/// the damping a loop that reads filtered forces (the daemon's stiffness mode) needs,
/// since a filter's lag can make a loop diverge that converges unfiltered.
pub fn damping_for_filtered(
    m: &KinetostaticMatrices,
    k_p: &DMatrix<f64>,
    filter: &SampledFilter,
) -> Option<(f64, f64)> {
    let plain = loop_radius_filtered(m, k_p, 1.0, filter)?;
    if plain < 1.0 {
        return Some((1.0, plain));
    }
    (1..ALPHA_STEPS)
        .filter_map(|k| {
            let alpha = k as f64 / ALPHA_STEPS as f64;
            loop_radius_filtered(m, k_p, alpha, filter).map(|radius| (alpha, radius))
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

    /// A first-order low-pass at `cutoff_hz` sampled at `sample_hz` (bilinear
    /// transform of `1 / (1 + s)`), as a section `[b0, b1, b2, a1, a2]`.
    fn one_pole(cutoff_hz: f64, sample_hz: f64) -> [f64; 5] {
        let k = (std::f64::consts::PI * cutoff_hz / sample_hz).tan();
        [
            k / (k + 1.0),
            k / (k + 1.0),
            0.0,
            (k - 1.0) / (k + 1.0),
            0.0,
        ]
    }

    /// The scalar loop stepped by its difference equations (no state space): the
    /// setpoint's deviation at each step, from 1 with the filters at rest.
    fn simulate_scalar(
        stiffness: f64,
        gain: f64,
        alpha: f64,
        sections: &[[f64; 5]],
        steps: usize,
    ) -> Vec<f64> {
        let mut setpoint = 1.0;
        let mut history = vec![[0.0_f64; 4]; sections.len()];
        let mut trace = Vec::with_capacity(steps);
        for _ in 0..steps {
            let tau = stiffness * setpoint;
            let read = sections.iter().zip(&mut history).fold(tau, |x, (c, h)| {
                let [b0, b1, b2, a1, a2] = *c;
                let y = b0 * x + b1 * h[0] + b2 * h[1] - a1 * h[2] - a2 * h[3];
                *h = [x, h[0], y, h[2]];
                y
            });
            setpoint = (1.0 - alpha) * setpoint - alpha * read / gain;
            trace.push(setpoint);
        }
        trace
    }

    /// The rate `|s_k| ~ r^k` of a trace: the growth of its envelope (the largest value
    /// over a window, an oscillating mode included) from one window to a later one.
    fn envelope_rate(trace: &[f64]) -> f64 {
        let window = 50;
        let peak = |from: usize| {
            trace[from..from + window]
                .iter()
                .fold(0.0_f64, |a, v| a.max(v.abs()))
        };
        let (early, late) = (200, trace.len() - window);
        (peak(late) / peak(early)).powf(1.0 / (late - early) as f64)
    }

    #[test]
    fn a_lagging_filter_can_make_a_converging_loop_diverge() {
        // k = 3, K_p = k_p I: the unfiltered factor is 1 - alpha - alpha k / k_p. The
        // filtered radii are the largest roots of the characteristic polynomial
        // D(z) (z - 1 + alpha) + alpha (k / k_p) N(z), H = N / D the two one-pole
        // sections, found independently (numpy.roots).
        let m = diagonal(2.0, 0.5, 3.0, 4.0);
        let lag = [one_pole(2.0, 25.0), one_pole(2.0, 25.0)];
        let filter = SampledFilter::from_sections(&lag);
        assert_eq!(filter.order(), 4);
        let unit = |r: Option<f64>| r.unwrap_or(f64::NAN);
        let cases = [
            (6.0, 1.0, 0.669_187_606_888),
            (0.375, 0.2, 1.046_199_804_252),
            (0.375, 0.1, 0.985_513_218_869),
        ];
        for (k_p, alpha, expected) in cases {
            let gain = DMatrix::identity(6, 6) * k_p;
            let plain = unit(loop_radius(&m, &gain, alpha));
            assert!(plain < 1.0, "unfiltered k_p {k_p} alpha {alpha}: {plain}");
            let lagged = unit(loop_radius_filtered(&m, &gain, alpha, &filter));
            assert!(
                (lagged - expected).abs() < 1e-9,
                "k_p {k_p} alpha {alpha}: {lagged}"
            );
            // The radius is the simulated loop's rate: |s_k| ~ radius^k.
            let rate = envelope_rate(&simulate_scalar(3.0, k_p, alpha, &lag, 800));
            assert!(
                (rate - lagged).abs() < 5e-3,
                "k_p {k_p}: {rate} vs {lagged}"
            );
        }
        let passthrough = SampledFilter::passthrough();
        let gain = DMatrix::identity(6, 6) * 6.0;
        assert_eq!(
            loop_radius_filtered(&m, &gain, 1.0, &passthrough),
            loop_radius(&m, &gain, 1.0)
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
