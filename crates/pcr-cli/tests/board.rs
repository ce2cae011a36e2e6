//! `pcr board probe` and `pcr board check-wiring` against the emulated board (the
//! firmware's own logic behind a pty; the check with session files wired wrongly on
//! purpose), against a pty with nothing behind it, and against ports that can never be a
//! board.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{configure_load_cells, pcr, simavr_built, Emulator};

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
        "--load-cell-noise-n",
        "0",
        "--load-cell-repeatability-n",
        "0",
    ]);
    // The probe configures nothing, and opening the port resets the board: the cells are
    // the ones an earlier host saved in its EEPROM.
    let settings = pcr_link::LinkSettings {
        reset_grace: std::time::Duration::from_millis(300),
        ..pcr_link::LinkSettings::default()
    };
    let (mut link, _) = pcr_link::BoardLink::open(&emulator.link, &settings).expect("READY");
    configure_load_cells(&mut link);
    let save = pcr_link::Message::SaveConfig;
    link.command(&save, std::time::Duration::from_secs(5))
        .expect("SAVE_CONFIG ACKed");
    drop(link);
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
    // A huge number is echoed readably, not with 300 digits.
    let out = pcr(&[
        "board",
        "probe",
        "--port",
        "/dev/null",
        "--seconds",
        "1e300",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--seconds 1.000e300 is outside"),
        "{stderr}"
    );
}

/// The shipped bench session copied to a scratch directory with `[[board.actuators]]`
/// entries (1-based) edited `(entry, from, to)`: a wiring mistake on purpose.
fn miswired(name: &str, edits: &[(usize, &str, &str)]) -> String {
    let dir = common::scratch(name);
    for file in ["gripper-pcr.toml", "gamepad-xbox-analog.toml"] {
        std::fs::copy(common::repo().join("config").join(file), dir.join(file)).unwrap();
    }
    let path = dir.join("gripper-pcr.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut entries: Vec<String> = text
        .split("[[board.actuators]]")
        .map(str::to_owned)
        .collect();
    for &(entry, from, to) in edits {
        assert!(entries[entry].contains(from), "entry {entry} has {from:?}");
        entries[entry] = entries[entry].replacen(from, to, 1);
    }
    std::fs::write(&path, entries.join("[[board.actuators]]")).unwrap();
    path.to_str().unwrap().to_owned()
}

/// `pcr board check-wiring` of `config` against a fresh emulated board, with `enters`
/// presses of Enter; its exit code and stdout.
fn check_wiring(config: &str, only: &str, enters: usize) -> (Option<i32>, String) {
    check_wiring_on(
        &["--config", "config/gripper-pcr.toml"],
        config,
        only,
        enters,
    )
}

/// [`check_wiring`] against `pcr emulate EMULATOR_ARGS`.
fn check_wiring_on(
    emulator_args: &[&str],
    config: &str,
    only: &str,
    enters: usize,
) -> (Option<i32>, String) {
    let emulator = Emulator::start(emulator_args);
    let out = common::pcr_with_input(
        &[
            "board",
            "check-wiring",
            "--config",
            config,
            "--port",
            &emulator.link,
            "--reset-grace-ms",
            "300",
            "--only",
            only,
        ],
        &"\n".repeat(enters),
    );
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    (out.status.code(), text)
}

#[test]
fn a_correctly_wired_board_passes_legs_and_a_cable_pair() {
    let (code, text) = check_wiring("config/gripper-pcr.toml", "leg1,leg6,cable3", 3);
    assert_eq!(code, Some(0), "{text}");
    for needle in [
        "leg 1: stepped",
        "leg 6: stepped",
        "cable 3: stepped",
        "cable 4: stepped",
    ] {
        let line = text
            .lines()
            .find(|l| l.starts_with(needle))
            .unwrap_or_default();
        assert!(line.ends_with(": correct"), "{needle:?}:\n{text}");
    }
    assert!(
        text.contains("every actuator checked is wired as configured"),
        "{text}"
    );
}

#[test]
fn swapped_motors_are_found_on_both_legs_with_the_keys_to_exchange() {
    let config = miswired(
        "wiring-swapped",
        &[(2, "motor = 1", "motor = 2"), (3, "motor = 2", "motor = 1")],
    );
    let (code, text) = check_wiring(&config, "leg2,leg3,leg4", 3);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("leg 2: stepped -0.30 mm: its own pot stayed still, leg 3's moved"),
        "{text}"
    );
    assert!(
        text.contains("leg 3's rod moved, exchange `motor` (2 and 1)"),
        "{text}"
    );
    assert!(
        text.contains("between [[board.actuators]] entries 3 and 2"),
        "{text}"
    );
    assert!(text.contains("leg 4: stepped -0.30 mm, moved"), "{text}");
    assert!(text.contains("wiring: NOT as configured"), "{text}");
}

