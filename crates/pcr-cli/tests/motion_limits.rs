//! `pcr motion-limits` reports the 16 isolated motion limits and refuses malformed flags
//! with exit code 2, naming the flag.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{assert_success, pcr};

#[test]
fn the_prototype_reports_every_motion_both_ways_within_its_limits() {
    let out = pcr(&[
        "motion-limits",
        "--config",
        "config/prototype-406.toml",
        "--json",
    ]);
    assert_success(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(
        report["strain_limit"], 0.025,
        "the file has no [teleop]: the default"
    );
    let limits = report["limits"].as_array().unwrap();
    assert_eq!(limits.len(), 16);
    for l in limits {
        assert!(l["extent"].as_f64().unwrap() > 0.0, "{l}");
        assert!(l["strain"].as_f64().unwrap() <= 0.025, "{l}");
        assert!(l["stop"]["kind"].is_string(), "{l}");
    }
    let table = pcr(&["motion-limits", "--config", "config/prototype-406.toml"]);
    assert_success(&table);
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(
        text.contains("translate_z") && text.contains("the stroke of leg"),
        "{text}"
    );
}

#[test]
fn malformed_flags_exit_2_naming_the_flag() {
    for (args, flag) in [
        (["--strain-limit", "2.5"], "--strain-limit"),
        (["--step-mm", "0"], "--step-mm"),
        (["--step-deg", "20"], "--step-deg"),
        (["--step-deg", "nan"], "--step-deg"),
        // Steps so fine the rays would not end: refused, the number shown readably.
        (
            ["--step-mm", "1e-12"],
            "--step-mm: 1.000e-12 is not a step in [0.0406, 40.6] mm",
        ),
        (
            ["--step-deg", "1e-300"],
            "--step-deg: 1.000e-300 is not a step in [0.018, 10] deg",
        ),
        (["--step-deg", "1e300"], "--step-deg: 1.000e300 is not"),
    ] {
        let mut all = vec!["motion-limits", "--config", "config/prototype-406.toml"];
        all.extend_from_slice(&args);
        let out = pcr(&all);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(flag), "{args:?}: {stderr}");
    }
}
