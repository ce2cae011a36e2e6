//! `pcr compare-joints`: the torsional and torsionless joint models over the seed-like
//! accuracy set (Sec. 3.8.4).

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{assert_success, pcr};
use serde_json::Value;

#[test]
fn on_the_gripper_the_joint_model_matters_in_twist_and_little_elsewhere() {
    let out = pcr(&[
        "compare-joints",
        "--config",
        "config/gripper-pcr.toml",
        "--json",
    ]);
    assert_success(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    let json: Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(json["own_joints"], "torsional (fixed)");
    assert_eq!(json["other_joints"], "torsionless");
    let poses = json["poses"].as_array().unwrap();
    assert_eq!(poses.len(), 42, "{:?}", json["not_solved"]);
    let worst = |kind: &str| {
        poses
            .iter()
            .filter(|p| p["kind"] == kind)
            .map(|p| p["angle_difference_rad"].as_f64().unwrap())
            .fold(0.0, f64::max)
    };
    // Twisting loads the tubes in torsion, which only the torsional model carries.
    assert!(worst("twist") > 10.0 * worst("translation").max(worst("tilt")));
    assert!(worst("twist") > 5f64.to_radians());
    let neutral = &poses[0];
    assert!(neutral["position_difference_m"].as_f64().unwrap() < 1e-9);
    let mean = json["angle_rad"]["mean"].as_f64().unwrap();
    assert!(mean > 0.0 && mean < json["angle_rad"]["max"].as_f64().unwrap());
}

#[test]
fn a_scale_out_of_range_exits_2() {
    let out = pcr(&[
        "compare-joints",
        "--config",
        "config/gripper-pcr.toml",
        "--scale",
        "3",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--scale"));
}
