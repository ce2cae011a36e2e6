//! `[robot.markers]`: the tracker's markers on the robot, in SI, each bad value named by
//! file, line and key.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{assert_located, config_dir, gripper};

#[test]
fn the_shipped_gripper_has_the_seeds_drawing_value_of_3t4_in_si() {
    let config = pcr_config::load(config_dir().join("gripper-pcr.toml")).unwrap();
    let markers = config.robot.markers.unwrap();
    assert_eq!(markers.ee_in_tip.position_m, [-22e-3, 0.0, 8e-3]);
    assert!((markers.ee_in_tip.euler_xyz_rad[1] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    assert!((markers.characteristic_length_m - 8.25e-3).abs() < 1e-15);
    // A robot without markers has none.
    let sensing = pcr_config::load(config_dir().join("sensing-145.toml")).unwrap();
    assert!(sensing.robot.markers.is_none());
}

#[test]
fn bad_marker_values_are_named() {
    let shipped = gripper();
    let cases = [
        (
            "ee_in_tip = { position_mm = [-22.0, 0.0, 8.0]",
            "ee_in_tip = { position_mm = [-22000.0, 0.0, 8.0]",
            "robot.markers.ee_in_tip.position_mm",
        ),
        (
            "euler_xyz_deg = [0.0, 0.0, 0.0] }",
            "euler_xyz_deg = [0.0, nan, 0.0] }",
            "robot.markers.base_in_robot.euler_xyz_deg",
        ),
        (
            "characteristic_length_mm = 8.25",
            "characteristic_length_mm = 0.0",
            "robot.markers.characteristic_length_mm",
        ),
    ];
    for (from, to, key) in cases {
        let text = shipped.replacen(from, to, 1);
        assert_ne!(text, shipped, "{from}");
        let needle = to.split(" = ").next().unwrap();
        let message = assert_located(&text, needle, key);
        assert!(!message.is_empty());
    }
    let unknown = shipped.replacen(
        "characteristic_length_mm = 8.25",
        "characteristic_length_mm = 8.25\nscale = 2.0",
        1,
    );
    let message = assert_located(&unknown, "scale = 2.0", "robot.markers.scale");
    assert!(message.contains("unknown field"), "{message}");
}
