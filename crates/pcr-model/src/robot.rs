//! A parallel continuum robot: per-rod proximal conditions (Table 3.2, eq. 3.14-3.16),
//! distal conditions (Table 3.1) and end-effector equilibrium (eq. 3.8).
//!
//! # Unknowns per rod (`gamma`)
//! The proximal unknowns other than `tau_i = -n_iz(0)` are stored in [`LegState::gamma`]:
//! - fixed proximal joint: `[n_x, n_y, m_x, m_y, m_z]` at `s = 0`;
//! - torsionless proximal joint (or spherical behind a base plate): `[n_x, n_y, m_x, m_y, phi]`
//!   with `m_z(0) = 0` and `R(0) = Rz(phi)`;
//! - spherical proximal joint without base plate: `[n_x, n_y, theta_x, theta_y, theta_z]` with
//!   `m(0) = 0` and `R(0) = exp(theta^)` (eq. 3.13).
//!
//! # Torsion gauge
//! When neither end can carry torsion (proximal and distal joints both torsionless or
//! spherical), a straight isotropic rod has zero torsion everywhere, its spin about its own
//! tangent is a free gauge and the distal torsion condition holds identically. Such robots are
//! *torsion-free*: the spin unknown (`phi`, or `theta_z`) is fixed at the leg's
//! `base_twist_rad` (resp. 0) and the redundant distal torsion equation is dropped, so
//! `gamma` has 4 entries (the fifth is ignored) and each rod has 5 distal equations.
//!
//! # Residual rows
//! Rod `i`: position `p_e + R_e rho_i - p_i(l_i)` (m), then either the fixed-joint rotation error
//! `log(R_i^T R_e R_alpha)^v` (rad), the torsionless `xy` part of it plus the torsion
//! `e_z^T (R_e R_alpha)^T m_i(l_i)` (N*m), or the spherical tip moment `R_e^T m_i(l_i)` (N*m;
//! torsion-free: the two bending components `(R_i^T m_i)_xy`). Then 6 equilibrium rows:
//! `sum n_i(l_i) - F` (N) and `sum (p_i - p_e) x n_i + m_i - M` (N*m), i.e. eq. 3.8 with
//! moments taken about `p_e` (same solutions, better scaled). `F`, `M` are global, at `p_e`.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::params::{BaseConfig, JointKind, ParamError, RobotParams};
use crate::rod::{RodModel, RodState};

/// Physical kind of a residual row or unknown, which sets its unit and tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// A length, m.
    Position,
    /// An angle, rad.
    Angle,
    /// A force, N.
    Force,
    /// A moment, N*m.
    Moment,
}

/// Unknown proximal variables and actuation of one leg.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegState {
    /// Actuator displacement from home, m (see the crate docs for the convention).
    pub q_m: f64,
    /// Actuator force `tau_i = -n_iz(0)`, N: positive when the actuator pushes the rod
    /// (the rod in compression, e.g. a platform carrying a weight).
    pub tau_n: f64,
    /// Remaining proximal unknowns; layout in the module docs.
    pub gamma: [f64; 5],
}

/// Every variable of the residual `b(g_e, q, w, tau, gamma)` of eq. 3.18.
///
/// `clone_from` reuses the leg buffer (the solvers rely on it to stay allocation-free).
#[derive(Debug, PartialEq)]
pub struct RobotState {
    /// End-effector pose `g_e` in the global (base) frame.
    pub pose: Isometry3<f64>,
    /// Applied wrench `[F; M]` at the end-effector centroid, global frame, N and N*m.
    pub wrench: Vector6<f64>,
    /// Per-leg variables, in leg order.
    pub legs: Vec<LegState>,
}

impl Clone for RobotState {
    fn clone(&self) -> Self {
        RobotState {
            pose: self.pose,
            wrench: self.wrench,
            legs: self.legs.clone(),
        }
    }

    fn clone_from(&mut self, source: &Self) {
        self.pose = source.pose;
        self.wrench = source.wrench;
        self.legs.clone_from(&source.legs);
    }
}

/// How the proximal end of every rod is parameterised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Proximal {
    Fixed,
    Torsionless,
    Spherical,
}

