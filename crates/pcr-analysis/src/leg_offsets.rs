//! The tip-marker calibration with the legs' length offsets fitted jointly.
//!
//! The seed's calibration ([`crate::tip_marker`], Sec. 3.8.4) fits `3T4` alone, so the
//! calibrated transform takes in whatever the model gets wrong the same way at every pose.
//! On the gripper PCR the largest such error is the rods' lengths: each tube is cut and set
//! in its epoxy to some tens of micrometres, and a rod `delta` longer, through the base
//! plate, has a free length longer by `delta` at every actuator position: it is the model's
//! leg at `q + delta`. The platform's twist is so sensitive to them (seed Sec. 3.8.4: 0.1 mm
//! on three legs is 10 deg about z) that 60 um put the robot degrees from the model, a
//! nearly constant rotation that a `3T4` fitted alone absorbs. That `3T4` predicts the
//! calibration set well and is still not the marker's transform.
//!
//! [`calibrate_with_leg_offsets`] takes one length offset per leg as unknowns beside `3T4`
//! and minimises the seed's objective (position error plus `S` times rotation error,
//! squared and summed over the poses) with each pose predicted by the model at its legs'
//! actuation plus the offsets. The model is linearised in the offsets around the current
//! ones ([`OffsetModel::linearise`]); Gauss-Newton with Levenberg-Marquardt damping solves
//! the linearised problem; the model is linearised again at the new offsets until they move
//! by less than [`OFFSET_TOLERANCE_M`].
//!
//! The offsets' common mode moves the platform along z, and their twist mode turns it about
//! z, much as `3T4`'s own translation and rotation do: on a set of poses close to home the
//! two are told apart only by how the poses differ. So the result carries each parameter's
//! standard deviation from the fit's covariance, and a lab reads it before trusting the
//! numbers.

use nalgebra::{DMatrix, DVector, Isometry3, Matrix3xX, Translation3, UnitQuaternion};
use pcr_model::{BaseConfig, Formulation, Robot, RobotState, Solver, SolverOptions};
use serde::Serialize;

use crate::tip_marker::{CalibrationError, Chart, EulerPose, TipMarkerCalibration, TipMarkerSet};

/// The offsets are settled when a relinearisation moves none by more than this, m.
pub const OFFSET_TOLERANCE_M: f64 = 1e-9;

/// Step of the model's central differences in a leg's offset, m: far above the solver's
/// tolerance, far below the offsets' size, so neither noise nor curvature shows.
const MODEL_STEP_M: f64 = 10e-6;

/// At most this many linearisations of the model.
const MAX_LINEARISATIONS: usize = 12;

/// At most this many damped Gauss-Newton iterations on one linearisation.
const MAX_ITERATIONS: usize = 200;

/// A pose of the model near a set of leg offsets: the pose there and its first derivative.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearisedPose {
    /// The model's end-effector pose at the offsets it was taken at, robot frame.
    pub pose: Isometry3<f64>,
    /// The position's derivative in each leg's offset (a column a leg), m/m.
    pub d_position: Matrix3xX<f64>,
    /// The rotation's derivative in each leg's offset, as a rotation vector in the robot's
    /// frame (`R(delta0 + d) = exp(D d) R(delta0)`), rad/m.
    pub d_rotation: Matrix3xX<f64>,
}

impl LinearisedPose {
    /// The pose with the offsets moved by `step_m` from where it was taken.
    pub fn at(&self, step_m: &DVector<f64>) -> Isometry3<f64> {
        let dp = &self.d_position * step_m;
        let dr = &self.d_rotation * step_m;
        Isometry3::from_parts(
            Translation3::from(self.pose.translation.vector + dp),
            UnitQuaternion::from_scaled_axis(dr) * self.pose.rotation,
        )
    }
}

/// The model the joint fit predicts each calibration pose with.
pub trait OffsetModel {
    /// The robot's legs: the number of offsets.
    fn legs(&self) -> usize;

