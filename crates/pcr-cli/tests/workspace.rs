//! `pcr workspace` refuses malformed flags with exit code 2, naming the flag.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::pcr;

fn refused(args: &[&str], flag: &str) {
    let mut all = vec!["workspace", "--config", "config/gripper-pcr.toml"];
    all.extend_from_slice(args);
    let out = pcr(&all);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(stderr.contains(flag), "{args:?}: {stderr}");
}

#[test]
fn a_malformed_shard_exits_2_naming_the_flag() {
    for bad in ["3/2", "2", "a/4", "1/0"] {
        refused(&["--shard", bad], "--shard");
    }
}

#[test]
fn a_malformed_wrench_exits_2_naming_the_flag() {
    for bad in ["1,0,0", "1,0,0,0,0,x", "1,0,0,0,0,0,0", "inf,0,0,0,0,0"] {
        refused(&["--wrench", bad], "--wrench");
    }
}

#[test]
fn other_malformed_sweeps_exit_2_naming_the_flag() {
    refused(&["--per-leg", "1"], "--per-leg");
    refused(&["--strain-limit", "2.5"], "--strain-limit");
    refused(&["--voxel-mm", "0"], "--voxel-mm");
}

#[test]
fn merging_no_part_file_or_a_foreign_file_exits_2() {
    let out = pcr(&["workspace", "merge", "config/gripper-pcr.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a part file"));
}
