//! How well each force-sensing formulation can know the tip wrench at a pose (seed Sec.
//! 5.1, eq. 5.1-5.3): the input uncertainties pushed through the linearised model.
//!
//! Linearised about a solved pose, the model is (eq. 4.1)
//! `dx = J dq + C dw` and `dtau = K dq + W dw`, `dx` the body-frame pose change. Each
//! sensing formulation solves these for `dw` from the inputs it measures:
//!
//! - `F_qtau` (actuation-based): `dw = W^-1 dtau - W^-1 K dq` (eq. 5.1);
//! - `F_gq` (deflection-based, pose and actuator positions): `dw = C^-1 dx - C^-1 J dq`
//!   (eq. 5.3);
//! - `F_gtau` (pose and actuator forces): eliminating `dq` with the second equation,
//!   `dw = M^-1 dx - M^-1 J K^-1 dtau` with `M = C - J K^-1 W`.
//!
//! With independent Gaussian input errors, the wrench covariance is `A S A^T` (eq. 5.2),
//! `A` the map above and `S` the inputs' diagonal covariance. A 95 % range `r` (as the
//! seed states its input accuracies) is taken as three standard deviations, so
//! `S = diag((r / 3)^2)`, and each output range is `3 sqrt(diag)`.
//! [`sampled_qtau_range`] checks the linearisation: it draws such errors and solves the
//! nonlinear `F_qtau` for each.

use nalgebra::{DMatrix, DVector, Vector6};
use pcr_model::{Formulation, KinetostaticMatrices, Robot, RobotState, Solver, SolverOptions};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xorshift::XorShiftRng;
use serde::Serialize;

/// The 95 % ranges of the inputs a sensing formulation measures, SI.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct InputRanges {
    /// Actuator force measurement, N (the seed: 0.1 N, from its load cells' data).
    pub tau_n: f64,
    /// Actuator position, m (the seed: 0.5 mm, the linear actuators' repeatability, for
    /// `F_qtau`; it takes 1 mm of "link length" for `F_gq`).
    pub q_m: f64,
    /// End-effector position from a tracker, m (the seed: 0.2 mm).
    pub position_m: f64,
    /// End-effector orientation from a tracker, rad. The seed gives none; 0.2 mrad is
    /// what its 0.2 would be on every pose row in SI.
    pub angle_rad: f64,
}

impl Default for InputRanges {
    /// The seed's Sec. 5.1 figures (with the assumed 0.2 mrad for orientation).
    fn default() -> Self {
        Self {
            tau_n: 0.1,
            q_m: 0.5e-3,
            position_m: 0.2e-3,
            angle_rad: 0.2e-3,
        }
    }
}

/// A sensing formulation of seed Sec. 3.5.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Sensing {
    /// Actuation-based: actuator positions and forces.
    #[serde(rename = "F_qtau")]
    ActuationQTau,
    /// Deflection-based: pose and actuator positions.
    #[serde(rename = "F_gq")]
    DeflectionGQ,
    /// Deflection-based: pose and actuator forces.
    #[serde(rename = "F_gtau")]
    DeflectionGTau,
}

impl Sensing {
    /// The three, in the seed's order.
    pub const ALL: [Sensing; 3] = [
        Sensing::ActuationQTau,
        Sensing::DeflectionGQ,
        Sensing::DeflectionGTau,
    ];

    /// The seed's symbol.
    pub fn symbol(self) -> &'static str {
        match self {
            Sensing::ActuationQTau => "F_qtau",
            Sensing::DeflectionGQ => "F_gq",
            Sensing::DeflectionGTau => "F_gtau",
        }
    }
}

/// The 95 % error range of the wrench one formulation senses.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WrenchBound {
    /// Which formulation.
    pub sensing: Sensing,
    /// Per wrench component `[Fx, Fy, Fz, Mx, My, Mz]` (N, N m; the global frame of `w`);
    /// infinite where the map does not exist (a singular `W`, `C` or `M`).
    pub range: [f64; 6],
    /// The largest force range, N.
    pub max_force_n: f64,
    /// The largest moment range, N m.
    pub max_moment_nm: f64,
}

/// The wrench bound of every formulation of [`Sensing::ALL`] at the pose of `m`.
pub fn wrench_bounds(m: &KinetostaticMatrices, inputs: &InputRanges) -> Vec<WrenchBound> {
    Sensing::ALL
        .iter()
        .map(|&s| wrench_bound(s, m, inputs))
        .collect()
}

