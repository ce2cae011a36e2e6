//! Loading the shipped robot configurations, and the errors that bad files produce.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use pcr_config::{load, parse, ConfigError};
use pcr_model::params::{BaseConfig, CrossSection, JointKind};

fn config_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config")
}

fn shipped(name: &str) -> String {
    std::fs::read_to_string(config_dir().join(name)).expect("shipped config is readable")
}

/// Parses `text` as if it were `bad.toml` and returns the error, which must be located.
fn error_of(text: &str) -> (usize, String, String) {
    match parse(Path::new("bad.toml"), text) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(ConfigError::Invalid { location, message }) => {
            assert_eq!(location.file, Path::new("bad.toml"));
            (location.line, location.key, message)
        }
        Err(other) => panic!("unexpected error kind: {other}"),
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    let offset = text.find(needle).expect("needle in text");
    text[..offset].matches('\n').count() + 1
}

#[test]
fn every_shipped_robot_config_loads() {
    for name in ["prototype-406.toml", "gripper-pcr.toml", "sensing-145.toml"] {
        let config = load(config_dir().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(config.robot.params.legs.len(), 6, "{name}");
        assert_eq!(format!("{}.toml", config.robot.name), name);
    }
}

#[test]
fn gripper_config_is_converted_to_si() {
    let params = load(config_dir().join("gripper-pcr.toml"))
        .unwrap()
        .robot
        .params;
    assert!((params.nominal_length_m - 0.042).abs() < 1e-15);
    assert_eq!(params.proximal_joint, JointKind::Fixed);
    assert_eq!(params.distal_joint, JointKind::Fixed);
    assert!(matches!(params.base, BaseConfig::BasePlate { .. }));
    match params.rod.section {
        CrossSection::Tube {
            outer_radius_m,
            inner_radius_m,
        } => {
            assert!((outer_radius_m - 0.2985e-3).abs() < 1e-15);
            assert!((inner_radius_m - 0.2475e-3).abs() < 1e-15);
        }
        other => panic!("expected a tube, got {other:?}"),
    }
    assert!((params.rod.material.youngs_modulus_pa - 58e9).abs() < 1.0);
    let leg0 = &params.legs[0];
    assert!((leg0.stroke.min_m + 0.005).abs() < 1e-15 && (leg0.stroke.max_m - 0.005).abs() < 1e-15);
    let expected = nalgebra::Vector3::new(
        5e-3 * (-12f64).to_radians().cos(),
        5e-3 * (-12f64).to_radians().sin(),
        0.0,
    );
    assert!((leg0.base_position_m - expected).norm() < 1e-15);
    let a2 = &params.legs[2].attachment_m;
    assert!((a2.y.atan2(a2.x).to_degrees() - 72.0).abs() < 1e-9);
}

#[test]
fn sensing_config_has_no_base_plate() {
    let params = load(config_dir().join("sensing-145.toml"))
        .unwrap()
        .robot
        .params;
    assert_eq!(params.base, BaseConfig::NoBasePlate);
    assert!(matches!(params.rod.section, CrossSection::SolidWire { .. }));
}

#[test]
fn an_unreadable_file_is_a_read_error_naming_it() {
    let err = load("/nonexistent/robot.toml").unwrap_err();
    assert!(matches!(err, ConfigError::Read { .. }));
    assert!(err.to_string().contains("/nonexistent/robot.toml"));
}

/// A device that never ends is refused, not read for ever: `/dev/zero` past the size
/// limit, `/dev/urandom` at its first bytes that are not UTF-8.
#[test]
fn an_endless_file_is_a_read_error_naming_it() {
    for (file, says) in [
        ("/dev/zero", "longer than 16 MiB"),
        ("/dev/urandom", "valid UTF-8"),
    ] {
        let err = load(file).unwrap_err();
        assert!(matches!(err, ConfigError::Read { .. }), "{err}");
        let message = err.to_string();
        assert!(
            message.contains(file) && message.contains(says),
            "{message}"
        );
    }
}

#[test]
fn an_unknown_key_names_its_line_and_path() {
    let text = shipped("gripper-pcr.toml").replacen(
        "stroke_mm = 10.0",
        "stroke_mm = 10.0\nstroke_length = 3",
        1,
    );
    let (line, key, message) = error_of(&text);
    assert_eq!(line, line_of(&text, "stroke_length"));
    assert_eq!(key, "robot.actuation.stroke_length");
    assert!(message.contains("unknown field"), "{message}");
}

#[test]
fn a_duplicate_key_is_named_with_its_table_at_its_second_line() {
    let text = shipped("gripper-pcr.toml").replacen(
        "stroke_mm = 10.0",
        "stroke_mm = 10.0\nstroke_mm = 11.0",
        1,
    );
    let (line, key, message) = error_of(&text);
    assert_eq!(key, "robot.actuation.stroke_mm", "{message}");
    assert_eq!(line, line_of(&text, "stroke_mm = 11.0"));
    assert!(message.contains("duplicate key"), "{message}");
}

#[test]
fn a_duplicate_table_and_a_duplicate_in_an_inline_table_are_named() {
    let robot = shipped("gripper-pcr.toml");
    let twice = format!("{robot}\n[robot.actuation]\nstroke_mm = 10.0\n");
    let (line, key, _) = error_of(&twice);
    assert_eq!(key, "robot.actuation");
    assert_eq!(line, robot.matches('\n').count() + 2);
    let inline = format!("{robot}\n[extra]\nx = 1\ny = {{ a = 1, b = 2, a = 3 }}\n");
    let (line, key, _) = error_of(&inline);
    assert_eq!(key, "extra.y.a");
    assert_eq!(line, robot.matches('\n').count() + 4);
}

#[test]
fn an_unknown_section_is_an_error() {
    let text = format!("{}\n[robto]\nx = 1\n", shipped("gripper-pcr.toml"));
    let (line, key, _) = error_of(&text);
    assert_eq!(key, "robto");
    assert_eq!(line, line_of(&text, "[robto]"));
}

#[test]
fn a_missing_key_is_named() {
    let text = shipped("gripper-pcr.toml").replace("nominal_length_mm = 42.0", "");
    let (_, key, message) = error_of(&text);
    assert_eq!(key, "robot.geometry.nominal_length_mm");
    assert!(message.contains("missing field"), "{message}");
}

#[test]
fn a_value_of_the_wrong_type_is_located() {
    let text = shipped("gripper-pcr.toml").replacen("stroke_mm = 10.0", "stroke_mm = \"ten\"", 1);
    let (line, key, _) = error_of(&text);
    assert_eq!(key, "robot.actuation.stroke_mm");
    assert_eq!(line, line_of(&text, "stroke_mm = \"ten\""));
}

#[test]
fn inner_diameter_not_below_outer_is_rejected_at_its_key() {
    let text =
        shipped("gripper-pcr.toml").replace("inner_diameter_mm = 0.495", "inner_diameter_mm = 0.6");
    let (line, key, message) = error_of(&text);
    assert_eq!(key, "robot.rod.inner_diameter_mm");
    assert_eq!(line, line_of(&text, "inner_diameter_mm = 0.6"));
    assert!(message.contains("smaller"), "{message}");
}

#[test]
fn negative_stiffness_is_rejected() {
    let text = shipped("prototype-406.toml")
        .replace("youngs_modulus_gpa = 207.0", "youngs_modulus_gpa = -207.0");
    let (line, key, _) = error_of(&text);
    assert_eq!(key, "robot.rod.youngs_modulus_gpa");
    assert_eq!(line, line_of(&text, "youngs_modulus_gpa = -207.0"));
}

#[test]
fn fewer_than_three_legs_is_rejected() {
    let text = shipped("prototype-406.toml")
        .replace("[-10.0, 10.0, 110.0, 130.0, 230.0, 250.0]", "[-10.0, 10.0]")
        .replace("[-50.0, 50.0, 70.0, 170.0, 190.0, 290.0]", "[-50.0, 50.0]");
    let (_, key, message) = error_of(&text);
    assert_eq!(key, "robot.geometry.base_angles_deg");
    assert!(message.contains("3 legs"), "{message}");
}

#[test]
fn per_leg_arrays_must_agree_in_length() {
    let text = shipped("prototype-406.toml").replace(
        "[-50.0, 50.0, 70.0, 170.0, 190.0, 290.0]",
        "[-50.0, 50.0, 70.0]",
    );
    let (line, key, message) = error_of(&text);
    assert_eq!(key, "robot.geometry.platform_angles_deg");
    assert_eq!(line, line_of(&text, "platform_angles_deg"));
    assert!(message.contains("one per leg"), "{message}");
}

#[test]
fn rod_length_offsets_are_one_per_leg_and_leave_each_rod_a_length() {
    let with = |offsets: &str| {
        shipped("gripper-pcr.toml").replace(
            "nominal_length_mm = 42.0",
            &format!("rod_length_offset_mm = {offsets}\nnominal_length_mm = 42.0"),
        )
    };
    let text = with("[0.05, -0.04, 0.03, -0.06, 0.01, 0.04]");
    let config = parse(Path::new("good.toml"), &text).unwrap();
    let offsets: Vec<f64> = config
        .robot
        .params
        .legs
        .iter()
        .map(|l| l.length_offset_m)
        .collect();
    assert_eq!(
        offsets,
        [0.05e-3, -0.04e-3, 0.03e-3, -0.06e-3, 0.01e-3, 0.04e-3]
    );
    let text = with("[0.05, -0.04]");
    let (line, key, message) = error_of(&text);
    assert_eq!(key, "robot.geometry.rod_length_offset_mm");
    assert_eq!(line, line_of(&text, "rod_length_offset_mm"));
    assert!(message.contains("one per leg"), "{message}");
    let text = with("[0.0, 0.0, -42.0, 0.0, 0.0, 0.0]");
    let (line, key, message) = error_of(&text);
    assert_eq!(key, "robot.geometry.rod_length_offset_mm[2]");
    assert_eq!(line, line_of(&text, "rod_length_offset_mm"));
    assert!(message.contains("no free length"), "{message}");
}

#[test]
fn a_base_plate_needs_the_length_behind_it() {
    let text = shipped("gripper-pcr.toml").replace("straight_length_behind_plate_mm = 20.0", "");
    let (_, key, _) = error_of(&text);
    assert_eq!(key, "robot.base.straight_length_behind_plate_mm");
}

#[test]
fn both_shear_specs_at_once_are_rejected() {
    let text = shipped("gripper-pcr.toml").replace(
        "poissons_ratio = 0.33",
        "poissons_ratio = 0.33\nshear_modulus_gpa = 21.8",
    );
    let (_, key, message) = error_of(&text);
    assert_eq!(key, "robot.rod");
    assert!(message.contains("exactly one"), "{message}");
}

#[test]
fn an_unknown_joint_type_is_rejected() {
    let text =
        shipped("gripper-pcr.toml").replace("distal_joint = \"fixed\"", "distal_joint = \"glued\"");
    let (line, key, _) = error_of(&text);
    assert_eq!(key, "robot.base.distal_joint");
    assert_eq!(line, line_of(&text, "distal_joint = \"glued\""));
}

#[test]
fn invalid_toml_syntax_is_located() {
    let text = shipped("gripper-pcr.toml").replace("stroke_mm = 10.0", "stroke_mm = = 10.0");
    let (line, _, _) = error_of(&text);
    assert_eq!(line, line_of(&text, "stroke_mm = = 10.0"));
}
