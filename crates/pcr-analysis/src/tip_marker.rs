//! The tip-marker calibration of seed Sec. 3.8.4 (Table 3.5) and the pose-error
//! statistics of Tables 3.6-3.8.
//!
//! A tracker sees two markers: one on the robot's base (frame F2) and one on the end
//! effector (F3). With `1T2` the base marker in the robot's global frame F1 (measured once,
//! with a stylus on known points of the base plate), `tTk` marker `k` in the tracker's
//! frame and `3T4` the end-effector frame F4 in the tip marker's, the sensed end-effector
//! pose is
//!
//! `1T4_sensed = 1T2 * (tT2)^-1 * tT3 * 3T4`.
//!
//! `3T4` is not known to better than the drawings: it is calibrated by minimising, over the
//! poses of a calibration set, the position error plus the rotation error scaled by a
//! characteristic length `S` (the seed's 8.25 mm, from the end-effector origin to the jaws'
//! axis):
//!
//! `f(P) = sum_k |p_sensed - p_predicted|^2 + S^2 |log(R_s^T R_p)^v|^2`,
//!
//! with `P = {x, y, z, theta_x, theta_y, theta_z}` the position and XYZ Euler angles of
//! `3T4` (`R = Rx(theta_x) Ry(theta_y) Rz(theta_z)`, rotations about the moving axes, as
//! MATLAB's `eul2rotm(..., 'XYZ')`), by the derivative-free Nelder-Mead simplex the seed
//! used (MATLAB's `fminsearch`; here argmin's).

use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

/// The seed's characteristic length: the end-effector origin to the jaws' axis, m.
pub const SEED_CHARACTERISTIC_LENGTH_M: f64 = 8.25e-3;

/// The seed's nominal length of the robot at home, for errors in percent, m.
pub const SEED_NOMINAL_LENGTH_M: f64 = 42e-3;

/// One pose of a calibration or accuracy set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerSample {
    /// The model's end-effector pose in the robot's frame F1, `1T4`.
    pub predicted: Isometry3<f64>,
    /// The base marker in the tracker's frame, `tT2`.
    pub base_marker: Isometry3<f64>,
    /// The tip marker in the tracker's frame, `tT3`.
    pub tip_marker: Isometry3<f64>,
}

/// A pose as the calibration's parameters: position and XYZ Euler angles (SI: m, rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EulerPose {
    /// Position `[x, y, z]`, m.
    pub position_m: [f64; 3],
    /// XYZ Euler angles `[theta_x, theta_y, theta_z]`, rad: `R = Rx Ry Rz`.
    pub euler_xyz_rad: [f64; 3],
}

impl EulerPose {
    /// The rigid transform.
    pub fn isometry(&self) -> Isometry3<f64> {
        pcr_model::pose_from_xyz_euler(Vector3::from(self.position_m), self.euler_xyz_rad)
    }

    /// The parameters of `pose` (the XYZ Euler angles with `theta_y` in [-pi/2, pi/2]).
    pub fn of(pose: &Isometry3<f64>) -> Self {
        let m = pose.rotation.to_rotation_matrix().into_inner();
        // R = Rx(a) Ry(b) Rz(c): R[0,2] = sin b, R[1,2] = -sin a cos b, R[2,2] = cos a cos b,
        // R[0,1] = -cos b sin c, R[0,0] = cos b cos c.
        let b = m[(0, 2)].clamp(-1.0, 1.0).asin();
        let a = (-m[(1, 2)]).atan2(m[(2, 2)]);
        let c = (-m[(0, 1)]).atan2(m[(0, 0)]);
        let t = pose.translation.vector;
        Self {
            position_m: [t.x, t.y, t.z],
            euler_xyz_rad: [a, b, c],
        }
    }
}

/// The optimiser's 6 parameters around a centre pose: a position change in mm and a
/// rotation vector in degrees applied in the centre's frame (`R = R0 exp(delta)`), so that
/// a step of one means about as much in each, and the search never meets the Euler angles'
/// singularity (`theta_y` = 90 deg, where the seed's `3T4` nearly is).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Chart {
    pub(crate) centre: Isometry3<f64>,
}

