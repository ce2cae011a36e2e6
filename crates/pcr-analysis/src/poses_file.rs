//! The poses file: one row per measured pose of an experiment, the model's end-effector
//! pose in the robot's frame (`predicted_*`) beside the tracker's base and tip marker
//! poses (`base_*`, `tip_*`). `pcrd` writes it at each dwell of a playlist; `pcr calibrate
//! tip-marker` and `pcr experiment report` read it. Positions in mm (`_x_mm`, `_y_mm`,
//! `_z_mm`), rotations as rotation vectors in degrees (`_rx_deg`, `_ry_deg`, `_rz_deg`), an
//! optional `label` first.

use nalgebra::Isometry3;
use pcr_model::{
    check_rotation_vector_deg, pose_from_mm_deg, pose_to_mm_deg, RotationVectorTooLong,
};
use serde::{Deserialize, Serialize};

use crate::tip_marker::MarkerSample;

/// The farthest from its frame's origin a position of the file may lie, mm: a kilometre,
/// beyond any tracker's range (and far below where a calibration's squared errors would
/// overflow).
pub const MAX_POSITION_MM: f64 = 1e6;

/// The three poses of a row, by the prefix of their columns.
const POSES: [&str; 3] = ["predicted", "base", "tip"];

/// The six columns of a pose, after its prefix.
const POSE_COLUMNS: [&str; 6] = ["x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg"];

/// Why a row of the poses file does not hold three poses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseRowError {
    /// A number is NaN or infinite.
    #[error("{column}: {value} is not a finite number")]
    NotFinite {
        /// The column's name.
        column: String,
        /// Its value.
        value: f64,
    },
    /// A position lies beyond [`MAX_POSITION_MM`].
    #[error("{pose}: the position is {mm:.3e} mm from the origin, beyond the {MAX_POSITION_MM:e} mm a tracker measures")]
    Position {
        /// The pose's column prefix.
        pose: &'static str,
        /// Its distance from the origin, mm.
        mm: f64,
    },
    /// A rotation vector is longer than [`pcr_model::MAX_ROTATION_VECTOR_DEG`].
    #[error("{pose}: {source}")]
    Rotation {
        /// The pose's column prefix.
        pose: &'static str,
        /// How long it is.
        source: RotationVectorTooLong,
    },
}

/// One row of the poses file (CSV with a header of these names).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseRow {
    /// The pose's name (a playlist's label), if any.
    #[serde(default)]
    pub label: Option<String>,
    /// The model's end-effector pose: x position, mm.
    pub predicted_x_mm: f64,
    /// The model's end-effector pose: y position, mm.
    pub predicted_y_mm: f64,
    /// The model's end-effector pose: z position, mm.
    pub predicted_z_mm: f64,
    /// The model's end-effector pose: rotation vector's x component, deg.
    pub predicted_rx_deg: f64,
    /// The model's end-effector pose: rotation vector's y component, deg.
    pub predicted_ry_deg: f64,
    /// The model's end-effector pose: rotation vector's z component, deg.
    pub predicted_rz_deg: f64,
    /// The base marker in the tracker's frame: x position, mm.
    pub base_x_mm: f64,
    /// The base marker in the tracker's frame: y position, mm.
    pub base_y_mm: f64,
    /// The base marker in the tracker's frame: z position, mm.
    pub base_z_mm: f64,
    /// The base marker in the tracker's frame: rotation vector's x component, deg.
    pub base_rx_deg: f64,
    /// The base marker in the tracker's frame: rotation vector's y component, deg.
    pub base_ry_deg: f64,
    /// The base marker in the tracker's frame: rotation vector's z component, deg.
    pub base_rz_deg: f64,
    /// The tip marker in the tracker's frame: x position, mm.
    pub tip_x_mm: f64,
    /// The tip marker in the tracker's frame: y position, mm.
    pub tip_y_mm: f64,
    /// The tip marker in the tracker's frame: z position, mm.
    pub tip_z_mm: f64,
    /// The tip marker in the tracker's frame: rotation vector's x component, deg.
    pub tip_rx_deg: f64,
    /// The tip marker in the tracker's frame: rotation vector's y component, deg.
    pub tip_ry_deg: f64,
    /// The tip marker in the tracker's frame: rotation vector's z component, deg.
    pub tip_rz_deg: f64,
}

impl PoseRow {
    /// The row of `sample`, labelled.
    pub fn new(label: Option<String>, sample: &MarkerSample) -> Self {
        let ([px, py, pz], [prx, pry, prz]) = pose_to_mm_deg(&sample.predicted);
        let ([bx, by, bz], [brx, bry, brz]) = pose_to_mm_deg(&sample.base_marker);
        let ([tx, ty, tz], [trx, try_, trz]) = pose_to_mm_deg(&sample.tip_marker);
        Self {
            label,
            predicted_x_mm: px,
            predicted_y_mm: py,
            predicted_z_mm: pz,
            predicted_rx_deg: prx,
            predicted_ry_deg: pry,
            predicted_rz_deg: prz,
            base_x_mm: bx,
            base_y_mm: by,
            base_z_mm: bz,
            base_rx_deg: brx,
            base_ry_deg: bry,
            base_rz_deg: brz,
            tip_x_mm: tx,
            tip_y_mm: ty,
            tip_z_mm: tz,
            tip_rx_deg: trx,
            tip_ry_deg: try_,
            tip_rz_deg: trz,
        }
    }

