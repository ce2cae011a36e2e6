//! `pcr buckle` as a lab script calls it: the JSON, the files, the exit codes.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{assert_success, pcr, scratch};
use serde_json::Value;

fn last_json(out: &std::process::Output) -> Value {
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().unwrap_or_default();
    serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

#[test]
fn the_translated_prototype_gives_way_at_a_fold_and_the_files_are_written() {
    let dir = scratch("buckle");
    let out = pcr(&[
        "buckle",
        "--config",
        "config/prototype-406.toml",
        "--q-mm",
        "0,0,20,0,0,20",
        "--max-load-n",
        "40",
        "--step-n",
        "0.5",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_success(&out);
    let json = last_json(&out);
    assert_eq!(json["end"], "not_converged");
    let fold = json["end_load_n"].as_f64().unwrap();
    assert_eq!(json["stability_lost_n"].as_f64(), Some(fold));
    assert!((10.0..20.0).contains(&fold), "{fold}");
    let points = json["points"].as_array().unwrap();
    assert_eq!(points[0]["load_n"], 0.0);
    // Pushed down, the centroid goes down.
    assert!(
        points.last().unwrap()["displacement_m"][2]
            .as_f64()
            .unwrap()
            < 0.0
    );
    let csv = std::fs::read_to_string(dir.join("buckle.csv")).unwrap();
    assert_eq!(csv.lines().count(), points.len() + 1);
    let svg = std::fs::read_to_string(dir.join("buckle.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("stability lost"));
}

#[test]
fn bad_load_arguments_exit_2_naming_the_flag() {
    for (flag, value) in [
        ("--direction", "0,0,0"),
        ("--direction", "1,2"),
        ("--max-load-n", "-1"),
        ("--step-n", "0"),
        ("--q-mm", "1,2,3"),
    ] {
        let out = pcr(&[
            "buckle",
            "--config",
            "config/prototype-406.toml",
            flag,
            value,
        ]);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(flag), "{flag}: {stderr}");
    }
}
