//! `pcr analyze` and `pcr design-study` as a lab script calls them: JSON, figures, the
//! `--set` overrides and their errors.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{assert_success, pcr, scratch};

use serde_json::Value;

fn last_json_line(out: &std::process::Output) -> Value {
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().expect("a line");
    serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"))
}

fn analyze(extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "analyze",
        "--config",
        "config/prototype-406.toml",
        "--q-mm",
        "0,0,0,0,0,0",
        "--json",
    ];
    args.extend_from_slice(extra);
    pcr(&args)
}

fn force_table(json: &Value) -> Vec<Vec<f64>> {
    json["analysis"]["force_table_n_per_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|row| {
            row.as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        })
        .collect()
}

#[test]
fn analysis_at_nominal_prints_blocks_indices_and_the_force_table() {
    let out = analyze(&[]);
    assert_success(&out);
    let json = last_json_line(&out);
    assert_eq!(json["solve"]["converged"], true);
    assert_eq!(json["solve"]["matrices"]["J"].as_array().unwrap().len(), 6);
    let blocks = json["analysis"]["blocks"].as_array().unwrap();
    let symbols: Vec<_> = blocks
        .iter()
        .map(|b| b["symbol"].as_str().unwrap())
        .collect();
    assert_eq!(symbols, ["J_p", "J_r", "C_f", "W_f"]);
    // J_r's mu in deg/mm is its SI value times (180/pi/1000)^3.
    let j_r = &blocks[1];
    let scale = (1f64.to_degrees() * 1e-3).powi(3);
    let (si, table) = (
        j_r["mu_si"].as_f64().unwrap(),
        j_r["mu_table"].as_f64().unwrap(),
    );
    assert!((table / (si * scale) - 1.0).abs() < 1e-9, "{si} {table}");
    assert_eq!(j_r["units_table"], "deg/mm");
    // Table 4.2 at nominal: x and y symmetric, z far stiffer.
    let t = force_table(&json);
    assert!(
        (t[0][0] - t[1][1]).abs() < 1e-4 * t[0][0] && t[2][2] > 50.0 * t[0][0],
        "{t:?}"
    );
    let capacity = json["analysis"]["force_capacity"]["min_n_per_m"]
        .as_f64()
        .unwrap();
    assert!((capacity - 1e3 * t[0][0]).abs() < 1e-3 * capacity);
}