    /// `Ok` if the row holds three poses: every number finite, every position within
    /// [`MAX_POSITION_MM`] and every rotation vector within [`MAX_ROTATION_VECTOR_DEG`].
    /// Readers check each row before they use it.
    pub fn check(&self) -> Result<(), PoseRowError> {
        for (pose, values) in POSES.into_iter().zip(self.poses_mm_deg()) {
            if let Some((name, value)) =
                (POSE_COLUMNS.iter().zip(values)).find(|(_, v)| !v.is_finite())
            {
                let column = format!("{pose}_{name}");
                return Err(PoseRowError::NotFinite { column, value });
            }
            let mm = values[0].hypot(values[1]).hypot(values[2]);
            if mm > MAX_POSITION_MM {
                return Err(PoseRowError::Position { pose, mm });
            }
            check_rotation_vector_deg([values[3], values[4], values[5]])
                .map_err(|source| PoseRowError::Rotation { pose, source })?;
        }
        Ok(())
    }

    /// The predicted, base and tip poses' columns, in [`POSE_COLUMNS`] order.
    fn poses_mm_deg(&self) -> [[f64; 6]; 3] {
        [
            [
                self.predicted_x_mm,
                self.predicted_y_mm,
                self.predicted_z_mm,
                self.predicted_rx_deg,
                self.predicted_ry_deg,
                self.predicted_rz_deg,
            ],
            [
                self.base_x_mm,
                self.base_y_mm,
                self.base_z_mm,
                self.base_rx_deg,
                self.base_ry_deg,
                self.base_rz_deg,
            ],
            [
                self.tip_x_mm,
                self.tip_y_mm,
                self.tip_z_mm,
                self.tip_rx_deg,
                self.tip_ry_deg,
                self.tip_rz_deg,
            ],
        ]
    }

    /// The sample this row holds.
    pub fn sample(&self) -> MarkerSample {
        let [predicted, base_marker, tip_marker] = self.poses_mm_deg().map(pose_of_columns);
        MarkerSample {
            predicted,
            base_marker,
            tip_marker,
        }
    }

    /// The model's end-effector pose.
    pub fn predicted(&self) -> Isometry3<f64> {
        pose_of_columns(self.poses_mm_deg()[0])
    }
}

/// The pose of a row's six [`POSE_COLUMNS`].
fn pose_of_columns([x, y, z, rx, ry, rz]: [f64; 6]) -> Isometry3<f64> {
    pose_from_mm_deg([x, y, z], [rx, ry, rz])
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn a_row_holds_its_sample_to_rounding() {
        let pose = |x: f64, r: [f64; 3]| {
            Isometry3::from_parts(
                Translation3::new(x, -0.002, 0.04),
                UnitQuaternion::from_scaled_axis(Vector3::from(r)),
            )
        };
        let sample = MarkerSample {
            predicted: pose(0.001, [0.1, -0.2, 0.3]),
            base_marker: pose(0.2, [3.0, 0.0, 0.0]),
            tip_marker: pose(-0.1, [0.0, 0.0, -1e-9]),
        };
        let back = PoseRow::new(Some("x".into()), &sample).sample();
        for (a, b) in [
            (back.predicted, sample.predicted),
            (back.base_marker, sample.base_marker),
            (back.tip_marker, sample.tip_marker),
        ] {
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-15);
            assert!(a.rotation.angle_to(&b.rotation) < 1e-12);
        }
    }

    fn row() -> PoseRow {
        let pose = Isometry3::from_parts(
            Translation3::new(0.001, -0.002, 0.04),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.1, 0.0, -0.2)),
        );
        let sample = MarkerSample {
            predicted: pose,
            base_marker: pose,
            tip_marker: pose,
        };
        PoseRow::new(None, &sample)
    }

    #[test]
    fn a_row_of_three_poses_passes_its_check_and_a_bad_number_is_named() {
        assert_eq!(row().check(), Ok(()));
        let mut nan = row();
        nan.base_z_mm = f64::NAN;
        assert!(
            matches!(nan.check(), Err(PoseRowError::NotFinite { ref column, .. }) if column == "base_z_mm"),
            "{:?}",
            nan.check()
        );
        let mut far = row();
        far.tip_y_mm = 1e300;
        assert!(matches!(
            far.check(),
            Err(PoseRowError::Position { pose: "tip", .. })
        ));
        let mut turned = row();
        turned.predicted_rx_deg = 361.0;
        assert!(matches!(
            turned.check(),
            Err(PoseRowError::Rotation {
                pose: "predicted",
                ..
            })
        ));
        // Its sample is the one it was written from, to rounding.
        let sample = row().sample();
        assert!((sample.tip_marker.translation.vector.y + 0.002).abs() < 1e-15);
    }
}
