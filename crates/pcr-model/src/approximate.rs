//! Approximate inverse models for teleoperation (seed Sec. 4.2.1, Fig. 4.2).
//!
//! Each maps a target end-effector pose to leg displacements `q` (m from home) in closed
//! form or nearly so, without solving the Cosserat boundary-value problem:
//! - [`ApproximateKind::Rigid6`]: the 6-link rigid Stewart-Gough platform of eq. 4.7, one
//!   straight link per leg from its base hole to its platform attachment,
//!   `L_i = |p + R rho_i - d_i|`;
//! - [`ApproximateKind::Rigid18`]: the 18-link platform of eq. 4.8, whose legs leave the
//!   base and enter the platform along their clamp axes (`z` of each) for an outer segment
//!   `l_i` each, joined by a straight middle link:
//!   `L_i = 2 l_i + |p + R (rho_i - l_i z) - (d_i + l_i z)|`, with `l_i = beta L_i`
//!   (`beta = 0.25`, the seed's value);
//! - [`ApproximateKind::ConstantJacobian`]: the Cosserat body Jacobian `J_0` at home,
//!   `q = J_0^+ xi` with `xi` the body twist from the home pose to the target (eq. 4.9 with
//!   the integral of the twist replaced by the twist itself, so the model is a function of
//!   the pose and not of the path).
//!
//! The rigid models report the change of their leg length from the home pose, so every
//! model gives `q = 0` at home, exactly where the Cosserat model does. The seed iterates
//! eq. 4.8's outer segment once per control tick with a damping of `alpha = 0.001`; here it
//! is iterated to its fixed point `l = beta L` on each call (warm-started from the last
//! call), which is what the seed's iteration converges to whatever `alpha` is.

use nalgebra::{DMatrix, Isometry3, Point3, Vector3};

use crate::params::BaseConfig;
use crate::robot::{body_twist, Robot, RobotState};
use crate::MatrixWorkspace;

/// Fraction of a leg's length in each outer segment of the 18-link model (seed: 0.25).
pub const RIGID_18_OUTER_FRACTION: f64 = 0.25;

/// Convergence of the 18-link model's outer segment length, m.
const OUTER_SEGMENT_TOLERANCE_M: f64 = 1e-13;

/// Iteration cap of the 18-link fixed point (it contracts by about `|1 - cos|` of the
/// leg's tilt per iteration, so a handful suffice).
const OUTER_SEGMENT_MAX_ITERATIONS: usize = 100;

/// Which approximation of Sec. 4.2.1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ApproximateKind {
    /// 6-link rigid Stewart-Gough leg lengths (eq. 4.7).
    Rigid6,
    /// 18-link rigid Stewart-Gough leg lengths (eq. 4.8).
    Rigid18,
    /// The Cosserat body Jacobian at home, held constant (eq. 4.9).
    ConstantJacobian,
}

impl ApproximateKind {
    /// Every approximation, in the seed's order.
    pub const ALL: [ApproximateKind; 3] = [
        ApproximateKind::Rigid6,
        ApproximateKind::Rigid18,
        ApproximateKind::ConstantJacobian,
    ];

    /// The name used in configuration files and reports.
    pub fn name(self) -> &'static str {
        match self {
            ApproximateKind::Rigid6 => "rigid_6",
            ApproximateKind::Rigid18 => "rigid_18",
            ApproximateKind::ConstantJacobian => "constant_jacobian",
        }
    }
}

/// Why an approximate model cannot be built for a robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ApproximateError {
    /// The 18-link model's legs change length through a base plate; without one they
    /// do not.
    #[error("the 18-link model needs a base plate (legs whose free length changes with q)")]
    NeedsBasePlate,
    /// The kinetostatic matrices at home could not be computed, or `J_0` has no
    /// pseudo-inverse.
    #[error("the Jacobian at home is singular")]
    SingularJacobian,
    /// The home state does not belong to the robot.
    #[error("the home state has {found} legs; the robot has {expected}")]
    LegCount {
        /// Legs of the robot.
        expected: usize,
        /// Legs of the state.
        found: usize,
    },
}

/// What each model keeps between calls.
#[derive(Debug, Clone)]
enum Model {
    Rigid6,
    Rigid18 {
        /// Outer segment length of each leg at the last call (its warm start), m.
        outer_m: Vec<f64>,
    },
    ConstantJacobian {
        /// `J_0^+` (n x 6): leg displacement per unit body twist from home.
        inverse: DMatrix<f64>,
    },
}

/// One approximate inverse model of a robot, set up at its home pose.
#[derive(Debug, Clone)]
pub struct ApproximateModel {
    robot: Robot,
    home: Isometry3<f64>,
    /// The model's own leg lengths at home (rigid models), m.
    home_lengths_m: Vec<f64>,
    model: Model,
}

