//! `pcr experiment run` and `pcr experiment report`: the shipped playlists solve within
//! the gate's limits at every pose; a playlist played by `pcrd` against the emulated
//! board and its emulated tracker writes one row per measured dwell with the commanded
//! pose and the tracker's markers, which the reports and `pcr calibrate tip-marker` read;
//! held by a pose stream's clutch, nothing moves until the clutch is held.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{pcr, repo, scratch, Emulator};

use std::io::Write;
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use pcr_analysis::poses_file::PoseRow;

const CONFIG: &str = "config/gripper-pcr.toml";

/// The home pose of CONFIG's robot (its legs at q = 0).
fn home() -> Isometry3<f64> {
    common::home_pose(CONFIG)
}

#[test]
fn every_pose_of_the_shipped_playlists_solves_within_the_strain_limit_and_the_strokes() {
    let home = home();
    for (file, visits, measured) in [
        ("experiments/tip-marker-calibration.toml", 37, 37),
        ("experiments/repeatability.toml", 60, 32),
        ("experiments/accuracy.toml", 42, 42),
    ] {
        let playlist = pcr_config::load_playlist(repo().join(file)).unwrap();
        let all = playlist.visits(&home);
        assert_eq!(all.len(), visits, "{file}");
        assert_eq!(all.iter().filter(|v| v.measure).count(), measured, "{file}");
        let targets: Vec<_> = all.iter().map(|v| v.target).collect();
        let out = common::solve_from_home("shipped-playlists", CONFIG, &home, &targets);
        // Exit 0: every pose converged inside every stroke and under the strain limit
        // (3 would name a pose outside them, 1 one that did not converge).
        assert!(
            out.status.success(),
            "{file}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// A session of CONFIG reading the emulated tracker at `tracker`, with `experiment` as
/// its `[experiment]` section, written for test `name`.
fn session(name: &str, tracker: &str, experiment: &str) -> PathBuf {
    let text = std::fs::read_to_string(repo().join(CONFIG))
        .unwrap()
        .replace(
            "enabled = false\nserver = \"127.0.0.1:18944\"",
            &format!("enabled = true\nserver = \"{tracker}\""),
        )
        .replace("base = \"BaseToTracker\"", "base = \"BaseMarkerToTracker\"")
        .replace("tip = \"TipToTracker\"", "tip = \"TipMarkerToTracker\"");
    assert!(text.contains(tracker), "the shipped [tracker] changed");
    let path = scratch(name).join("session.toml");
    std::fs::write(&path, format!("{text}\n[experiment]\n{experiment}\n")).unwrap();
    path
}

const SHORT: &str = r#"
dwell_s = 1.2
measure_s = 0.4
[[pose]]
label = "neutral"
[[pose]]
label = "x+2"
offset_mm = [2.0, 0.0, 0.0]
[[pose]]
label = "pass"
rotation_deg = [0.0, 0.0, 10.0]
measure = false
[[pose]]
label = "tilt-x+8"
rotation_deg = [8.0, 0.0, 0.0]
[[pose]]
label = "legs up"
legs_mm = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
"#;

fn playlist(name: &str) -> PathBuf {
    let path = scratch(name).join("playlist.toml");
    std::fs::write(&path, SHORT).unwrap();
    path
}

fn rows(path: &Path) -> Vec<PoseRow> {
    csv::Reader::from_path(path)
        .unwrap()
        .deserialize()
        .collect::<Result<_, _>>()
        .unwrap()
}

#[test]
fn a_bench_playlist_writes_the_commanded_pose_and_the_markers_at_each_measured_dwell() {
    let (emulator, tracker) =
        Emulator::start_with_tracker(&["--config", CONFIG, "--tracker", "127.0.0.1:0"]);
    let config = session("bench-playlist", &tracker.to_string(), "bench_mode = true");
    let poses = scratch("bench-playlist").join("poses.csv");
    let out = pcr(&[
        "experiment",
        "run",
        playlist("bench-playlist").to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--port",
        &emulator.link,
        "--poses-out",
        poses.to_str().unwrap(),
    ]);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    let rows = rows(&poses);
    let labels: Vec<_> = rows.iter().map(|r| r.label.clone().unwrap()).collect();
    assert_eq!(labels, ["neutral", "x+2", "tilt-x+8", "legs up"]);
    let home = home();
    let commanded = [
        home,
        home * Isometry3::translation(0.002, 0.0, 0.0),
        home * Isometry3::rotation(nalgebra::Vector3::x() * 8f64.to_radians()),
    ];
    for (row, want) in rows.iter().zip(&commanded) {
        let got = row.predicted();
        // Exactly the commanded pose; `pcr solve`'s home and pcrd's agree to the solver's
        // tolerance.
        assert!((got.translation.vector - want.translation.vector).norm() < 1e-6);
        assert!(got.rotation.angle_to(&want.rotation) < 1e-6);
    }
    // Equal legs 0.5 mm out lift the platform straight up by about as much: the pose
    // the model finds for them, commanded like any other.
    let up = rows[3].predicted();
    let lift = up.translation.vector - home.translation.vector;
    assert!((0.4e-3..0.51e-3).contains(&lift.z), "{lift}");
    assert!(lift.xy().norm() < 1e-6 && up.rotation.angle_to(&home.rotation) < 1e-6);
    // The tip marker moved with the robot, as the tracker saw it: about 2 mm for x+2
    // (the markers are averaged over 0.4 s of 0.2 mm RMS noise), the base stayed.
    let samples: Vec<_> = rows.iter().map(PoseRow::sample).collect();
    let tip_moved = (samples[1].tip_marker.translation.vector
        - samples[0].tip_marker.translation.vector)
        .norm();
    assert!((1.5e-3..2.5e-3).contains(&tip_moved), "{tip_moved}");
    let base_moved = (samples[1].base_marker.translation.vector
        - samples[0].base_marker.translation.vector)
        .norm();
    assert!(base_moved < 0.3e-3, "{base_moved}");
    let tilt = samples[2]
        .tip_marker
        .rotation
        .angle_to(&samples[0].tip_marker.rotation)
        .to_degrees();
    assert!((6.0..10.0).contains(&tilt), "{tilt}");
    let report = common::experiment_report("accuracy", &poses, &repo().join(CONFIG), &[]);
    let text = String::from_utf8_lossy(&report.stdout);
    assert!(
        text.contains("4 poses") && text.contains("Std. dev."),
        "{text}"
    );
    drop(emulator);
}

#[test]
fn a_held_playlist_waits_for_the_clutch_and_measures_while_it_is_held() {
    let (emulator, tracker) =
        Emulator::start_with_tracker(&["--config", CONFIG, "--tracker", "127.0.0.1:0"]);
    let hold_port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let config = session(
        "held-playlist",
        &tracker.to_string(),
        &format!("hold = \"pose:127.0.0.1:{hold_port}\""),
    );
    let poses = scratch("held-playlist").join("poses.csv");
    let recording = scratch("held-playlist").join("session.mcap");
    let mut daemon = Command::new(env!("CARGO_BIN_EXE_pcr"))
        .args(["experiment", "run"])
        .arg(playlist("held-playlist"))
        .arg("--config")
        .arg(&config)
        .args(["--port", &emulator.link, "--poses-out"])
        .arg(&poses)
        .arg("--record")
        .arg(&recording)
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let mut stream = loop {
        match TcpStream::connect(("127.0.0.1", hold_port)) {
            Ok(s) => break s,
            Err(_) if start.elapsed() < Duration::from_secs(20) => {
                std::thread::sleep(Duration::from_millis(50))
            }
            Err(e) => panic!("the hold never listened: {e}"),
        }
    };
    let mut t = 0.0;
    let mut send = |clutch: bool, seconds: f64| {
        let until = Instant::now() + Duration::from_secs_f64(seconds);
        while Instant::now() < until {
            t += 0.02;
            let line = format!(
                "{{\"t_s\": {t}, \"position_m\": [0, 0, 0], \"orientation_xyzw\": [0, 0, 0, 1], \"clutch\": {clutch}}}\n"
            );
            if stream.write_all(line.as_bytes()).is_err() {
                return; // The playlist ended and the daemon with it.
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    // Held from before the board is up (about 1 s): nothing moves for 3 s, as a deadman
    // held through the start must first be released.
    send(true, 3.0);
    assert_eq!(
        rows(&poses).len(),
        0,
        "nothing measured on a hold from before the start"
    );
    // Released: still nothing.
    send(false, 1.0);
    assert_eq!(rows(&poses).len(), 0, "nothing measured without the hold");
    // Held: the four visits take about 1.2 s of dwell each plus the moves (10 s).
    send(true, 30.0);
    let status = daemon.wait().unwrap();
    let mut log = String::new();
    std::io::Read::read_to_string(&mut daemon.stderr.take().unwrap(), &mut log).unwrap();
    assert!(status.success(), "{log}");
    let labels: Vec<_> = rows(&poses).into_iter().map(|r| r.label.unwrap()).collect();
    assert_eq!(labels, ["neutral", "x+2", "tilt-x+8", "legs up"], "{log}");
    // The recording has the playlist's moments: each measured visit arrived, opened its
    // window and was measured, in that order; the passed one only arrived and passed.
    let moments: Vec<pcr_record::messages::ExperimentMsg> =
        pcr_record::read_messages(&recording).unwrap();
    let story: Vec<(String, String)> = moments
        .iter()
        .map(|m| {
            let event = serde_json::to_value(m.event).unwrap();
            (m.label.clone(), event.as_str().unwrap().to_owned())
        })
        .collect();
    let expected: Vec<(String, String)> = [
        ("neutral", "arrived"),
        ("neutral", "window_opened"),
        ("neutral", "measured"),
        ("x+2", "arrived"),
        ("x+2", "window_opened"),
        ("x+2", "measured"),
        ("pass", "arrived"),
        ("pass", "passed"),
        ("tilt-x+8", "arrived"),
        ("tilt-x+8", "window_opened"),
        ("tilt-x+8", "measured"),
        ("legs up", "arrived"),
        ("legs up", "window_opened"),
        ("legs up", "measured"),
    ]
    .iter()
    .map(|(l, e)| (l.to_string(), e.to_string()))
    .collect();
    assert_eq!(story, expected);
    // The recording holds the hold's inputs; it is not replayed as if they had driven.
    let mut replay = std::ffi::OsString::from("replay:");
    replay.push(&recording);
    let check = Command::new(common::pcrd_binary())
        .arg("--config")
        .arg(&config)
        .arg("--input")
        .arg(replay)
        .arg("--check-config")
        .output()
        .unwrap();
    let why = String::from_utf8_lossy(&check.stderr);
    assert_eq!(check.status.code(), Some(2), "{why}");
    assert!(why.contains("an experiment's recording"), "{why}");
    drop(emulator);
}

#[test]
fn an_experiment_without_a_tracker_or_a_poses_file_or_with_a_bad_playlist_is_refused() {
    let dir = scratch("experiment-refusals");
    let list = playlist("experiment-refusals");
    let bench = session("experiment-refusals", "127.0.0.1:9", "bench_mode = true");
    let no_tracker = dir.join("no-tracker.toml");
    std::fs::write(
        &no_tracker,
        std::fs::read_to_string(repo().join(CONFIG)).unwrap()
            + "\n[experiment]\nbench_mode = true\n",
    )
    .unwrap();
    let p_csv = dir.join("p.csv");
    // Exit 2 for `playlist` under `config` writing `poses`; the error's words.
    let refused_to = |playlist: &Path, config: &Path, poses: &Path| {
        let out = pcr(&[
            "experiment",
            "run",
            playlist.to_str().unwrap(),
            "--config",
            config.to_str().unwrap(),
            "--port",
            "/dev/null",
            "--poses-out",
            poses.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(2), "{err}");
        err
    };
    let refused = |playlist: &Path, config: &Path| {
        let err = refused_to(playlist, config, &p_csv);
        assert!(!p_csv.exists(), "nothing written");
        err
    };
    assert!(refused(&list, &no_tracker).contains("tracker.enabled"));
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "[[pose]]\nlabel = \"a\"\n[[pose]]\nlabel = \"b\"\nrepeats = 0\n",
    )
    .unwrap();
    let err = refused(&bad, &bench);
    assert!(
        err.contains("bad.toml") && err.contains("pose[1].repeats"),
        "{err}"
    );
    let far = dir.join("far.toml");
    std::fs::write(
        &far,
        "[[pose]]\nlabel = \"a\"\n[[pose]]\nlabel = \"far\"\nlegs_mm = [20.0, 20.0, -20.0, 0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let err = refused(&far, &bench);
    assert!(
        err.contains("far.toml:5:") && err.contains("pose[1].legs_mm"),
        "{err}"
    );
    // A poses file that cannot be created stops the session before it starts.
    let err = refused_to(&list, &bench, &dir.join("no-such-dir/p.csv"));
    assert!(err.contains("cannot create"), "{err}");
    // An existing poses file is never overwritten.
    let earlier = dir.join("earlier.csv");
    std::fs::write(&earlier, "label\nmeasured before\n").unwrap();
    let err = refused_to(&list, &bench, &earlier);
    assert!(err.contains("exists"), "{err}");
    assert_eq!(
        std::fs::read_to_string(&earlier).unwrap(),
        "label\nmeasured before\n"
    );
    let fast = session(
        "experiment-refusals",
        "127.0.0.1:9",
        "bench_mode = true\nbench_speed_mm_s = 3.0",
    );
    let err = refused(&list, &fast);
    assert!(err.contains("experiment.bench_speed_mm_s"), "{err}");
}
