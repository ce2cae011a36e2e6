//! Design and analysis of parallel continuum robots on top of the kinetostatics of
//! [`pcr_model`]: what a lab asks of a design before a surgeon drives it. Pure math and
//! report structs, no I/O (the `pcr` command line prints and plots them).
//!
//! - [`indices`]: manipulability `mu = sqrt(det(A A^T))` (eq. 4.10), isotropy
//!   `beta = sigma_min / sigma_max`, and the ellipsoid of a 3-row matrix (Sec. 4.3);
//! - [`pose`]: the kinetostatic analysis at one solved pose: the sub-blocks `J_p`, `J_r`,
//!   `C_f`, `W_f` with their indices and ellipsoids, the force-application table (Sec. 4.5,
//!   Table 4.2), the output stiffness and the force capacity;
//! - [`sensing`]: how well each force-sensing formulation knows the tip wrench at a pose,
//!   from the uncertainty of what it measures (Sec. 5.1, eq. 5.1-5.3);
//! - [`sensing_experiment`]: the parts of the seed's force-sensing experiment (Sec. 5.1.3,
//!   Table 5.1): its nine configurations, three loads and the errors of eq. 5.4;
//! - [`stiffness`]: passive stiffness control (Sec. 5.2): the gain of eq. 5.11 for a
//!   desired compliance, whether its loop converges (with the damping of eq. 5.12 where
//!   the plain law does not), and the simulation of Fig. 5.3;
//! - [`motion_limits`]: the isolated motion limits of Sec. 3.8.3 (pure translations,
//!   pure rotations and bends from home within the strain limit), by inverse solves
//!   along rays;
//! - [`rod_stiffness`]: Young's modulus from a cantilever test (Sec. 5.1.5), with its
//!   confidence interval;
//! - [`tip_marker`]: the tip-marker calibration of Sec. 3.8.4 (Table 3.5) and the pose
//!   error statistics of Tables 3.6-3.8;
//! - [`design`]: the non-dimensional compliance study of Sec. 4.4 (`Pi_3 = C_xx EI / L^3`
//!   over angular offset and aspect ratio) and a least-squares surrogate of it.
//!
//! Everything is SI (m, rad, N); each report says in which units a number is, and the
//! indices are also given in the units of the seed's Table 4.1 (mm, deg).

pub mod design;
pub mod indices;
pub mod leg_offsets;
pub mod motion_limits;
pub mod pose;
pub mod poses_file;
pub mod rod_stiffness;
pub mod sensing;
pub mod sensing_experiment;
pub mod stiffness;
pub mod tip_marker;

/// Made-up kinetostatic matrices for the unit tests of the modules that take them.
#[cfg(test)]
mod test_matrices {
    use nalgebra::{DMatrix, Matrix6};
    use pcr_model::KinetostaticMatrices;

    /// A 6-leg robot whose matrices are multiples of the identity (C, W, K, J per axis),
    /// so every map built from them can be worked out by hand.
    pub(crate) fn diagonal(c: f64, w: f64, k: f64, j: f64) -> KinetostaticMatrices {
        KinetostaticMatrices {
            jacobian: DMatrix::identity(6, 6) * j,
            compliance: Matrix6::identity() * c,
            input_stiffness: DMatrix::identity(6, 6) * k,
            wrench_reflectivity: DMatrix::identity(6, 6) * w,
        }
    }
}
