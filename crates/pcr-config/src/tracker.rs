//! The emulated tracker's truth file (`config/tracker-truth.toml`): how the "true" robot
//! of the emulator differs from the model, where its two markers are, and the tracker's
//! noise. Millimetres and degrees in the file, SI in [`TrackerTruth`]; every error names
//! file, line and key like the robot configuration's.
//!
//! Frames (seed Sec. 3.8.4, Fig. 3.15): the robot's base frame F1, which the emulated
//! base marker's frame is (the stylus calibration of `1T2` taken as done and exact); the
//! tip marker F3; the end-effector frame F4; the tracker's (camera's) frame. Rotations
//! are XYZ Euler angles as the seed's Table 3.5 gives them: `R = Rx(θx) · Ry(θy) · Rz(θz)`.

use std::path::Path;

use nalgebra::{Isometry3, Vector3};
use pcr_model::pose_from_xyz_euler;
use serde::Deserialize;

use crate::error::{self, ConfigError, KeyError};
use crate::markers::TransformSection;

const MM: f64 = 1e-3;

/// The MicronTracker H3-60's accuracy, mm RMS (seed Sec. 3.8.4): the default position noise.
pub const MICRONTRACKER_POSITION_RMS_MM: f64 = 0.2;

/// Default orientation noise, deg RMS. Assumption (the seed states only the 0.2 mm): the
/// angle that 0.2 mm on a marker's targets subtends over a 40 mm lever, the size of a
/// Claron marker for a 12 mm gripper, is 0.29 deg.
pub const DEFAULT_ORIENTATION_RMS_DEG: f64 = 0.3;

/// Young's modulus scales accepted: a perturbation of the model's material, not another one.
pub const YOUNGS_MODULUS_SCALE: (f64, f64) = (0.5, 2.0);

/// Largest |rod length delta|, mm: a fifth of the 10 mm leg stroke; beyond it the rod
/// was cut for another robot.
pub const ROD_LENGTH_DELTA_MAX_MM: f64 = 2.0;

/// Largest noise figures (position mm, orientation deg): ten times the tracker's, past
/// which no calibration against it means anything.
pub const NOISE_MAX: (f64, f64) = (2.0, 3.0);

/// The truth of the emulated tracker, SI.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerTruth {
    /// The true rods' Young's modulus over the model's (the shear modulus scales with it:
    /// the same Poisson's ratio).
    pub youngs_modulus_scale: f64,
    /// Each true rod's length over the model's, leg order, m: with a base plate, the free
    /// length at every actuator position is longer by this.
    pub rod_length_delta_m: Vec<f64>,
    /// The end-effector frame in the tip marker's (`3T4`, as `[robot.markers] ee_in_tip`
    /// and the seed's Table 3.5 give it).
    pub ee_in_tip: Isometry3<f64>,
    /// The base marker's frame (the robot's base frame) in the tracker's frame.
    pub base_marker: Isometry3<f64>,
    /// The tracker's noise.
    pub noise: TrackerNoise,
}

/// The tracker's measurement noise: isotropic, zero-mean Gaussian, independent per
/// marker and sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerNoise {
    /// RMS length of the position error vector, m.
    pub position_rms_m: f64,
    /// RMS angle of the orientation error (a rotation in the marker's frame), rad.
    pub orientation_rms_rad: f64,
    /// Seed of the noise: a run replays sample for sample.
    pub seed: u64,
}

/// The file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TruthFile {
    robot: RobotPerturbation,
    ee_in_tip: TransformSection,
    base_marker: TransformSection,
    #[serde(default)]
    noise: NoiseSection,
}

/// `[robot]`: the true robot against the model.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotPerturbation {
    youngs_modulus_scale: f64,
    rod_length_delta_mm: Vec<f64>,
}

/// `[noise]`: every key optional (the MicronTracker's figures, seed 0).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct NoiseSection {
    #[serde(default = "default_position_rms_mm")]
    position_rms_mm: f64,
    #[serde(default = "default_orientation_rms_deg")]
    orientation_rms_deg: f64,
    #[serde(default)]
    seed: u64,
}

impl Default for NoiseSection {
    fn default() -> Self {
        Self {
            position_rms_mm: MICRONTRACKER_POSITION_RMS_MM,
            orientation_rms_deg: DEFAULT_ORIENTATION_RMS_DEG,
            seed: 0,
        }
    }
}

fn default_position_rms_mm() -> f64 {
    MICRONTRACKER_POSITION_RMS_MM
}

fn default_orientation_rms_deg() -> f64 {
    DEFAULT_ORIENTATION_RMS_DEG
}

