//! `pcr solve` and `pcr bench` as a lab script calls them: the binary, its JSON and its
//! exit codes.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{assert_success, pcr, repo};

use std::process::Output;

use serde_json::Value;

fn json_of(output: &Output) -> Value {
    let text = String::from_utf8_lossy(&output.stdout);
    serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

fn numbers(value: &Value) -> Vec<f64> {
    value
        .as_array()
        .expect("array")
        .iter()
        .map(|v| v.as_f64().expect("number"))
        .collect()
}

#[test]
fn forward_solve_of_the_prototype_at_home_prints_the_documented_json() {
    let out = pcr(&[
        "solve",
        "--config",
        "config/prototype-406.toml",
        "--q-mm",
        "0,0,0,0,0,0",
        "--json",
    ]);
    assert_success(&out);
    let json = json_of(&out);
    assert_eq!(json["converged"], true);
    assert_eq!(json["formulation"], "F_qw");
    let position = numbers(&json["pose"]["position_m"]);
    assert!(
        position[0].abs() < 1e-9 && position[1].abs() < 1e-9,
        "{position:?}"
    );
    assert!(
        (position[2] - 0.400).abs() < 0.002,
        "height {}",
        position[2]
    );
    let rotation = &json["pose"]["rotation"];
    for i in 0..3 {
        for j in 0..3 {
            let expected = if i == j { 1.0 } else { 0.0 };
            assert!((rotation[i][j].as_f64().unwrap() - expected).abs() < 1e-9);
        }
    }
    assert_eq!(numbers(&json["q_m"]).len(), 6);
    assert_eq!(json["within_stroke"], true);
    assert_eq!(numbers(&json["tau_n"]).len(), 6);
    assert_eq!(numbers(&json["wrench"]).len(), 6);
    let strain = numbers(&json["strain"]);
    let max = json["max_strain"].as_f64().unwrap();
    assert!(strain.iter().all(|s| *s > 0.0 && *s <= max));
    let j = &json["matrices"]["J"];
    assert_eq!(j.as_array().unwrap().len(), 6);
    assert_eq!(j[0].as_array().unwrap().len(), 6);
    // Seed Sec. 3.7.2: J[0][0] = -1.62 (mm/mm), J[5][0] = -0.65 deg/mm.
    assert!((j[0][0].as_f64().unwrap() + 1.62).abs() < 0.05 * 1.62);
    let deg_per_mm = j[5][0].as_f64().unwrap().to_degrees() / 1000.0;
    assert!((deg_per_mm + 0.65).abs() < 0.05 * 0.65, "{deg_per_mm}");
    for key in ["C", "K", "W"] {
        assert!(json["matrices"][key].as_array().is_some(), "{key}");
    }
}

#[test]
fn inverse_then_forward_returns_the_pose() {
    let inverse = json_of(&pcr(&[
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--pose",
        "1,0,42,0,5,0",
        "--json",
    ]));
    assert_eq!(inverse["converged"], true, "{inverse}");
    assert_eq!(inverse["formulation"], "F_gw");
    assert_eq!(inverse["within_stroke"], true);
    let q_mm: Vec<String> = numbers(&inverse["q_m"])
        .iter()
        .map(|q| format!("{}", q * 1e3))
        .collect();
    let forward = json_of(&pcr(&[
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--q-mm",
        &q_mm.join(","),
        "--json",
    ]));
    assert_eq!(forward["converged"], true, "{forward}");
    let p = numbers(&forward["pose"]["position_m"]);
    for (got, want) in p.iter().zip([1e-3, 0.0, 42e-3]) {
        assert!((got - want).abs() < 1e-8, "{p:?}");
    }
    let r = &forward["pose"]["rotation"];
    // 5 deg about y: R[0][2] = sin 5 deg.
    assert!((r[0][2].as_f64().unwrap() - 5f64.to_radians().sin()).abs() < 1e-8);
}

/// The tip load of the sensing tests, N and N*m (global frame).
const SENSING_WRENCH: &str = "0.3,-0.2,-1.0,0,0,0";

/// The forward solve (F_qw) of sensing-145 at q = (1, 0, -1, 2, 0, 0) mm under
/// [`SENSING_WRENCH`]: the state whose actuator forces the sensing tests start from.
fn loaded_sensing_robot() -> Value {
    let loaded = json_of(&pcr(&[
        "solve",
        "--config",
        "config/sensing-145.toml",
        "--q-mm",
        "1,0,-1,2,0,0",
        "--wrench",
        SENSING_WRENCH,
        "--json",
    ]));
    assert_eq!(loaded["converged"], true, "{loaded}");
    loaded
}

#[test]
fn actuation_based_sensing_recovers_an_applied_wrench() {
    let loaded = loaded_sensing_robot();
    let tau: Vec<String> = numbers(&loaded["tau_n"])
        .iter()
        .map(|t| format!("{t}"))
        .collect();
    let sensed = json_of(&pcr(&[
        "solve",
        "--config",
        "config/sensing-145.toml",
        "--q-mm",
        "1,0,-1,2,0,0",
        "--tau-n",
        &tau.join(","),
        "--json",
    ]));
    assert_eq!(sensed["formulation"], "F_qtau");
    assert_eq!(sensed["converged"], true, "{sensed}");
    for (got, want) in numbers(&sensed["wrench"])
        .iter()
        .zip([0.3, -0.2, -1.0, 0.0, 0.0, 0.0])
    {
        assert!((got - want).abs() < 1e-6, "{sensed}");
    }
}

#[test]
fn a_pose_beyond_the_stroke_is_solved_but_flagged() {
    let out = pcr(&[
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--pose",
        "0,0,60,0,0,0",
        "--json",
    ]);
    assert_eq!(out.status.code(), Some(3), "outside the stroke: exit 3");
    let json = json_of(&out);
    assert_eq!(json["converged"], true, "{json}");
    assert_eq!(json["within_stroke"], false);
}

#[test]
fn the_human_report_is_in_mm_and_deg() {
    let out = pcr(&[
        "solve",
        "--config",
        "config/prototype-406.toml",
        "--q-mm",
        "0,0,0,0,0,0",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("F_qw converged"), "{text}");
    assert!(
        text.contains("mm") && text.contains("deg") && text.contains("strain [%]"),
        "{text}"
    );
}

#[test]
fn a_pose_below_the_base_plate_fails_with_exit_1_and_a_status() {
    let out = pcr(&[
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--pose",
        "0,0,-10,0,0,0",
        "--json",
    ]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let json = json_of(&out);
    assert_eq!(json["converged"], false);
    assert_ne!(json["status"], "converged");
    assert!(json["pose"].is_null() && json["q_m"].is_null());
}

#[test]
fn a_bad_config_exits_2_naming_file_line_and_key() {
    let dir = std::env::temp_dir().join(format!("pcr-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    let text = std::fs::read_to_string(repo().join("config/gripper-pcr.toml"))
        .unwrap()
        .replace("inner_diameter_mm = 0.495", "inner_diameter_mm = 0.7");
    std::fs::write(&bad, &text).unwrap();
    let out = pcr(&[
        "solve",
        "--config",
        bad.to_str().unwrap(),
        "--q-mm",
        "0,0,0,0,0,0",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let line = text[..text.find("inner_diameter_mm = 0.7").unwrap()]
        .matches('\n')
        .count()
        + 1;
    assert!(stderr.contains(&format!("bad.toml:{line}:")), "{stderr}");
    assert!(stderr.contains("robot.rod.inner_diameter_mm"), "{stderr}");
}

#[test]
fn malformed_arguments_exit_2() {
    let wrong_count = pcr(&[
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--q-mm",
        "0,0,0",
    ]);
    assert_eq!(wrong_count.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&wrong_count.stderr).contains("expected 6 values"));
    let nothing = pcr(&["solve", "--config", "config/gripper-pcr.toml"]);
    assert_eq!(nothing.status.code(), Some(2));
    let wrench_as_output = pcr(&[
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--q-mm",
        "0,0,0,0,0,0",
        "--tau-n",
        "0,0,0,0,0,0",
        "--wrench",
        "0,0,0,0,0,0",
    ]);
    assert_eq!(wrench_as_output.status.code(), Some(2));
    let not_a_number = pcr(&[
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--q-mm",
        "0,0,0,0,0,x",
    ]);
    assert_eq!(not_a_number.status.code(), Some(2));
}

#[test]
fn batch_solves_every_line_warm_started_in_order() {
    let dir = std::env::temp_dir().join(format!("pcr-cli-batch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let batch = dir.join("sweep.jsonl");
    let lines: Vec<String> = (0..5)
        .map(|k| format!("{{\"pose\": [{}, 0, 42, 0, 0, 0]}}", 0.2 * k as f64))
        .chain(std::iter::once(
            "{\"q_mm\": [0, 0, 0, 0, 0, 0], \"wrench\": [0, 0, -0.1, 0, 0, 0]}".to_owned(),
        ))
        .collect();
    std::fs::write(&batch, lines.join("\n") + "\n").unwrap();
    let out = pcr(&[
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--batch",
        batch.to_str().unwrap(),
    ]);
    assert_success(&out);
    let results: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(results.len(), 6);
    for (k, result) in results.iter().take(5).enumerate() {
        assert_eq!(result["converged"], true);
        let x = numbers(&result["pose"]["position_m"])[0];
        assert!((x - 0.2e-3 * k as f64).abs() < 1e-9, "line {k}: x = {x}");
    }
    assert_eq!(results[5]["formulation"], "F_qw");
    // A downward load lowers the platform below its unloaded home height.
    assert!(
        numbers(&results[5]["pose"]["position_m"])[2]
            < numbers(&results[0]["pose"]["position_m"])[2]
    );
}

#[test]
fn a_malformed_batch_line_is_named() {
    let dir = std::env::temp_dir().join(format!("pcr-cli-badbatch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let batch = dir.join("bad.jsonl");
    std::fs::write(
        &batch,
        "{\"pose\": [0, 0, 42, 0, 0, 0]}\n{\"pos\": [0, 0, 42, 0, 0, 0]}\n",
    )
    .unwrap();
    let out = pcr(&[
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--batch",
        batch.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad.jsonl:2:"));
}

#[test]
fn bench_json_has_the_documented_keys() {
    let out = pcr(&["bench", "--solves", "50", "--json"]);
    assert_success(&out);
    let json = json_of(&out);
    for scenario in [
        "published_ik",
        "published_ik_previous_solution",
        "teleop_step",
    ] {
        let s = &json[scenario];
        assert_eq!(s["solves"], 50, "{json}");
        assert!(s["solves_per_second"].as_f64().unwrap() > 0.0);
        assert!(s["worst_tip_error_m"].as_f64().unwrap() <= 1e-6);
        assert!(s["worst_force_balance_n"].as_f64().unwrap() <= 1e-6);
    }
}

#[test]
fn a_weight_on_the_platform_is_shared_as_positive_actuator_forces() {
    // tau_i = -n_iz(0) (eq. 3.18) is positive when the actuator pushes: a 6 N weight on the
    // symmetric prototype at home puts 1 N on each leg.
    let json = json_of(&pcr(&[
        "solve",
        "--config",
        "config/prototype-406.toml",
        "--q-mm",
        "0,0,0,0,0,0",
        "--wrench",
        "0,0,-6,0,0,0",
        "--json",
    ]));
    for tau in numbers(&json["tau_n"]) {
        assert!((tau - 1.0).abs() < 1e-6, "{json}");
    }
}

#[test]
fn force_controlled_forward_returns_a_lifted_member_of_its_family() {
    // The forces of a loaded F_qw solve, then F_tauw with them: on the sensing robot (no
    // base plate) the free direction is a rigid lift, so the answer is the F_qw state moved
    // up by some d: every q and the platform height change by the same d.
    let wrench = SENSING_WRENCH;
    let loaded = loaded_sensing_robot();
    let tau = numbers(&loaded["tau_n"]);
    let tau_text: Vec<String> = tau.iter().map(|t| format!("{t}")).collect();
    let out = pcr(&[
        "solve",
        "--config",
        "config/sensing-145.toml",
        "--tau-n",
        &tau_text.join(","),
        "--wrench",
        wrench,
        "--json",
    ]);
    assert_success(&out);
    let forced = json_of(&out);
    assert_eq!(forced["formulation"], "F_tauw");
    assert_eq!(forced["converged"], true, "{forced}");
    assert_eq!(numbers(&forced["tau_n"]), tau);
    let lift: Vec<f64> = numbers(&forced["q_m"])
        .iter()
        .zip(numbers(&loaded["q_m"]))
        .map(|(a, b)| a - b)
        .collect();
    let d = lift[0];
    assert!(lift.iter().all(|x| (x - d).abs() < 1e-8), "{lift:?}");
    let (p, p_loaded) = (
        numbers(&forced["pose"]["position_m"]),
        numbers(&loaded["pose"]["position_m"]),
    );
    assert!((p[0] - p_loaded[0]).abs() < 1e-8 && (p[1] - p_loaded[1]).abs() < 1e-8);
    assert!(
        (p[2] - p_loaded[2] - d).abs() < 1e-8,
        "{p:?} vs {p_loaded:?}, d {d}"
    );
}

#[test]
fn a_solution_outside_the_stroke_and_over_the_strain_limit_warns_and_exits_3() {
    // Leg 1 pushed 12 mm on the gripper PCR (stroke +-5 mm): the model converges, but
    // the leg is 7 mm past its stroke and bent to about 3 % (limit 2.5 %).
    let args = [
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--q-mm",
        "12,0,0,0,0,0",
    ];
    let text = pcr(&args);
    assert_eq!(text.status.code(), Some(3), "{text:?}");
    let stdout = String::from_utf8_lossy(&text.stdout);
    assert!(stdout.contains("F_qw converged"), "{stdout}");
    assert!(
        stdout.contains(
            "warning: leg 1: q = 12.000 mm is 7.000 mm outside its stroke [-5.000, 5.000] mm"
        ),
        "{stdout}"
    );
    let strain_warning = stdout
        .lines()
        .find(|l| l.contains("warning: leg 1: strain"))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(
        strain_warning.contains("over the strain limit 2.500 % by"),
        "{strain_warning}"
    );
    assert_eq!(stdout.matches("warning:").count(), 2, "{stdout}");

    let json = pcr(&[&args[..], &["--json"]].concat());
    assert_eq!(json.status.code(), Some(3));
    let json = json_of(&json);
    assert_eq!(json["converged"], true);
    assert_eq!(json["within_stroke"], false);
    assert_eq!(json["within_strain_limit"], false);
    assert_eq!(json["strain_limit"], 0.025);
    assert_eq!(json["warnings"].as_array().unwrap().len(), 2);
    let over = json["max_strain"].as_f64().unwrap() - 0.025;
    assert!(
        strain_warning.contains(&format!("by {:.3} percentage points", over * 100.0)),
        "{strain_warning} vs {over}"
    );
}

#[test]
fn a_solution_within_its_limits_has_no_warnings() {
    let out = pcr(&[
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--q-mm",
        "5,0,0,0,0,0",
        "--json",
    ]);
    assert_success(&out);
    let json = json_of(&out);
    assert_eq!(json["within_stroke"], true);
    assert_eq!(json["within_strain_limit"], true);
    assert_eq!(json["warnings"].as_array().unwrap().len(), 0);
}

#[test]
fn numbers_the_robot_cannot_take_are_bad_input_naming_the_argument() {
    for (flag, value, expected) in [
        (
            "--q-mm",
            "1e9,0,0,0,0,0",
            "--q-mm: leg 1: 1.000e9 mm is outside",
        ),
        (
            "--q-mm",
            "0,0,-42,0,0,0",
            "--q-mm: leg 3: -42 mm is outside",
        ),
        (
            "--q-mm",
            "0,0,0,0,0,NaN",
            "--q-mm: every value must be a finite number",
        ),
        ("--pose", "0,0,1e9,0,0,0", "--pose: the position is"),
        // Huge numbers are shown in scientific notation, not with 300 digits.
        (
            "--q-mm",
            "1e300,0,0,0,0,0",
            "--q-mm: leg 1: 1.000e300 mm is outside",
        ),
        // A rotation vector longer than a full turn (a huge one overflows to NaN).
        (
            "--pose",
            "0,0,42,0,0,1e300",
            "--pose: a rotation vector of 1.000e300 deg is not one of at most 360 deg",
        ),
        (
            "--pose",
            "0,0,42,300,0,300",
            "--pose: a rotation vector of 4.243e2 deg",
        ),
        (
            "--pose",
            "0,0,42,0,inf,0",
            "--pose: every value must be a finite number",
        ),
        (
            "--tau-n",
            "0,0,0,1e9,0,0",
            "--tau-n: leg 4: 1.000e9 N is not below",
        ),
    ] {
        let out = pcr(&["solve", "--config", "config/gripper-pcr.toml", flag, value]);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {out:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(expected), "{stderr}");
    }
    let wrench = pcr(&[
        "solve",
        "--config",
        "config/gripper-pcr.toml",
        "--q-mm",
        "0,0,0,0,0,0",
        "--wrench",
        "0,0,-1e12,0,0,0",
    ]);
    assert_eq!(wrench.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&wrench.stderr).contains("--wrench: |F| = 1.000e12 N"));
}

#[test]
fn a_batch_exits_with_its_worst_line_and_names_a_bad_number_by_line_and_key() {
    let dir = std::env::temp_dir().join(format!("pcr-cli-limits-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |name: &str, lines: &[&str]| {
        let batch = dir.join(name);
        std::fs::write(&batch, lines.join("\n") + "\n").unwrap();
        pcr(&[
            "solve",
            "--config",
            "config/gripper-pcr.toml",
            "--batch",
            batch.to_str().unwrap(),
        ])
    };
    let home = r#"{"q_mm": [0, 0, 0, 0, 0, 0]}"#;
    let outside = r#"{"q_mm": [12, 0, 0, 0, 0, 0]}"#;
    let failing = r#"{"pose": [0, 0, -10, 0, 0, 0]}"#;
    assert_eq!(
        run("outside.jsonl", &[home, outside, home]).status.code(),
        Some(3)
    );
    assert_eq!(
        run("failing.jsonl", &[outside, failing]).status.code(),
        Some(1)
    );
    let bad = run("bad.jsonl", &[home, r#"{"q_mm": [0, 0, 0, 0, 0, 1e9]}"#]);
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(stderr.contains("bad.jsonl:2: q_mm: leg 6:"), "{stderr}");
}

#[test]
fn the_help_documents_the_exit_codes() {
    let out = pcr(&["--help"]);
    assert_success(&out);
    let help = String::from_utf8_lossy(&out.stdout);
    for code in [
        "0 success",
        "1 a failed result",
        "2 bad",
        "3 a solve converged outside",
    ] {
        assert!(help.contains(code), "{code}: {help}");
    }
}
