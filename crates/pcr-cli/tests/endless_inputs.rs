//! No file makes a command read for ever: each data file a `pcr` command reads, given a
//! device that never ends (`/dev/zero`), exits 2 naming it; so does a measurement file
//! larger than any bench writes.

#![allow(clippy::unwrap_used)]

mod common;

use common::pcr;

fn assert_refused(args: &[&str], file: &str, says: &str) {
    let out = pcr(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(
        stderr.contains(file) && stderr.contains(says),
        "{args:?}: {stderr}"
    );
}

#[test]
fn an_endless_device_as_any_data_file_exits_2() {
    let zero = "/dev/zero";
    let gripper = "config/gripper-pcr.toml";
    let sensing = "config/sensing-145.toml";
    for args in [
        &["record", "summarize", zero][..],
        &[
            "record",
            "recover",
            zero,
            "/tmp/pcr-cli-endless-recovered.mcap",
        ],
        &["workspace", "dexterity", zero],
        &["workspace", "merge", zero],
        &["calibrate", "jaws", "--config", gripper, "--samples", zero],
        &[
            "calibrate",
            "tip-marker",
            "--config",
            gripper,
            "--poses",
            zero,
        ],
        &[
            "experiment",
            "report",
            "accuracy",
            "--config",
            gripper,
            "--poses",
            zero,
        ],
        &[
            "calibrate",
            "stiffness",
            "--config",
            sensing,
            "--readings",
            zero,
            "--free-length-mm",
            "160",
        ],
    ] {
        assert_refused(args, zero, "not a regular file");
    }
    for args in [
        &["solve", "--config", gripper, "--batch", zero][..],
        &["analyze", "--config", gripper, "--batch", zero],
    ] {
        assert_refused(args, "/dev/zero:1", "a line longer than 64 KiB");
    }
    assert_refused(
        &["analyze", "--config", zero, "--q-mm", "0,0,0,0,0,0"],
        zero,
        "longer than 16 MiB",
    );
}

#[test]
fn a_measurement_file_larger_than_any_bench_writes_exits_2() {
    let dir = common::scratch("endless");
    let huge = dir.join("readings.csv");
    // Sparse: 17 MiB long without writing them.
    let file = std::fs::File::create(&huge).unwrap();
    file.set_len(17 << 20).unwrap();
    let huge = huge.to_str().unwrap();
    assert_refused(
        &[
            "calibrate",
            "jaws",
            "--config",
            "config/gripper-pcr.toml",
            "--samples",
            huge,
        ],
        huge,
        "more than the 16 MiB a file of measurements has",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