impl Chart {
    /// The pose at parameters `p` (its first six: mm, then deg).
    pub(crate) fn pose(&self, p: &[f64]) -> Isometry3<f64> {
        let at = |i: usize| p.get(i).copied().unwrap_or(f64::NAN);
        let dp = Vector3::new(at(0), at(1), at(2)) * 1e-3;
        let dr = Vector3::new(at(3), at(4), at(5)).map(f64::to_radians);
        Isometry3::from_parts(
            Translation3::from(self.centre.translation.vector + dp),
            self.centre.rotation * UnitQuaternion::from_scaled_axis(dr),
        )
    }
}

/// The position and rotation error of a sensed pose against a predicted one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseError {
    /// `|p_sensed - p_predicted|`, m.
    pub position_m: f64,
    /// `|log(R_s^T R_p)^v|`, the single-axis rotation between them, rad.
    pub rotation_rad: f64,
}

impl PoseError {
    /// The error of `sensed` against `predicted`.
    pub fn between(sensed: &Isometry3<f64>, predicted: &Isometry3<f64>) -> Self {
        let dp = sensed.translation.vector - predicted.translation.vector;
        let dr = sensed.rotation.inverse() * predicted.rotation;
        Self {
            position_m: dp.norm(),
            rotation_rad: dr.angle(),
        }
    }
}

/// A calibration or accuracy set.
#[derive(Debug, Clone)]
pub struct TipMarkerSet {
    /// `1T2`: the base marker in the robot's frame.
    pub base_marker_in_robot: Isometry3<f64>,
    /// `S`, m.
    pub characteristic_length_m: f64,
    /// The poses.
    pub samples: Vec<MarkerSample>,
}

/// Why a calibration could not be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CalibrationError {
    /// Fewer poses than unknowns.
    #[error("{0} poses: a tip-marker calibration needs at least 6 (the seed used 37)")]
    TooFewPoses(usize),
    /// A pose, a marker or `S` is not finite.
    #[error("pose {0} is not a finite transform")]
    NotFinite(usize),
    /// The optimiser stopped on an error.
    #[error("the optimiser failed: {0}")]
    Optimiser(String),
}

/// A calibrated `3T4`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TipMarkerCalibration {
    /// Where the optimiser started.
    pub initial: EulerPose,
    /// The calibrated `3T4`.
    pub calibrated: EulerPose,
    /// The objective at the start and at the end, m^2.
    pub cost_initial_m2: f64,
    /// ... at the end.
    pub cost_m2: f64,
    /// Nelder-Mead iterations.
    pub iterations: u64,
}

impl TipMarkerSet {
    /// `1T4_sensed` of `sample` with the tip marker's `3T4 = tip_to_ee`.
    pub fn sensed(&self, sample: &MarkerSample, tip_to_ee: &Isometry3<f64>) -> Isometry3<f64> {
        self.base_marker_in_robot * sample.base_marker.inverse() * sample.tip_marker * tip_to_ee
    }

    /// The error of each pose with `3T4 = tip_to_ee`.
    pub fn errors(&self, tip_to_ee: &Isometry3<f64>) -> Vec<PoseError> {
        self.samples
            .iter()
            .map(|s| PoseError::between(&self.sensed(s, tip_to_ee), &s.predicted))
            .collect()
    }

    /// The objective `f` with `3T4 = tip_to_ee`, m^2.
    pub fn cost(&self, tip_to_ee: &Isometry3<f64>) -> f64 {
        let s2 = self.characteristic_length_m.powi(2);
        self.errors(tip_to_ee)
            .iter()
            .map(|e| e.position_m.powi(2) + s2 * e.rotation_rad.powi(2))
            .sum()
    }

    /// Calibrates `3T4` from `initial` (the drawings' value): Nelder-Mead from a simplex of
    /// 2 mm and 5 deg steps around it, restarted from its result until a restart improves
    /// the objective by less than 1e-12 of it (at most 5 runs: one run of a simplex method
    /// can stall on a ridge).
    pub fn calibrate(&self, initial: &EulerPose) -> Result<TipMarkerCalibration, CalibrationError> {
        self.check()?;
        let mut best = *initial;
        let mut best_cost = self.cost(&best.isometry());
        let mut iterations = 0;
        for _ in 0..5 {
            let (pose, cost, iters) = self.nelder_mead(&best)?;
            iterations += iters;
            let gain = best_cost - cost;
            if cost < best_cost {
                best = pose;
                best_cost = cost;
            }
            if gain <= 1e-12 * best_cost.max(f64::MIN_POSITIVE) {
                break;
            }
        }
        Ok(TipMarkerCalibration {
            initial: *initial,
            calibrated: best,
            cost_initial_m2: self.cost(&initial.isometry()),
            cost_m2: best_cost,
            iterations,
        })
    }

