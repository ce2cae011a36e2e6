//! The robot as the Foxglove 3D panel draws it: the base to end-effector transform, the
//! six rod centrelines coloured by strain (green at zero, red at the strain limit) with
//! a strain label each, and the gripper body with its two jaws.

use crate::messages::{PoseMsg, Stamp, JAWS};
use crate::wellknown::{
    Color, CubePrimitive, Duration, FrameTransform, FrameTransforms, LinePrimitive, Point3, Pose,
    Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, TextPrimitive, Time, Vector3,
};

/// The base (world-fixed) frame.
pub const BASE_FRAME: &str = "base";
/// The end-effector frame (gripper base, jaw axis at its origin).
pub const END_EFFECTOR_FRAME: &str = "end_effector";

/// One rod as solved.
#[derive(Debug, Clone, PartialEq)]
pub struct Rod {
    /// Sampled centreline in the base frame, m (from `Robot::leg_strain`).
    pub points_m: Vec<[f64; 3]>,
    /// Its largest bending strain.
    pub strain: f64,
}

/// Sizes of the drawing. Purely visual; the daemon may take them from the gripper's
/// configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneStyle {
    /// Drawn rod thickness, m.
    pub rod_thickness_m: f64,
    /// Drawn jaw length, m.
    pub jaw_length_m: f64,
    /// Drawn jaw thickness, m.
    pub jaw_thickness_m: f64,
    /// Edge of the cube drawn as the gripper body, m.
    pub body_size_m: f64,
    /// Height of the strain labels, m.
    pub label_size_m: f64,
}

impl Default for SceneStyle {
    /// Sizes for the 12 mm gripper robot.
    fn default() -> Self {
        Self {
            rod_thickness_m: 0.0008,
            jaw_length_m: 0.006,
            jaw_thickness_m: 0.0008,
            body_size_m: 0.003,
            label_size_m: 0.002,
        }
    }
}

/// Everything one tick's view shows.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotView {
    /// When.
    pub stamp: Stamp,
    /// End-effector pose in the base frame.
    pub ee_pose: PoseMsg,
    /// The rods, in leg order.
    pub rods: Vec<Rod>,
    /// Jaw angles, rad: jaw 0 opens towards +x, jaw 1 towards -x of the end-effector
    /// frame, both measured from its +z axis.
    pub jaw_rad: [f64; JAWS],
    /// The strain at which a rod is drawn fully red.
    pub strain_limit: f64,
    /// Sizes.
    pub style: SceneStyle,
}

impl RobotView {
    /// The base to end-effector transform, for `/tf`.
    pub fn transforms(&self) -> FrameTransforms {
        let [x, y, z] = self.ee_pose.position_m;
        FrameTransforms {
            transforms: vec![FrameTransform {
                timestamp: self.time(),
                parent_frame_id: BASE_FRAME.into(),
                child_frame_id: END_EFFECTOR_FRAME.into(),
                translation: Vector3 { x, y, z },
                rotation: quaternion(self.ee_pose.orientation_xyzw),
            }],
        }
    }

    /// The rods and the gripper, for `/scene`.
    pub fn scene(&self) -> SceneUpdate {
        SceneUpdate {
            deletions: Vec::<SceneEntityDeletion>::new(),
            entities: vec![self.rods_entity(), self.gripper_entity()],
        }
    }

    fn time(&self) -> Time {
        Time::from_ns(self.stamp.t_ns)
    }

    fn entity(&self, id: &str, frame_id: &str) -> SceneEntity {
        SceneEntity {
            timestamp: self.time(),
            frame_id: frame_id.into(),
            id: id.into(),
            lifetime: Duration { sec: 0, nsec: 0 },
            frame_locked: true,
            metadata: Vec::new(),
            cubes: Vec::new(),
            lines: Vec::new(),
            texts: Vec::new(),
        }
    }

    fn rods_entity(&self) -> SceneEntity {
        let mut entity = self.entity("rods", BASE_FRAME);
        for (leg, rod) in self.rods.iter().enumerate() {
            let color = strain_color(rod.strain, self.strain_limit);
            let points: Vec<Point3> = rod.points_m.iter().map(|&p| point(p)).collect();
            if let Some(&top) = points.last() {
                entity.texts.push(self.label(leg, rod.strain, top, color));
            }
            entity
                .lines
                .push(line(points, self.style.rod_thickness_m, color));
        }
        entity
    }

    fn label(&self, leg: usize, strain: f64, at: Point3, color: Color) -> TextPrimitive {
        TextPrimitive {
            pose: Pose {
                position: Vector3 {
                    x: at.x,
                    y: at.y,
                    z: at.z,
                },
                orientation: Quaternion::IDENTITY,
            },
            billboard: true,
            font_size: self.style.label_size_m,
            scale_invariant: false,
            color,
            text: format!("leg {leg}: {:.2}%", strain * 100.0),
        }
    }

