//! The passive stiffness mode end to end (docs/force-sensing.md): `pcrd --emulate` with
//! the emulated board's load cells (the model's forces with the seed's noise and
//! repeatability), `[teleop.stiffness] compliance_scale = 3` switched on at start-up; the
//! operator holds the deadman while the gripper is pulled along +z (2.94 N), then
//! lets go. The platform, solved forward from the commanded legs under the load, moves
//! towards `C_d F`: about three times as far as the robot alone under the same load.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use std::process::Command;

use nalgebra::{Isometry3, Vector3, Vector6};
use pcr_model::scenario::benchmark_options;
use pcr_model::{Formulation, Robot, Solver};
use pcr_record::messages::{ForceMsg, GateDecision, GateMsg, SetpointsMsg};

/// The pull along +z, N (a 300 g mass's weight, seed Table 5.1; along +z the tubes are
/// in tension: 2.94 N pushing them, grown by the estimate's bound as the gate assumes,
/// takes the model to its elastic limit).
const WEIGHT_N: f64 = 2.94;
/// The mode's offset limit, mm, and rate, mm/s.
const MAX_OFFSET_MM: f64 = 1.0;
const MAX_RATE_MM_S: f64 = 0.5;

/// Where the platform stands with legs `q_m` under the tip wrench `w` (base frame).
fn platform(robot: &Robot, q_m: &[f64; 6], w: &Vector6<f64>) -> Vector3<f64> {
    let mut solver = Solver::new(robot.clone(), Formulation::ForwardQW, benchmark_options());
    let z = robot.params().nominal_length_m;
    let mut state = robot.straight_guess(Isometry3::translation(0.0, 0.0, z), q_m);
    state.wrench = *w;
    match solver.solve(&mut state) {
        Ok(stats) if stats.residual_norm <= 1.0 => state.pose.translation.vector,
        _ => {
            let (solved, _) = solver.solve_cold(&state).unwrap();
            solved.pose.translation.vector
        }
    }
}

fn seconds(t_ns: u64) -> f64 {
    t_ns as f64 * 1e-9
}

