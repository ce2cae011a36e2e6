//! Cosserat-rod kinetostatics of parallel continuum robots: rods, joints, boundary-value
//! residual, every formulation, J/C/K/W and strain. Pure math, no I/O, no threads.
//!
//! Equations follow the seed dissertation (Ch. 3-4); `API.md` in this crate lists the
//! public surface. Layers, bottom up:
//! - [`params`]: SI parameter types and their validation;
//! - [`rod`]: one Cosserat rod (eq. 3.7) and its fixed-step integrator;
//! - [`robot`]: proximal/distal boundary conditions and equilibrium (Tables 3.1, 3.2);
//! - [`residual`]: the residual `b` of eq. 3.18 and its block-structured Jacobian;
//! - [`solver`]: the formulations of Table 3.3 and the allocation-free solver workspace;
//! - [`matrices`]: J, C, K, W by the B-matrix method (eq. 4.2-4.6);
//! - [`buckling`]: quasi-static load stepping and where stability is lost (Sec. 3.7.4);
//! - [`approximate`]: the approximate inverse models of Sec. 4.2.1 (rigid 6- and
//!   18-link Stewart-Gough platforms, constant Jacobian) for teleoperation;
//! - [`scenario`]: the benchmark definitions shared by the benches and `pcr bench`.
//!
//! Conventions: the actuation `q_i` is the displacement of actuator `i` from home, positive
//! towards the end effector (see [`params`]); poses are [`nalgebra::Isometry3`] in the base
//! frame; twists are body-frame `[v; w]`; wrenches are global `[F; M]` at the end-effector
//! centroid; `tau_i = -n_iz(0)`.

pub mod approximate;
pub mod arrowhead;
pub mod buckling;
pub mod cantilever;
pub mod linalg;
pub mod matrices;
pub mod params;
pub mod residual;
pub mod robot;
pub mod rod;
pub mod scenario;
pub mod solver;
pub mod through_inverse;

pub use matrices::{stability_margin, KinetostaticMatrices, MatrixWorkspace};
pub use params::*;
pub use robot::{
    body_twist, check_rotation_vector_deg, pose_from_mm_deg, pose_from_xyz_euler, pose_to_mm_deg,
    retract_pose, LegState, Quantity, Robot, RobotState, RotationVectorTooLong,
    MAX_ROTATION_VECTOR_DEG,
};
pub use rod::{RodModel, RodState, RodTangent};
pub use solver::{
    FailureKind, Formulation, ResidualSummary, SolveError, SolveStats, Solver, SolverOptions,
    StepTest,
};
pub use through_inverse::{ThroughInverse, ThroughInverseStats};
