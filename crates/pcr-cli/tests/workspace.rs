//! `pcr workspace` sweeps a small grid end to end (its JSON line, its files, shards that
//! merge into the whole run), maps the dexterity of a `poses.csv`, and refuses malformed
//! flags and files with exit code 2, naming the flag or the file and line.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{assert_success, pcr, scratch};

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
    // Finer than the solver's tolerance, whose voxel coordinates would also overflow.
    refused(&["--voxel-mm", "1e-9"], "at least 0.001 mm");
}

#[test]
fn merging_no_part_file_or_a_foreign_file_exits_2() {
    let out = pcr(&["workspace", "merge", "config/gripper-pcr.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a part file"));
}

/// The JSON object on the last line of a successful `pcr` run's stdout.
fn last_json(out: &std::process::Output) -> serde_json::Value {
    assert_success(out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last().unwrap()).unwrap()
}

#[test]
fn a_small_sweep_reports_writes_its_files_and_merges_from_shards() {
    let dir = scratch("workspace-out");
    let dir_arg = dir.to_str().unwrap();
    let sweep = [
        "workspace",
        "--config",
        "config/prototype-406.toml",
        "--per-leg",
        "2",
    ];
    let whole = last_json(&pcr(&[&sweep[..], &["--json", "--out", dir_arg]].concat()));
    assert_eq!(whole["poses"], 64);
    let failed: u64 = whole["failed"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(whole["converged"].as_u64().unwrap() + failed, 64, "{whole}");
    for key in [
        "reachable_volume_mm3",
        "strain_limited_volume_mm3",
        "max_strain",
        "max_actuator_force_n",
        "mean_actuator_force_n",
        "seconds",
    ] {
        assert!(
            whole[key].as_f64().is_some_and(f64::is_finite),
            "{key}: {whole}"
        );
    }
    assert!(whole["strain_limited_volume_mm3"].as_f64() <= whole["reachable_volume_mm3"].as_f64());
    let csv = std::fs::read_to_string(dir.join("poses.csv")).unwrap();
    assert_eq!(csv.lines().count(), 65, "a header and one row per sample");
    assert!(whole["dexterity"]["hubs"].as_u64().is_some(), "{whole}");
    for file in [
        "summary.json",
        "reachable.png",
        "strain-limited.png",
        "dexterity.csv",
        "dexterity.png",
    ] {
        assert!(dir.join(file).is_file(), "{file}");
    }
    let parts = scratch("workspace-parts");
    let parts_arg = parts.to_str().unwrap();
    for shard in ["0/2", "1/2"] {
        assert_success(&pcr(
            &[&sweep[..], &["--shard", shard, "--out", parts_arg]].concat()
        ));
    }
    let part = |k: usize| parts.join(format!("workspace-part-{k}-of-2.json"));
    let (p0, p1) = (part(0), part(1));
    let merged = last_json(&pcr(&[
        "workspace",
        "merge",
        p0.to_str().unwrap(),
        p1.to_str().unwrap(),
        "--json",
    ]));
    for key in [
        "poses",
        "converged",
        "failed",
        "reachable_volume_mm3",
        "max_strain",
        "max_actuator_force_n",
    ] {
        assert_eq!(merged[key], whole[key], "{key}");
    }
    // Part files hold summaries, not poses: no dexterity from a merge.
    assert!(merged.get("dexterity").is_none());
}

/// A `poses.csv` of one spot turned by up to +-0.2 rad about each axis (and a row of a
/// sample not reached): one hub, whose range in every direction is 0.4 rad.
#[test]
fn the_dexterity_of_a_poses_file_is_read_from_its_rows() {
    let dir = scratch("workspace-dexterity");
    std::fs::create_dir_all(&dir).unwrap();
    let mut csv = String::from("sample,status,x_mm,y_mm,z_mm,rx_deg,ry_deg,rz_deg,max_strain\n");
    csv.push_str("0,stalled,,,,,,,\n");
    let angle = |i: usize| (0.2 * (2.0 * i as f64 / 8.0 - 1.0)).to_degrees();
    for i in 0..=8 {
        for j in 0..=8 {
            for k in 0..=8 {
                let row = format!(
                    "1,converged,0.01,0.02,40,{},{},{},0.01\n",
                    angle(i),
                    angle(j),
                    angle(k)
                );
                csv.push_str(&row);
            }
        }
    }
    let poses = dir.join("poses.csv");
    std::fs::write(&poses, csv).unwrap();
    let out_dir = dir.join("map");
    let report = last_json(&pcr(&[
        "workspace",
        "dexterity",
        poses.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(report["hubs"], 1, "{report}");
    let diameter = report["max_diameter_deg"].as_f64().unwrap();
    assert!((diameter - 0.4f64.to_degrees()).abs() < 1.5, "{report}");
    assert!((report["mean_twist_range_deg"].as_f64().unwrap() - 0.4f64.to_degrees()).abs() < 1e-6);
    assert!(out_dir.join("dexterity.png").is_file() && out_dir.join("dexterity.csv").is_file());
}

/// Too few poses for a hub: a map of none, its means zero (not the -0 of an empty sum).
#[test]
fn a_poses_file_without_a_hub_maps_to_none() {
    let dir = scratch("workspace-dexterity-none");
    std::fs::create_dir_all(&dir).unwrap();
    let poses = dir.join("poses.csv");
    let csv = "sample,status,x_mm,y_mm,z_mm,rx_deg,ry_deg,rz_deg,max_strain\n\
               0,converged,0,0,40,0,0,0,0.01\n";
    std::fs::write(&poses, csv).unwrap();
    let out = pcr(&["workspace", "dexterity", poses.to_str().unwrap(), "--json"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(!stdout.contains("-0.0"), "{stdout}");
    let report = last_json(&out);
    assert_eq!(report["hubs"], 0, "{report}");
    for key in [
        "max_diameter_deg",
        "mean_diameter_deg",
        "mean_twist_range_deg",
    ] {
        assert_eq!(report[key].as_f64(), Some(0.0), "{key}: {report}");
    }
}

#[test]
fn a_poses_file_that_is_not_one_exits_2_naming_the_file_and_line() {
    let dir = scratch("workspace-dexterity-bad");
    std::fs::create_dir_all(&dir).unwrap();
    // A row that is not a pose: a NaN, a rotation vector beyond a full turn.
    for (name, bad_row, named) in [
        ("poses.csv", "1,2,NaN,4,5,6", "z_mm"),
        (
            "turned.csv",
            "1,2,3,4,5,1e300",
            "rotation vector of 1.000e300 deg",
        ),
    ] {
        let file = dir.join(name);
        let text = format!("x_mm,y_mm,z_mm,rx_deg,ry_deg,rz_deg\n1,2,3,4,5,6\n{bad_row}\n");
        std::fs::write(&file, text).unwrap();
        let out = pcr(&["workspace", "dexterity", file.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains(&format!("{name}:3")) && stderr.contains(named),
            "{stderr}"
        );
    }
    for not_poses in ["config/gripper-pcr.toml", "no/such/file.csv"] {
        let out = pcr(&["workspace", "dexterity", not_poses]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{not_poses}: {stderr}");
        assert!(stderr.contains(not_poses), "{stderr}");
    }
}