    fn gripper_entity(&self) -> SceneEntity {
        const JAW_COLOR: Color = Color {
            r: 0.6,
            g: 0.7,
            b: 0.9,
            a: 1.0,
        };
        let mut entity = self.entity("gripper", END_EFFECTOR_FRAME);
        let edge = self.style.body_size_m;
        entity.cubes.push(CubePrimitive {
            pose: Pose {
                position: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: -edge / 2.0,
                },
                orientation: Quaternion::IDENTITY,
            },
            size: Vector3 {
                x: edge,
                y: edge,
                z: edge,
            },
            color: JAW_COLOR,
        });
        for (jaw, side) in [(0, 1.0), (1, -1.0)] {
            let angle = self.jaw_rad[jaw];
            let length = self.style.jaw_length_m;
            let tip = [side * length * angle.sin(), 0.0, length * angle.cos()];
            let points = vec![point([0.0; 3]), point(tip)];
            entity
                .lines
                .push(line(points, self.style.jaw_thickness_m, JAW_COLOR));
        }
        entity
    }
}

/// Green at zero strain, yellow at half the limit, red at (and beyond) the limit.
pub fn strain_color(strain: f64, limit: f64) -> Color {
    let fraction = if limit > 0.0 && strain.is_finite() {
        (strain.abs() / limit).clamp(0.0, 1.0)
    } else {
        1.0
    };
    Color {
        r: (2.0 * fraction).min(1.0),
        g: (2.0 * (1.0 - fraction)).min(1.0),
        b: 0.0,
        a: 1.0,
    }
}

fn point([x, y, z]: [f64; 3]) -> Point3 {
    Point3 { x, y, z }
}

fn quaternion([x, y, z, w]: [f64; 4]) -> Quaternion {
    Quaternion { x, y, z, w }
}

fn line(points: Vec<Point3>, thickness_m: f64, color: Color) -> LinePrimitive {
    LinePrimitive {
        kind: LinePrimitive::LINE_STRIP,
        pose: Pose::IDENTITY,
        thickness: thickness_m,
        scale_invariant: false,
        points,
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(strains: [f64; 6]) -> RobotView {
        RobotView {
            stamp: Stamp {
                tick: 3,
                t_ns: 1_500_000_000,
            },
            ee_pose: PoseMsg {
                position_m: [0.001, 0.0, 0.042],
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            },
            rods: strains
                .iter()
                .map(|&strain| Rod {
                    points_m: vec![[0.0, 0.0, 0.0], [0.0, 0.001, 0.02], [0.0, 0.0, 0.04]],
                    strain,
                })
                .collect(),
            jaw_rad: [std::f64::consts::FRAC_PI_2, 0.0],
            strain_limit: 0.025,
            style: SceneStyle::default(),
        }
    }

    #[test]
    fn strain_colour_runs_from_green_to_red_at_the_limit() {
        let green = strain_color(0.0, 0.025);
        assert_eq!((green.r, green.g), (0.0, 1.0));
        let yellow = strain_color(0.0125, 0.025);
        assert_eq!((yellow.r, yellow.g), (1.0, 1.0));
        let red = strain_color(0.025, 0.025);
        assert_eq!((red.r, red.g), (1.0, 0.0));
        assert_eq!(strain_color(0.05, 0.025), red);
        assert_eq!(strain_color(f64::NAN, 0.025), red);
    }

    #[test]
    fn scene_draws_six_coloured_rods_and_two_jaws() {
        let scene = view([0.0, 0.005, 0.01, 0.015, 0.02, 0.03]).scene();
        let rods = &scene.entities[0];
        assert_eq!(rods.frame_id, BASE_FRAME);
        assert_eq!(rods.lines.len(), 6);
        assert_eq!(rods.lines[0].points.len(), 3);
        assert_eq!(rods.lines[0].color.g, 1.0);
        assert_eq!(rods.lines[5].color.r, 1.0);
        assert_eq!(rods.lines[5].color.g, 0.0);
        assert_eq!(rods.texts[4].text, "leg 4: 2.00%");
        assert_eq!(
            rods.timestamp,
            Time {
                sec: 1,
                nsec: 500_000_000
            }
        );
        let gripper = &scene.entities[1];
        assert_eq!(gripper.frame_id, END_EFFECTOR_FRAME);
        assert_eq!(gripper.lines.len(), 2);
        // Jaw 0 at 90 deg lies along +x, jaw 1 at 0 deg along +z.
        let tip0 = gripper.lines[0].points[1];
        let tip1 = gripper.lines[1].points[1];
        assert!((tip0.x - 0.006).abs() < 1e-12 && tip0.z.abs() < 1e-12);
        assert!(tip1.x.abs() < 1e-12 && (tip1.z - 0.006).abs() < 1e-12);
    }

    #[test]
    fn transform_places_the_end_effector_in_the_base_frame() {
        let tf = view([0.0; 6]).transforms();
        let t = &tf.transforms[0];
        assert_eq!(
            (t.parent_frame_id.as_str(), t.child_frame_id.as_str()),
            (BASE_FRAME, END_EFFECTOR_FRAME)
        );
        assert_eq!((t.translation.x, t.translation.z), (0.001, 0.042));
        assert_eq!(t.rotation.w, 1.0);
    }
}