    fn check(&self) -> Result<(), CalibrationError> {
        if self.samples.len() < 6 {
            return Err(CalibrationError::TooFewPoses(self.samples.len()));
        }
        let finite = |p: &Isometry3<f64>| {
            p.translation.vector.iter().all(|v| v.is_finite())
                && p.rotation.coords.iter().all(|v| v.is_finite())
        };
        match self.samples.iter().position(|s| {
            !(finite(&s.predicted) && finite(&s.base_marker) && finite(&s.tip_marker))
        }) {
            Some(k) => Err(CalibrationError::NotFinite(k + 1)),
            None if !self.characteristic_length_m.is_finite() => {
                Err(CalibrationError::NotFinite(0))
            }
            None => Ok(()),
        }
    }

    /// One Nelder-Mead run from `start`: the result, its cost and the iterations.
    fn nelder_mead(&self, start: &EulerPose) -> Result<(EulerPose, f64, u64), CalibrationError> {
        let chart = Chart {
            centre: start.isometry(),
        };
        let steps = [2.0, 2.0, 2.0, 5.0, 5.0, 5.0];
        let mut simplex = vec![vec![0.0; 6]];
        for (i, step) in steps.iter().enumerate() {
            let mut vertex = vec![0.0; 6];
            vertex[i] = *step;
            simplex.push(vertex);
        }
        let solver = NelderMead::new(simplex)
            .with_sd_tolerance(1e-16)
            .map_err(|e| CalibrationError::Optimiser(e.to_string()))?;
        let result = Executor::new(Objective { set: self, chart }, solver)
            .configure(|state| state.max_iters(20_000))
            .run()
            .map_err(|e| CalibrationError::Optimiser(e.to_string()))?;
        let state = result.state();
        let best = state
            .get_best_param()
            .map(|p| EulerPose::of(&chart.pose(p)))
            .unwrap_or(*start);
        Ok((best, state.get_best_cost(), state.get_iter()))
    }
}

/// The objective as argmin takes it, in the optimiser's parameters around a centre.
struct Objective<'a> {
    set: &'a TipMarkerSet,
    chart: Chart,
}

impl CostFunction for Objective<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(self.set.cost(&self.chart.pose(p)))
    }
}

/// Statistics of one error over a set, as the seed's Tables 3.6-3.8 give them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (of the set, n - 1).
    pub std: f64,
    /// Root mean square.
    pub rms: f64,
    /// Largest.
    pub max: f64,
    /// Smallest.
    pub min: f64,
}

impl ErrorStats {
    /// Of `values` (all zero for none).
    pub fn of(values: impl Iterator<Item = f64> + Clone) -> Self {
        let n = values.clone().count();
        if n == 0 {
            return Self {
                mean: 0.0,
                std: 0.0,
                rms: 0.0,
                max: 0.0,
                min: 0.0,
            };
        }
        let count = n as f64;
        let mean = values.clone().sum::<f64>() / count;
        let square = values.clone().map(|v| v * v).sum::<f64>() / count;
        let spread = values.clone().map(|v| (v - mean).powi(2)).sum::<f64>();
        Self {
            mean,
            std: match n {
                1 => 0.0,
                _ => (spread / (count - 1.0)).sqrt(),
            },
            rms: square.sqrt(),
            max: values.clone().fold(f64::NEG_INFINITY, f64::max),
            min: values.fold(f64::INFINITY, f64::min),
        }
    }
}

/// Position and rotation error statistics of a set of poses (Tables 3.6-3.8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseErrorStats {
    /// Poses.
    pub poses: usize,
    /// Position error, m.
    pub position_m: ErrorStats,
    /// Position error in percent of the nominal length (the seed's 42 mm).
    pub position_percent: ErrorStats,
    /// Rotation error, rad.
    pub rotation_rad: ErrorStats,
}

impl PoseErrorStats {
    /// Of `errors`, with percentages of `nominal_length_m`.
    pub fn of(errors: &[PoseError], nominal_length_m: f64) -> Self {
        let position = errors.iter().map(|e| e.position_m);
        Self {
            poses: errors.len(),
            position_m: ErrorStats::of(position.clone()),
            position_percent: ErrorStats::of(position.map(|p| 100.0 * p / nominal_length_m)),
            rotation_rad: ErrorStats::of(errors.iter().map(|e| e.rotation_rad)),
        }
    }
}