/// A validated robot model, ready to evaluate its residual.
#[derive(Debug, Clone)]
pub struct Robot {
    params: RobotParams,
    rod: RodModel,
    proximal: Proximal,
    torsion_free: bool,
    torsional_compliance: f64,
    characteristic_force_n: f64,
    characteristic_moment_nm: f64,
}

/// Rotation of a rotation vector, `exp(theta^)`.
pub fn exp_so3(theta: &Vector3<f64>) -> Matrix3<f64> {
    *Rotation3::new(*theta).matrix()
}

/// The pose `R = Rx(theta_x) Ry(theta_y) Rz(theta_z)` (XYZ Euler angles about the moving
/// axes, rad; the convention of the seed's Table 3.5 and MATLAB's `eul2rotm(.., 'XYZ')`),
/// translated by `position_m`.
pub fn pose_from_xyz_euler(position_m: Vector3<f64>, euler_xyz_rad: [f64; 3]) -> Isometry3<f64> {
    let [x, y, z] = euler_xyz_rad;
    let rotation = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), x)
        * nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), y)
        * nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), z);
    Isometry3::from_parts(
        nalgebra::Translation3::from(position_m),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// The longest rotation vector a pose given at the edge may have, deg: every rotation has
/// one of at most 180 deg (what [`pose_to_mm_deg`] gives), one of a full turn or more is a
/// mistake, and a huge one overflows [`pose_from_mm_deg`] to a rotation of NaNs. Readers of
/// poses refuse longer ones.
pub const MAX_ROTATION_VECTOR_DEG: f64 = 360.0;

/// A rotation vector longer than [`MAX_ROTATION_VECTOR_DEG`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "a rotation vector of {length_deg:.3e} deg is not one of at most {MAX_ROTATION_VECTOR_DEG} \
     deg"
)]
pub struct RotationVectorTooLong {
    /// Its length, deg.
    pub length_deg: f64,
}

/// `Ok` if the rotation vector `rotation_deg` is at most [`MAX_ROTATION_VECTOR_DEG`] long
/// (its length taken without overflow: `1e300` is `1e300` long, not infinite).
pub fn check_rotation_vector_deg(rotation_deg: [f64; 3]) -> Result<(), RotationVectorTooLong> {
    let [x, y, z] = rotation_deg;
    let length_deg = x.hypot(y).hypot(z);
    match length_deg <= MAX_ROTATION_VECTOR_DEG {
        true => Ok(()),
        false => Err(RotationVectorTooLong { length_deg }),
    }
}

/// The pose at `xyz_mm` turned by the rotation vector `rotation_deg`: how the command line,
/// playlists and the poses file write a pose at the edge (mm, deg).
pub fn pose_from_mm_deg(xyz_mm: [f64; 3], rotation_deg: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        nalgebra::Translation3::from(Vector3::from(xyz_mm) * 1e-3),
        nalgebra::UnitQuaternion::from_scaled_axis(
            Vector3::from(rotation_deg).map(f64::to_radians),
        ),
    )
}

/// The position (mm) and rotation vector (deg) of `pose`, the inverse of
/// [`pose_from_mm_deg`].
pub fn pose_to_mm_deg(pose: &Isometry3<f64>) -> ([f64; 3], [f64; 3]) {
    let position = pose.translation.vector * 1e3;
    let rotation = log_so3(pose.rotation.to_rotation_matrix().matrix()).map(f64::to_degrees);
    (position.into(), rotation.into())
}

/// Rotation vector of a rotation matrix, `log(R)^v`, accurate near the identity and finite
/// near a half turn.
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let w = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * 0.5;
    let sin = w.norm();
    let cos = 0.5 * (r.trace() - 1.0);
    let angle = sin.atan2(cos);
    if sin > 1e-6 || cos > 0.0 {
        let factor = if sin > 1e-12 { angle / sin } else { 1.0 };
        return w * factor;
    }
    // Near a half turn: axis from the symmetric part, sign from the skew part.
    let s = (r + Matrix3::identity()) * 0.5;
    let k = (0..3).fold(
        0,
        |best, j| if s[(j, j)] > s[(best, best)] { j } else { best },
    );
    let mut axis = s.column(k).into_owned() / s[(k, k)].max(1e-300).sqrt();
    if axis.dot(&w) < 0.0 {
        axis = -axis;
    }
    axis.normalize() * angle
}

