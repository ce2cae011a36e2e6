//! `pcr emulate --tracker`: the emulated tracker announced on stdout's second line, its
//! two streams read by pcr-igtl's client (fresh, stale once the markers are occluded,
//! lost when the emulator stops) and by the independent pyigtl, its truth file and
//! address refused with exit 2 when bad.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;
#[path = "../../pcr-igtl/tests/common/mod.rs"]
mod igtl;

use common::{pcr, repo, scratch, Emulator};

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector6};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use pcr_board::{EmulatedTracker, MarkerPoses, TrueRobot};
use pcr_config::tracker::SHIPPED_TRACKER_TRUTH;
use pcr_igtl::{StreamState, TrackerClient, TrackerSettings};

/// Generous bound on every wait.
const LIMIT: Duration = Duration::from_secs(20);
const CONFIG: &str = "config/gripper-pcr.toml";
const PYIGTL_CLIENT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../pcr-igtl/tests/pyigtl_client.py"
);

/// The shipped truth with its noise off, written for test `name`.
fn quiet_truth(name: &str) -> PathBuf {
    let text = SHIPPED_TRACKER_TRUTH
        .replace("position_rms_mm = 0.2", "position_rms_mm = 0.0")
        .replace("orientation_rms_deg = 0.3", "orientation_rms_deg = 0.0");
    let path = scratch(name).join("truth.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `pcr emulate` of CONFIG with the tracker on a free port, its truth quiet, and `more`
/// flags: the emulator, the tracker's address, the truth file.
fn start_quiet(name: &str, more: &[&str]) -> (Emulator, SocketAddr, PathBuf) {
    let truth = quiet_truth(name);
    let path = truth.to_str().unwrap();
    let args = [
        "--config",
        CONFIG,
        "--tracker",
        "127.0.0.1:0",
        "--tracker-truth",
        path,
    ];
    let (emulator, address) = Emulator::start_with_tracker(&[&args[..], more].concat());
    (emulator, address, truth)
}

/// The markers the truth at `path` puts the robot of CONFIG at home (where the plant
/// starts: every leg at 5 mm, `[teleop.actuators] leg_home_mm`), carrying `wrench`.
fn markers_at_home(path: &Path, wrench: Vector6<f64>) -> MarkerPoses {
    let model = pcr_config::load(repo().join(CONFIG)).unwrap().robot.params;
    let truth = pcr_config::load_tracker_truth(path, 6).unwrap();
    let robot = TrueRobot::new(&model, &truth, &[0.005; 6], wrench).unwrap();
    let mut tracker = EmulatedTracker::new(robot, &truth);
    tracker.measure(&[0.005; 6]).unwrap()
}

fn close(a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
    igtl::close(a, b, 1e-6)
}

/// Polls `done` until it holds or [`LIMIT`] passes; whether it held.
async fn eventually(done: impl FnMut() -> bool) -> bool {
    igtl::eventually(LIMIT, done).await
}

/// Sends SIGTERM and returns the closing line(s) on stderr.
fn stop(mut emulator: Emulator) -> String {
    kill(Pid::from_raw(emulator.child.id() as i32), Signal::SIGTERM).unwrap();
    let status = emulator.child.wait().unwrap();
    assert!(status.success(), "{status}");
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut emulator.child.stderr.take().unwrap(), &mut stderr).unwrap();
    stderr
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn the_streams_are_fresh_with_the_truth_then_stale_once_occluded_then_lost() {
    let (emulator, address, truth) =
        start_quiet("tracker-streams", &["--tracker-occlude-at-s", "3"]);
    assert!(
        address.ip().is_loopback() && address.port() != 0,
        "{address}"
    );
    let (base, tip) = (
        igtl::name("BaseMarkerToTracker"),
        igtl::name("TipMarkerToTracker"),
    );
    let settings = TrackerSettings::new(
        address.to_string(),
        vec![base.clone(), tip.clone()],
        Duration::from_millis(300),
    );
    let client = TrackerClient::spawn(settings);
    let home = markers_at_home(&truth, Vector6::zeros());
    for (stream, want) in [(&base, home.base), (&tip, home.tip)] {
        let mut seen = None;
        let fresh = eventually(|| {
            if let StreamState::Fresh {
                pose, device_time, ..
            } = client.stream(stream)
            {
                seen = Some((pose, device_time));
            }
            seen.is_some()
        })
        .await;
        assert!(fresh, "{stream}: {:?}", client.stream(stream));
        let (pose, device_time) = seen.unwrap();
        assert!(close(&pose, &want), "{stream}: {pose:?} vs {want:?}");
        // The device time is the emulator's: seconds since it started, before the occlusion.
        assert!(device_time.as_secs_f64() < 3.0, "{device_time:?}");
    }
    for stream in [&base, &tip] {
        let stale = eventually(|| matches!(client.stream(stream), StreamState::Stale { .. })).await;
        assert!(stale, "{stream}: {:?}", client.stream(stream));
    }
    let StreamState::Stale { device_time, .. } = client.stream(&tip) else {
        panic!("{:?}", client.stream(&tip));
    };
    // 20 Hz: the last pose streamed is from shortly before the occlusion.
    let last = device_time.as_secs_f64();
    assert!((2.5..3.0).contains(&last), "last pose at {last} s");
    let closing = stop(emulator);
    assert!(
        closing.contains("tracker:")
            && closing.contains(", 0 not solved")
            && !closing.contains(", 0 occluded"),
        "{closing}"
    );
    let lost = eventually(|| matches!(client.stream(&tip), StreamState::Lost { .. })).await;
    assert!(lost, "{:?}", client.stream(&tip));
}

#[test]
fn a_bad_truth_file_exits_2_naming_file_and_key() {
    let dir = scratch("tracker-bad-truth");
    let cases = [
        (
            "youngs_modulus_scale = 1.03",
            "youngs_modulus_scale = 7.0",
            "robot.youngs_modulus_scale",
        ),
        (
            "[0.05, -0.04, 0.03, -0.06, 0.01, 0.04]",
            "[0.20, -0.15]",
            "robot.rod_length_delta_mm",
        ),
        ("seed = 13", "seed = 13\ncolour = \"red\"", "noise.colour"),
    ];
    for (k, (from, to, key)) in cases.into_iter().enumerate() {
        let path = dir.join(format!("truth-{k}.toml"));
        let text = SHIPPED_TRACKER_TRUTH.replacen(from, to, 1);
        // A valid file would start an emulator that runs until stopped.
        assert_ne!(
            text, SHIPPED_TRACKER_TRUTH,
            "{from} is not in the shipped truth"
        );
        std::fs::write(&path, text).unwrap();
        let out = pcr(&[
            "emulate",
            "--config",
            CONFIG,
            "--tracker",
            "127.0.0.1:0",
            "--tracker-truth",
            path.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains(path.to_str().unwrap()) && stderr.contains(key),
            "{stderr}"
        );
        assert!(out.stdout.is_empty(), "nothing announced: {:?}", out.stdout);
    }
}

#[test]
fn a_tracker_off_the_loopback_or_with_simavr_exits_2() {
    for address in ["0.0.0.0:18944", "192.0.2.7:0", "[::]:0"] {
        let out = pcr(&["emulate", "--config", CONFIG, "--tracker", address]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{address}: {stderr}");
        assert!(stderr.contains("loopback"), "{address}: {stderr}");
    }
    let out = pcr(&[
        "emulate",
        "--config",
        CONFIG,
        "--simavr",
        "--tracker",
        "127.0.0.1:0",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--simavr"), "{stderr}");
}

/// The pose of a pyigtl 4x4 matrix (translation in mm), in metres.
fn pose_of_matrix(value: &serde_json::Value) -> Isometry3<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(value.clone()).unwrap();
    let rotation = Matrix3::from_fn(|r, c| rows[r][c]);
    Isometry3::from_parts(
        Translation3::new(rows[0][3] * 1e-3, rows[1][3] * 1e-3, rows[2][3] * 1e-3),
        UnitQuaternion::from_matrix(&rotation),
    )
}

#[test]
fn pyigtl_receives_both_marker_streams_under_their_configured_names() {
    if !igtl::python::require_python("pyigtl") {
        return;
    }
    let names = [
        "--tracker-base-device",
        "RobotBase",
        "--tracker-tip-device",
        "Gripper",
    ];
    let (emulator, address, truth) = start_quiet(
        "tracker-pyigtl",
        &[&["--tracker-rate-hz", "40"][..], &names].concat(),
    );
    let out = std::process::Command::new("python3")
        .args([
            PYIGTL_CLIENT,
            &address.port().to_string(),
            "RobotBase,Gripper",
            "3",
        ])
        .stderr(Stdio::inherit())
        .output()
        .unwrap();
    assert!(out.status.success(), "pyigtl client failed");
    let home = markers_at_home(&truth, Vector6::zeros());
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .collect();
    assert_eq!(lines.len(), 6, "{lines:?}");
    for line in &lines {
        let want = match line["device"].as_str().unwrap() {
            "RobotBase" => home.base,
            "Gripper" => home.tip,
            other => panic!("device {other}"),
        };
        let pose = pose_of_matrix(&line["matrix"]);
        assert!(close(&pose, &want), "{line}: {pose:?} vs {want:?}");
        assert!(
            line["timestamp"].as_f64().unwrap() < LIMIT.as_secs_f64() * 2.0,
            "{line}"
        );
    }
    let closing = stop(emulator);
    assert!(closing.contains("1 client(s)"), "{closing}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn the_true_robot_carries_the_tip_wrench() {
    let wrench = ["--tip-wrench", "0.2,0,0,0,0,0"];
    let (emulator, address, truth) = start_quiet("tracker-wrench", &wrench);
    let tip = igtl::name("TipMarkerToTracker");
    let settings = TrackerSettings::new(address.to_string(), vec![tip.clone()], LIMIT);
    let client = TrackerClient::spawn(settings);
    let mut seen = None;
    let fresh = eventually(|| {
        if let StreamState::Fresh { pose, .. } = client.stream(&tip) {
            seen = Some(pose);
        }
        seen.is_some()
    })
    .await;
    assert!(fresh, "{:?}", client.stream(&tip));
    let pushed = markers_at_home(&truth, Vector6::new(0.2, 0.0, 0.0, 0.0, 0.0, 0.0)).tip;
    let free = markers_at_home(&truth, Vector6::zeros()).tip;
    let pose = seen.unwrap();
    assert!(close(&pose, &pushed), "{pose:?} vs {pushed:?}");
    assert!(!close(&pose, &free), "the load moves the tip marker");
    drop(emulator);
}
