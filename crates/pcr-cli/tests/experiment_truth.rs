//! The shipped calibration and accuracy playlists against the emulator's true robot,
//! without the real-time loop: each pose's legs from the model's inverse solve (`pcr
//! solve --batch`, as `pcrd` commands them), the true robot and its markers at those legs
//! with the MicronTracker's noise (`pcr_board::EmulatedTracker`, what `pcr emulate
//! --tracker` streams), written as the poses file an experiment writes, then read by
//! `pcr calibrate tip-marker` and `pcr experiment report`. (`experiment_run.rs` plays
//! playlists through `pcrd` end to end; 37 poses there would take minutes.)

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{pcr, repo, scratch};

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, UnitQuaternion, Vector3, Vector4, Vector6};
use pcr_analysis::poses_file::PoseRow;
use pcr_analysis::tip_marker::{MarkerSample, PoseError};
use pcr_board::{EmulatedTracker, TrueRobot};
use pcr_config::tracker::SHIPPED_TRACKER_TRUTH;
use pcr_config::TrackerTruth;
use serde_json::Value;

const CONFIG: &str = "config/gripper-pcr.toml";
/// `[teleop.actuators] leg_home_mm` of CONFIG: actuator position at q = 0, m.
const LEG_HOME_M: f64 = 0.005;

fn home() -> Isometry3<f64> {
    common::home_pose(CONFIG)
}

/// The targets of `playlist`'s measured visits, labelled.
fn measured_visits(playlist: &str) -> Vec<(String, Isometry3<f64>)> {
    let playlist = pcr_config::load_playlist(repo().join(playlist)).unwrap();
    playlist
        .visits(&home())
        .into_iter()
        .filter(|v| v.measure)
        .map(|v| (v.label, v.target))
        .collect()
}

/// The leg actuations of `config`'s model for `targets`, each solved warm from home.
fn model_legs(name: &str, config: &str, targets: &[Isometry3<f64>]) -> Vec<Vec<f64>> {
    let out = common::solve_from_home(name, config, &home(), targets);
    assert!(out.status.success());
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .skip(1)
        .step_by(2)
        .map(|l| {
            let v: Value = serde_json::from_str(l).unwrap();
            v["q_m"]
                .as_array()
                .unwrap()
                .iter()
                .map(|q| q.as_f64().unwrap())
                .collect()
        })
        .collect()
}

/// The shipped truth with `edit` applied to its text.
fn truth(edit: impl Fn(String) -> String) -> TrackerTruth {
    let text = edit(SHIPPED_TRACKER_TRUTH.to_owned());
    pcr_config::parse_tracker_truth(Path::new("truth"), &text, 6).unwrap()
}

/// The poses file of `visits` measured on `truth`'s robot, one tracker sample a pose, and
/// each visit's true end-effector pose.
fn measure(
    name: &str,
    truth: &TrackerTruth,
    visits: &[(String, Isometry3<f64>)],
) -> (PathBuf, Vec<Isometry3<f64>>) {
    measure_with(name, truth, visits, CONFIG, 1)
}

/// As [`measure`], the legs placed by `config`'s model, each pose's markers the mean of
/// `samples` tracker samples (a dwell's `measure_s` of 0.5 s at the emulated tracker's
/// 20 Hz is ten, averaged as `pcrd` averages them).
fn measure_with(
    name: &str,
    truth: &TrackerTruth,
    visits: &[(String, Isometry3<f64>)],
    config: &str,
    samples: usize,
) -> (PathBuf, Vec<Isometry3<f64>>) {
    let model = pcr_config::load(repo().join(CONFIG)).unwrap().robot.params;
    let targets: Vec<_> = visits.iter().map(|v| v.1).collect();
    let legs = model_legs(name, config, &targets);
    let robot = || TrueRobot::new(&model, truth, &[LEG_HOME_M; 6], Vector6::zeros()).unwrap();
    let mut tracker = EmulatedTracker::new(robot(), truth);
    let mut exact = robot();
    let path = scratch(name).join("poses.csv");
    let mut out = csv::Writer::from_path(&path).unwrap();
    let mut true_poses = Vec::new();
    for ((label, target), q) in visits.iter().zip(&legs) {
        let positions: Vec<f64> = q.iter().map(|q| q + LEG_HOME_M).collect();
        let dwell: Vec<_> = (0..samples)
            .map(|_| tracker.measure(&positions).unwrap())
            .collect();
        true_poses.push(exact.end_effector(&positions).unwrap());
        let sample = MarkerSample {
            predicted: *target,
            base_marker: mean(dwell.iter().map(|m| m.base)),
            tip_marker: mean(dwell.iter().map(|m| m.tip)),
        };
        out.serialize(PoseRow::new(Some(label.clone()), &sample))
            .unwrap();
    }
    out.flush().unwrap();
    (path, true_poses)
}

