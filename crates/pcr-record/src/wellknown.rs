//! The Foxglove well-known message types the 3D panel understands, in their JSON form.
//!
//! Field names and shapes follow Foxglove's published schemas (`foxglove.FrameTransforms`,
//! `foxglove.SceneUpdate`, and the types inside them); the app recognises a JSON channel
//! by the schema name, so these are recorded with the schema names in
//! [`crate::channel::Channel::schema_name`]. Only the subset the robot view uses is
//! mirrored; every field of each mirrored type is present.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A timestamp: seconds and nanoseconds (Foxglove `time`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Time {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds past `sec`, < 1e9.
    pub nsec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the epoch (saturating after 2106).
    pub fn from_ns(ns: u64) -> Self {
        let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
        // The remainder is below 1e9 and fits.
        let nsec = u32::try_from(ns % 1_000_000_000).unwrap_or(0);
        Self { sec, nsec }
    }

    /// Nanoseconds since the epoch.
    pub fn ns(self) -> u64 {
        u64::from(self.sec) * 1_000_000_000 + u64::from(self.nsec)
    }
}

/// A duration: seconds and nanoseconds (Foxglove `duration`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Duration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds past `sec`.
    pub nsec: u32,
}

/// A 3-vector (Foxglove `Vector3`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// A point (Foxglove `Point3`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Point3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// A rotation (Foxglove `Quaternion`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// The identity rotation.
    pub const IDENTITY: Self = Self {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
}

/// A position and orientation (Foxglove `Pose`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// The identity pose.
    pub const IDENTITY: Self = Self {
        position: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        },
        orientation: Quaternion::IDENTITY,
    };
}

/// An RGBA colour, components in [0, 1] (Foxglove `Color`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

/// The transform from a parent frame to a child frame (Foxglove `FrameTransform`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameTransform {
    /// Timestamp of the transform.
    pub timestamp: Time,
    /// Name of the parent frame.
    pub parent_frame_id: String,
    /// Name of the child frame.
    pub child_frame_id: String,
    /// Translation of the child frame's origin in the parent frame.
    pub translation: Vector3,
    /// Rotation of the child frame in the parent frame.
    pub rotation: Quaternion,
}

/// Several frame transforms (Foxglove `FrameTransforms`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameTransforms {
    /// The transforms.
    pub transforms: Vec<FrameTransform>,
}

/// A polyline (Foxglove `LinePrimitive`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LinePrimitive {
    /// Line type: 0 line strip, 1 line loop, 2 line list.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Origin of the points in the entity's frame.
    pub pose: Pose,
    /// Line thickness (m unless `scale_invariant`).
    pub thickness: f64,
    /// Whether `thickness` is in screen pixels.
    pub scale_invariant: bool,
    /// The points.
    pub points: Vec<Point3>,
    /// Colour of the whole line, used when `colors` is empty.
    pub color: Color,
    /// Per-point colours (empty, or one per point).
    pub colors: Vec<Color>,
    /// Point indices to draw (empty: all points in order).
    pub indices: Vec<u32>,
}

impl LinePrimitive {
    /// [`LinePrimitive::kind`] of a line strip: 0-1, 1-2, ..., (n-1)-n.
    pub const LINE_STRIP: u8 = 0;
}

/// A box (Foxglove `CubePrimitive`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CubePrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Size along each axis, m.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// An arrow along the +x axis of its pose (Foxglove `ArrowPrimitive`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ArrowPrimitive {
    /// Tail position and orientation (the arrow points along the pose's +x).
    pub pose: Pose,
    /// Shaft length, m.
    pub shaft_length: f64,
    /// Shaft diameter, m.
    pub shaft_diameter: f64,
    /// Head length, m.
    pub head_length: f64,
    /// Head diameter, m.
    pub head_diameter: f64,
    /// Colour.
    pub color: Color,
}

/// An ellipsoid (Foxglove `SpherePrimitive`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SpherePrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Diameter along each axis, m.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// A text label (Foxglove `TextPrimitive`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TextPrimitive {
    /// Position and orientation.
    pub pose: Pose,
    /// Always face the camera.
    pub billboard: bool,
    /// Font size (m unless `scale_invariant`).
    pub font_size: f64,
    /// Whether `font_size` is in screen pixels.
    pub scale_invariant: bool,
    /// Colour.
    pub color: Color,
    /// The text.
    pub text: String,
}

/// A key and value (Foxglove `KeyValuePair`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// A visual element of the scene (Foxglove `SceneEntity`); primitive arrays this view
/// never uses (cylinders, triangles, models) are left out, which the app reads as
/// empty.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SceneEntity {
    /// Timestamp of the entity.
    pub timestamp: Time,
    /// Frame of reference.
    pub frame_id: String,
    /// Identifier: replaces any earlier entity with the same id on the topic.
    pub id: String,
    /// Time after which it disappears; zero keeps it until replaced.
    pub lifetime: Duration,
    /// Whether it follows `frame_id` as that frame moves.
    pub frame_locked: bool,
    /// Metadata.
    pub metadata: Vec<KeyValuePair>,
    /// Arrows (absent in recordings made before they were drawn).
    #[serde(default)]
    pub arrows: Vec<ArrowPrimitive>,
    /// Boxes.
    pub cubes: Vec<CubePrimitive>,
    /// Spheres (absent in recordings made before they were drawn).
    #[serde(default)]
    pub spheres: Vec<SpherePrimitive>,
    /// Lines.
    pub lines: Vec<LinePrimitive>,
    /// Labels.
    pub texts: Vec<TextPrimitive>,
}

/// Entities to delete (Foxglove `SceneEntityDeletion`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SceneEntityDeletion {
    /// Only entities older than this are deleted.
    pub timestamp: Time,
    /// 0: the entity `id`; 1: all entities.
    #[serde(rename = "type")]
    pub kind: u8,
    /// The entity id (for type 0).
    pub id: String,
}

/// An update of the 3D scene (Foxglove `SceneUpdate`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SceneUpdate {
    /// Entities to delete.
    pub deletions: Vec<SceneEntityDeletion>,
    /// Entities to add or replace.
    pub entities: Vec<SceneEntity>,
}