/// The bound of one formulation at the pose of `m` (the daemon's live estimate takes
/// [`Sensing::ActuationQTau`]'s at every pose it senses at).
pub fn wrench_bound(
    sensing: Sensing,
    m: &KinetostaticMatrices,
    inputs: &InputRanges,
) -> WrenchBound {
    bound(
        sensing,
        error_map(sensing, m),
        &input_ranges(sensing, m, inputs),
    )
}

/// The `F_qtau` wrench's 95 % ranges found by sampling the nonlinear model rather than
/// linearising it (the Monte-Carlo check of eq. 5.2).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SampledRange {
    /// Per wrench component `[Fx, Fy, Fz, Mx, My, Mz]`: three standard deviations of the
    /// sensed wrench about its mean, N and N m.
    pub range: [f64; 6],
    /// Samples whose solve converged (the ranges are theirs).
    pub samples: usize,
    /// Samples whose solve did not converge (left out).
    pub failed: usize,
}

/// Samples `F_qtau` at the solved `state` of `robot`: each of `samples` draws moves every
/// actuator position and force by a Gaussian error whose three standard deviations are the
/// ranges of `inputs` (as eq. 5.2 takes them), solves `F_qtau` from `state` with those
/// inputs, and the wrench's spread over the draws is the range. Where the model is linear
/// over the inputs' errors this is [`wrench_bounds`]' `F_qtau` row; the draws come from
/// `seed` (a run replays).
pub fn sampled_qtau_range(
    robot: &Robot,
    state: &RobotState,
    inputs: &InputRanges,
    samples: usize,
    seed: u64,
) -> SampledRange {
    let mut solver = Solver::new(
        robot.clone(),
        Formulation::SensingQTau,
        SolverOptions::default(),
    );
    let mut rng = XorShiftRng::seed_from_u64(seed);
    let tau_error = Normal::new(0.0, inputs.tau_n / 3.0).ok();
    let q_error = Normal::new(0.0, inputs.q_m / 3.0).ok();
    let mut sensed = Vec::with_capacity(samples);
    for _ in 0..samples {
        let mut draw = state.clone();
        for leg in &mut draw.legs {
            leg.tau_n += tau_error.map_or(0.0, |d| d.sample(&mut rng));
            leg.q_m += q_error.map_or(0.0, |d| d.sample(&mut rng));
        }
        if solver.solve(&mut draw).is_ok() {
            sensed.push(draw.wrench);
        }
    }
    let n = sensed.len().max(1) as f64;
    let mean = sensed.iter().sum::<Vector6<f64>>() / n;
    let variance = sensed
        .iter()
        .map(|w| (w - mean).component_mul(&(w - mean)))
        .sum::<Vector6<f64>>()
        / (n - 1.0).max(1.0);
    SampledRange {
        range: std::array::from_fn(|k| 3.0 * variance[k].sqrt()),
        samples: sensed.len(),
        failed: samples - sensed.len(),
    }
}

/// The map `A` from the formulation's input errors to `dw`, or `None` if it is singular.
fn error_map(sensing: Sensing, m: &KinetostaticMatrices) -> Option<DMatrix<f64>> {
    let j = &m.jacobian;
    let c = DMatrix::from_fn(6, 6, |r, k| m.compliance[(r, k)]);
    let k = &m.input_stiffness;
    let w = &m.wrench_reflectivity;
    match sensing {
        Sensing::ActuationQTau => {
            let w_inv = inverse(w)?;
            let w_inv_k = &w_inv * k;
            Some(side_by_side(&w_inv, &(-w_inv_k)))
        }
        Sensing::DeflectionGQ => {
            let c_inv = inverse(&c)?;
            let c_inv_j = &c_inv * j;
            Some(side_by_side(&c_inv, &(-c_inv_j)))
        }
        Sensing::DeflectionGTau => {
            let k_inv = inverse(k)?;
            let j_k_inv = j * &k_inv;
            let m_inv = inverse(&(c - &j_k_inv * w))?;
            let through_tau = &m_inv * j_k_inv;
            Some(side_by_side(&m_inv, &(-through_tau)))
        }
    }
}

/// The formulation's input ranges, in the order of its map's columns.
fn input_ranges(sensing: Sensing, m: &KinetostaticMatrices, r: &InputRanges) -> DVector<f64> {
    let n = m.input_stiffness.nrows();
    let pose = [r.position_m; 3].into_iter().chain([r.angle_rad; 3]);
    let values: Vec<f64> = match sensing {
        Sensing::ActuationQTau => std::iter::repeat_n(r.tau_n, n)
            .chain(std::iter::repeat_n(r.q_m, n))
            .collect(),
        Sensing::DeflectionGQ => pose.chain(std::iter::repeat_n(r.q_m, n)).collect(),
        Sensing::DeflectionGTau => pose.chain(std::iter::repeat_n(r.tau_n, n)).collect(),
    };
    DVector::from_vec(values)
}

