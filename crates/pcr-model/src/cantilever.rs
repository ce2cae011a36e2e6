//! A single rod clamped at one end with a dead force at its free end: the bench test that
//! calibrates a rod's stiffness (seed Sec. 5.1.5), solved with the Cosserat model of
//! [`crate::rod`] at any deflection, not only the small ones of `F L^3 / 3EI`.
//!
//! The rod leaves the clamp at the origin along +z. Shooting on the unknown clamp moment,
//! Newton's method drives the free end's moment to zero, with the load ramped in
//! [`RAMP_STEPS`] steps so that a large deflection is reached along its branch.

use nalgebra::{Matrix3, Vector3};

use crate::params::RodParams;
use crate::rod::{RodModel, RodState};

/// Load steps from zero to the full tip force.
pub const RAMP_STEPS: usize = 20;

/// Integration steps along the rod.
const GRID_STEPS: usize = 400;

/// Newton iterations per load step.
const MAX_ITERATIONS: usize = 30;

/// Why a cantilever did not solve.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CantileverError {
    /// A length, force or stiffness that is not a finite positive number (length) or a
    /// finite vector (force).
    #[error("cantilever: the length must be finite and positive and the force finite")]
    BadInput,
    /// Newton's method did not bring the free end's moment to zero.
    #[error(
        "cantilever: no equilibrium found at {0:.0} % of the load (free-end moment {1:.3e} N m)"
    )]
    NotConverged(f64, f64),
}

/// The free end's state of a rod of `rod` and `length_m`, clamped at the origin along +z,
/// under the dead tip force `tip_force_n` (N, global frame).
pub fn cantilever_tip(
    rod: &RodParams,
    length_m: f64,
    tip_force_n: Vector3<f64>,
) -> Result<RodState, CantileverError> {
    let finite_force = tip_force_n.iter().all(|f| f.is_finite());
    if !(length_m.is_finite() && length_m > 0.0 && finite_force) {
        return Err(CantileverError::BadInput);
    }
    let model = RodModel::new(rod, None);
    let tip = |force: Vector3<f64>, moment: Vector3<f64>| {
        model.integrate(&clamped(force, moment), length_m, GRID_STEPS, |_, _| {})
    };
    let tolerance = 1e-12 * (1.0 + tip_force_n.norm() * length_m);
    let mut m0 = Vector3::zeros();
    for ramp in 1..=RAMP_STEPS {
        let fraction = ramp as f64 / RAMP_STEPS as f64;
        let force = tip_force_n * fraction;
        let residual = |m: &Vector3<f64>| tip(force, *m).moment_nm;
        let mut r = residual(&m0);
        for _ in 0..MAX_ITERATIONS {
            if r.norm() < tolerance {
                break;
            }
            let h = 1e-7 * (1.0 + m0.norm());
            let mut jacobian = Matrix3::zeros();
            for c in 0..3 {
                let mut stepped = m0;
                stepped[c] += h;
                jacobian.set_column(c, &((residual(&stepped) - r) / h));
            }
            let Some(inverse) = jacobian.try_inverse() else {
                break;
            };
            m0 -= inverse * r;
            r = residual(&m0);
        }
        let converged = r.norm() < tolerance;
        if !converged {
            return Err(CantileverError::NotConverged(100.0 * fraction, r.norm()));
        }
    }
    Ok(tip(tip_force_n, m0))
}

/// The clamp's state: at the origin, along +z, with the force and moment it carries.
pub(crate) fn clamped(force_n: Vector3<f64>, moment_nm: Vector3<f64>) -> RodState {
    RodState {
        position_m: Vector3::zeros(),
        rotation: Matrix3::identity(),
        force_n,
        moment_nm,
    }
}