/// The mean of poses a fraction of a degree apart: positions averaged, rotations as the
/// normalised sum of their quaternions.
fn mean(poses: impl Iterator<Item = Isometry3<f64>>) -> Isometry3<f64> {
    let (mut position, mut rotation, mut n) = (Vector3::zeros(), Vector4::zeros(), 0.0);
    for pose in poses {
        position += pose.translation.vector;
        rotation += pose.rotation.coords;
        n += 1.0;
    }
    Isometry3::from_parts(
        (position / n).into(),
        UnitQuaternion::from_quaternion(Quaternion::from(rotation)),
    )
}

/// A copy of CONFIG whose `[robot.markers] ee_in_tip` is `truth`'s, for test `name`.
fn config_with_true_tip_marker(name: &str) -> PathBuf {
    let text = std::fs::read_to_string(repo().join(CONFIG)).unwrap();
    let drawing =
        "ee_in_tip = { position_mm = [-22.0, 0.0, 8.0], euler_xyz_deg = [0.0, 90.0, 90.0] }";
    assert!(
        text.contains(drawing),
        "the shipped [robot.markers] changed"
    );
    let text = text.replace(
        drawing,
        "ee_in_tip = { position_mm = [-22.51, -1.86, 6.63], euler_xyz_deg = [7.5, 87.95, 84.46] }",
    );
    let path = scratch(name).join("robot.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn the_37_pose_calibration_recovers_the_true_tip_marker_when_the_rods_are_as_modelled() {
    // Young's modulus 3 % off (it moves no unloaded pose), the rods' lengths exact,
    // the tracker's noise on (0.2 mm, 0.3 deg RMS; one sample a pose, where a dwell
    // averages about ten).
    let truth = truth(|t| {
        t.replace(
            "[0.05, -0.04, 0.03, -0.06, 0.01, 0.04]",
            "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
        )
    });
    let visits = measured_visits("experiments/tip-marker-calibration.toml");
    assert_eq!(visits.len(), 37);
    let (poses, _) = measure("calibration-truth", &truth, &visits);
    let out = pcr(&[
        "calibrate",
        "tip-marker",
        "--poses",
        poses.to_str().unwrap(),
        "--config",
        CONFIG,
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let calibrated = &report["calibration"]["calibrated"];
    let numbers = |key: &str| -> [f64; 3] {
        let v: Vec<f64> = calibrated[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        [v[0], v[1], v[2]]
    };
    let found =
        pcr_model::pose_from_xyz_euler(numbers("position_m").into(), numbers("euler_xyz_rad"));
    let error = PoseError::between(&found, &truth.ee_in_tip);
    assert!(error.position_m < 0.3e-3, "{} mm", error.position_m * 1e3);
    assert!(
        error.rotation_rad < 0.5f64.to_radians(),
        "{} deg",
        error.rotation_rad.to_degrees()
    );
}

#[test]
fn the_accuracy_report_is_the_true_robots_error_against_the_commanded_poses() {
    // The shipped truth (rods 10-60 um off, modulus 3 %), the noise off: the report,
    // through the markers and 3T4, must give exactly the true robot's error.
    let truth = truth(|t| {
        t.replace("position_rms_mm = 0.2", "position_rms_mm = 0.0")
            .replace("orientation_rms_deg = 0.3", "orientation_rms_deg = 0.0")
    });
    let visits = measured_visits("experiments/accuracy.toml");
    assert_eq!(visits.len(), 42);
    let (poses, true_poses) = measure("accuracy-truth", &truth, &visits);
    let config = config_with_true_tip_marker("accuracy-truth");
    let out = common::experiment_report("accuracy", &poses, &config, &["--json"]);
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let stats = &report[0]["stats"];
    let direct: Vec<_> = visits
        .iter()
        .zip(&true_poses)
        .map(|((_, target), truth)| PoseError::between(truth, target))
        .collect();
    let mean = |f: fn(&PoseError) -> f64| direct.iter().map(f).sum::<f64>() / direct.len() as f64;
    let max = |f: fn(&PoseError) -> f64| direct.iter().map(f).fold(0.0, f64::max);
    let reported = |what: &str, stat: &str| stats[what][stat].as_f64().unwrap();
    for (got, want) in [
        (reported("position_m", "mean"), mean(|e| e.position_m)),
        (reported("position_m", "max"), max(|e| e.position_m)),
        (reported("rotation_rad", "mean"), mean(|e| e.rotation_rad)),
        (reported("rotation_rad", "max"), max(|e| e.rotation_rad)),
    ] {
        assert!((got - want).abs() < 1e-9, "{got} against {want}");
    }
    // The perturbation is felt: rods 10-60 um off twist the platform by degrees.
    assert!(mean(|e| e.rotation_rad).to_degrees() > 0.5);
}

#[test]
fn the_repeatability_report_compares_each_return_to_a_reference_with_the_one_before() {
    // The true robot returns exactly (no backlash in the emulator): what the report sees
    // is the tracker's noise on two poses, about 0.2 mm * sqrt(2) RMS between them.
    let truth = truth(|t| t);
    let visits = measured_visits("experiments/repeatability.toml");
    let (poses, _) = measure("repeatability-truth", &truth, &visits);
    let config = config_with_true_tip_marker("repeatability-truth");
    let out = common::experiment_report("repeatability", &poses, &config, &["--json"]);
    let groups: Vec<Value> = serde_json::from_slice(&out.stdout).unwrap();
    let summary: Vec<(&str, u64)> = groups
        .iter()
        .map(|g| {
            (
                g["label"].as_str().unwrap(),
                g["stats"]["poses"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        summary,
        [
            ("home", 16),
            ("bending", 4),
            ("translation", 4),
            ("twisting", 4)
        ]
    );
    for g in &groups {
        let rms_mm = g["stats"]["position_m"]["rms"].as_f64().unwrap() * 1e3;
        let rms_deg = g["stats"]["rotation_rad"]["rms"]
            .as_f64()
            .unwrap()
            .to_degrees();
        assert!((0.05..0.6).contains(&rms_mm), "{}: {rms_mm} mm", g["label"]);
        assert!(rms_deg < 1.5, "{}: {rms_deg} deg", g["label"]);
    }
}

/// `[key]` of a JSON object as numbers.
fn numbers(value: &Value) -> Vec<f64> {
    value
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// A `3T4` as the report gives it.
fn euler_pose(value: &Value) -> Isometry3<f64> {
    let v = |key: &str| -> [f64; 3] { numbers(&value[key]).try_into().unwrap() };
    pcr_model::pose_from_xyz_euler(v("position_m").into(), v("euler_xyz_rad"))
}

#[test]
fn fitting_the_rod_lengths_too_recovers_the_true_tip_marker_and_makes_the_model_accurate() {
    // The shipped truth: rods 10-60 um off (2.9 deg of twist at home), modulus 3 % off,
    // the tracker's noise on, each pose the mean of a dwell's ten samples.
    let truth = truth(|t| t);
    let visits = measured_visits("experiments/tip-marker-calibration.toml");
    let (poses, _) = measure_with("calibration-legs", &truth, &visits, CONFIG, 10);
    let (config, report) = calibrate_into_copy("calibration-legs", &poses, &["--fit-leg-offsets"]);
    let error = PoseError::between(
        &euler_pose(&report["calibration"]["calibrated"]),
        &truth.ee_in_tip,
    );
    assert!(error.position_m < 0.3e-3, "{} mm", error.position_m * 1e3);
    assert!(
        error.rotation_rad < 0.5f64.to_radians(),
        "{} deg",
        error.rotation_rad.to_degrees()
    );
    // The seed's fit of 3T4 alone takes the twist in.
    let legs = &report["leg_offsets"];
    let plain = PoseError::between(&euler_pose(&legs["without_offsets"]), &truth.ee_in_tip);
    assert!(plain.rotation_rad > 1f64.to_radians(), "{plain:?}");
    // The offsets' differences (which tilt and twist the platform) each within three of
    // their standard deviations of the truth's, and their mean (traded against 3T4's
    // translation) within three of its own.
    let fit = &legs["fit"];
    let relative = |v: &[f64]| -> Vec<f64> {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| x - mean).collect()
    };
    let (got, want) = (numbers(&fit["leg_offsets_m"]), &truth.rod_length_delta_m);
    for ((got, want), sigma) in relative(&got)
        .iter()
        .zip(relative(want))
        .zip(numbers(&fit["relative_offset_std_m"]))
    {
        assert!(
            (got - want).abs() < 3.0 * sigma,
            "{got} +- {sigma} against {want}"
        );
    }
    let common = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let sigma = fit["common_offset_std_m"].as_f64().unwrap();
    assert!((common(&got) - common(want)).abs() < 3.0 * sigma);
    eprintln!(
        "3T4 {:.3} mm, {:.3} deg from the truth; offsets {:?} um",
        error.position_m * 1e3,
        error.rotation_rad.to_degrees(),
        got.iter()
            .map(|v| (v * 1e7).round() / 10.0)
            .collect::<Vec<_>>()
    );
    // With both written, the model places the legs where the true robot reaches the
    // accuracy set's targets: what is left is the calibration's own error. The seed's
    // calibration (3T4 alone, from the same poses) leaves the twist's varying part.
    let text = std::fs::read_to_string(&config).unwrap();
    assert!(text.contains("rod_length_offset_mm = ["), "{text}");
    let (plain, _) = calibrate_into_copy("calibration-plain", &poses, &[]);
    let quiet = truth_without_noise(&truth);
    let joint = accuracy("accuracy-joint", &quiet, &config);
    let seed = accuracy("accuracy-plain", &quiet, &plain);
    eprintln!("accuracy (mean mm, mean deg): joint {joint:.3?}, 3T4 alone {seed:.3?}");
    assert!(joint[0] < 0.1 && joint[1] < 0.3, "{joint:?}");
    assert!(joint[1] < seed[1] / 2.0, "{joint:?} against {seed:?}");
}

/// `pcr calibrate tip-marker --poses POSES --write --json` and `flags` on a scratch copy
/// of CONFIG for test `name`: the copy and the report.
fn calibrate_into_copy(name: &str, poses: &Path, flags: &[&str]) -> (PathBuf, Value) {
    let config = scratch(name).join("robot.toml");
    std::fs::copy(repo().join(CONFIG), &config).unwrap();
    let (poses, copy) = (poses.to_str().unwrap(), config.to_str().unwrap());
    let mut args = vec![
        "calibrate",
        "tip-marker",
        "--poses",
        poses,
        "--config",
        copy,
    ];
    args.extend(["--write", "--json"].iter().chain(flags));
    let out = pcr(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (config, serde_json::from_slice(&out.stdout).unwrap())
}

/// The mean position (mm) and rotation (deg) error of the 42-pose accuracy set on
/// `truth`'s robot, the legs placed and the markers read with `config`.
fn accuracy(name: &str, truth: &TrackerTruth, config: &Path) -> [f64; 2] {
    let visits = measured_visits("experiments/accuracy.toml");
    let (poses, _) = measure_with(name, truth, &visits, config.to_str().unwrap(), 1);
    let out = common::experiment_report("accuracy", &poses, config, &["--json"]);
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let stats = &report[0]["stats"];
    [
        stats["position_m"]["mean"].as_f64().unwrap() * 1e3,
        stats["rotation_rad"]["mean"].as_f64().unwrap().to_degrees(),
    ]
}

/// `truth` with the tracker's noise off.
fn truth_without_noise(truth: &TrackerTruth) -> TrackerTruth {
    let mut quiet = truth.clone();
    quiet.noise.position_rms_m = 0.0;
    quiet.noise.orientation_rms_rad = 0.0;
    quiet
}