impl ApproximateModel {
    /// The `kind` model of `robot`, relative to the solved home state `home` (`q = 0`,
    /// no load). Allocates; [`Self::inverse`] does not.
    pub fn new(
        kind: ApproximateKind,
        robot: &Robot,
        home: &RobotState,
    ) -> Result<Self, ApproximateError> {
        let n = robot.leg_count();
        if home.legs.len() != n {
            return Err(ApproximateError::LegCount {
                expected: n,
                found: home.legs.len(),
            });
        }
        let model = match kind {
            ApproximateKind::Rigid6 => Model::Rigid6,
            ApproximateKind::Rigid18 => {
                if robot.params().base == BaseConfig::NoBasePlate {
                    return Err(ApproximateError::NeedsBasePlate);
                }
                let start = RIGID_18_OUTER_FRACTION * robot.params().nominal_length_m;
                Model::Rigid18 {
                    outer_m: vec![start; n],
                }
            }
            ApproximateKind::ConstantJacobian => {
                let matrices = MatrixWorkspace::new(robot.clone())
                    .compute(home)
                    .ok_or(ApproximateError::SingularJacobian)?;
                let inverse = matrices
                    .jacobian
                    .pseudo_inverse(1e-12)
                    .map_err(|_| ApproximateError::SingularJacobian)?;
                if inverse.iter().any(|x| !x.is_finite()) {
                    return Err(ApproximateError::SingularJacobian);
                }
                Model::ConstantJacobian { inverse }
            }
        };
        let mut built = ApproximateModel {
            robot: robot.clone(),
            home: home.pose,
            home_lengths_m: vec![0.0; n],
            model,
        };
        let home_pose = built.home;
        for i in 0..n {
            built.home_lengths_m[i] = built.leg_length(&home_pose, i);
        }
        Ok(built)
    }

    /// Which model this is.
    pub fn kind(&self) -> ApproximateKind {
        match self.model {
            Model::Rigid6 => ApproximateKind::Rigid6,
            Model::Rigid18 { .. } => ApproximateKind::Rigid18,
            Model::ConstantJacobian { .. } => ApproximateKind::ConstantJacobian,
        }
    }

    /// The home pose the model is built around.
    pub fn home(&self) -> &Isometry3<f64> {
        &self.home
    }

    /// Leg displacements from home (m) that the model gives for `target`, into `q_m`
    /// (one per leg; extra entries are left alone). No allocation.
    pub fn inverse(&mut self, target: &Isometry3<f64>, q_m: &mut [f64]) {
        let n = self.robot.leg_count().min(q_m.len());
        if let Model::ConstantJacobian { inverse } = &self.model {
            let xi = body_twist(&self.home, target);
            for (i, q) in q_m.iter_mut().enumerate().take(n) {
                *q = (0..6).map(|j| inverse[(i, j)] * xi[j]).sum();
            }
            return;
        }
        for (i, q) in q_m.iter_mut().enumerate().take(n) {
            *q = self.leg_length(target, i) - self.home_lengths_m[i];
        }
    }

    /// The rigid model's measure of leg `i` at `pose` (0 for the constant Jacobian): the
    /// straight-leg actuation of eq. 4.7 for the 6-link model, the total length of eq. 4.8
    /// for the 18-link model.
    fn leg_length(&mut self, pose: &Isometry3<f64>, i: usize) -> f64 {
        match &mut self.model {
            Model::Rigid6 => self.robot.straight_leg_actuation(pose, i),
            Model::Rigid18 { outer_m } => {
                let (length, outer) = rigid_18_length(&self.robot, pose, i, outer_m[i]);
                outer_m[i] = outer;
                length
            }
            Model::ConstantJacobian { .. } => 0.0,
        }
    }
}

/// Total length of leg `i` of the 18-link model at `pose` (eq. 4.8) and its outer segment
/// length, iterated to `l = beta L` from `outer_m`.
fn rigid_18_length(robot: &Robot, pose: &Isometry3<f64>, i: usize, outer_m: f64) -> (f64, f64) {
    let g = &robot.params().legs[i];
    let z = Vector3::z();
    let attachment = pose * Point3::from(g.attachment_m);
    let platform_axis = pose.rotation * z;
    let length = |l: f64| {
        let middle = attachment.coords - platform_axis * l - (g.base_position_m + z * l);
        2.0 * l + middle.norm()
    };
    let mut l = outer_m;
    for _ in 0..OUTER_SEGMENT_MAX_ITERATIONS {
        let next = RIGID_18_OUTER_FRACTION * length(l);
        let done = (next - l).abs() <= OUTER_SEGMENT_TOLERANCE_M;
        l = next;
        if done {
            break;
        }
    }
    (length(l), l)
}