/// The 95 % ranges of `A dx` for inputs with 95 % ranges `ranges` (eq. 5.2, 3 sigma).
fn bound(sensing: Sensing, map: Option<DMatrix<f64>>, ranges: &DVector<f64>) -> WrenchBound {
    let range: [f64; 6] = match map {
        Some(a) if a.ncols() == ranges.len() => std::array::from_fn(|row| {
            // diag(A S A^T)_row = sum_k A_rk^2 sigma_k^2, sigma = range / 3.
            let variance: f64 = (0..a.ncols())
                .map(|k| (a[(row, k)] * ranges[k] / 3.0).powi(2))
                .sum();
            let r = 3.0 * variance.sqrt();
            if r.is_finite() {
                r
            } else {
                f64::INFINITY
            }
        }),
        _ => [f64::INFINITY; 6],
    };
    WrenchBound {
        sensing,
        max_force_n: range[..3].iter().copied().fold(0.0, f64::max),
        max_moment_nm: range[3..].iter().copied().fold(0.0, f64::max),
        range,
    }
}

/// The inverse of a square matrix, or the least-squares (pseudo-)inverse of another;
/// `None` if it is singular or not finite.
fn inverse(a: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let inv = match a.is_square() {
        true => a.clone().try_inverse()?,
        false => a.clone().pseudo_inverse(1e-14 * a.amax()).ok()?,
    };
    inv.iter().all(|x| x.is_finite()).then_some(inv)
}

fn side_by_side(left: &DMatrix<f64>, right: &DMatrix<f64>) -> DMatrix<f64> {
    let mut both = DMatrix::zeros(left.nrows(), left.ncols() + right.ncols());
    both.columns_mut(0, left.ncols()).copy_from(left);
    both.columns_mut(left.ncols(), right.ncols())
        .copy_from(right);
    both
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_matrices::diagonal;

    #[test]
    fn a_diagonal_robot_propagates_each_input_by_hand() {
        // W = 2, K = 100, C = 1e-3, J = 0.5 (per axis).
        let m = diagonal(1e-3, 2.0, 100.0, 0.5);
        let r = InputRanges {
            tau_n: 0.1,
            q_m: 1e-3,
            position_m: 2e-4,
            angle_rad: 2e-4,
        };
        let bounds = wrench_bounds(&m, &r);
        // F_qtau: dw = dtau/2 - (100/2) dq: sqrt(0.05^2 + 0.05^2) per axis.
        let expected = (0.05f64.powi(2) + 0.05f64.powi(2)).sqrt();
        assert!(
            (bounds[0].range[0] - expected).abs() < 1e-12,
            "{:?}",
            bounds[0]
        );
        // F_gq: dw = dx/1e-3 - (0.5/1e-3) dq: sqrt(0.2^2 + 0.5^2).
        let expected = (0.2f64.powi(2) + 0.5f64.powi(2)).sqrt();
        assert!(
            (bounds[1].range[2] - expected).abs() < 1e-9,
            "{:?}",
            bounds[1]
        );
        // F_gtau: M = C - J W / K = 1e-3 - 0.01 = -9e-3; dw = dx/M - (J/K)/M dtau.
        let m_: f64 = 1e-3 - 0.5 * 2.0 / 100.0;
        let expected = ((2e-4 / m_).powi(2) + (0.005 * 0.1 / m_).powi(2)).sqrt();
        assert!(
            (bounds[2].range[5] - expected).abs() < 1e-9,
            "{:?}",
            bounds[2]
        );
        assert_eq!(bounds[0].max_force_n, bounds[0].range[0]);
    }

    #[test]
    fn a_singular_map_has_no_finite_bound() {
        let mut m = diagonal(1e-3, 2.0, 100.0, 0.5);
        m.compliance[(1, 1)] = 0.0;
        let bounds = wrench_bounds(&m, &InputRanges::default());
        assert!(
            bounds[0].max_force_n.is_finite(),
            "F_qtau does not need C^-1"
        );
        assert_eq!(bounds[1].max_force_n, f64::INFINITY);
        assert_eq!(bounds[1].sensing.symbol(), "F_gq");
    }
}