    /// Each pose's prediction, linearised at leg offsets `offsets_m`, in the set's order.
    fn linearise(&mut self, offsets_m: &DVector<f64>)
        -> Result<Vec<LinearisedPose>, JointFitError>;
}

/// Why the joint fit could not be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum JointFitError {
    /// The set itself is unusable (as for the plain calibration).
    #[error(transparent)]
    Set(#[from] CalibrationError),
    /// The model does not solve at a pose.
    #[error("pose {pose}: the model does not solve there ({what})")]
    Model {
        /// The pose, counted from 1.
        pose: usize,
        /// The solver's failure.
        what: String,
    },
    /// The model gave a different number of poses than the set has.
    #[error("the model predicted {given} poses for a set of {expected}")]
    PoseCount {
        /// Poses in the set.
        expected: usize,
        /// Poses the model gave.
        given: usize,
    },
    /// The normal equations are singular: some combination of `3T4` and offsets changes no
    /// prediction on these poses.
    #[error(
        "3T4 and the leg offsets are not identifiable from these poses (some combination of \
         them changes no prediction): add poses that tilt and twist the platform"
    )]
    NotIdentifiable,
    /// The robot has no base plate, so a rod's length is not a shift of its actuation.
    #[error(
        "the robot has no base plate: a rod's length offset is not a shift of its actuation there"
    )]
    NoBasePlate,
    /// The offsets did not settle.
    #[error("the leg offsets did not settle in {MAX_LINEARISATIONS} linearisations")]
    NotSettled,
}

/// `3T4` and the legs' length offsets, calibrated together, with their uncertainty.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointCalibration {
    /// Where the fit started (the drawings' `3T4`).
    pub initial: EulerPose,
    /// The calibrated `3T4`.
    pub calibrated: EulerPose,
    /// Each leg's length offset, m: a rod this much longer than the model's (positive) has
    /// the model's leg at `q + offset`.
    pub leg_offsets_m: Vec<f64>,
    /// The objective with the initial `3T4` and no offsets, m^2.
    pub cost_initial_m2: f64,
    /// ... at the result.
    pub cost_m2: f64,
    /// One standard deviation of `3T4`'s position, m (from the covariance, the residuals'
    /// spread taken as the noise).
    pub position_std_m: [f64; 3],
    /// One standard deviation of `3T4`'s rotation about its own axes, rad.
    pub rotation_std_rad: [f64; 3],
    /// One standard deviation of each leg's offset, m.
    pub leg_offset_std_m: Vec<f64>,
    /// One standard deviation of the offsets' mean, m: it moves the platform along its axis
    /// much as `3T4`'s translation does, so it is the least certain combination.
    pub common_offset_std_m: f64,
    /// One standard deviation of each leg's offset less the offsets' mean, m: the
    /// differences, which tilt and twist the platform, are far better determined.
    pub relative_offset_std_m: Vec<f64>,
    /// Linearisations of the model.
    pub linearisations: usize,
    /// Damped Gauss-Newton iterations, over all linearisations.
    pub iterations: usize,
    /// The model's pose of each sample at the offsets, in the set's order.
    #[serde(skip)]
    pub predicted: Vec<Isometry3<f64>>,
}

/// The fit's parameters around a centre: `3T4`'s position change in mm and rotation vector
/// in degrees (in its own frame, as [`crate::tip_marker`]'s chart), then each leg's offset
/// change in mm, so a unit step means about as much in each.
struct Centre {
    tip_to_ee: Isometry3<f64>,
    offsets_m: DVector<f64>,
}

impl Centre {
    fn tip_to_ee(&self, x: &DVector<f64>) -> Isometry3<f64> {
        Chart {
            centre: self.tip_to_ee,
        }
        .pose(x.as_slice())
    }

    fn offset_step_m(x: &DVector<f64>) -> DVector<f64> {
        x.rows(6, x.len() - 6) * 1e-3
    }

