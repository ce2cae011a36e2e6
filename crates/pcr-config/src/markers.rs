//! `[robot.markers]`: where a tracker's markers sit on the robot (seed Sec. 3.8.4, Fig.
//! 3.15): the base marker in the robot's frame (`1T2`, measured with a stylus on known
//! points of the base plate) and the end effector in the tip marker's frame (`3T4`, from
//! the drawings, then calibrated by `pcr calibrate tip-marker --write`), with the length
//! that weighs rotation errors against position errors in that calibration.

use serde::Deserialize;

use crate::error::KeyError;

/// A rigid transform as written: position in mm, XYZ Euler angles in degrees
/// (`R = Rx Ry Rz`, about the moving axes, as the seed's Table 3.5).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransformSection {
    /// Position, mm.
    pub position_mm: [f64; 3],
    /// XYZ Euler angles, deg.
    pub euler_xyz_deg: [f64; 3],
}

/// `[robot.markers]` as written.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkersSection {
    /// `1T2`: the base marker in the robot's frame.
    pub base_in_robot: TransformSection,
    /// `3T4`: the end effector in the tip marker's frame.
    pub ee_in_tip: TransformSection,
    /// The rotation error's scale in the tip-marker calibration, mm (the seed: 8.25, the
    /// end-effector origin to the jaws' axis).
    pub characteristic_length_mm: f64,
}

/// A rigid transform in SI: position in m, XYZ Euler angles in rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerTransform {
    /// Position, m.
    pub position_m: [f64; 3],
    /// XYZ Euler angles, rad.
    pub euler_xyz_rad: [f64; 3],
}

impl MarkerTransform {
    /// The rigid transform (`R = Rx Ry Rz`, as [`pcr_model::pose_from_xyz_euler`]).
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        pcr_model::pose_from_xyz_euler(self.position_m.into(), self.euler_xyz_rad)
    }
}

/// `[robot.markers]`, validated, in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Markers {
    /// `1T2`.
    pub base_in_robot: MarkerTransform,
    /// `3T4`.
    pub ee_in_tip: MarkerTransform,
    /// The calibration's characteristic length, m.
    pub characteristic_length_m: f64,
}

/// Largest marker offset, mm: a marker further than this from the robot's frames is a
/// unit mistake (metres written as millimetres, or the reverse).
const MAX_OFFSET_MM: f64 = 1000.0;

impl TransformSection {
    fn to_si(self, key: &str) -> Result<MarkerTransform, KeyError> {
        if let Some(v) = self
            .position_mm
            .iter()
            .find(|v| !(v.is_finite() && v.abs() <= MAX_OFFSET_MM))
        {
            return Err(KeyError::new(
                &format!("{key}.position_mm"),
                format!("{v} mm: a marker offset is a finite number within +-{MAX_OFFSET_MM} mm"),
            ));
        }
        if let Some(v) = self
            .euler_xyz_deg
            .iter()
            .find(|v| !(v.is_finite() && v.abs() <= 360.0))
        {
            return Err(KeyError::new(
                &format!("{key}.euler_xyz_deg"),
                format!("{v} deg: an angle is a finite number within +-360 deg"),
            ));
        }
        Ok(MarkerTransform {
            position_m: self.position_mm.map(|v| v * 1e-3),
            euler_xyz_rad: self.euler_xyz_deg.map(f64::to_radians),
        })
    }
}

impl MarkersSection {
    /// The validated markers; errors name the key.
    pub fn to_markers(&self) -> Result<Markers, KeyError> {
        let s = self.characteristic_length_mm;
        if !(s.is_finite() && s > 0.0 && s <= 100.0) {
            return Err(KeyError::new(
                "robot.markers.characteristic_length_mm",
                format!("{s} mm: a length in (0, 100] mm (the seed's gripper: 8.25)"),
            ));
        }
        Ok(Markers {
            base_in_robot: self.base_in_robot.to_si("robot.markers.base_in_robot")?,
            ee_in_tip: self.ee_in_tip.to_si("robot.markers.ee_in_tip")?,
            characteristic_length_m: s * 1e-3,
        })
    }
}
