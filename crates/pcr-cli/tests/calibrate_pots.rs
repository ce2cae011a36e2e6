//! `pcr calibrate pots` against the emulated board (the firmware's C++ core on a pty) and
//! the real sketch in simavr, whose plant mounts pots off their nominal span on purpose
//! (`pcr emulate --pot-span`): the counts written are the plant's at its end stops, only
//! while a key is held, and nothing is written unless every actuator was calibrated.

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests

mod common;

use std::time::Duration;

use common::{pcr_with_keys, simavr_built, Emulator, Key};

fn ms(t: u64) -> Duration {
    Duration::from_millis(t)
}

/// A key held from shortly after the start until `pcr` exits.
const HELD: [Key; 2] = [Key::Up(Duration::from_millis(300)), Key::HoldToTheEnd];

/// The shipped bench session copied to a scratch directory, and its path.
fn session(name: &str) -> String {
    let dir = common::scratch(name);
    for file in ["gripper-pcr.toml", "gamepad-xbox-analog.toml"] {
        std::fs::copy(common::repo().join("config").join(file), dir.join(file)).unwrap();
    }
    dir.join("gripper-pcr.toml").to_str().unwrap().to_owned()
}

/// What one run printed.
struct Run {
    code: Option<i32>,
    out: String,
    err: String,
    /// The session file it ran on.
    config: String,
    /// That file's text before the run.
    before: String,
}

impl Run {
    /// The file's text now.
    fn after(&self) -> String {
        std::fs::read_to_string(&self.config).unwrap()
    }
}