#[test]
fn simavr_swapped_motors_are_found_by_the_real_firmware() {
    if !simavr_built() {
        return;
    }
    let config = miswired(
        "wiring-swapped-simavr",
        &[(2, "motor = 1", "motor = 2"), (3, "motor = 2", "motor = 1")],
    );
    let simavr = ["--config", "config/gripper-pcr.toml", "--simavr"];
    let (code, text) = check_wiring_on(&simavr, &config, "leg1,leg2", 2);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("leg 1: stepped -0.30 mm, moved"), "{text}");
    assert!(
        text.contains("its own pot stayed still, leg 3's moved"),
        "{text}"
    );
}

#[test]
fn a_reversed_motor_is_found_and_left_where_the_board_stopped_it() {
    let config = miswired(
        "wiring-reversed",
        &[(1, "motor = 0\n", "motor = 0\nreverse_motor = true\n")],
    );
    let (code, text) = check_wiring(&config, "leg1", 1);
    assert_eq!(code, Some(1), "{text}");
    let line = text.lines().next().unwrap_or_default();
    assert!(line.contains("the wrong way"), "{text}");
    assert!(
        line.contains("`reverse_motor = false` in [[board.actuators]] entry 1"),
        "{text}"
    );
    assert!(text.contains("leg 1: left where it stopped"), "{text}");
}

#[test]
fn a_plant_wired_wrong_is_found_against_the_right_config() {
    // The mistakes in the hardware this time, the config as shipped: the emulated plant
    // has legs 2 and 3's motors on each other's terminals and leg 5's leads crossed.
    let emulator = [
        "--config",
        "config/gripper-pcr.toml",
        "--swap-motors",
        "1,2",
        "--reverse-motor",
        "4",
    ];
    let (code, text) = check_wiring_on(&emulator, "config/gripper-pcr.toml", "leg1,leg2,leg5", 3);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("leg 1: stepped -0.30 mm, moved"), "{text}");
    assert!(
        text.contains("leg 2: stepped -0.30 mm: its own pot stayed still, leg 3's moved"),
        "{text}"
    );
    assert!(
        text.contains("between [[board.actuators]] entries 2 and 3"),
        "{text}"
    );
    let leg5 = text
        .lines()
        .find(|l| l.starts_with("leg 5"))
        .unwrap_or_default();
    assert!(leg5.contains("the wrong way"), "{text}");
    assert!(
        leg5.contains("`reverse_motor = true` in [[board.actuators]] entry 5"),
        "{text}"
    );
}

#[test]
fn simavr_a_plant_with_swapped_and_reversed_motors_is_found_by_the_real_firmware() {
    if !simavr_built() {
        return;
    }
    let simavr = [
        "--config",
        "config/gripper-pcr.toml",
        "--simavr",
        "--swap-motors",
        "1,2",
        "--reverse-motor",
        "4",
    ];
    let (code, text) = check_wiring_on(&simavr, "config/gripper-pcr.toml", "leg2,leg5", 2);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("leg 2: stepped -0.30 mm: its own pot stayed still, leg 3's moved"),
        "{text}"
    );
    assert!(
        text.contains("`reverse_motor = true` in [[board.actuators]] entry 5"),
        "{text}"
    );
}

#[test]
fn a_plant_miswiring_that_names_no_actuator_or_one_twice_is_refused() {
    for flags in [
        ["--swap-motors", "1,1"],
        ["--swap-motors", "1,99"],
        ["--swap-motors", "1"],
        ["--reverse-motor", "10"],
    ] {
        let out = pcr(&[
            "emulate",
            "--config",
            "config/gripper-pcr.toml",
            flags[0],
            flags[1],
        ]);
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {out:?}");
        assert!(!out.stderr.is_empty(), "{flags:?}");
    }
}

#[test]
fn a_pot_on_an_empty_channel_stops_the_check_before_anything_moves() {
    let config = miswired(
        "wiring-dead-pot",
        &[(4, "adc_channel = 3", "adc_channel = 12")],
    );
    let (code, text) = check_wiring(&config, "leg1", 1);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("fault before anything moved: sensor (open pot wire) on leg 4"),
        "{text}"
    );
    assert!(!text.contains("stepped"), "{text}");
}

#[test]
fn without_an_enter_nothing_is_stepped() {
    let (code, text) = check_wiring("config/gripper-pcr.toml", "leg1,leg2", 1);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("leg 1: stepped"), "{text}");
    assert!(
        text.contains("stopped before leg 2: end of input"),
        "{text}"
    );
    assert!(!text.contains("leg 2: stepped"), "{text}");
}

#[test]
fn bad_steps_and_names_exit_2_before_the_port_is_opened() {
    for args in [
        ["--step-mm", "5", "--only", "leg1"],
        ["--step-mm", "NaN", "--only", "leg1"],
        ["--step-mm", "0.3", "--only", "leg7"],
    ] {
        let mut all = vec![
            "board",
            "check-wiring",
            "--config",
            "config/gripper-pcr.toml",
            "--port",
            "/nonexistent/tty",
        ];
        all.extend(args);
        let out = pcr(&all);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {out:?}");
        assert!(!out.stderr.is_empty(), "{out:?}");
    }
}