    /// The residuals of every pose (position, m; `S` times rotation, m) at `x`.
    fn residuals(
        &self,
        set: &TipMarkerSet,
        model: &[LinearisedPose],
        x: &DVector<f64>,
    ) -> DVector<f64> {
        let tip_to_ee = self.tip_to_ee(x);
        let step = Self::offset_step_m(x);
        let s = set.characteristic_length_m;
        let mut r = DVector::zeros(6 * set.samples.len());
        for (k, (sample, linear)) in set.samples.iter().zip(model).enumerate() {
            let sensed = set.sensed(sample, &tip_to_ee);
            let predicted = linear.at(&step);
            let dp = sensed.translation.vector - predicted.translation.vector;
            let dr = (sensed.rotation.inverse() * predicted.rotation).scaled_axis() * s;
            r.fixed_rows_mut::<3>(6 * k).copy_from(&dp);
            r.fixed_rows_mut::<3>(6 * k + 3).copy_from(&dr);
        }
        r
    }

    /// The residuals' Jacobian in `x` by central differences (the residuals are cheap: the
    /// model is linearised).
    fn jacobian(
        &self,
        set: &TipMarkerSet,
        model: &[LinearisedPose],
        x: &DVector<f64>,
    ) -> DMatrix<f64> {
        let h = 1e-4;
        let mut j = DMatrix::zeros(6 * set.samples.len(), x.len());
        for c in 0..x.len() {
            let mut plus = x.clone();
            let mut minus = x.clone();
            plus[c] += h;
            minus[c] -= h;
            let column = (self.residuals(set, model, &plus) - self.residuals(set, model, &minus))
                / (2.0 * h);
            j.set_column(c, &column);
        }
        j
    }

    /// Minimises the linearised objective from `x = 0` by damped Gauss-Newton: the best `x`
    /// and the iterations taken.
    fn minimise(&self, set: &TipMarkerSet, model: &[LinearisedPose]) -> (DVector<f64>, usize) {
        let n = 6 + self.offsets_m.len();
        let mut x = DVector::zeros(n);
        let mut r = self.residuals(set, model, &x);
        let mut cost = r.norm_squared();
        let mut damping = None;
        for iteration in 1..=MAX_ITERATIONS {
            let j = self.jacobian(set, model, &x);
            let normal = j.transpose() * &j;
            let gradient = j.transpose() * &r;
            let mu = *damping.get_or_insert(1e-6 * normal.diagonal().max());
            let Some(step) = damped_step(&normal, &gradient, mu) else {
                return (x, iteration);
            };
            let trial = &x + &step;
            let trial_r = self.residuals(set, model, &trial);
            let trial_cost = trial_r.norm_squared();
            if trial_cost < cost {
                let settled = step.norm() < 1e-9 || cost - trial_cost <= 1e-15 * cost;
                (x, r, cost) = (trial, trial_r, trial_cost);
                damping = Some(mu / 3.0);
                if settled {
                    return (x, iteration);
                }
            } else if step.norm() < 1e-9 {
                return (x, iteration);
            } else {
                damping = Some(mu * 4.0);
            }
        }
        (x, MAX_ITERATIONS)
    }
}

/// `-(N + mu I)^-1 g`, or None when that matrix is not positive definite.
fn damped_step(normal: &DMatrix<f64>, gradient: &DVector<f64>, mu: f64) -> Option<DVector<f64>> {
    let damped = normal + DMatrix::identity(normal.nrows(), normal.ncols()) * mu;
    Some(-damped.cholesky()?.solve(gradient))
}

