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

use nalgebra::{Isometry3, Vector6};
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

/// The model's leg actuations for `targets`, each solved warm from home.
fn model_legs(name: &str, targets: &[Isometry3<f64>]) -> Vec<Vec<f64>> {
    let out = common::solve_from_home(name, CONFIG, &home(), targets);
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

/// The poses file of `visits` measured on `truth`'s robot, and each visit's true
/// end-effector pose.
fn measure(
    name: &str,
    truth: &TrackerTruth,
    visits: &[(String, Isometry3<f64>)],
) -> (PathBuf, Vec<Isometry3<f64>>) {
    let model = pcr_config::load(repo().join(CONFIG)).unwrap().robot.params;
    let targets: Vec<_> = visits.iter().map(|v| v.1).collect();
    let legs = model_legs(name, &targets);
    let robot = || TrueRobot::new(&model, truth, &[LEG_HOME_M; 6], Vector6::zeros()).unwrap();
    let mut tracker = EmulatedTracker::new(robot(), truth);
    let mut exact = robot();
    let path = scratch(name).join("poses.csv");
    let mut out = csv::Writer::from_path(&path).unwrap();
    let mut true_poses = Vec::new();
    for ((label, target), q) in visits.iter().zip(&legs) {
        let positions: Vec<f64> = q.iter().map(|q| q + LEG_HOME_M).collect();
        let markers = tracker.measure(&positions).unwrap();
        true_poses.push(exact.end_effector(&positions).unwrap());
        let sample = MarkerSample {
            predicted: *target,
            base_marker: markers.base,
            tip_marker: markers.tip,
        };
        out.serialize(PoseRow::new(Some(label.clone()), &sample))
            .unwrap();
    }
    out.flush().unwrap();
    (path, true_poses)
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
