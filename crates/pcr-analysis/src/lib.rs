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
//! - [`design`]: the non-dimensional compliance study of Sec. 4.4 (`Pi_3 = C_xx EI / L^3`
//!   over angular offset and aspect ratio) and a least-squares surrogate of it.
//!
//! Everything is SI (m, rad, N); each report says in which units a number is, and the
//! indices are also given in the units of the seed's Table 4.1 (mm, deg).

pub mod design;
pub mod indices;
pub mod pose;
pub mod sensing;