/// The pose of `written` in SI, or the first key of `section` that is not finite.
fn to_pose(written: &TransformSection, section: &str) -> Result<Isometry3<f64>, KeyError> {
    finite_all(section, "position_mm", &written.position_mm)?;
    finite_all(section, "euler_xyz_deg", &written.euler_xyz_deg)?;
    let position = Vector3::from(written.position_mm) * MM;
    Ok(pose_from_xyz_euler(
        position,
        written.euler_xyz_deg.map(f64::to_radians),
    ))
}

/// Every element of `values` finite, or an error at `section.key[i]`.
fn finite_all(section: &str, key: &str, values: &[f64]) -> Result<(), KeyError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(KeyError::new(
            &format!("{section}.{key}[{i}]"),
            format!("{} is not a finite number", values[i]),
        )),
        None => Ok(()),
    }
}

/// `value` within `low..=high`, or an error at `key` saying why the bound is there.
fn within(key: &str, value: f64, (low, high): (f64, f64), why: &str) -> Result<(), KeyError> {
    match (low..=high).contains(&value) {
        true => Ok(()),
        false => Err(KeyError::new(
            key,
            format!("{value} is outside {low}..={high} ({why})"),
        )),
    }
}

impl RobotPerturbation {
    /// The scale and the deltas (m), checked against a robot of `legs` legs.
    fn check(&self, legs: usize) -> Result<(), KeyError> {
        within(
            "robot.youngs_modulus_scale",
            self.youngs_modulus_scale,
            YOUNGS_MODULUS_SCALE,
            "a perturbation of the model's material",
        )?;
        if self.rod_length_delta_mm.len() != legs {
            return Err(KeyError::new(
                "robot.rod_length_delta_mm",
                format!(
                    "{} deltas given, the robot has {legs} legs",
                    self.rod_length_delta_mm.len()
                ),
            ));
        }
        let bound = (-ROD_LENGTH_DELTA_MAX_MM, ROD_LENGTH_DELTA_MAX_MM);
        for (i, delta) in self.rod_length_delta_mm.iter().enumerate() {
            let key = format!("robot.rod_length_delta_mm[{i}]");
            within(&key, *delta, bound, "a fifth of the leg stroke")?;
        }
        Ok(())
    }
}

impl NoiseSection {
    /// The noise in SI, each figure checked.
    fn to_noise(&self) -> Result<TrackerNoise, KeyError> {
        let (position_max, orientation_max) = NOISE_MAX;
        let why = "zero switches the noise off; ten times the tracker's is no tracker";
        within(
            "noise.position_rms_mm",
            self.position_rms_mm,
            (0.0, position_max),
            why,
        )?;
        within(
            "noise.orientation_rms_deg",
            self.orientation_rms_deg,
            (0.0, orientation_max),
            why,
        )?;
        Ok(TrackerNoise {
            position_rms_m: self.position_rms_mm * MM,
            orientation_rms_rad: self.orientation_rms_deg.to_radians(),
            seed: self.seed,
        })
    }
}

impl TruthFile {
    /// The validated truth for a robot of `legs` legs.
    fn to_truth(&self, legs: usize) -> Result<TrackerTruth, KeyError> {
        self.robot.check(legs)?;
        Ok(TrackerTruth {
            youngs_modulus_scale: self.robot.youngs_modulus_scale,
            rod_length_delta_m: self
                .robot
                .rod_length_delta_mm
                .iter()
                .map(|d| d * MM)
                .collect(),
            ee_in_tip: to_pose(&self.ee_in_tip, "ee_in_tip")?,
            base_marker: to_pose(&self.base_marker, "base_marker")?,
            noise: self.noise.to_noise()?,
        })
    }
}

/// The truth file that ships with the project (`config/tracker-truth.toml`): what
/// `pcr emulate --tracker` uses without `--tracker-truth`.
pub const SHIPPED_TRACKER_TRUTH: &str = include_str!("../../../config/tracker-truth.toml");

/// The name the shipped truth goes by in errors.
pub const SHIPPED_TRACKER_TRUTH_NAME: &str = "config/tracker-truth.toml (shipped)";

/// Reads and validates the truth file at `path` for a robot of `legs` legs.
pub fn load_tracker_truth(path: &Path, legs: usize) -> Result<TrackerTruth, ConfigError> {
    let text = crate::read_text(path)?;
    parse_tracker_truth(path, &text, legs)
}