#[test]
fn a_set_override_changes_the_result_and_is_validated() {
    let base = force_table(&last_json_line(&analyze(&[])));
    // A thicker wire is stiffer: EI grows with d^4.
    let out = analyze(&["--set", "robot.rod.wire_diameter_mm=1.4"]);
    assert_success(&out);
    let thick = force_table(&last_json_line(&out));
    let ratio = thick[0][0] / base[0][0];
    assert!(
        (ratio / (1.4f64 / 1.3).powi(4) - 1.0).abs() < 0.01,
        "{ratio}"
    );
    // The override passes the loader's checks: a negative modulus is refused by key.
    let out = analyze(&["--set", "robot.rod.youngs_modulus_gpa=-207"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("robot.rod.youngs_modulus_gpa"), "{stderr}");
}

#[test]
fn an_unknown_key_or_a_bad_value_exits_2_naming_the_key() {
    for (set, named) in [
        ("robot.geometry.radius_mm=40", "robot.geometry.radius_mm"),
        (
            "robot.rod.wire_diameter_mm=thick",
            "robot.rod.wire_diameter_mm",
        ),
        (
            "robot.rod.wire_diameter_mm=\"1.4\"",
            "robot.rod.wire_diameter_mm",
        ),
    ] {
        let out = analyze(&["--set", set]);
        assert_eq!(out.status.code(), Some(2), "{set}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(named), "{set}: {stderr}");
    }
}

#[test]
fn out_writes_the_ellipsoid_figure() {
    let dir = scratch("analyze-out");
    let out = analyze(&["--out", dir.to_str().unwrap()]);
    assert_success(&out);
    let svg = std::fs::read_to_string(dir.join("ellipsoids.svg")).unwrap();
    assert!(svg.starts_with("<svg"));
    for label in [
        "J_p",
        "J_r",
        "C_f",
        "W_f",
        "[mm/N]",
        "[deg/mm]",
        "scale factor 1",
    ] {
        assert!(svg.contains(label), "{label}");
    }
    let json = last_json_line(&out);
    assert_eq!(json["figures"].as_array().unwrap().len(), 1);
}

/// The seed's Fig. 4.5 poses (docs/analysis.md): nominal, twisting, translating, bending.
const FIG_4_5: &str = "{\"q_mm\":[0,0,0,0,0,0]}\n{\"q_mm\":[0,20,0,20,0,20]}\n\n\
                       {\"q_mm\":[0,0,20,0,0,20]}\n{\"q_mm\":[-20,-20,0,20,20,0]}\n";

#[test]
fn a_batch_of_poses_is_analysed_in_order_and_drawn_side_by_side() {
    let dir = scratch("analyze-batch");
    let poses = dir.join("fig45.jsonl");
    std::fs::write(&poses, FIG_4_5).unwrap();
    let out = pcr(&[
        "analyze",
        "--config",
        "config/prototype-406.toml",
        "--batch",
        poses.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert_success(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 4, "one line per pose, the blank line skipped");
    let mu_c_f = |line: &Value| {
        let blocks = line["analysis"]["blocks"].as_array().unwrap();
        let c_f = blocks.iter().find(|b| b["symbol"] == "C_f").unwrap();
        c_f["mu_si"].as_f64().unwrap()
    };
    // Bent, the robot is far softer (seed Sec. 4.3.1: the compliance ellipsoid grows in x
    // and y), as docs/analysis.md reports for the single poses.
    assert!(mu_c_f(&lines[3]) > 10.0 * mu_c_f(&lines[0]));
    let svg = std::fs::read_to_string(dir.join("ellipsoids.svg")).unwrap();
    for label in [
        "at 4 poses",
        "line 1: J_p",
        "line 2: C_f",
        "line 4: W_f",
        "line 5: W_f",
        "one scale per row",
    ] {
        assert!(svg.contains(label), "{label}");
    }
    assert_eq!(lines[3]["figures"].as_array().unwrap().len(), 1);
}

#[test]
fn a_bad_batch_line_or_an_empty_batch_exits_2_naming_file_and_line() {
    let dir = scratch("analyze-batch-bad");
    let bad = dir.join("bad.jsonl");
    std::fs::write(&bad, "{\"q_mm\":[0,0,0,0,0,0]}\n{\"q_mm\":[1,2]}\n").unwrap();
    let empty = dir.join("empty.jsonl");
    std::fs::write(&empty, "\n").unwrap();
    for (file, needle) in [(&bad, ":2: "), (&empty, "no pose")] {
        let out = pcr(&[
            "analyze",
            "--config",
            "config/prototype-406.toml",
            "--batch",
            file.to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2), "{out:?}");
        let errors = String::from_utf8_lossy(&out.stderr);
        assert!(errors.contains(needle), "{errors}");
    }
    let out = analyze(&["--batch", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "--batch with --q-mm: {out:?}");
}

#[test]
fn the_sensing_bounds_of_each_formulation_follow_the_input_ranges() {
    let bounds = |extra: &[&str]| {
        let mut args = vec!["--config", "config/sensing-145.toml"];
        args.extend_from_slice(extra);
        let out = pcr(&[&["analyze", "--q-mm", "0,0,0,0,0,0", "--json"], &args[..]].concat());
        assert_success(&out);
        last_json_line(&out)["sensing"].as_array().unwrap().clone()
    };
    let default = bounds(&[]);
    let names: Vec<&str> = default
        .iter()
        .map(|b| b["sensing"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["F_qtau", "F_gq", "F_gtau"]);
    // Twice every range: twice every bound (the map is linear).
    let doubled = bounds(&[
        "--tau-range-n",
        "0.2",
        "--q-range-mm",
        "1",
        "--pose-range-mm",
        "0.4",
        "--angle-range-deg",
        &(2.0 * 0.2e-3_f64.to_degrees()).to_string(),
    ]);
    for (a, b) in default.iter().zip(&doubled) {
        let (a, b) = (
            a["max_force_n"].as_f64().unwrap(),
            b["max_force_n"].as_f64().unwrap(),
        );
        assert!((b - 2.0 * a).abs() < 1e-9 * b, "{a} {b}");
    }
    for bad in ["0", "-1", "NaN", "inf"] {
        let flag = format!("--tau-range-n={bad}");
        let out = pcr(&[
            "analyze",
            "--config",
            "config/sensing-145.toml",
            "--q-mm",
            "0,0,0,0,0,0",
            &flag,
        ]);
        assert_eq!(out.status.code(), Some(2), "{bad}: {out:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("--tau-range-n"));
    }
}

#[test]
fn monte_carlo_draws_sample_f_qtau_beside_its_linear_bound() {
    let run = |extra: &[&str]| {
        let base = [
            "analyze",
            "--config",
            "config/sensing-145.toml",
            "--q-mm",
            "0,0,0,0,0,0",
        ];
        pcr(&[&base[..], extra].concat())
    };
    let out = run(&["--json", "--monte-carlo", "400"]);
    assert_success(&out);
    let json = last_json_line(&out);
    let sampled = &json["sensing_sampled"];
    assert_eq!(sampled["samples"], 400);
    assert_eq!(sampled["failed"], 0);
    let linear_fz = json["sensing"][0]["range"][2].as_f64().unwrap();
    let sampled_fz = sampled["range"][2].as_f64().unwrap();
    assert!(
        (sampled_fz / linear_fz - 1.0).abs() < 0.15,
        "{sampled_fz} vs {linear_fz}"
    );
    let text = run(&["--monte-carlo", "20"]);
    assert_success(&text);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("20 draws, 0 not converged"), "{text}");
    let none = last_json_line(&run(&["--json"]));
    assert!(none["sensing_sampled"].is_null());
    let huge = run(&["--monte-carlo", "2000000"]);
    assert_eq!(huge.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&huge.stderr).contains("--monte-carlo 2000000"));
}

#[test]
fn design_study_on_a_small_grid_reports_the_fit_and_plots() {
    let dir = scratch("design-study");
    let out = pcr(&[
        "design-study",
        "--config",
        "config/prototype-406.toml",
        "--offsets",
        "9",
        "--aspects",
        "3",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_success(&out);
    let json = last_json_line(&out);
    assert_eq!(json["points"].as_array().unwrap().len(), 27);
    let r2 = json["fit"]["score"]["r_squared"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&r2), "{r2}");
    assert_eq!(json["seed_r_squared"], 0.966);
    let pi3_at_30 = json["points"][8]["pi3"].as_f64().unwrap();
    assert!((pi3_at_30 * 72.0 - 1.0).abs() < 5e-3, "{pi3_at_30}");
    let svg = std::fs::read_to_string(dir.join("design-study.svg")).unwrap();
    assert!(svg.contains("angular offset theta [deg]") && svg.contains("r/L = 0.0625"));
}

#[test]
fn design_study_refuses_a_robot_that_is_not_a_hexapod() {
    let out = pcr(&[
        "design-study",
        "--config",
        "config/prototype-406.toml",
        "--set",
        "robot.geometry.base_angles_deg=[0,120,240]",
        "--set",
        "robot.geometry.platform_angles_deg=[60,180,300]",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("six-leg"));
}
