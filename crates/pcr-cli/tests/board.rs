//! `pcr board probe` against the emulated board (the firmware's own logic behind a pty),
//! against a pty with nothing behind it, and against ports that can never be a board.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{pcr, simavr_built, Emulator};

fn probe_json(link: &str) -> serde_json::Value {
    let out = pcr(&[
        "board",
        "probe",
        "--port",
        link,
        "--reset-grace-ms",
        "300",
        "--json",
    ]);
    common::assert_success(&out);
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn a_probe_reads_the_boot_of_a_board_reset_by_the_port_and_a_second_of_still_telemetry() {
    let emulator = Emulator::start(&["--config", "config/gripper-pcr.toml"]);
    let report = probe_json(&emulator.link);
    assert_eq!(report["actuator_count"], 10, "{report}");
    // Opening the port resets the emulated board, as the Mega's DTR line does.
    let reset = report["reset_cause"].as_str().unwrap();
    assert!(reset.starts_with("external"), "{report}");
    let configuration = report["configuration"].as_str().unwrap();
    assert!(configuration.contains("defaults"), "{report}");
    let t = &report["telemetry"];
    // The idle board streams TELEMETRY every 100 ms by default: about ten in a second.
    let frames = t["frames"].as_u64().unwrap();
    assert!((5..=15).contains(&frames), "{report}");
    assert_eq!(t["faults"], "none", "{report}");
    assert!(t["state"].as_str().unwrap().starts_with("idle"), "{report}");
    let actuators = t["actuators"].as_array().unwrap();
    assert_eq!(actuators.len(), 10, "{report}");
    for a in actuators {
        // Braked: nothing driven; a still rod's pot noise is a few counts at most.
        assert_eq!(a["max_output"], 0, "{report}");
        let spread = a["spread_um"].as_f64().unwrap();
        assert!((0.0..500.0).contains(&spread), "{report}");
        assert!(a["position_mm"].as_f64().unwrap().is_finite(), "{report}");
    }
    assert!(t["forces_n"].as_array().unwrap().is_empty(), "{report}");
}

#[test]
fn the_words_name_the_firmware_the_reset_and_every_actuator() {
    let emulator = Emulator::start(&["--config", "config/gripper-pcr.toml"]);
    let out = pcr(&[
        "board",
        "probe",
        "--port",
        &emulator.link,
        "--reset-grace-ms",
        "300",
        "--seconds",
        "0.5",
    ]);
    common::assert_success(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "firmware ",
        "last reset     external",
        "built-in defaults",
        "faults         none",
        "leg 1",
        "leg 6",
        "cable 4",
        "load cells     none reported",
    ] {
        assert!(text.contains(needle), "{needle:?} missing:\n{text}");
    }
}

#[test]
fn simavr_a_probe_reads_the_real_firmware_on_the_simulated_mega() {
    if !simavr_built() {
        return;
    }
    let emulator = Emulator::start(&["--config", "config/gripper-pcr.toml", "--simavr"]);
    let report = probe_json(&emulator.link);
    assert_eq!(report["actuator_count"], 10, "{report}");
    let t = &report["telemetry"];
    assert!(t["frames"].as_u64().unwrap() >= 5, "{report}");
    assert_eq!(t["faults"], "none", "{report}");
    // The real sketch's PI tick takes real (simulated) time on the AVR.
    assert!(t["loop_us_max"].as_u64().unwrap() > 0, "{report}");
    assert_eq!(t["actuators"].as_array().unwrap().len(), 10, "{report}");
}

#[test]
fn load_cells_are_reported_in_newtons() {
    // A 3 N weight on the symmetric gripper PCR at home: 0.5 N on each leg's load cell.
    let emulator = Emulator::start(&[
        "--config",
        "config/gripper-pcr.toml",
        "--tip-wrench",
        "0,0,-3,0,0,0",
    ]);
    let report = probe_json(&emulator.link);
    let forces = report["telemetry"]["forces_n"].as_array().unwrap();
    assert!(forces.len() >= 6, "{report}");
    for f in &forces[..6] {
        assert!((f.as_f64().unwrap() - 0.5).abs() < 0.01, "{report}");
    }
}

#[test]
fn a_pty_with_no_board_behind_it_exits_1_naming_the_port() {
    let pair = nix::pty::openpty(None, None).unwrap();
    let path = nix::unistd::ttyname(&pair.slave).unwrap();
    let path = path.to_str().unwrap();
    let out = pcr(&["board", "probe", "--port", path, "--reset-grace-ms", "0"]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let errors = String::from_utf8_lossy(&out.stderr);
    assert!(
        errors.contains(path) && errors.contains("READY"),
        "{errors}"
    );
    assert!(out.stdout.is_empty(), "{out:?}");
    drop(pair);
}

#[test]
fn ports_that_can_never_be_a_board_and_bad_windows_exit_2() {
    for (port, seconds) in [
        ("/dev/null", "1"),
        ("/nonexistent/ttyACM0", "1"),
        ("/dev/null", "0"),
        ("/dev/null", "NaN"),
        ("/dev/null", "1e9"),
    ] {
        let out = pcr(&["board", "probe", "--port", port, "--seconds", seconds]);
        assert_eq!(out.status.code(), Some(2), "{port} {seconds}: {out:?}");
        assert!(!out.stderr.is_empty(), "{out:?}");
    }
}