/// Calibrates `3T4` and one length offset per leg of `model` from `set`, starting from
/// `plain`, the seed's calibration of `3T4` alone on the same set ([`TipMarkerSet::calibrate`]),
/// with no offsets.
pub fn calibrate_with_leg_offsets(
    set: &TipMarkerSet,
    plain: &TipMarkerCalibration,
    model: &mut impl OffsetModel,
) -> Result<JointCalibration, JointFitError> {
    let legs = model.legs();
    let mut centre = Centre {
        tip_to_ee: plain.calibrated.isometry(),
        offsets_m: DVector::zeros(legs),
    };
    let mut iterations = 0;
    for linearisations in 1..=MAX_LINEARISATIONS {
        let linear = model.linearise(&centre.offsets_m)?;
        if linear.len() != set.samples.len() {
            return Err(JointFitError::PoseCount {
                expected: set.samples.len(),
                given: linear.len(),
            });
        }
        let (x, taken) = centre.minimise(set, &linear);
        iterations += taken;
        let step = Centre::offset_step_m(&x);
        centre = Centre {
            tip_to_ee: centre.tip_to_ee(&x),
            offsets_m: &centre.offsets_m + &step,
        };
        if step.amax() < OFFSET_TOLERANCE_M {
            let linear = model.linearise(&centre.offsets_m)?;
            return finish(set, &centre, &linear, plain).map(|fit| JointCalibration {
                linearisations: linearisations + 1,
                iterations,
                ..fit
            });
        }
    }
    Err(JointFitError::NotSettled)
}

/// The result at `centre`, with the standard deviations of the covariance
/// `s^2 (J^T J)^-1`, `s^2` the residuals' squared sum over the degrees of freedom.
fn finish(
    set: &TipMarkerSet,
    centre: &Centre,
    linear: &[LinearisedPose],
    plain: &TipMarkerCalibration,
) -> Result<JointCalibration, JointFitError> {
    let n = 6 + centre.offsets_m.len();
    let zero = DVector::zeros(n);
    let r = centre.residuals(set, linear, &zero);
    let j = centre.jacobian(set, linear, &zero);
    let covariance = (j.transpose() * &j)
        .cholesky()
        .ok_or(JointFitError::NotIdentifiable)?
        .inverse()
        * (r.norm_squared() / (r.len() - n) as f64);
    let std = |i: usize| covariance[(i, i)].max(0.0).sqrt();
    let legs = n - 6;
    let offsets = covariance.view((6, 6), (legs, legs)) * 1e-6;
    let spread = |weights: DVector<f64>| {
        (weights.transpose() * &offsets * &weights)[0]
            .max(0.0)
            .sqrt()
    };
    let mean = DVector::from_element(legs, 1.0 / legs as f64);
    let relative = (0..legs).map(|i| {
        let mut weights = -mean.clone();
        weights[i] += 1.0;
        spread(weights)
    });
    Ok(JointCalibration {
        initial: plain.initial,
        calibrated: EulerPose::of(&centre.tip_to_ee),
        leg_offsets_m: centre.offsets_m.iter().copied().collect(),
        cost_initial_m2: plain.cost_initial_m2,
        cost_m2: r.norm_squared(),
        position_std_m: std::array::from_fn(|i| std(i) * 1e-3),
        rotation_std_rad: std::array::from_fn(|i| std(3 + i).to_radians()),
        leg_offset_std_m: (6..n).map(|i| std(i) * 1e-3).collect(),
        common_offset_std_m: spread(mean.clone()),
        relative_offset_std_m: relative.collect(),
        linearisations: 0,
        iterations: 0,
        predicted: linear.iter().map(|l| l.pose).collect(),
    })
}

/// The Cosserat model of a robot as an [`OffsetModel`]: each pose's legs from an inverse
/// solve of its predicted pose (no load, as the daemon commanded it), then forward solves
/// (`F_qw`) at those legs plus the offsets, warm from the pose's last solution, with central
/// differences of `MODEL_STEP_M` (10 um) for the derivatives.
#[derive(Debug)]
pub struct CosseratOffsets {
    forward: Solver,
    /// Each pose's last forward solution.
    states: Vec<RobotState>,
    /// Each pose's actuation without offsets, m.
    actuations: Vec<Vec<f64>>,
}

