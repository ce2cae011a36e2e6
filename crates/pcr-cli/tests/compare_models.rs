//! `pcr compare-models` as a lab script calls it: the binary and its JSON.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{assert_success, pcr};
use serde_json::Value;

fn json_of(args: &[&str]) -> Value {
    let out = pcr(args);
    assert_success(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last().unwrap()).unwrap()
}

#[test]
fn every_model_is_compared_with_the_cosserat_reference() {
    let json = json_of(&[
        "compare-models",
        "--config",
        "config/gripper-pcr.toml",
        "--json",
    ]);
    let models = json["models"].as_array().unwrap();
    let names: Vec<&str> = models
        .iter()
        .map(|m| m["model"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["cosserat", "rigid_6", "rigid_18", "constant_jacobian"]
    );
    assert_eq!(json["paths"].as_array().unwrap().len(), 6);
    let error = |m: &Value, key: &str| m[key].as_f64().unwrap();
    for m in models {
        assert_eq!(m["solves"], 120, "{m}");
        assert_eq!(m["failures"], 0, "{m}");
        assert!(error(m, "microseconds_per_solve") > 0.0, "{m}");
        assert!(error(m, "mean_position_error_mm") <= error(m, "max_position_error_mm"));
        assert!(error(m, "mean_angle_error_deg") <= error(m, "max_angle_error_deg"));
    }
    // The reference reaches its targets within the solver's tolerance (1 um); every
    // approximation misses them by more.
    assert!(
        error(&models[0], "max_position_error_mm") < 1e-2,
        "{}",
        models[0]
    );
    for m in &models[1..] {
        assert!(
            error(m, "max_position_error_mm") > error(&models[0], "max_position_error_mm"),
            "{m}"
        );
    }
}

#[test]
fn a_missing_config_is_bad_input() {
    let out = pcr(&["compare-models", "--config", "config/no-such-robot.toml"]);
    assert_eq!(out.status.code(), Some(2));
}