fn rot_z(angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Apply a body-frame twist `[v; w]` to a pose: `p + R v`, `R exp(w^)` (the retraction used
/// by every solver, by the pose columns of the Jacobian and so by the kinetostatic matrices).
pub fn retract_pose(pose: &Isometry3<f64>, twist: &Vector6<f64>) -> Isometry3<f64> {
    let v = Vector3::new(twist[0], twist[1], twist[2]);
    let w = Vector3::new(twist[3], twist[4], twist[5]);
    let translation = pose.translation.vector + pose.rotation * v;
    Isometry3::from_parts(
        Translation3::from(translation),
        pose.rotation * UnitQuaternion::from_scaled_axis(w),
    )
}

/// Body-frame twist `[v; w]` from pose `from` to pose `to`: `v = R_from^T (p_to - p_from)`,
/// `w = log(R_from^T R_to)`; the inverse of [`retract_pose`] to first order.
pub fn body_twist(from: &Isometry3<f64>, to: &Isometry3<f64>) -> Vector6<f64> {
    let v = from.rotation.inverse() * (to.translation.vector - from.translation.vector);
    let w = (from.rotation.inverse() * to.rotation).scaled_axis();
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

impl Robot {
    /// Validate the parameters and build the model.
    pub fn new(params: RobotParams) -> Result<Self, ParamError> {
        params.validate()?;
        let rod = RodModel::new(&params.rod, params.distributed_load.as_ref());
        let proximal = match (params.proximal_joint, params.base) {
            (JointKind::Fixed, _) => Proximal::Fixed,
            (JointKind::Torsionless, _) | (JointKind::Spherical, BaseConfig::BasePlate { .. }) => {
                Proximal::Torsionless
            }
            (JointKind::Spherical, BaseConfig::NoBasePlate) => Proximal::Spherical,
        };
        let torsion_free = proximal != Proximal::Fixed && params.distal_joint != JointKind::Fixed;
        let k = params.rod.stiffness();
        let ei = k.bending_torsion_nm2.x;
        let l = params.nominal_length_m;
        Ok(Robot {
            torsional_compliance: 1.0 / k.bending_torsion_nm2.z,
            characteristic_force_n: ei / (l * l),
            characteristic_moment_nm: ei / l,
            params,
            rod,
            proximal,
            torsion_free,
        })
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &RobotParams {
        &self.params
    }

    /// Number of legs `n`.
    pub fn leg_count(&self) -> usize {
        self.params.legs.len()
    }

    /// The single-rod model shared by all legs.
    pub fn rod_model(&self) -> &RodModel {
        &self.rod
    }

    /// Whether the torsion gauge is fixed (see the module docs).
    pub fn is_torsion_free(&self) -> bool {
        self.torsion_free
    }

    /// Number of `gamma` entries in use per leg (4 or 5).
    pub fn gamma_len(&self) -> usize {
        if self.torsion_free {
            4
        } else {
            5
        }
    }

    /// Physical kind of `gamma[k]`.
    pub fn gamma_quantity(&self, k: usize) -> Quantity {
        match (k, self.proximal) {
            (0 | 1, _) => Quantity::Force,
            (_, Proximal::Fixed) => Quantity::Moment,
            (2 | 3, Proximal::Torsionless) => Quantity::Moment,
            _ => Quantity::Angle,
        }
    }

    /// Distal residual rows per rod (6, or 5 when torsion-free).
    pub fn rows_per_rod(&self) -> usize {
        if self.torsion_free {
            5
        } else {
            6
        }
    }

    /// Physical kind of distal row `k` of a rod.
    pub fn distal_row_quantity(&self, k: usize) -> Quantity {
        match (k, self.params.distal_joint) {
            (0..=2, _) => Quantity::Position,
            (_, JointKind::Fixed) => Quantity::Angle,
            (3 | 4, JointKind::Torsionless) => Quantity::Angle,
            _ => Quantity::Moment,
        }
    }

    /// Typical magnitude of a quantity for this robot (`L`, 1 rad, `EI/L^2`, `EI/L`), used to
    /// scale unknowns and finite-difference increments.
    pub fn characteristic(&self, quantity: Quantity) -> f64 {
        match quantity {
            Quantity::Position => self.params.nominal_length_m,
            Quantity::Angle => 1.0,
            Quantity::Force => self.characteristic_force_n,
            Quantity::Moment => self.characteristic_moment_nm,
        }
    }

    /// Free (integrated) length of leg `i` at actuation `q_m`, m: the nominal length plus
    /// the leg's [`crate::LegGeometry::length_offset_m`], plus `q_m` with a base plate.
    pub fn free_length_m(&self, i: usize, q_m: f64) -> f64 {
        let rod = self.params.nominal_length_m + self.params.legs[i].length_offset_m;
        match self.params.base {
            BaseConfig::BasePlate { .. } => rod + q_m,
            BaseConfig::NoBasePlate => rod,
        }
    }

    /// Proximal rod state at `s = 0` and the free length of leg `i` (Table 3.2).
    pub fn rod_start(&self, i: usize, leg: &LegState) -> (RodState, f64) {
        let geometry = &self.params.legs[i];
        let g = &leg.gamma;
        let force_n = Vector3::new(g[0], g[1], -leg.tau_n);
        let (position_m, behind_plate_m) = match self.params.base {
            BaseConfig::BasePlate {
                straight_length_behind_plate_m,
            } => (
                geometry.base_position_m,
                straight_length_behind_plate_m - leg.q_m,
            ),
            BaseConfig::NoBasePlate => (geometry.base_position_m + Vector3::z() * leg.q_m, 0.0),
        };
        let phi = geometry.base_twist_rad;
        let (rotation, moment_nm) = match self.proximal {
            Proximal::Fixed => {
                // eq. 3.15: torsion of the straight section behind the plate.
                let theta_z = phi + behind_plate_m * g[4] * self.torsional_compliance;
                (rot_z(theta_z), Vector3::new(g[2], g[3], g[4]))
            }
            Proximal::Torsionless => {
                let spin = if self.torsion_free { phi } else { g[4] };
                (rot_z(spin), Vector3::new(g[2], g[3], 0.0))
            }
            Proximal::Spherical => {
                let spin = if self.torsion_free { 0.0 } else { g[4] };
                (exp_so3(&Vector3::new(g[2], g[3], spin)), Vector3::zeros())
            }
        };
        let start = RodState {
            position_m,
            rotation,
            force_n,
            moment_nm,
        };
        (start, self.free_length_m(i, leg.q_m))
    }

    /// Integrate leg `i` from base to tip. A non-positive free length gives a NaN tip, which
    /// the solvers treat as a failed trial.
    pub fn rod_tip(&self, i: usize, leg: &LegState) -> RodState {
        let (start, length) = self.rod_start(i, leg);
        if length.is_nan() || length <= 0.0 {
            let mut nan = start;
            nan.position_m = Vector3::repeat(f64::NAN);
            return nan;
        }
        self.rod
            .integrate(&start, length, self.params.integration_steps, |_, _| {})
    }

    /// Maximum bending strain `r_outer |u_xy|` of leg `i` over its grid nodes (Sec. 3.8.3),
    /// optionally appending the centreline nodes (base to tip) to `centreline`.
    pub fn leg_strain(
        &self,
        i: usize,
        leg: &LegState,
        mut centreline: Option<&mut Vec<Vector3<f64>>>,
    ) -> f64 {
        let (start, length) = self.rod_start(i, leg);
        let mut worst = 0.0_f64;
        self.rod
            .integrate(&start, length, self.params.integration_steps, |_, y| {
                worst = worst.max(self.rod.bending_strain(y));
                if let Some(points) = centreline.as_deref_mut() {
                    points.push(y.position_m);
                }
            });
        worst
    }

    /// Per-leg maximum bending strain of a solved state, in leg order.
    pub fn strains(&self, state: &RobotState) -> Vec<f64> {
        (0..self.leg_count())
            .map(|i| self.leg_strain(i, &state.legs[i], None))
            .collect()
    }

    /// Distal rows of rod `i` (Table 3.1) into `out` (length [`Self::rows_per_rod`]).
    pub fn distal_residual(
        &self,
        i: usize,
        tip: &RodState,
        pose: &Isometry3<f64>,
        out: &mut [f64],
    ) {
        let geometry = &self.params.legs[i];
        let re = pose.rotation.to_rotation_matrix().into_inner();
        let target = pose.translation.vector + re * geometry.attachment_m;
        let dp = target - tip.position_m;
        out[..3].copy_from_slice(dp.as_slice());
        let joint_frame = re * geometry.offset_rotation.matrix();
        match self.params.distal_joint {
            JointKind::Fixed => {
                let e = log_so3(&(tip.rotation.transpose() * joint_frame));
                out[3..6].copy_from_slice(e.as_slice());
            }
            JointKind::Torsionless => {
                let e = log_so3(&(tip.rotation.transpose() * joint_frame));
                out[3] = e.x;
                out[4] = e.y;
                if !self.torsion_free {
                    out[5] = joint_frame.column(2).dot(&tip.moment_nm);
                }
            }
            JointKind::Spherical => {
                if self.torsion_free {
                    let m = tip.rotation.transpose() * tip.moment_nm;
                    out[3] = m.x;
                    out[4] = m.y;
                } else {
                    let m = re.transpose() * tip.moment_nm;
                    out[3..6].copy_from_slice(m.as_slice());
                }
            }
        }
    }

    /// Force and moment (about `p_e`) that rod `i`'s tip contributes to eq. 3.8.
    pub fn tip_load(tip: &RodState, pose: &Isometry3<f64>) -> Vector6<f64> {
        let arm = tip.position_m - pose.translation.vector;
        let moment = arm.cross(&tip.force_n) + tip.moment_nm;
        Vector6::new(
            tip.force_n.x,
            tip.force_n.y,
            tip.force_n.z,
            moment.x,
            moment.y,
            moment.z,
        )
    }

    /// Reference pose for cold starts: centred over the base holes, at the nominal length
    /// above them, `R = I`.
    pub fn reference_pose(&self) -> Isometry3<f64> {
        let legs = &self.params.legs;
        let centre = legs
            .iter()
            .fold(Vector3::zeros(), |sum, leg| sum + leg.base_position_m)
            / legs.len() as f64;
        Isometry3::translation(centre.x, centre.y, centre.z + self.params.nominal_length_m)
    }

    /// A straight-rod guess: zero internal loads, gauge values, the given pose and `q`.
    pub fn straight_guess(&self, pose: Isometry3<f64>, q_m: &[f64]) -> RobotState {
        let legs = self
            .params
            .legs
            .iter()
            .zip(q_m.iter().copied().chain(std::iter::repeat(0.0)))
            .map(|(geometry, q_m)| {
                let mut gamma = [0.0; 5];
                if self.proximal == Proximal::Torsionless {
                    gamma[4] = geometry.base_twist_rad;
                }
                LegState {
                    q_m,
                    tau_n: 0.0,
                    gamma,
                }
            })
            .collect();
        RobotState {
            pose,
            wrench: Vector6::zeros(),
            legs,
        }
    }

    /// Actuation that makes straight legs reach `pose` (the rigid Stewart-Gough leg length of
    /// eq. 4.7, or the base height without a base plate): a cold-start guess for `q`.
    pub fn straight_leg_actuation(&self, pose: &Isometry3<f64>, leg: usize) -> f64 {
        let g = &self.params.legs[leg];
        let tip = pose * nalgebra::Point3::from(g.attachment_m);
        let d = tip.coords - g.base_position_m;
        let l = self.params.nominal_length_m + g.length_offset_m;
        match self.params.base {
            BaseConfig::BasePlate { .. } => d.norm() - l,
            BaseConfig::NoBasePlate => d.z - (l * l - d.xy().norm_squared()).max(0.0).sqrt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rotation_vector_longer_than_a_turn_is_refused_with_its_length() {
        assert_eq!(check_rotation_vector_deg([0.0, 359.0, 0.0]), Ok(()));
        assert_eq!(check_rotation_vector_deg([-200.0, 0.0, 0.0]), Ok(()));
        let long = check_rotation_vector_deg([300.0, 0.0, 300.0]).unwrap_err();
        assert!((long.length_deg - 300.0 * 2f64.sqrt()).abs() < 1e-9);
        // Its length does not overflow, while the pose it would give is NaN.
        let huge = check_rotation_vector_deg([0.0, 0.0, 1e300]).unwrap_err();
        assert_eq!(huge.length_deg, 1e300);
        let pose = pose_from_mm_deg([0.0; 3], [0.0, 0.0, 1e300]);
        assert!(pose.rotation.coords.iter().any(|c| c.is_nan()));
        assert!(check_rotation_vector_deg([f64::NAN, 0.0, 0.0]).is_err());
    }
}
