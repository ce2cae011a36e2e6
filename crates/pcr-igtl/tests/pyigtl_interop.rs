//! Interop with pyigtl (PyPI), an OpenIGTLink implementation that knows nothing of our
//! code, over real TCP sockets on 127.0.0.1 (ephemeral ports):
//!
//! * `pyigtl_server.py` serves TRANSFORMs of two devices (header versions 1 and 2, a
//!   STRING between them); our tracker client receives them with the right values, reports
//!   them stale once the script stops sending and lost once it exits.
//! * our publisher serves, `pyigtl_client.py` receives and prints what it got as JSON.
//!
//! Needs `python3 -m pip install pyigtl` (tools/install-system-deps). Without it the tests
//! are skipped locally, and fail when `CI=true`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests

mod common;

use std::process::Stdio;
use std::time::Duration;

use common::python::require_python;
use common::{close, eventually, name};
use nalgebra::{Isometry3, Matrix3, Matrix4, Translation3, UnitQuaternion, Vector3};
use pcr_igtl::header::HeaderVersion;
use pcr_igtl::{
    PosePublisher, PublisherSettings, StreamState, Timestamp, TrackerClient, TrackerSettings,
};
use serde_json::Value;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader, Lines};
use tokio::process::{Child, ChildStdout, Command};

const SERVER_SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/pyigtl_server.py");
const CLIENT_SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/pyigtl_client.py");
/// Generous bound on every wait; nothing here depends on a deadline being tight.
const LIMIT: Duration = Duration::from_secs(20);

fn spawn_python(args: &[&str]) -> (Child, Lines<BufReader<ChildStdout>>) {
    let mut child = Command::new("python3")
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    let lines = BufReader::new(child.stdout.take().unwrap()).lines();
    (child, lines)
}

/// The next stdout line of a script, as JSON.
async fn next_json(lines: &mut Lines<BufReader<ChildStdout>>) -> Value {
    let line = tokio::time::timeout(LIMIT, lines.next_line())
        .await
        .expect("the script answers in time")
        .unwrap()
        .expect("the script printed a line");
    serde_json::from_str(&line).unwrap()
}

/// A 4x4 homogeneous matrix (translation in mm) from JSON.
fn matrix_mm(value: &Value) -> Matrix4<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(value.clone()).unwrap();
    Matrix4::from_fn(|r, c| rows[r][c])
}

/// The pose of a 4x4 matrix in mm, in metres.
fn pose_of(m: &Matrix4<f64>) -> Isometry3<f64> {
    let rotation: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    Isometry3::from_parts(
        Translation3::new(m[(0, 3)] / 1000.0, m[(1, 3)] / 1000.0, m[(2, 3)] / 1000.0),
        UnitQuaternion::from_matrix(&rotation),
    )
}

fn seconds(timestamp: Timestamp) -> f64 {
    timestamp.to_duration().as_secs_f64()
}

#[tokio::test]
async fn our_client_reads_a_pyigtl_server_then_reports_stale_then_lost() {
    if !require_python("pyigtl") {
        return;
    }
    let rounds = 20;
    let (mut child, mut lines) = spawn_python(&[SERVER_SCRIPT, &rounds.to_string()]);
    let port = next_json(&mut lines).await["port"].as_u64().unwrap();
    let (base, tip) = (name("BaseToTracker"), name("TipToTracker"));
    let mut settings = TrackerSettings::new(
        format!("127.0.0.1:{port}"),
        vec![base.clone(), tip.clone()],
        Duration::from_secs(1),
    );
    settings.silence_timeout = LIMIT * 3;
    let client = TrackerClient::spawn(settings);

    let sent = next_json(&mut lines).await["sent"].clone();
    for device in [&base, &tip] {
        let expected = &sent[device.as_str()];
        let stamp = expected["timestamp"].as_f64().unwrap();
        // The last message of the script is in, fresh, and has the values sent.
        let mut fresh = None;
        assert!(
            eventually(LIMIT, || {
                if let StreamState::Fresh {
                    pose, device_time, ..
                } = client.stream(device)
                {
                    if (seconds(device_time) - stamp).abs() < 1e-6 {
                        fresh = Some(pose);
                    }
                }
                fresh.is_some()
            })
            .await,
            "{device}: {:?}",
            client.stream(device)
        );
        let pose = fresh.unwrap();
        let want = pose_of(&matrix_mm(&expected["matrix"]));
        assert!(close(&pose, &want, 1e-6), "{device}: {pose:?} vs {want:?}");
    }
    let counts = client.counts();
    assert_eq!(counts.decoded.accepted, 2 * rounds);
    assert_eq!(
        counts.decoded.unknown_type, rounds,
        "the STRINGs are skipped"
    );
    assert_eq!(counts.decoded.dropped(), rounds);

    // The script sends nothing more: stale, with the age growing.
    for device in [&base, &tip] {
        assert!(
            eventually(LIMIT, || matches!(
                client.stream(device),
                StreamState::Stale { age, .. } if age > Duration::from_secs(1)
            ))
            .await,
            "{device}: {:?}",
            client.stream(device)
        );
    }
    // The script exits: lost, with why.
    let mut stdin = child.stdin.take().unwrap();
    stdin.write_all(b"exit\n").await.unwrap();
    drop(stdin);
    let status = tokio::time::timeout(LIMIT, child.wait())
        .await
        .unwrap()
        .unwrap();
    assert!(status.success());
    for device in [&base, &tip] {
        assert!(
            eventually(LIMIT, || matches!(
                client.stream(device),
                StreamState::Lost { .. }
            ))
            .await,
            "{device}: {:?}",
            client.stream(device)
        );
    }
    assert!(client.tip_in_base(&base, &tip).is_err());
}

