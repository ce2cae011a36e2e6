//! `pcrd --emulate` with `[teleop.sensing] source = "board"`: the in-process emulated
//! board has load cells (the model's forces with the seed's errors), and a script step's
//! `tip_wrench_n` hangs a weight on the emulated robot mid-session; the daemon senses it.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use std::path::Path;
use std::process::Command;

use pcr_record::messages::ForceMsg;

#[test]
fn a_scripted_weight_on_the_emulated_robot_is_sensed_within_its_bound() {
    let (dir, config, _) = common::gripper_session(
        "scripted-load",
        "gripper-sensing.toml",
        "\n[teleop.sensing]\nsource = \"board\"\n",
    );
    let script = dir.join("weight.toml");
    std::fs::write(
        &script,
        "end_s = 8.0\n[[step]]\nat_s = 0.0\ndeadman = false\n\
         [[step]]\nat_s = 4.0\ndeadman = false\ntip_wrench_n = [0.0, 0.0, -2.94, 0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let recording = dir.join("weight.mcap");
    let out = common::run_emulated(&config, &script, &recording);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    assert!(
        log.contains("hanging a tip wrench on the emulated robot"),
        "{log}"
    );
    let forces: Vec<ForceMsg> = pcr_record::read_messages(&recording).unwrap();
    // The script starts at the first idle tick; the weight hangs 4 s later: well
    // before 3 s of the session it is unloaded, from 6.5 s it is loaded and filtered.
    let at = |from_s: f64, to_s: f64| -> Vec<([f64; 3], [f64; 3])> {
        forces
            .iter()
            .filter(|m| m.in_use && (from_s..to_s).contains(&(m.stamp.t_ns as f64 * 1e-9)))
            .filter_map(|m| m.estimate.as_ref().map(|e| (e.force_n, e.force_bound_n)))
            .collect()
    };
    let unloaded = at(1.5, 3.0);
    let loaded = at(6.5, 8.0);
    assert!(
        unloaded.len() > 20 && loaded.len() > 20,
        "{} {}",
        unloaded.len(),
        loaded.len()
    );
    for (force, bound) in unloaded {
        assert!(
            (0..3).all(|i| force[i].abs() <= bound[i]),
            "unloaded: {force:?} {bound:?}"
        );
    }
    for (force, bound) in loaded {
        let applied = [0.0, 0.0, -2.94];
        let within = (0..3).all(|i| (force[i] - applied[i]).abs() <= bound[i]);
        assert!(within, "loaded: {force:?} {bound:?}");
    }
}

/// `pcrd --emulate` on the shipped session (no `[teleop.sensing]`) with `script`.
fn run_shipped(name: &str, script: &str) -> std::process::Output {
    let dir = std::env::temp_dir().join(format!("pcrd-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("script.toml");
    std::fs::write(&path, script).unwrap();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args([
            "--config".as_ref(),
            repo.join("config/gripper-pcr.toml").as_os_str(),
        ])
        .arg("--emulate")
        .arg("--input")
        .arg(format!("script:{}", path.display()))
        .output()
        .unwrap()
}

#[test]
fn a_scripted_weight_out_of_range_is_refused_and_one_without_load_cells_ignored() {
    let huge = "end_s = 1.0\n[[step]]\nat_s = 0.0\ndeadman = false\n\
                tip_wrench_n = [0.0, 0.0, -1e6, 0.0, 0.0, 0.0]\n";
    let out = run_shipped("huge-load", huge);
    let log = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "a configuration error: {log}");
    assert!(
        log.contains("script.toml:5:16: key `step[0].tip_wrench_n`"),
        "{log}"
    );
    // The shipped session has no load cells: the weight is said to be ignored.
    let weight = huge
        .replace("-1e6", "-1.0")
        .replace("end_s = 1.0", "end_s = 2.0");
    let out = run_shipped("no-cells", &weight);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    assert!(
        log.contains("needs --emulate with [teleop.sensing]"),
        "{log}"
    );
}