impl CosseratOffsets {
    /// The model `robot` at `predicted`, each pose solved inversely warm from the one
    /// before (the first from cold, by homotopy from the reference pose).
    pub fn new(robot: Robot, predicted: &[Isometry3<f64>]) -> Result<Self, JointFitError> {
        if matches!(robot.params().base, BaseConfig::NoBasePlate) {
            return Err(JointFitError::NoBasePlate);
        }
        let mut inverse = Solver::new(
            robot.clone(),
            Formulation::InverseGW,
            SolverOptions::default(),
        );
        inverse.set_predictor(false);
        let mut states: Vec<RobotState> = Vec::with_capacity(predicted.len());
        for (k, pose) in predicted.iter().enumerate() {
            let failed = |e: pcr_model::SolveError| JointFitError::Model {
                pose: k + 1,
                what: format!("inverse solve: {e}"),
            };
            let state = match states.last() {
                Some(last) => {
                    let mut state = last.clone();
                    state.pose = *pose;
                    inverse.solve(&mut state).map_err(failed)?;
                    state
                }
                None => {
                    let knowns = robot.straight_guess(*pose, &[]);
                    inverse.solve_cold(&knowns).map_err(failed)?.0
                }
            };
            states.push(state);
        }
        let actuations = states
            .iter()
            .map(|s| s.legs.iter().map(|l| l.q_m).collect())
            .collect();
        let mut forward = Solver::new(robot, Formulation::ForwardQW, SolverOptions::default());
        forward.set_predictor(false);
        Ok(Self {
            forward,
            states,
            actuations,
        })
    }

    /// Pose `k`'s end effector with the legs at its actuation plus `offsets_m`, solved from
    /// `state` (which holds the solution after).
    fn solve(
        &mut self,
        k: usize,
        state: &mut RobotState,
        offsets_m: &[f64],
    ) -> Result<Isometry3<f64>, JointFitError> {
        for ((leg, q), offset) in state
            .legs
            .iter_mut()
            .zip(&self.actuations[k])
            .zip(offsets_m)
        {
            leg.q_m = q + offset;
        }
        self.forward.set_anchor(&self.states[k]);
        self.forward
            .solve(state)
            .map(|_| state.pose)
            .map_err(|e| JointFitError::Model {
                pose: k + 1,
                what: format!("forward solve: {e}"),
            })
    }

    /// Pose `k` linearised at `offsets_m`.
    fn linearise_pose(
        &mut self,
        k: usize,
        offsets_m: &[f64],
    ) -> Result<LinearisedPose, JointFitError> {
        let mut state = self.states[k].clone();
        let pose = self.solve(k, &mut state, offsets_m)?;
        self.states[k] = state;
        let legs = offsets_m.len();
        let mut d_position = Matrix3xX::zeros(legs);
        let mut d_rotation = Matrix3xX::zeros(legs);
        for leg in 0..legs {
            let mut moved = |sign: f64| {
                let mut offsets = offsets_m.to_vec();
                offsets[leg] += sign * MODEL_STEP_M;
                let mut state = self.states[k].clone();
                self.solve(k, &mut state, &offsets)
            };
            let (plus, minus) = (moved(1.0)?, moved(-1.0)?);
            let scale = 1.0 / (2.0 * MODEL_STEP_M);
            d_position.set_column(
                leg,
                &((plus.translation.vector - minus.translation.vector) * scale),
            );
            d_rotation.set_column(
                leg,
                &((plus.rotation * minus.rotation.inverse()).scaled_axis() * scale),
            );
        }
        Ok(LinearisedPose {
            pose,
            d_position,
            d_rotation,
        })
    }
}

impl OffsetModel for CosseratOffsets {
    fn legs(&self) -> usize {
        self.forward.robot().leg_count()
    }