/// The pose published as number `k`.
fn published_pose(k: u64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.001 * k as f64, -0.0125, 0.25),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.02 * k as f64),
    )
}

/// Timestamps identify the pose: number `k` is sent at `EPOCH + k` seconds.
const EPOCH: f64 = 1_766_000_000.5;

async fn pyigtl_client_receives_published_poses(version: HeaderVersion) {
    let mut settings =
        PublisherSettings::new("127.0.0.1:0".parse().unwrap(), name("GripperToRobotBase"));
    settings.version = version;
    let publisher = PosePublisher::bind(settings).unwrap();
    let port = publisher.local_addr().port().to_string();
    let wanted = 5;
    let (mut child, mut lines) = spawn_python(&[
        CLIENT_SCRIPT,
        &port,
        "GripperToRobotBase",
        &wanted.to_string(),
    ]);

    // Publish a new pose every 5 ms while the script prints what it receives.
    let (sender, mut printed) = tokio::sync::mpsc::unbounded_channel();
    let reader = tokio::spawn(async move {
        for _ in 0..wanted {
            sender.send(next_json(&mut lines).await).unwrap();
        }
    });
    let mut got = Vec::new();
    let mut k = 0u64;
    let started = tokio::time::Instant::now();
    while got.len() < wanted {
        assert!(
            started.elapsed() < LIMIT && k < 10_000,
            "pyigtl received {got:?}"
        );
        let stamp = Timestamp::from_duration(Duration::from_secs_f64(EPOCH + k as f64)).unwrap();
        publisher.publish(&published_pose(k), stamp).unwrap();
        k += 1;
        tokio::time::sleep(Duration::from_millis(5)).await;
        while let Ok(line) = printed.try_recv() {
            got.push(line);
        }
    }
    reader.await.unwrap();
    let status = tokio::time::timeout(LIMIT, child.wait())
        .await
        .unwrap()
        .unwrap();
    assert!(status.success());

    let mut previous = None;
    for line in &got {
        assert_eq!(line["device"], "GripperToRobotBase");
        assert_eq!(line["header_version"], u64::from(version.number()));
        let number = (line["timestamp"].as_f64().unwrap() - EPOCH).round();
        assert!(number >= 0.0 && number < k as f64, "{line}");
        let number = number as u64;
        assert!(previous < Some(number), "newest first, in order: {got:?}");
        previous = Some(number);
        let received = pose_of(&matrix_mm(&line["matrix"]));
        assert!(
            close(&received, &published_pose(number), 2e-6),
            "pose {number}: {received:?}"
        );
    }
    assert!(publisher.stats().accepted >= 1);
}

#[tokio::test]
async fn a_pyigtl_client_receives_our_version_1_transforms() {
    if require_python("pyigtl") {
        pyigtl_client_receives_published_poses(HeaderVersion::V1).await;
    }
}

#[tokio::test]
async fn a_pyigtl_client_receives_our_version_2_transforms() {
    if require_python("pyigtl") {
        pyigtl_client_receives_published_poses(HeaderVersion::V2).await;
    }
}
