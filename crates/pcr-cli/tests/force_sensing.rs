//! Live force sensing end to end (docs/force-sensing.md): `pcr emulate` with load cells
//! whose tip wrench changes mid-session (`--tip-wrench-at`), `pcrd` with
//! `[teleop.sensing] source = "board"` reading them from TELEMETRY, zeroing at the first
//! rest, estimating `F_qtau` on its sensing thread, recording `/pcr/force`, and latching
//! the force limit.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{pcrd_binary, repo, scratch, Emulator};
use pcr_record::messages::{Fault, FaultAction, FaultMsg, ForceMsg};

/// The gripper PCR's session with the legs' load cells read from the board.
fn sensing_config(dir: &Path, force_limit_n: f64) -> PathBuf {
    let base = std::fs::read_to_string(repo().join("config/gripper-pcr.toml")).unwrap();
    let path = dir.join("gripper-sensing.toml");
    let sensing =
        format!("\n[teleop.sensing]\nsource = \"board\"\nforce_limit_n = {force_limit_n}\n");
    std::fs::write(&path, base + &sensing).unwrap();
    path
}

/// A session of `end_s` seconds in which the operator never touches the deadman.
fn resting_script(dir: &Path, end_s: f64) -> PathBuf {
    let path = dir.join("rest.toml");
    let text = format!("end_s = {end_s}\n[[step]]\nat_s = 0.0\ndeadman = false\n");
    std::fs::write(&path, text).unwrap();
    path
}

/// `pcrd` on the emulated board `link` for the script, recording to `recording`.
fn run_pcrd(config: &Path, link: &str, script: &Path, recording: &Path) -> Output {
    Command::new(pcrd_binary())
        .args(["--config".as_ref(), config.as_os_str()])
        .args(["--port", link])
        .arg("--input")
        .arg(format!("script:{}", script.display()))
        .arg("--record")
        .arg(recording)
        .current_dir(repo())
        .output()
        .expect("pcrd runs")
}

/// The recording's `/pcr/force` messages whose estimate is in use, as (tick time s,
/// force N, force bound N).
fn sensed(recording: &Path) -> Vec<(f64, [f64; 3], [f64; 3])> {
    let forces: Vec<ForceMsg> = pcr_record::read_messages(recording).unwrap();
    forces
        .iter()
        .filter(|m| m.in_use)
        .filter_map(|m| {
            let e = m.estimate.as_ref()?;
            Some((m.stamp.t_ns as f64 * 1e-9, e.force_n, e.force_bound_n))
        })
        .collect()
}

/// The weight (a 300 g mass, seed Table 5.1: 2.94 N) hung from the gripper along -z
/// 6 s into the board's time.
const WEIGHT_N: f64 = 2.94;

#[test]
fn a_weight_hung_mid_session_is_sensed_within_its_bound_and_recorded() {
    let dir = scratch("force-sensing");
    let config = sensing_config(&dir, 5.0);
    let weight = format!("6:0,0,-{WEIGHT_N},0,0,0");
    let emulator = Emulator::start(&[
        "--config",
        config.to_str().unwrap(),
        "--tip-wrench-at",
        &weight,
    ]);
    let recording = dir.join("sensing.mcap");
    let out = run_pcrd(
        &config,
        &emulator.link,
        &resting_script(&dir, 10.0),
        &recording,
    );
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("load cells zeroed"), "{log}");
    let sensed = sensed(&recording);
    assert!(sensed.len() > 100, "estimates every tick: {}", sensed.len());
    // The board starts a moment after pcrd; its 6 s are at least 6 s into the session.
    let before: Vec<_> = sensed.iter().filter(|(t, ..)| *t < 5.5).collect();
    let after: Vec<_> = sensed.iter().filter(|(t, ..)| *t > 8.0).collect();
    assert!(
        before.len() > 50 && after.len() > 25,
        "{} {}",
        before.len(),
        after.len()
    );
    for (t, force, bound) in before {
        for axis in 0..3 {
            assert!(
                force[axis].abs() <= bound[axis],
                "unloaded at {t:.2} s: {force:?} {bound:?}"
            );
        }
    }
    for (t, force, bound) in after {
        let applied = [0.0, 0.0, -WEIGHT_N];
        for axis in 0..3 {
            let error = (force[axis] - applied[axis]).abs();
            assert!(
                error <= bound[axis],
                "loaded at {t:.2} s: {force:?} {bound:?}"
            );
        }
        assert!(bound.iter().all(|b| *b > 0.0 && *b < 1.0), "{bound:?}");
    }
}

#[test]
fn a_force_over_the_limit_latches_a_fault_that_names_it() {
    let dir = scratch("force-limit");
    let config = sensing_config(&dir, 2.0);
    let emulator = Emulator::start(&[
        "--config",
        config.to_str().unwrap(),
        "--tip-wrench-at",
        &format!("5:0,0,-{WEIGHT_N},0,0,0"),
    ]);
    let recording = dir.join("limit.mcap");
    let out = run_pcrd(
        &config,
        &emulator.link,
        &resting_script(&dir, 8.0),
        &recording,
    );
    let log = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(3),
        "a faulted session exits 3: {log}"
    );
    assert!(log.contains("exceeded the 2.00 N force limit"), "{log}");
    let faults: Vec<FaultMsg> = pcr_record::read_messages(&recording).unwrap();
    let latched: Vec<_> = faults
        .iter()
        .filter(|f| f.action == FaultAction::Latched)
        .collect();
    assert_eq!(latched.len(), 1, "{faults:?}");
    match &latched[0].fault {
        Fault::ForceLimit { force_n, limit_n } => {
            assert_eq!(*limit_n, 2.0);
            assert!(*force_n > 2.0 && *force_n < WEIGHT_N + 0.5, "{force_n}");
        }
        other => panic!("{other:?}"),
    }
}
