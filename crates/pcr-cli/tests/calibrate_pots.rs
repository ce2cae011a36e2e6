//! `pcr calibrate-pots` against the emulated board (the firmware's C++ core on a pty) and
//! the real sketch in simavr, whose plant mounts pots off their nominal span on purpose
//! (`pcr emulate --pot-span`): the counts written are the plant's at its end stops, only
//! while a key is held, and nothing is written unless every actuator was calibrated.

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests

mod common;

use std::time::Duration;

use common::{pcr_with_keys, simavr_built, Emulator, Key};

/// The shipped bench session copied to a scratch directory, and its path.
fn session(name: &str) -> String {
    let dir = common::scratch(name);
    for file in ["gripper-pcr.toml", "gamepad-xbox-analog.toml"] {
        std::fs::copy(common::repo().join("config").join(file), dir.join(file)).unwrap();
    }
    dir.join("gripper-pcr.toml").to_str().unwrap().to_owned()
}

/// The mean count the board reads at a wiper voltage: the plant's ADC floors
/// `mv * 1024 / 5000`, and its noise dithers that to a mean half a count lower.
fn counts_at(mv: f64) -> f64 {
    mv * 1024.0 / 5000.0 - 0.5
}

/// `pcr calibrate-pots` of `config` on `link` with `extra` arguments and `keys`; its exit
/// code, stdout and stderr.
fn calibrate(
    link: &str,
    config: &str,
    extra: &[&str],
    keys: &[Key],
) -> (Option<i32>, String, String) {
    let mut args = vec![
        "calibrate-pots",
        "--config",
        config,
        "--port",
        link,
        "--reset-grace-ms",
        "300",
        "--rods-free",
    ];
    args.extend_from_slice(extra);
    let out = pcr_with_keys(&args, keys);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The `[[board.actuators]]` entry `entry` (1-based) of the session file at `path`, as
/// `(adc_a, um_a, adc_b, um_b)`.
fn points(path: &str, entry: usize) -> (i64, i64, i64, i64) {
    let text = std::fs::read_to_string(path).unwrap();
    let document: toml_edit::DocumentMut = text.parse().unwrap();
    let table = &document["board"]["actuators"][entry - 1];
    let get = |key: &str| table[key].as_integer().unwrap();
    (get("adc_a"), get("um_a"), get("adc_b"), get("um_b"))
}

#[test]
fn offset_pots_are_measured_within_two_counts_and_written_keeping_the_file() {
    let emulator = Emulator::start(&[
        "--config",
        "config/gripper-pcr.toml",
        "--pot-span",
        "1:300:4700",
        "--pot-span",
        "7:450:4550",
    ]);
    let config = session("pots-offset");
    let before = std::fs::read_to_string(&config).unwrap();
    let (code, out, err) = calibrate(
        &emulator.link,
        &config,
        &[
            "--only",
            "leg2,cable2",
            "--duty-percent",
            "60",
            "--write",
            "--json",
        ],
        &[Key::Up(Duration::from_millis(300)), Key::HoldToTheEnd],
    );
    assert_eq!(code, Some(0), "{out}\n{err}");
    let report: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(report["written"], true, "{out}");

    let (adc_a, um_a, adc_b, um_b) = points(&config, 2);
    assert!(
        (adc_a as f64 - counts_at(300.0)).abs() <= 2.0,
        "leg 2 adc_a {adc_a}"
    );
    assert!(
        (adc_b as f64 - counts_at(4700.0)).abs() <= 2.0,
        "leg 2 adc_b {adc_b}"
    );
    assert_eq!((um_a, um_b), (0, 10_000));
    let (adc_a, _, adc_b, um_b) = points(&config, 8);
    assert!(
        (adc_a as f64 - counts_at(450.0)).abs() <= 2.0,
        "cable 2 adc_a {adc_a}"
    );
    assert!(
        (adc_b as f64 - counts_at(4550.0)).abs() <= 2.0,
        "cable 2 adc_b {adc_b}"
    );
    assert_eq!(um_b, 50_000);

    // Only those eight values changed: every comment and every other line is kept.
    let after = std::fs::read_to_string(&config).unwrap();
    let changed: Vec<(&str, &str)> = before
        .lines()
        .zip(after.lines())
        .filter(|(a, b)| a != b)
        .collect();
    assert_eq!(before.lines().count(), after.lines().count());
    assert_eq!(changed.len(), 8, "{changed:?}");
    assert!(changed
        .iter()
        .all(|(_, b)| ["adc_a = ", "um_a = ", "adc_b = ", "um_b = "]
            .iter()
            .any(|k| b.starts_with(k))));
}

#[test]
fn a_pot_reading_end_for_end_is_found_and_nothing_is_written() {
    // Leg 2's pot reads 4.6 V retracted, 0.4 V extended; the session calibrates it rising.
    let emulator = Emulator::start(&[
        "--config",
        "config/gripper-pcr.toml",
        "--pot-span",
        "1:4600:400",
    ]);
    let config = session("pots-backwards");
    let before = std::fs::read_to_string(&config).unwrap();
    let (code, out, err) = calibrate(
        &emulator.link,
        &config,
        &["--only", "leg2", "--duty-percent", "60", "--write"],
        &[Key::Up(Duration::from_millis(300)), Key::HoldToTheEnd],
    );
    assert_eq!(code, Some(1), "{out}\n{err}");
    assert!(
        out.contains("leg 2: its pot's counts fell as the rod was driven out"),
        "{out}"
    );
    assert!(out.contains("nothing written"), "{out}");
    assert_eq!(std::fs::read_to_string(&config).unwrap(), before);
}

#[test]
fn a_release_brakes_a_fresh_press_goes_on_and_the_result_is_the_same() {
    let emulator = Emulator::start(&[
        "--config",
        "config/gripper-pcr.toml",
        "--pot-span",
        "1:300:4700",
    ]);
    let config = session("pots-release");
    let held = Duration::from_millis(1200);
    let up = Duration::from_millis(800);
    let (code, out, err) = calibrate(
        &emulator.link,
        &config,
        &["--only", "leg2", "--duty-percent", "60", "--write"],
        &[
            Key::Up(Duration::from_millis(300)),
            Key::HoldSpace(held),
            Key::Up(up),
            Key::HoldSpace(held),
            Key::Up(up),
            Key::HoldToTheEnd,
        ],
    );
    assert_eq!(code, Some(0), "{out}\n{err}");
    assert_eq!(err.matches("key released: braked").count(), 2, "{err}");
    assert_eq!(err.matches("key held: driving").count(), 3, "{err}");
    let (adc_a, _, adc_b, _) = points(&config, 2);
    assert!(
        (adc_a as f64 - counts_at(300.0)).abs() <= 2.0,
        "adc_a {adc_a}"
    );
    assert!(
        (adc_b as f64 - counts_at(4700.0)).abs() <= 2.0,
        "adc_b {adc_b}"
    );
}

#[test]
fn without_a_held_key_nothing_moves_and_nothing_is_written() {
    let emulator = Emulator::start(&["--config", "config/gripper-pcr.toml"]);
    let config = session("pots-no-key");
    let before = std::fs::read_to_string(&config).unwrap();
    // A single byte is a press that never repeats (not a hold), then the input ends.
    let (code, out, err) = calibrate(
        &emulator.link,
        &config,
        &["--only", "leg2", "--write", "--json"],
        &[
            Key::Up(Duration::from_millis(300)),
            Key::HoldSpace(Duration::from_millis(10)),
            Key::Up(Duration::from_millis(600)),
        ],
    );
    assert_eq!(code, Some(1), "{out}\n{err}");
    assert!(!err.contains("key held: driving"), "{err}");
    let report: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(report["written"], false);
    assert!(report["actuators"][0]["ends"].is_null(), "{out}");
    assert!(
        report["stopped"].as_str().unwrap().contains("end of input"),
        "{out}"
    );
    assert_eq!(std::fs::read_to_string(&config).unwrap(), before);
}

#[test]
fn a_pot_that_hardly_moves_is_named_and_not_calibrated() {
    // A wiper that spans 2.4-2.6 V: 41 counts over the stroke.
    let emulator = Emulator::start(&[
        "--config",
        "config/gripper-pcr.toml",
        "--pot-span",
        "1:2400:2600",
    ]);
    let config = session("pots-short");
    let (code, out, err) = calibrate(
        &emulator.link,
        &config,
        &["--only", "leg2", "--duty-percent", "60"],
        &[Key::Up(Duration::from_millis(300)), Key::HoldToTheEnd],
    );
    assert_eq!(code, Some(1), "{out}\n{err}");
    assert!(out.contains("leg 2: its pot moved only"), "{out}");
}

#[test]
fn a_pot_that_reaches_the_open_wire_margin_is_named_with_the_key() {
    // 20 mV at the retracted end: 4 counts, inside `pot_margin_counts = 10`.
    let emulator = Emulator::start(&[
        "--config",
        "config/gripper-pcr.toml",
        "--pot-span",
        "1:20:4700",
    ]);
    let config = session("pots-margin");
    let (code, out, err) = calibrate(
        &emulator.link,
        &config,
        &["--only", "leg2", "--duty-percent", "60"],
        &[Key::Up(Duration::from_millis(300)), Key::HoldToTheEnd],
    );
    assert_eq!(code, Some(1), "{out}\n{err}");
    assert!(out.contains("leg 2: the board faulted (sensor"), "{out}");
    assert!(out.contains("`pot_margin_counts = 10`"), "{out}");
}

#[test]
fn simavr_the_real_firmware_measures_an_offset_pot() {
    if !simavr_built() {
        return;
    }
    let emulator = Emulator::start(&[
        "--config",
        "config/gripper-pcr.toml",
        "--simavr",
        "--pot-span",
        "2:250:4750",
    ]);
    let config = session("pots-simavr");
    // The sketch takes a few seconds to boot and be configured in simavr: a key held from
    // before the prompt does not drive, so the press comes after.
    let (code, out, err) = calibrate(
        &emulator.link,
        &config,
        &["--only", "leg3", "--duty-percent", "60", "--write"],
        &[Key::Up(Duration::from_secs(4)), Key::HoldToTheEnd],
    );
    assert_eq!(code, Some(0), "{out}\n{err}");
    let (adc_a, _, adc_b, _) = points(&config, 3);
    assert!(
        (adc_a as f64 - counts_at(250.0)).abs() <= 2.0,
        "adc_a {adc_a}"
    );
    assert!(
        (adc_b as f64 - counts_at(4750.0)).abs() <= 2.0,
        "adc_b {adc_b}"
    );
}

#[test]
fn bad_usage_exits_2_before_the_port_is_opened() {
    let config = session("pots-usage");
    for args in [
        vec![
            "calibrate-pots",
            "--config",
            config.as_str(),
            "--port",
            "/dev/null",
        ],
        vec![
            "calibrate-pots",
            "--config",
            config.as_str(),
            "--port",
            "/dev/null",
            "--rods-free",
            "--duty-percent",
            "90",
        ],
        vec![
            "calibrate-pots",
            "--config",
            config.as_str(),
            "--port",
            "/dev/null",
            "--rods-free",
            "--only",
            "leg7",
        ],
        vec![
            "calibrate-pots",
            "--config",
            config.as_str(),
            "--port",
            "/dev/null",
            "--rods-free",
            "--duty-percent",
            "NaN",
        ],
    ] {
        let out = common::pcr(&args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let out = common::pcr(&[
        "calibrate-pots",
        "--config",
        config.as_str(),
        "--port",
        "/dev/null",
    ]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("--rods-free"));
}
