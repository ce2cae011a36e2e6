//! The configured workspace around home: a box on position and a cone on tilt.
//!
//! This is a coarse, cheap first fence applied to the target before the solver
//! sees it; the strain-limited workspace (seed Sec. 3.8.3) is enforced by the gate.
//! Position is measured in the home frame; orientation is split into a swing (tilt of
//! the tool z axis away from home z, bounded by a cone) and a twist about tool z.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::Deserialize;

/// Limits of the target around the home pose.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceSettings {
    /// Half extents of the position box along home x, y, z, mm. Default 12 mm each:
    /// the seed's pure-translation range (Sec. 3.8.3) is about 12 mm.
    #[serde(default = "default_half_extent_mm")]
    pub half_extent_mm: [f64; 3],
    /// Largest tilt of the tool z axis away from home z, deg. Default 45 deg, the
    /// seed's bending reach (Sec. 3.8.3).
    #[serde(default = "default_max_tilt_deg")]
    pub max_tilt_deg: f64,
    /// Largest rotation about the tool z axis, deg. Default 70 deg (Sec. 3.8.3).
    #[serde(default = "default_max_twist_deg")]
    pub max_twist_deg: f64,
}

fn default_half_extent_mm() -> [f64; 3] {
    [12.0; 3]
}
fn default_max_tilt_deg() -> f64 {
    45.0
}
fn default_max_twist_deg() -> f64 {
    70.0
}

impl Default for WorkspaceSettings {
    fn default() -> Self {
        Self {
            half_extent_mm: default_half_extent_mm(),
            max_tilt_deg: default_max_tilt_deg(),
            max_twist_deg: default_max_twist_deg(),
        }
    }
}

/// The result of clamping a target into the workspace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clamped {
    /// The target inside the workspace.
    pub pose: Isometry3<f64>,
    /// True when the input was outside and had to be moved.
    pub was_clamped: bool,
}

/// Clamps `target` into the workspace around `home`.
pub fn clamp(
    settings: &WorkspaceSettings,
    home: &Isometry3<f64>,
    target: &Isometry3<f64>,
) -> Clamped {
    let relative = home.inverse() * target;
    let p = relative.translation.vector;
    let half = Vector3::from(settings.half_extent_mm) * 1e-3;
    let clamped_p = Vector3::new(
        p.x.clamp(-half.x, half.x),
        p.y.clamp(-half.y, half.y),
        p.z.clamp(-half.z, half.z),
    );
    let (swing, twist) = swing_twist(&relative.rotation);
    let swing_c = clamp_angle(&swing, settings.max_tilt_deg.to_radians());
    let twist_c = clamp_angle(&twist, settings.max_twist_deg.to_radians());
    let moved = clamped_p != p || swing_c.1 || twist_c.1;
    if !moved {
        return Clamped {
            pose: *target,
            was_clamped: false,
        };
    }
    let rel = Isometry3::from_parts(Translation3::from(clamped_p), swing_c.0 * twist_c.0);
    Clamped {
        pose: home * rel,
        was_clamped: true,
    }
}

/// Splits `q` into `swing * twist` with `twist` about local z and `swing` about an
/// axis perpendicular to z.
fn swing_twist(q: &UnitQuaternion<f64>) -> (UnitQuaternion<f64>, UnitQuaternion<f64>) {
    let raw = q.quaternion();
    let (w, z) = (raw.w, raw.k);
    let norm = (w * w + z * z).sqrt();
    let twist = if norm < 1e-12 {
        // Pure 180 deg swing: the twist is undefined, take none.
        UnitQuaternion::identity()
    } else {
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w / norm, 0.0, 0.0, z / norm))
    };
    (q * twist.inverse(), twist)
}

/// Limits the rotation angle of `q` to `max_rad`, keeping its axis. Returns the
/// possibly reduced rotation and whether it was reduced.
fn clamp_angle(q: &UnitQuaternion<f64>, max_rad: f64) -> (UnitQuaternion<f64>, bool) {
    match q.axis_angle() {
        Some((axis, angle)) if angle > max_rad => (
            UnitQuaternion::from_axis_angle(&Unit::new_unchecked(axis.into_inner()), max_rad),
            true,
        ),
        _ => (*q, false),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn home() -> Isometry3<f64> {
        Isometry3::translation(0.0, 0.0, 0.042)
    }

    #[test]
    fn a_target_inside_is_left_alone() {
        let target =
            home() * Isometry3::new(Vector3::new(0.001, 0.0, 0.0), Vector3::new(0.1, 0.0, 0.2));
        let c = clamp(&WorkspaceSettings::default(), &home(), &target);
        assert!(!c.was_clamped);
        assert_eq!(c.pose, target);
    }

    #[test]
    fn position_is_clamped_to_the_box_per_axis() {
        let target = home() * Isometry3::translation(0.020, -0.001, -0.030);
        let c = clamp(&WorkspaceSettings::default(), &home(), &target);
        assert!(c.was_clamped);
        assert_relative_eq!(
            c.pose.translation.vector,
            Vector3::new(0.012, -0.001, 0.030),
            epsilon = 1e-12
        );
    }

    #[test]
    fn tilt_beyond_the_cone_is_reduced_keeping_the_twist() {
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 60f64.to_radians());
        let twist = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians());
        let target = home() * Isometry3::from_parts(Translation3::identity(), tilt * twist);
        let c = clamp(&WorkspaceSettings::default(), &home(), &target);
        assert!(c.was_clamped);
        let rel = (home().inverse() * c.pose).rotation;
        let z = rel * Vector3::z();
        assert_relative_eq!(z.angle(&Vector3::z()), 45f64.to_radians(), epsilon = 1e-9);
        let (_, t) = swing_twist(&rel);
        assert_relative_eq!(t.angle(), 30f64.to_radians(), epsilon = 1e-9);
    }

    proptest::proptest! {
        #[test]
        fn clamped_targets_are_inside_and_clamping_again_changes_nothing(
            p in proptest::array::uniform3(-0.03..0.03f64),
            w in proptest::array::uniform3(-3.0..3.0f64),
        ) {
            let settings = WorkspaceSettings::default();
            let target = home() * Isometry3::new(Vector3::from(p), Vector3::from(w));
            let once = clamp(&settings, &home(), &target).pose;
            let rel = home().inverse() * once;
            for i in 0..3 {
                proptest::prop_assert!(rel.translation.vector[i].abs() <= 0.012 + 1e-12);
            }
            let tilt = (rel.rotation * Vector3::z()).angle(&Vector3::z());
            proptest::prop_assert!(tilt <= 45f64.to_radians() + 1e-9);
            let twice = clamp(&settings, &home(), &once);
            proptest::prop_assert!((twice.pose.translation.vector - once.translation.vector).norm() < 1e-12);
            proptest::prop_assert!(twice.pose.rotation.angle_to(&once.rotation) < 1e-9);
        }
    }

    #[test]
    fn twist_beyond_the_limit_is_reduced() {
        let twist = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -100f64.to_radians());
        let target = home() * Isometry3::from_parts(Translation3::identity(), twist);
        let c = clamp(&WorkspaceSettings::default(), &home(), &target);
        let rel = (home().inverse() * c.pose).rotation;
        assert_relative_eq!(
            rel.scaled_axis(),
            Vector3::new(0.0, 0.0, -70f64.to_radians()),
            epsilon = 1e-9
        );
    }
}