#[test]
fn with_three_times_the_compliance_a_weight_moves_the_platform_three_times_as_far() {
    let sections = format!(
        "\n[teleop.sensing]\nsource = \"board\"\n\n[teleop.stiffness]\ncompliance_scale = 3.0\n\
         max_offset_mm = {MAX_OFFSET_MM}\nmax_offset_rate_mm_s = {MAX_RATE_MM_S}\nstart_on = true\n"
    );
    let (dir, config, text) =
        common::gripper_session("stiffness", "gripper-stiffness.toml", &sections);
    std::fs::write(&config, &text).unwrap();
    // The zero is taken in the first rest (1 s); the operator engages at 3.5 s, the
    // pull starts at 4 s, the deadman is released at 12 s.
    let script = dir.join("weight.toml");
    std::fs::write(
        &script,
        format!(
            "end_s = 15.0\n[[step]]\nat_s = 0.0\ndeadman = false\n\
             [[step]]\nat_s = 3.5\ndeadman = true\n\
             [[step]]\nat_s = 4.0\ndeadman = true\ntip_wrench_n = [0.0, 0.0, {WEIGHT_N}, 0.0, 0.0, 0.0]\n\
             [[step]]\nat_s = 12.0\ndeadman = false\n"
        ),
    )
    .unwrap();
    let recording = dir.join("stiffness.mcap");
    let out = common::run_emulated(&config, &script, &recording);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("stiffness mode on"), "{log}");

    let gates: Vec<GateMsg> = pcr_record::read_messages(&recording).unwrap();
    let on = gates
        .iter()
        .find_map(|g| match g.decision {
            GateDecision::StiffnessOn { alpha, loop_radius } => Some((alpha, loop_radius)),
            _ => None,
        })
        .unwrap();
    assert!(on.1 < 0.95, "{on:?}");
    let forces: Vec<ForceMsg> = pcr_record::read_messages(&recording).unwrap();
    let on_ticks: Vec<_> = forces
        .iter()
        .filter_map(|f| Some((seconds(f.stamp.t_ns), f.stiffness.clone()?)))
        .filter(|(_, s)| s.mode == "on")
        .collect();
    assert!(!on_ticks.is_empty());
    let q_d = on_ticks[0].1.q_d_m.unwrap();
    let script_start_s = {
        let first_engaged = gates
            .iter()
            .find(|g| matches!(g.decision, GateDecision::StiffnessStep { .. }))
            .map(|g| seconds(g.stamp.t_ns));
        first_engaged.unwrap() - 3.5
    };
    let at = |s: f64| script_start_s + s;
    // The offsets stay within their limit.
    for (_, s) in &on_ticks {
        let offsets = s.offsets_m.unwrap();
        assert!(
            offsets
                .iter()
                .all(|o| o.abs() <= MAX_OFFSET_MM * 1e-3 + 1e-12),
            "{offsets:?}"
        );
    }
    // The setpoints move no faster than the rate, and not at all once the deadman is up.
    let setpoints: Vec<SetpointsMsg> = pcr_record::read_messages(&recording).unwrap();
    let step_m = MAX_RATE_MM_S * 1e-3 / 25.0;
    for pair in setpoints.windows(2) {
        let moved = (0..6)
            .map(|i| (pair[1].legs_m[i] - pair[0].legs_m[i]).abs())
            .fold(0.0, f64::max);
        assert!(moved <= step_m + 1e-12, "{moved} at {}", pair[1].stamp.t_ns);
    }
    let released: Vec<_> = setpoints
        .iter()
        .filter(|s| seconds(s.stamp.t_ns) > at(12.2))
        .collect();
    assert!(released.len() > 40, "{}", released.len());
    assert!(released.iter().all(|s| s.legs_m == released[0].legs_m));

    // Where the platform went: the legs of the last ticks before the release, under the
    // weight, against the unloaded platform at q_d.
    let settled: Vec<_> = setpoints
        .iter()
        .filter(|s| (at(10.0)..at(12.0)).contains(&seconds(s.stamp.t_ns)))
        .collect();
    assert!(settled.len() > 40);
    let mean_legs: [f64; 6] = std::array::from_fn(|i| {
        settled.iter().map(|s| s.legs_m[i]).sum::<f64>() / settled.len() as f64
    });
    let params = pcr_config::load(&config).unwrap().robot.params;
    let robot = Robot::new(params).unwrap();
    let weight = Vector6::new(0.0, 0.0, WEIGHT_N, 0.0, 0.0, 0.0);
    let unloaded = platform(&robot, &q_d, &Vector6::zeros());
    let passive = platform(&robot, &q_d, &weight) - unloaded;
    let compliant = platform(&robot, &mean_legs, &weight) - unloaded;
    let ratio = compliant.z / passive.z;
    // At rest (engaged, unloaded) the loop moves the legs on the cells' noise alone: up to
    // 1-2.2 um in the runs made, asserted below 4 um (a quarter of the mode's effect). A leg moves the platform about 1:1 along z
    // when all move together (J's z row is 0.167 per leg), so over the 2 s averaged
    // (some ten independent samples behind the 2 Hz filter) the noise is well under 1 um
    // of the 16.5 um with the mode: the ratio is 3 to within 0.3 (10 %).
    let rest_um = on_ticks
        .iter()
        .filter(|(t, _)| (at(3.5)..at(4.0)).contains(t))
        .map(|(_, s)| {
            s.offsets_m
                .unwrap()
                .iter()
                .fold(0.0, |a: f64, o| a.max(o.abs()))
        })
        .fold(0.0, f64::max)
        * 1e6;
    eprintln!(
        "passive {:.4} mm, with the mode {:.4} mm along z, ratio {ratio:.3}; alpha {:.2}, \
         loop radius {:.3}; unloaded offsets up to {rest_um:.2} um",
        passive.z * 1e3,
        compliant.z * 1e3,
        on.0,
        on.1
    );
    assert!(rest_um < 4.0, "{rest_um} um");
    assert!(passive.z > 0.0, "the pull lifts the platform: {passive:?}");
    assert!(
        (ratio - 3.0).abs() < 0.3,
        "ratio {ratio}: {passive:?} {compliant:?}"
    );
    // Sideways there is no pull, but the desired compliance there is 3 C_xx = 1.6 mm/N:
    // the estimate's few mN of sideways noise alone move the platform a few um (3.9 um
    // in one run).
    assert!(compliant.xy().norm() < 10e-6, "{compliant:?}");
}

#[test]
fn a_gain_whose_loop_would_not_settle_is_a_configuration_error_naming_its_key() {
    let (_, config, text) = common::gripper_session(
        "stiffness-check",
        "slow.toml",
        "\n[teleop.sensing]\nsource = \"board\"\n\n[teleop.stiffness]\n\
         compliance_scale = 3.0\ndamping = 0.02\n",
    );
    let out = Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args(["--config".as_ref(), config.as_os_str()])
        .arg("--check-config")
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{log}");
    let line = text.lines().position(|l| l == "damping = 0.02").unwrap() + 1;
    assert!(
        log.contains(&format!(
            "slow.toml:{line}:11: key `teleop.stiffness.damping`"
        )),
        "{log}"
    );
    assert!(log.contains("would not settle"), "{log}");
}
