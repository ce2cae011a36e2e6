//! `pcr calibrate stiffness` and `pcr calibrate tip-marker` on files made from a known truth:
//! the fits find it, `--write` changes only the calibrated key, and bad files exit 2
//! naming the row.

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests

mod common;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pcr_analysis::rod_stiffness::deflection_m;
use pcr_analysis::tip_marker::EulerPose;

/// A scratch copy of `config/NAME` with `edit` applied, and its path.
fn config_copy(test: &str, name: &str, edit: (&str, &str)) -> String {
    let dir = common::scratch(test);
    let text = std::fs::read_to_string(common::repo().join("config").join(name)).unwrap();
    assert!(text.contains(edit.0), "{name} has {:?}", edit.0);
    let path = dir.join(name);
    std::fs::write(&path, text.replacen(edit.0, edit.1, 1)).unwrap();
    path.to_str().unwrap().to_owned()
}

fn write(test: &str, file: &str, text: &str) -> String {
    let path = common::scratch(test).join(file);
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_owned()
}

#[test]
fn a_tube_of_the_emulated_true_robot_gives_its_modulus_within_2_percent() {
    // The emulator's shipped truth makes the gripper's NiTi 3 % stiffer than the model's
    // 58 GPa. One of its tubes clamped as a 40 mm cantilever under 0.5-5 g, read with a
    // dial gauge: 0.01 mm resolution, each reading off by up to half of that (fixed
    // errors here, so the test replays). The emulator has no cantilever rig: the
    // readings are the true tube's Cosserat deflections.
    let model = pcr_config::load(common::repo().join("config/gripper-pcr.toml"))
        .unwrap()
        .robot
        .params;
    let truth = pcr_config::parse_tracker_truth(
        std::path::Path::new("truth"),
        pcr_config::tracker::SHIPPED_TRACKER_TRUTH,
        6,
    )
    .unwrap();
    let tube = pcr_board::true_params(&model, &truth).rod;
    let true_e = tube.material.youngs_modulus_pa;
    let mut csv = String::from("mass_g,deflection_mm\n");
    let gauge_errors_mm = [0.004, -0.005, 0.003, -0.002, 0.005, -0.004];
    for (grams, error_mm) in [0.5, 1.0, 2.0, 3.0, 4.0, 5.0].iter().zip(gauge_errors_mm) {
        let d_mm = deflection_m(&tube, 0.04, grams * 1e-3 * 9.806_65).unwrap() * 1e3 + error_mm;
        csv += &format!("{grams},{:.2}\n", d_mm);
    }
    let readings = write("stiffness-truth", "cantilever.csv", &csv);
    let out = common::pcr(&[
        "calibrate",
        "stiffness",
        "--config",
        "config/gripper-pcr.toml",
        "--readings",
        &readings,
        "--free-length-mm",
        "40",
        "--json",
    ]);
    common::assert_success(&out);
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let fit = &report["fit"];
    let e = fit["youngs_modulus_pa"].as_f64().unwrap();
    let ci = fit["ci95_pa"].as_f64().unwrap();
    assert!(
        (e / true_e - 1.0).abs() < 0.02,
        "{e} against {true_e}: {csv}"
    );
    assert!(
        (e - true_e).abs() < ci,
        "the 95 % interval holds the truth: {report}"
    );
    let nominal = fit["nominal_pa"].as_f64().unwrap();
    assert!(
        (e - nominal).abs() > ci,
        "and not the model's {nominal}: {report}"
    );
}

#[test]
fn the_cantilever_readings_give_the_seeds_161_gpa_written_into_the_rod() {
    let config = config_copy(
        "stiffness",
        "sensing-145.toml",
        ("youngs_modulus_gpa = 161.0", "youngs_modulus_gpa = 193.0"),
    );
    let truth = pcr_config::load(common::repo().join("config/sensing-145.toml"))
        .unwrap()
        .robot
        .params
        .rod;
    let mut csv = String::from("mass_g,deflection_mm\n");
    for grams in [10.0, 20.0, 50.0, 100.0] {
        let d = deflection_m(&truth, 0.16, grams * 1e-3 * 9.806_65).unwrap();
        csv += &format!("{grams},{:.4}\n", d * 1e3);
    }
    let readings = write("stiffness", "cantilever.csv", &csv);
    let before = std::fs::read_to_string(&config).unwrap();
    let out = common::pcr(&[
        "calibrate",
        "stiffness",
        "--config",
        &config,
        "--readings",
        &readings,
        "--free-length-mm",
        "160",
        "--write",
        "--json",
    ]);
    common::assert_success(&out);
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let e = report["fit"]["youngs_modulus_pa"].as_f64().unwrap();
    assert!((e / 161e9 - 1.0).abs() < 1e-4, "{report}");
    let after = std::fs::read_to_string(&config).unwrap();
    let changed: Vec<_> = before
        .lines()
        .zip(after.lines())
        .filter(|(a, b)| a != b)
        .collect();
    assert_eq!(
        changed,
        [("youngs_modulus_gpa = 193.0", "youngs_modulus_gpa = 161.0")]
    );
}