/// Validates truth `text` for a robot of `legs` legs; `path` only names the file in errors.
pub fn parse_tracker_truth(
    path: &Path,
    text: &str,
    legs: usize,
) -> Result<TrackerTruth, ConfigError> {
    let file: TruthFile = toml::from_str(text).map_err(|e| error::from_toml(path, text, &e))?;
    file.to_truth(legs)
        .map_err(|e| error::locate(path, text, e))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn parse(text: &str) -> Result<TrackerTruth, ConfigError> {
        parse_tracker_truth(Path::new("truth.toml"), text, 6)
    }

    #[test]
    fn the_shipped_tip_marker_is_the_seeds_calibrated_transform() {
        let truth = parse_tracker_truth(Path::new("shipped"), SHIPPED_TRACKER_TRUTH, 6).unwrap();
        assert_eq!(truth.noise.position_rms_m, 0.2e-3);
        assert_eq!(truth.rod_length_delta_m.len(), 6);
        // Table 3.5, calibrated 3T4: the end effector in the tip marker's frame.
        let deg = [7.5f64, 87.95, 84.46].map(f64::to_radians);
        let ee_in_marker = pose_from_xyz_euler(Vector3::new(-22.51, -1.86, 6.63) * MM, deg);
        let residual = truth.ee_in_tip.inverse() * ee_in_marker;
        assert!(residual.translation.vector.norm() < 1e-12, "{residual:?}");
        assert!(residual.rotation.angle() < 1e-12, "{residual:?}");
    }

    #[test]
    fn euler_angles_turn_about_x_then_the_new_y_then_the_new_z() {
        let deg = std::f64::consts::PI / 180.0;
        // Table 3.5's nominal 3T4 (θy = 90, θz = 90): R = Ry(90) Rz(90), column by column
        // R e_x = Ry(90) e_y = e_y, R e_y = -Ry(90) e_x = e_z, R e_z = Ry(90) e_z = e_x.
        let pose = pose_from_xyz_euler(Vector3::zeros(), [0.0, 90.0 * deg, 90.0 * deg]);
        let r = pose.rotation;
        assert!((r * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert!((r * Vector3::y() - Vector3::z()).norm() < 1e-12);
        assert!((r * Vector3::z() - Vector3::x()).norm() < 1e-12);
    }

    const GOOD: &str = "
[robot]
youngs_modulus_scale = 1.03
rod_length_delta_mm = [0.1, 0.0, 0.0, 0.0, 0.0, -0.1]
[ee_in_tip]
position_mm = [1.0, -7.5, 22.0]
euler_xyz_deg = [-90.0, 0.0, -90.0]
[base_marker]
position_mm = [0.0, 0.0, 500.0]
euler_xyz_deg = [180.0, 0.0, 0.0]
";

    #[test]
    fn noise_defaults_to_the_microntrackers_and_zero_switches_it_off() {
        let truth = parse(GOOD).unwrap();
        assert_eq!(truth.noise.position_rms_m, 0.2e-3);
        assert_eq!(truth.noise.orientation_rms_rad, 0.3f64.to_radians());
        let quiet = format!("{GOOD}[noise]\nposition_rms_mm = 0.0\norientation_rms_deg = 0.0\n");
        assert_eq!(parse(&quiet).unwrap().noise.position_rms_m, 0.0);
        assert_eq!(parse(GOOD).unwrap().rod_length_delta_m[5], -0.1e-3);
    }

    /// The error's key and message for `text`.
    fn error_of(text: &str) -> (String, String) {
        match parse(text) {
            Err(ConfigError::Invalid { location, message }) => (location.key, message),
            other => panic!("expected an invalid file, got {other:?}"),
        }
    }

    #[test]
    fn every_bad_value_is_named_by_its_key() {
        let cases = [
            (
                "youngs_modulus_scale = 1.03",
                "youngs_modulus_scale = 3.0",
                "robot.youngs_modulus_scale",
            ),
            (
                "[0.1, 0.0, 0.0, 0.0, 0.0, -0.1]",
                "[0.1, 0.0]",
                "robot.rod_length_delta_mm",
            ),
            (
                "[0.1, 0.0, 0.0, 0.0, 0.0, -0.1]",
                "[0.1, 0.0, 5.0, 0.0, 0.0, 0.0]",
                "robot.rod_length_delta_mm[2]",
            ),
            (
                "[1.0, -7.5, 22.0]",
                "[1.0, nan, 22.0]",
                "ee_in_tip.position_mm[1]",
            ),
            (
                "[180.0, 0.0, 0.0]",
                "[180.0, 0.0, inf]",
                "base_marker.euler_xyz_deg[2]",
            ),
            ("[ee_in_tip]", "[ee_in_tip]\nscale = 1.0", "ee_in_tip.scale"),
        ];
        for (from, to, key) in cases {
            assert_eq!(error_of(&GOOD.replacen(from, to, 1)).0, key, "{to}");
        }
        let noisy = format!("{GOOD}[noise]\nposition_rms_mm = -0.2\n");
        assert_eq!(error_of(&noisy).0, "noise.position_rms_mm");
        let (key, message) = error_of(&GOOD.replace("[base_marker]", "[base_markers]"));
        assert!(key.starts_with("base_markers"), "{key}: {message}");
    }
}
