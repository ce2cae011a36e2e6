//! The robot as the Foxglove 3D panel draws it: the base to end-effector transform, the
//! six rod centrelines coloured by strain (green at zero, red at the strain limit) with
//! a strain label each, and the gripper body with its two jaws.

use crate::messages::{PoseMsg, Stamp, JAWS};
use crate::wellknown::{
    ArrowPrimitive, Color, CubePrimitive, Duration, FrameTransform, FrameTransforms, LinePrimitive,
    Point3, Pose, Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, SpherePrimitive,
    TextPrimitive, Time, Vector3,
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
    /// Length of the sensed force's arrow per newton, m/N.
    pub force_m_per_n: f64,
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
            force_m_per_n: 0.005,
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
    /// The sensed tip force, in a session with force sensing (`None`: none; a view with
    /// `Some` but no estimate draws nothing in the `force` entity, clearing the last).
    pub force: Option<ForceView>,
}

/// The sensed tip force as drawn: an arrow from the end effector along the force, and a
/// translucent sphere at its head whose radius is the length of its 95 % bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceView {
    /// The force on the end effector, N (base frame); `None` with no fresh estimate.
    pub force_n: Option<[f64; 3]>,
    /// The 95 % bound of each component, N.
    pub bound_n: [f64; 3],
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
            entities: [self.rods_entity(), self.gripper_entity()]
                .into_iter()
                .chain(self.force.map(|force| self.force_entity(&force)))
                .collect(),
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
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            lines: Vec::new(),
            texts: Vec::new(),
        }
    }

    /// The `force` entity: the arrow and the bound's sphere, in the base frame at the
    /// end effector (empty without an estimate).
    fn force_entity(&self, force: &ForceView) -> SceneEntity {
        const FORCE_COLOR: Color = Color {
            r: 1.0,
            g: 0.55,
            b: 0.0,
            a: 1.0,
        };
        let mut entity = self.entity("force", BASE_FRAME);
        let Some(f) = force.force_n.filter(|f| f.iter().all(|v| v.is_finite())) else {
            return entity;
        };
        let scale = self.style.force_m_per_n;
        let magnitude = norm(f);
        let [x, y, z] = self.ee_pose.position_m;
        let length = magnitude * scale;
        let head = (0.25 * length).min(0.002);
        entity.arrows.push(ArrowPrimitive {
            pose: Pose {
                position: Vector3 { x, y, z },
                orientation: x_axis_towards(f),
            },
            shaft_length: (length - head).max(0.0),
            shaft_diameter: 0.0004,
            head_length: head,
            head_diameter: 0.001,
            color: FORCE_COLOR,
        });
        let diameter = 2.0 * norm(force.bound_n) * scale;
        let tip = f.map(|c| c * scale);
        entity.spheres.push(SpherePrimitive {
            pose: Pose {
                position: Vector3 {
                    x: x + tip[0],
                    y: y + tip[1],
                    z: z + tip[2],
                },
                orientation: Quaternion::IDENTITY,
            },
            size: Vector3 {
                x: diameter,
                y: diameter,
                z: diameter,
            },
            color: Color {
                a: 0.3,
                ..FORCE_COLOR
            },
        });
        entity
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

/// The length of `v`.
fn norm(v: [f64; 3]) -> f64 {
    v.iter().map(|c| c * c).sum::<f64>().sqrt()
}

/// The rotation taking +x onto the direction of `v` (identity for a zero `v`; a half turn
/// about z for `v` along -x): an arrow primitive's orientation.
fn x_axis_towards(v: [f64; 3]) -> Quaternion {
    let length = norm(v);
    if length == 0.0 {
        return Quaternion::IDENTITY;
    }
    let [a, b, c] = v.map(|x| x / length);
    // Half-way between +x and the direction: axis +x cross d = (0, -c, b), w = 1 + a.
    let w = 1.0 + a;
    if w < 1e-9 {
        return Quaternion {
            x: 0.0,
            y: 0.0,
            z: 1.0,
            w: 0.0,
        };
    }
    let n = (b * b + c * c + w * w).sqrt();
    Quaternion {
        x: 0.0,
        y: -c / n,
        z: b / n,
        w: w / n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(strains: [f64; 6]) -> RobotView {
        RobotView {
            force: None,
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

    /// `v` rotated by `q`.
    fn rotate(q: Quaternion, v: [f64; 3]) -> [f64; 3] {
        let (qv, w) = ([q.x, q.y, q.z], q.w);
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let t = cross(qv, v).map(|c| 2.0 * c);
        let u = cross(qv, t);
        std::array::from_fn(|i| v[i] + w * t[i] + u[i])
    }

    #[test]
    fn the_sensed_force_is_an_arrow_from_the_end_effector_with_its_bound_at_the_head() {
        assert_eq!(
            view([0.0; 6]).scene().entities.len(),
            2,
            "no sensing, no entity"
        );
        for force in [
            [0.0, 0.0, -2.0],
            [1.0, 1.0, 0.0],
            [-1.5, 0.0, 0.0],
            [1.0, 0.0, 0.0],
        ] {
            let mut v = view([0.0; 6]);
            v.force = Some(ForceView {
                force_n: Some(force),
                bound_n: [0.3, 0.0, 0.4],
            });
            let scene = v.scene();
            let entity = &scene.entities[2];
            assert_eq!(
                (entity.id.as_str(), entity.frame_id.as_str()),
                ("force", BASE_FRAME)
            );
            let arrow = entity.arrows[0];
            let along = rotate(arrow.pose.orientation, [1.0, 0.0, 0.0]);
            let length = norm(force);
            for axis in 0..3 {
                assert!(
                    (along[axis] - force[axis] / length).abs() < 1e-12,
                    "{force:?} {along:?}"
                );
            }
            let drawn = arrow.shaft_length + arrow.head_length;
            assert!((drawn - length * 0.005).abs() < 1e-12, "5 mm per newton");
            assert_eq!(arrow.pose.position.z, 0.042, "from the end effector");
            let sphere = entity.spheres[0];
            assert!(
                (sphere.size.x - 2.0 * 0.5 * 0.005).abs() < 1e-12,
                "radius: the bound"
            );
            assert!((sphere.pose.position.x - (0.001 + force[0] * 0.005)).abs() < 1e-12);
        }
        let mut stale = view([0.0; 6]);
        stale.force = Some(ForceView {
            force_n: None,
            bound_n: [0.0; 3],
        });
        let entity = &stale.scene().entities[2];
        assert!(
            entity.arrows.is_empty() && entity.spheres.is_empty(),
            "cleared"
        );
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