    fn linearise(
        &mut self,
        offsets_m: &DVector<f64>,
    ) -> Result<Vec<LinearisedPose>, JointFitError> {
        let offsets: Vec<f64> = offsets_m.iter().copied().collect();
        (0..self.states.len())
            .map(|k| self.linearise_pose(k, &offsets))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::tip_marker::MarkerSample;
    use nalgebra::Vector3;

    /// A robot whose pose is exactly linear in the offsets: position `p_k + P_k delta`,
    /// rotation `exp(a_k (w_k . delta)) R_k` about a fixed axis per pose, so the
    /// linearisation is the model itself.
    struct Linear {
        poses: Vec<LinearPose>,
    }

    /// One pose of [`Linear`]: at no offsets, the position's derivative, the rotation's
    /// axis and the rotation angle's derivative.
    struct LinearPose {
        pose: Isometry3<f64>,
        position: Matrix3xX<f64>,
        axis: Vector3<f64>,
        angle: DVector<f64>,
    }

    impl Linear {
        /// Poses spread over a few mm and degrees, each with its own sensitivities, or all
        /// one pose with `same`.
        fn new(count: usize, same: bool) -> Self {
            let poses = (0..count)
                .map(|k| {
                    let t = if same { 0.0 } else { k as f64 };
                    let pose = Isometry3::new(
                        Vector3::new(2e-3 * (0.7 * t).sin(), 2e-3 * (1.3 * t).cos(), 0.05),
                        Vector3::new(
                            0.1 * (0.5 * t).sin(),
                            0.1 * (0.9 * t).cos(),
                            0.2 * (0.3 * t).sin(),
                        ),
                    );
                    let p = Matrix3xX::from_fn(6, |i, j| scatter(t, 6 * i + j) - 0.5);
                    let axis = Vector3::new((0.4 * t).cos(), (0.4 * t).sin(), 2.0).normalize();
                    // The twist of the alternating pattern, as the gripper's: 0.23 mm of
                    // it is some 2.6 deg.
                    let sign = |j: usize| if j.is_multiple_of(2) { 1.0 } else { -1.0 };
                    let angle =
                        DVector::from_fn(6, |j, _| 200.0 * sign(j) + 20.0 * scatter(t, 18 + j));
                    LinearPose {
                        pose,
                        position: p,
                        axis,
                        angle,
                    }
                })
                .collect();
            Self { poses }
        }

        fn pose(&self, k: usize, offsets: &DVector<f64>) -> Isometry3<f64> {
            let p = &self.poses[k];
            Isometry3::from_parts(
                Translation3::from(p.pose.translation.vector + &p.position * offsets),
                UnitQuaternion::from_scaled_axis(p.axis * p.angle.dot(offsets)) * p.pose.rotation,
            )
        }
    }

    /// A number in [0, 1) that looks random in `t` and `i` (the shader hash), so the
    /// poses' sensitivities span every direction of the offsets.
    fn scatter(t: f64, i: usize) -> f64 {
        let v = ((t * 12.9898 + i as f64 * 78.233).sin() * 43_758.545_3).abs();
        v - v.floor()
    }

    impl OffsetModel for Linear {
        fn legs(&self) -> usize {
            6
        }

        fn linearise(
            &mut self,
            offsets_m: &DVector<f64>,
        ) -> Result<Vec<LinearisedPose>, JointFitError> {
            Ok((0..self.poses.len())
                .map(|k| {
                    let p = &self.poses[k];
                    LinearisedPose {
                        pose: self.pose(k, offsets_m),
                        d_position: p.position.clone(),
                        d_rotation: p.axis * p.angle.transpose(),
                    }
                })
                .collect())
        }
    }

    fn tip_to_ee() -> EulerPose {
        EulerPose {
            position_m: [-22.51e-3, -1.86e-3, 6.63e-3],
            euler_xyz_rad: [7.5, 87.95, 84.46].map(f64::to_radians),
        }
    }

    fn drawing() -> EulerPose {
        EulerPose {
            position_m: [-22e-3, 0.0, 8e-3],
            euler_xyz_rad: [0.0, 90.0, 90.0].map(f64::to_radians),
        }
    }

    /// The set a tracker would measure on `model` with legs `offsets` longer, with the
    /// model's predictions at no offsets.
    fn measured(model: &Linear, offsets: &DVector<f64>) -> TipMarkerSet {
        let base = Isometry3::new(
            Vector3::new(0.04, -0.12, 0.55),
            Vector3::new(2.6, 0.2, -0.5),
        );
        let ee_in_tip = tip_to_ee().isometry();
        let samples = (0..model.poses.len())
            .map(|k| MarkerSample {
                predicted: model.pose(k, &DVector::zeros(6)),
                base_marker: base,
                tip_marker: base * model.pose(k, offsets) * ee_in_tip.inverse(),
            })
            .collect();
        TipMarkerSet {
            base_marker_in_robot: Isometry3::identity(),
            characteristic_length_m: 8.25e-3,
            samples,
        }
    }

    #[test]
    fn noiseless_poses_give_back_the_transform_and_the_offsets() {
        let mut model = Linear::new(37, false);
        let truth = DVector::from_column_slice(&[0.05, -0.04, 0.03, -0.06, 0.01, 0.04]) * 1e-3;
        let set = measured(&model, &truth);
        let fit = calibrate_with_leg_offsets(&set, &set.calibrate(&drawing()).unwrap(), &mut model)
            .unwrap();
        for (got, want) in fit.leg_offsets_m.iter().zip(truth.iter()) {
            assert!((got - want).abs() < 1e-9, "{:?}", fit.leg_offsets_m);
        }
        let error = PoseErrorOf::between(&fit.calibrated, &tip_to_ee());
        assert!(error.0 < 1e-9 && error.1 < 1e-8, "{error:?}");
        assert!(fit.cost_m2 < 1e-18 && fit.cost_initial_m2 > 1e-6);
        assert!(fit.linearisations >= 2);
    }

    #[test]
    fn the_plain_fit_absorbs_what_the_joint_fit_attributes_to_the_legs() {
        let mut model = Linear::new(37, false);
        let truth = DVector::from_column_slice(&[0.05, -0.04, 0.03, -0.06, 0.01, 0.04]) * 1e-3;
        let set = measured(&model, &truth);
        let plain = set.calibrate(&drawing()).unwrap();
        let joint = calibrate_with_leg_offsets(&set, &plain, &mut model).unwrap();
        assert!(joint.cost_m2 < 1e-6 * plain.cost_m2);
        let off = PoseErrorOf::between(&plain.calibrated, &tip_to_ee());
        assert!(off.1 > 0.02, "the plain fit took in no twist: {off:?}");
    }

    #[test]
    fn one_pose_repeated_cannot_tell_the_legs_from_the_marker() {
        let mut model = Linear::new(8, true);
        let set = measured(&model, &DVector::zeros(6));
        assert_eq!(
            calibrate_with_leg_offsets(&set, &set.calibrate(&drawing()).unwrap(), &mut model),
            Err(JointFitError::NotIdentifiable)
        );
    }

    #[test]
    fn a_model_that_predicts_other_poses_than_the_set_is_refused() {
        let set = measured(&Linear::new(8, false), &DVector::zeros(6));
        assert_eq!(
            calibrate_with_leg_offsets(
                &set,
                &set.calibrate(&drawing()).unwrap(),
                &mut Linear::new(7, false)
            ),
            Err(JointFitError::PoseCount {
                expected: 8,
                given: 7
            })
        );
    }

    #[test]
    fn a_linearisation_is_exact_on_a_linear_robot() {
        let mut model = Linear::new(3, false);
        let at = DVector::from_element(6, 1e-5);
        let step = DVector::from_column_slice(&[3e-5, -1e-5, 0.0, 2e-5, 0.0, -4e-5]);
        let linear = model.linearise(&at).unwrap();
        let direct = model.pose(2, &(&at + &step));
        let through = linear[2].at(&step);
        assert!((direct.translation.vector - through.translation.vector).norm() < 1e-15);
        assert!(direct.rotation.angle_to(&through.rotation) < 1e-12);
    }

    /// Position and rotation distance between two `3T4`s.
    #[derive(Debug)]
    struct PoseErrorOf(f64, f64);

    impl PoseErrorOf {
        fn between(a: &EulerPose, b: &EulerPose) -> Self {
            let e = crate::tip_marker::PoseError::between(&a.isometry(), &b.isometry());
            Self(e.position_m, e.rotation_rad)
        }
    }
}