#[test]
fn bad_cantilever_inputs_exit_2_naming_what() {
    let config = format!("{}/config/sensing-145.toml", common::repo().display());
    let both = write(
        "stiffness-bad",
        "both.csv",
        "load_n,mass_g,deflection_mm\n0.1,10,5\n",
    );
    let unknown = write(
        "stiffness-bad",
        "unknown.csv",
        "load_n,deflection_mm,colour\n0.1,5,red\n",
    );
    let negative = write(
        "stiffness-bad",
        "negative.csv",
        "load_n,deflection_mm\n0.1,5\n-0.2,9\n",
    );
    for (file, length, words) in [
        (&both, "160", "row 1: give either load_n or mass_g"),
        (&unknown, "160", "row 1"),
        (&negative, "160", "reading 2"),
        (&negative, "0", "--free-length-mm"),
    ] {
        let out = common::pcr(&[
            "calibrate",
            "stiffness",
            "--config",
            &config,
            "--readings",
            file,
            "--free-length-mm",
            length,
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{file}: {err}");
        assert!(err.contains(words), "{file}: {err}");
    }
}

fn pose(xyz_mm: [f64; 3], rotation_deg: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(Vector3::from(xyz_mm.map(|v| v * 1e-3))),
        UnitQuaternion::from_scaled_axis(Vector3::from(rotation_deg.map(f64::to_radians))),
    )
}

/// `x_mm,y_mm,z_mm,rx_deg,ry_deg,rz_deg` of a pose.
fn columns(p: &Isometry3<f64>) -> String {
    let t = p.translation.vector * 1e3;
    let r = p.rotation.scaled_axis().map(f64::to_degrees);
    format!("{},{},{},{},{},{}", t.x, t.y, t.z, r.x, r.y, r.z)
}

/// The seed's calibrated `3T4` (Table 3.5).
fn table_3_5() -> EulerPose {
    EulerPose {
        position_m: [-22.51e-3, -1.86e-3, 6.63e-3],
        euler_xyz_rad: [
            7.5f64.to_radians(),
            87.95f64.to_radians(),
            84.46f64.to_radians(),
        ],
    }
}

/// A poses file of eight exact poses with `3T4` = Table 3.5's and `1T2` = (0, -30, 0) mm,
/// 90 deg about z.
fn poses_file(test: &str) -> String {
    let truth = table_3_5();
    let base_in_robot = pose([0.0, -30.0, 0.0], [0.0, 0.0, 90.0]);
    let base = pose([100.0, 20.0, 500.0], [0.0, 180.0, 0.0]);
    let mut csv = String::from("label,predicted_x_mm,predicted_y_mm,predicted_z_mm,predicted_rx_deg,predicted_ry_deg,predicted_rz_deg,base_x_mm,base_y_mm,base_z_mm,base_rx_deg,base_ry_deg,base_rz_deg,tip_x_mm,tip_y_mm,tip_z_mm,tip_rx_deg,tip_ry_deg,tip_rz_deg\n");
    let predicted = [
        ([0.0, 0.0, 42.0], [0.0, 0.0, 0.0]),
        ([3.0, 0.0, 42.0], [0.0, 0.0, 0.0]),
        ([0.0, -3.0, 42.0], [0.0, 0.0, 0.0]),
        ([0.0, 0.0, 42.0], [10.0, 0.0, 0.0]),
        ([0.0, 0.0, 42.0], [0.0, -10.0, 0.0]),
        ([0.0, 0.0, 42.0], [0.0, 0.0, 20.0]),
        ([2.0, 2.0, 41.0], [5.0, 5.0, 0.0]),
        ([-2.0, 1.0, 41.5], [0.0, -8.0, 10.0]),
    ];
    for (k, (p, r)) in predicted.iter().enumerate() {
        let p = pose(*p, *r);
        let tip = base * base_in_robot.inverse() * p * truth.isometry().inverse();
        csv += &format!(
            "pose {},{},{},{}\n",
            k + 1,
            columns(&p),
            columns(&base),
            columns(&tip)
        );
    }
    write(test, "poses.csv", &csv)
}

#[test]
fn tracked_poses_give_the_tip_markers_transform_of_table_3_5() {
    let truth = table_3_5();
    let poses = poses_file("tip-marker");
    let out = common::pcr(&[
        "calibrate",
        "tip-marker",
        "--poses",
        &poses,
        "--base-marker-in-robot",
        "0,-30,0,0,0,90",
        "--initial",
        "-22,0,8,0,90,90",
        "--json",
    ]);
    common::assert_success(&out);
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let got = &report["calibration"]["calibrated"];
    for k in 0..3 {
        let p = got["position_m"][k].as_f64().unwrap();
        assert!((p - truth.position_m[k]).abs() < 1e-6, "{report}");
    }
    assert!(
        report["after"]["position_m"]["max"].as_f64().unwrap() < 1e-6,
        "{report}"
    );
    assert!(
        report["before"]["position_m"]["max"].as_f64().unwrap() > 1e-3,
        "{report}"
    );
    assert_eq!(report["poses"][7]["label"], "pose 8");
    // In words: Table 3.5's rows.
    let out = common::pcr(&[
        "calibrate",
        "tip-marker",
        "--poses",
        &poses,
        "--base-marker-in-robot",
        "0,-30,0,0,0,90",
        "--initial",
        "-22,0,8,0,90,90",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("calibrated       7.50     87.95     84.46     -22.51     -1.86      6.63"),
        "{text}"
    );
}

#[test]
fn bad_pose_files_and_transforms_exit_2() {
    let short = write("tip-marker-bad", "short.csv", "predicted_x_mm\n1\n");
    let out = common::pcr(&[
        "calibrate",
        "tip-marker",
        "--poses",
        &short,
        "--base-marker-in-robot",
        "0,0,0,0,0,0",
        "--initial",
        "0,0,0,0,0,0",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("row 1"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A row whose numbers are not a pose: named by row and column, for the calibration
    // and the accuracy report alike.
    let good = std::fs::read_to_string(poses_file("tip-marker-bad")).unwrap();
    let mut lines: Vec<String> = good.lines().map(str::to_owned).collect();
    let mut cells: Vec<String> = lines[3].split(',').map(str::to_owned).collect();
    for (column, value, named) in [
        (9, "NaN", "base_z_mm: NaN is not a finite number"),
        (14, "1e300", "tip: the position is 1.000e300 mm"),
        (17, "1e300", "tip: a rotation vector of 1.000e300 deg"),
    ] {
        let kept = std::mem::replace(&mut cells[column], value.to_owned());
        lines[3] = cells.join(",");
        let bad = write("tip-marker-bad", "bad-row.csv", &(lines.join("\n") + "\n"));
        cells[column] = kept;
        for command in [
            &[
                "calibrate",
                "tip-marker",
                "--base-marker-in-robot",
                "0,-30,0,0,0,90",
                "--initial",
                "-22,0,8,0,90,90",
            ][..],
            &[
                "experiment",
                "report",
                "accuracy",
                "--config",
                "config/gripper-pcr.toml",
            ][..],
        ] {
            let out = common::pcr(&[command, &["--poses", &bad, "--json"]].concat());
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{command:?} {value}: {stderr}");
            assert!(
                stderr.contains("row 3") && stderr.contains(named),
                "{stderr}"
            );
        }
    }
    for transform in ["1,2,3", "0,0,0,0,0,NaN", "a,b,c,d,e,f"] {
        let out = common::pcr(&[
            "calibrate",
            "tip-marker",
            "--poses",
            &short,
            "--base-marker-in-robot",
            transform,
            "--initial",
            "0,0,0,0,0,0",
        ]);
        assert_eq!(out.status.code(), Some(2), "{transform}");
    }
}

#[test]
fn the_config_gives_the_start_and_write_puts_the_calibrated_transform_there() {
    let config = config_copy(
        "tip-marker-config",
        "gripper-pcr.toml",
        (
            "base_in_robot = { position_mm = [0.0, 0.0, 0.0], euler_xyz_deg = [0.0, 0.0, 0.0] }",
            "base_in_robot = { position_mm = [0.0, -30.0, 0.0], euler_xyz_deg = [0.0, 0.0, 90.0] }",
        ),
    );
    // The session names its gamepad mapping, which is looked up beside it.
    let dir = std::path::Path::new(&config).parent().unwrap().to_owned();
    let mapping = "gamepad-xbox-analog.toml";
    std::fs::copy(
        common::repo().join("config").join(mapping),
        dir.join(mapping),
    )
    .unwrap();
    let poses = poses_file("tip-marker-config");
    let before = std::fs::read_to_string(&config).unwrap();
    let out = common::pcr(&[
        "calibrate",
        "tip-marker",
        "--poses",
        &poses,
        "--config",
        &config,
        "--write",
        "--json",
    ]);
    common::assert_success(&out);
    let after = std::fs::read_to_string(&config).unwrap();
    let changed: Vec<_> = before
        .lines()
        .zip(after.lines())
        .filter(|(a, b)| a != b)
        .collect();
    assert_eq!(
        changed,
        [(
            "ee_in_tip = { position_mm = [-22.0, 0.0, 8.0], euler_xyz_deg = [0.0, 90.0, 90.0] }",
            "ee_in_tip = { position_mm = [-22.51, -1.86, 6.63], euler_xyz_deg = [7.5, 87.95, 84.46] }"
        )]
    );
    // Without a config or the flags, the start is missing.
    let out = common::pcr(&["calibrate", "tip-marker", "--poses", &poses]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("[robot.markers]"));
}
