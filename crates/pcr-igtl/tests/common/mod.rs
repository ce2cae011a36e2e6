//! Helpers shared by the tests: names, poses, wire bytes, bounded waits.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)] // each test uses a part

pub mod python;

use std::time::Duration;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pcr_igtl::{encode, DeviceName, Envelope, Message, Timestamp};

/// Bytes of a hex string.
pub fn hex(text: &str) -> Vec<u8> {
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).unwrap())
        .collect()
}

/// A valid device name.
pub fn name(text: &str) -> DeviceName {
    DeviceName::new(text).unwrap()
}

/// A pose: translation in metres, rotation about `axis` by `angle`.
pub fn pose(x: f64, y: f64, z: f64, axis: Vector3<f64>, angle: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_scaled_axis(axis.normalize() * angle),
    )
}

/// Timestamp of `seconds` since the epoch.
pub fn at(seconds: f64) -> Timestamp {
    Timestamp::from_duration(Duration::from_secs_f64(seconds)).unwrap()
}

/// The wire bytes of a version-1 TRANSFORM.
pub fn transform(device: &str, seconds: f64, pose: &Isometry3<f64>) -> Vec<u8> {
    encode(
        &name(device),
        at(seconds),
        &Envelope::V1,
        &Message::Transform(*pose),
    )
    .unwrap()
}

/// Whether two poses agree to `tolerance` metres and radians.
pub fn close(a: &Isometry3<f64>, b: &Isometry3<f64>, tolerance: f64) -> bool {
    (a.translation.vector - b.translation.vector).norm() <= tolerance
        && a.rotation.angle_to(&b.rotation) <= tolerance
}

/// Polls `done` every 10 ms until it holds or `limit` passes; whether it held.
pub async fn eventually(limit: Duration, mut done: impl FnMut() -> bool) -> bool {
    let deadline = tokio::time::Instant::now() + limit;
    loop {
        if done() {
            return true;
        }
        if tokio::time::Instant::now() >= deadline {
            return false;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}