/// `pcr calibrate pots --duty-percent 60 ARGS` on a copy of the session (`name`), with
/// `pcr emulate --config ... EMULATOR` as the board and `keys` on stdin.
fn calibrate(name: &str, emulator: &[&str], args: &[&str], keys: &[Key]) -> Run {
    let emulator_args = [&["--config", "config/gripper-pcr.toml"], emulator].concat();
    let emulator = Emulator::start(&emulator_args);
    let config = session(name);
    let before = std::fs::read_to_string(&config).unwrap();
    let mut all = vec![
        "calibrate",
        "pots",
        "--config",
        &config,
        "--port",
        &emulator.link,
        "--reset-grace-ms",
        "300",
        "--rods-free",
        "--duty-percent",
        "60",
    ];
    all.extend_from_slice(args);
    let out = pcr_with_keys(&all, keys);
    Run {
        code: out.status.code(),
        out: String::from_utf8_lossy(&out.stdout).into_owned(),
        err: String::from_utf8_lossy(&out.stderr).into_owned(),
        config,
        before,
    }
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

/// Entry `entry`'s counts are within 2 of the plant's mean reading at wiper voltages
/// `low_mv` (retracted) and `high_mv` (extended): the plant's ADC floors
/// `mv * 1024 / 5000`, and its noise dithers that to a mean half a count lower.
fn assert_counts(path: &str, entry: usize, low_mv: f64, high_mv: f64) {
    let counts_at = |mv: f64| mv * 1024.0 / 5000.0 - 0.5;
    let (adc_a, _, adc_b, _) = points(path, entry);
    let near = |adc: i64, mv: f64| (adc as f64 - counts_at(mv)).abs() <= 2.0;
    assert!(
        near(adc_a, low_mv) && near(adc_b, high_mv),
        "entry {entry}: {adc_a}, {adc_b}"
    );
}

#[test]
fn offset_pots_are_measured_within_two_counts_and_written_keeping_the_file() {
    let run = calibrate(
        "pots-offset",
        &["--pot-span", "1:300:4700", "--pot-span", "7:450:4550"],
        &["--only", "leg2,cable2", "--write", "--json"],
        &HELD,
    );
    assert_eq!(run.code, Some(0), "{}\n{}", run.out, run.err);
    let report: serde_json::Value = serde_json::from_str(run.out.lines().last().unwrap()).unwrap();
    assert_eq!(report["written"], true, "{}", run.out);
    assert_counts(&run.config, 2, 300.0, 4700.0);
    assert_counts(&run.config, 8, 450.0, 4550.0);
    let strokes = |entry| {
        let (_, um_a, _, um_b) = points(&run.config, entry);
        (um_a, um_b)
    };
    assert_eq!((strokes(2), strokes(8)), ((0, 10_000), (0, 50_000)));
    // Only those eight values changed: every comment and every other line is kept.
    let after = run.after();
    let changed: Vec<(&str, &str)> = run
        .before
        .lines()
        .zip(after.lines())
        .filter(|(a, b)| a != b)
        .collect();
    assert_eq!(run.before.lines().count(), after.lines().count());
    assert_eq!(changed.len(), 8, "{changed:?}");
    let keys = ["adc_a = ", "um_a = ", "adc_b = ", "um_b = "];
    assert!(changed
        .iter()
        .all(|(_, b)| keys.iter().any(|k| b.starts_with(k))));
}

#[test]
fn a_release_brakes_a_fresh_press_goes_on_and_the_result_is_the_same() {
    let held = Key::HoldSpace(ms(1200));
    let up = Key::Up(ms(800));
    let keys = [Key::Up(ms(300)), held, up, held, up, Key::HoldToTheEnd];
    let run = calibrate(
        "pots-release",
        &["--pot-span", "1:300:4700"],
        &["--only", "leg2", "--write"],
        &keys,
    );
    assert_eq!(run.code, Some(0), "{}\n{}", run.out, run.err);
    assert_eq!(
        run.err.matches("key released: braked").count(),
        2,
        "{}",
        run.err
    );
    assert_eq!(
        run.err.matches("key held: driving").count(),
        3,
        "{}",
        run.err
    );
    assert_counts(&run.config, 2, 300.0, 4700.0);
}

#[test]
fn without_a_held_key_nothing_moves_and_nothing_is_written() {
    // A single byte is a press that never repeats (not a hold), then the input ends.
    let keys = [Key::Up(ms(300)), Key::Type(" "), Key::Up(ms(600))];
    let run = calibrate(
        "pots-no-key",
        &[],
        &["--only", "leg2", "--write", "--json"],
        &keys,
    );
    assert_eq!(run.code, Some(1), "{}\n{}", run.out, run.err);
    assert!(!run.err.contains("key held: driving"), "{}", run.err);
    let report: serde_json::Value = serde_json::from_str(run.out.lines().last().unwrap()).unwrap();
    assert_eq!(report["written"], false);
    assert!(report["actuators"][0]["ends"].is_null(), "{}", run.out);
    assert!(
        report["stopped"].as_str().unwrap().contains("end of input"),
        "{}",
        run.out
    );
    assert_eq!(run.after(), run.before);
}

/// Each pot leg 2 cannot be calibrated with: its span, and what the tool says.
#[test]
fn pots_that_cannot_be_calibrated_are_named_and_nothing_is_written() {
    let cases = [
        // 4.6 V retracted, 0.4 V extended; the session calibrates it rising.
        (
            "1:4600:400",
            "leg 2: its pot's counts fell as the rod was driven out",
        ),
        // A wiper spanning 2.4-2.6 V: 41 counts over the stroke.
        ("1:2400:2600", "leg 2: its pot moved only"),
        // 20 mV at the retracted end: 4 counts, inside `pot_margin_counts = 10`.
        ("1:20:4700", "leg 2: the board faulted (sensor"),
    ];
    for (k, (span, words)) in cases.into_iter().enumerate() {
        let run = calibrate(
            &format!("pots-bad-{k}"),
            &["--pot-span", span],
            &["--only", "leg2", "--write"],
            &HELD,
        );
        assert_eq!(run.code, Some(1), "{span}: {}\n{}", run.out, run.err);
        assert!(run.out.contains(words), "{span}: {}", run.out);
        assert!(run.out.contains("nothing written"), "{span}: {}", run.out);
        assert_eq!(run.after(), run.before, "{span}");
    }
}

#[test]
fn simavr_the_real_firmware_measures_an_offset_pot() {
    if !simavr_built() {
        return;
    }
    // The sketch takes a few seconds to boot and be configured in simavr: a key held from
    // before the prompt does not drive, so the press comes after.
    let keys = [Key::Up(ms(4000)), Key::HoldToTheEnd];
    let run = calibrate(
        "pots-simavr",
        &["--simavr", "--pot-span", "2:250:4750"],
        &["--only", "leg3", "--write"],
        &keys,
    );
    assert_eq!(run.code, Some(0), "{}\n{}", run.out, run.err);
    assert_counts(&run.config, 3, 250.0, 4750.0);
}

#[test]
fn bad_usage_exits_2_before_the_port_is_opened() {
    let config = session("pots-usage");
    let base = [
        "calibrate",
        "pots",
        "--config",
        config.as_str(),
        "--port",
        "/dev/null",
    ];
    for extra in [
        &[][..],
        &["--rods-free", "--duty-percent", "90"],
        &["--rods-free", "--only", "leg7"],
        &["--rods-free", "--duty-percent", "NaN"],
    ] {
        let out = common::pcr(&[&base[..], extra].concat());
        assert_eq!(
            out.status.code(),
            Some(2),
            "{extra:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let out = common::pcr(&base);
    assert!(String::from_utf8_lossy(&out.stderr).contains("--rods-free"));
}
