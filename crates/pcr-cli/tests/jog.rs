//! `pcr board jog` against the emulated board (the firmware's C++ core on a pty) and the
//! real sketch in simavr: a joint moves only while its direction key is held, at the
//! jog's speed, carrying the cables that run through it; the strain gate, the jaws'
//! virtual limits and the board's monitors stop it; a fault needs a clear and a fresh
//! press. With `--input spacemouse` a fake spacenavd (a Unix socket this test serves)
//! holds the deadman button and pushes the puck, and closes the socket mid-packet.

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests

mod common;

use std::io::Write;
use std::os::unix::net::UnixListener;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use common::{pcr_with_keys, pcr_with_keys_and_env, simavr_built, Emulator, Key};

fn ms(t: u64) -> Duration {
    Duration::from_millis(t)
}

/// `pcr board jog --json` of `config` on `link` with `extra` arguments and `keys`: exit
/// code, the report, stderr.
fn jog(
    link: &str,
    config: &str,
    extra: &[&str],
    keys: &[Key],
) -> (Option<i32>, serde_json::Value, String) {
    let mut args = vec![
        "board",
        "jog",
        "--config",
        config,
        "--port",
        link,
        "--reset-grace-ms",
        "300",
        "--json",
    ];
    args.extend_from_slice(extra);
    let out = pcr_with_keys(&args, keys);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let report = serde_json::from_str(stdout.lines().last().unwrap_or("null"))
        .unwrap_or_else(|e| panic!("{e}: {stdout}\n{stderr}"));
    (out.status.code(), report, stderr)
}

/// `pcr board jog --json --input INPUT` of the shipped session on `link` with `envs` and
/// `keys`: exit code, the report (null when none), stderr.
fn jog_with(
    link: &str,
    input: &str,
    envs: &[(&str, &str)],
    keys: &[Key],
) -> (Option<i32>, serde_json::Value, String) {
    let args = [
        "board",
        "jog",
        "--config",
        SHIPPED,
        "--port",
        link,
        "--reset-grace-ms",
        "300",
        "--json",
        "--input",
        input,
    ];
    let out = pcr_with_keys_and_env(&args, envs, keys);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let report = serde_json::from_str(stdout.lines().last().unwrap_or("null"))
        .unwrap_or(serde_json::Value::Null);
    (out.status.code(), report, stderr)
}

/// What the fake spacenavd does on one connection, in order.
#[derive(Debug, Clone)]
enum Puck {
    /// Nothing for this long.
    Wait(Duration),
    /// Button 0 (the shipped session's deadman) pressed or released.
    Deadman(bool),
    /// The puck held at these x, y, z, rx, ry, rz counts for this long: a motion packet
    /// every 16 ms, as spacenavd reports a deflected puck.
    Push([i32; 6], Duration),
    /// These bytes as they are (a packet of an unknown type, half a packet).
    Bytes(Vec<u8>),
}

/// One spacenavd packet of eight native-endian words.
fn spnav_packet(words: [i32; 8]) -> Vec<u8> {
    pcr_teleop::input::spacemouse::encode_packet(words).to_vec()
}

/// A fake spacenavd on a socket in a scratch directory: each connection it accepts plays
/// the next script and is then closed (abruptly, whatever was sent last).
fn fake_spacenavd(name: &str, scripts: Vec<Vec<Puck>>) -> (PathBuf, std::thread::JoinHandle<()>) {
    let path = common::scratch(name).join("spnav.sock");
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path).unwrap();
    let server = std::thread::spawn(move || {
        for script in scripts {
            let (mut client, _) = listener.accept().unwrap();
            for step in script {
                let sent = match step {
                    Puck::Wait(length) => {
                        std::thread::sleep(length);
                        Ok(())
                    }
                    Puck::Deadman(pressed) => client.write_all(&spnav_packet([
                        if pressed { 1 } else { 2 },
                        0,
                        0,
                        0,
                        0,
                        0,
                        0,
                        0,
                    ])),
                    Puck::Push(counts, length) => {
                        let end = Instant::now() + length;
                        let mut sent = Ok(());
                        while Instant::now() < end && sent.is_ok() {
                            let [x, y, z, rx, ry, rz] = counts;
                            sent = client.write_all(&spnav_packet([0, x, y, z, rx, ry, rz, 16]));
                            std::thread::sleep(ms(16));
                        }
                        sent
                    }
                    Puck::Bytes(bytes) => client.write_all(&bytes),
                };
                if sent.is_err() {
                    return; // pcr went away
                }
            }
        }
    });
    (path, server)
}

/// The jogs of a report, each as (direction, driven s).
fn jogs(report: &serde_json::Value) -> Vec<(String, f64)> {
    report["jogs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| {
            (
                j["direction"].as_str().unwrap().to_owned(),
                j["driven_s"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn a_spacemouse_jogs_a_leg_while_its_deadman_is_held_and_a_release_or_a_closed_socket_brakes() {
    let emulator = Emulator::start(&["--config", SHIPPED]);
    let up = [0, 0, 300, 0, 0, 0];
    let down = [0, 0, -300, 0, 0, 0];
    let (socket, server) = fake_spacenavd(
        "jog-spacemouse",
        vec![
            vec![
                // The jog is running by then (the key jog's tests hold after 500 ms).
                Puck::Wait(ms(1500)),
                Puck::Bytes(spnav_packet([7, 0, 0, 0, 0, 0, 0, 0])),
                Puck::Deadman(true),
                Puck::Push(up, ms(1000)),
                // Released while still pushed: braked at once.
                Puck::Deadman(false),
                Puck::Push(up, ms(500)),
                Puck::Deadman(true),
                Puck::Push(up, ms(600)),
                // Closed mid-packet with the deadman held and the puck pushed.
                Puck::Bytes(spnav_packet([0, 0, 0, 300, 0, 0, 0, 16])[..16].to_vec()),
            ],
            vec![
                // Reconnected: the deadman held before the close is forgotten, so the
                // puck alone moves nothing; a fresh press does.
                Puck::Push(up, ms(600)),
                Puck::Deadman(true),
                Puck::Push(down, ms(800)),
                Puck::Deadman(false),
                Puck::Wait(ms(300)),
            ],
        ],
    );
    let (code, report, err) = jog_with(
        &emulator.link,
        "spacemouse",
        &[("SPNAV_SOCKET", socket.to_str().unwrap())],
        // Leg 2 chosen on the terminal; `q` once both connections have played.
        &[
            Key::Up(ms(300)),
            Key::Type("2"),
            Key::Up(ms(7500)),
            Key::Type("q"),
        ],
    );
    server.join().unwrap();
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(report["input"], "spacemouse", "{report}");
    let jogs = jogs(&report);
    let directions: Vec<&str> = jogs.iter().map(|(d, _)| d.as_str()).collect();
    assert_eq!(
        directions,
        ["out", "out", "in"],
        "{report}
{err}"
    );
    // Each stretch lasts while its deadman was held and the puck pushed: not the push
    // after the release, not past the close, not the push before the fresh press.
    for ((_, driven), held) in jogs.iter().zip([1.0, 0.6, 0.8]) {
        assert!((driven - held).abs() < 0.25, "{jogs:?}: {err}");
    }
    let moved = moved_mm(&report);
    let net = 0.5 * (jogs[0].1 + jogs[1].1 - jogs[2].1);
    assert!((moved[1] - net).abs() < 0.1, "leg 2 {moved:?}, {jogs:?}");
    for (i, m) in moved
        .iter()
        .enumerate()
        .filter(|(i, _)| ![1, 7].contains(i))
    {
        assert!(m.abs() < 0.05, "actuator {i} moved {m} mm: {moved:?}");
    }
    // The unknown packet and the half packet were refused.
    assert_eq!(
        report["rejected_inputs"], 2,
        "{report}
{err}"
    );
    assert!(err.contains("unknown spacenavd event type 7"), "{err}");
    assert!(err.contains("deadman released: braked"), "{err}");
    assert!(
        err.contains("spacenavd closed the connection: reconnecting: braked"),
        "{err}"
    );
    assert!(err.contains("spacenavd connected again"), "{err}");
}

#[test]
fn an_absent_spacenavd_or_gamepad_exits_1_before_the_board_is_opened() {
    let missing = common::scratch("jog-no-spnav").join("none.sock");
    let (code, report, err) = jog_with(
        "/dev/null",
        "spacemouse",
        &[("SPNAV_SOCKET", missing.to_str().unwrap())],
        &[],
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(report.is_null());
    assert!(
        err.contains("pcr board jog: no spacenavd on") && err.contains("none.sock"),
        "{err}"
    );
    let (code, _, err) = jog_with("/dev/null", "gamepad", &[], &[]);
    if err.contains("/dev/null") {
        eprintln!("SKIPPED the gamepad half: a gamepad is connected here");
        return;
    }
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("pcr board jog: no gamepad connected")
            || err.contains("pcr board jog: no gamepad support"),
        "{err}"
    );
}

/// How far each actuator moved over the jog, mm.
fn moved_mm(report: &serde_json::Value) -> Vec<f64> {
    let at = |key: &str| -> Vec<f64> {
        report[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() * 1e-3)
            .collect()
    };
    at("end_um")
        .iter()
        .zip(at("start_um"))
        .map(|(b, a)| b - a)
        .collect()
}

/// Seconds the report says joint `index` of the jogs drove.
fn driven_s(report: &serde_json::Value) -> f64 {
    report["jogs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["driven_s"].as_f64().unwrap())
        .sum()
}

const SHIPPED: &str = "config/gripper-pcr.toml";

/// The keys of a jog session: after `wait_ms`, each `(typed, direction key, held ms)` in
/// turn (the typed keys 200 ms before the hold, 600 ms up after it), then `q`.
fn keys(wait_ms: u64, jogs: &[(&'static str, u8, u64)]) -> Vec<Key> {
    let mut keys = vec![Key::Up(ms(wait_ms))];
    for &(typed, direction, held_ms) in jogs {
        keys.extend([
            Key::Type(typed),
            Key::Up(ms(200)),
            Key::Hold(direction, ms(held_ms)),
            Key::Up(ms(600)),
        ]);
    }
    keys.push(Key::Type("q"));
    keys
}

#[test]
fn a_held_key_jogs_one_leg_at_its_speed_carrying_its_cable_and_nothing_else_moves() {
    let emulator = Emulator::start(&["--config", SHIPPED]);
    let (code, report, err) = jog(
        &emulator.link,
        SHIPPED,
        &[],
        &keys(300, &[("2", b'+', 2000)]),
    );
    assert_eq!(code, Some(0), "{err}");
    let moved = moved_mm(&report);
    let driven = driven_s(&report);
    assert!((1.5..=2.0).contains(&driven), "driven {driven} s: {err}");
    // 0.5 mm/s while driven; the rod follows to within the board's deadband.
    assert!(
        (moved[1] - 0.5 * driven).abs() < 0.1,
        "leg 2 moved {moved:?} in {driven} s"
    );
    // Cable 2 runs through leg 2 (cable_legs = [0, 1, 3, 4]): it moved with it, so the
    // jaw kept its angle.
    assert!((moved[7] - moved[1]).abs() < 0.07, "cable 2 {moved:?}");
    for (i, m) in moved
        .iter()
        .enumerate()
        .filter(|(i, _)| ![1, 7].contains(i))
    {
        assert!(m.abs() < 0.05, "actuator {i} moved {m} mm: {moved:?}");
    }
    assert!(err.contains("leg 2 chosen"), "{err}");
    assert!(err.contains("leg 2 +: driving"), "{err}");
}

#[test]
fn a_release_brakes_and_each_press_goes_on_from_where_the_rod_stands() {
    let emulator = Emulator::start(&["--config", SHIPPED]);
    let (code, report, err) = jog(
        &emulator.link,
        SHIPPED,
        &["--speed-mm-s", "1"],
        &keys(300, &[("4", b'-', 1000), ("", b'-', 1000)]),
    );
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(report["jogs"].as_array().unwrap().len(), 2, "{report}");
    assert_eq!(err.matches("key released: braked").count(), 2, "{err}");
    let moved = moved_mm(&report);
    let driven = driven_s(&report);
    // Nothing moved while the key was up: the travel is the driven time's alone.
    assert!(
        (moved[3] + 1.0 * driven).abs() < 0.12,
        "leg 4 {moved:?} in {driven} s"
    );
}

#[test]
fn a_jaw_opens_with_its_cables_in_opposition_and_stops_at_its_virtual_limit() {
    let emulator = Emulator::start(&["--config", SHIPPED]);
    let (code, report, err) = jog(
        &emulator.link,
        SHIPPED,
        &[],
        // The shipped home has the jaws at their minimum gap: closing jaw 1 by more
        // than it opened passes the limit, and the jog stops there.
        &keys(300, &[("7", b'+', 1000), ("", b'-', 2500)]),
    );
    assert_eq!(code, Some(0), "{err}");
    let refusals = report["refusals"].as_array().unwrap();
    assert_eq!(refusals.len(), 1, "{report}");
    assert!(
        refusals[0]
            .as_str()
            .unwrap()
            .contains("jaw 1 (cables 1 and 2): a jaw would pass its virtual limit"),
        "{report}"
    );
    let moved = moved_mm(&report);
    assert!(
        (moved[6] + moved[7]).abs() < 0.07,
        "in opposition: {moved:?}"
    );
    for (i, m) in moved.iter().enumerate().take(6) {
        assert!(m.abs() < 0.05, "leg {} moved {m} mm", i + 1);
    }
}

#[test]
fn the_strain_gate_stops_a_leg_before_a_tube_passes_the_sessions_limit() {
    let dir = common::scratch("jog-strain");
    for file in ["gripper-pcr.toml", "gamepad-xbox-analog.toml"] {
        std::fs::copy(common::repo().join("config").join(file), dir.join(file)).unwrap();
    }
    let config = dir.join("gripper-pcr.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    // Home bends the tubes to 0.31 %, leg 2 at +0.5 mm to 0.43 %, at +1 mm to 0.65 %.
    let tight = text.replacen("strain_limit = 0.025", "strain_limit = 0.005", 1);
    assert_ne!(tight, text);
    std::fs::write(&config, tight).unwrap();
    let config = config.to_str().unwrap();
    let emulator = Emulator::start(&["--config", SHIPPED]);
    let (code, report, err) = jog(
        &emulator.link,
        config,
        &["--speed-mm-s", "1"],
        &keys(300, &[("2", b'+', 2000)]),
    );
    assert_eq!(code, Some(0), "{err}");
    let refusals = report["refusals"].as_array().unwrap();
    assert!(
        refusals.len() == 1
            && refusals[0]
                .as_str()
                .unwrap()
                .contains("strain (limit 0.50 %)"),
        "{report}"
    );
    let moved = moved_mm(&report)[1];
    assert!(
        (0.4..0.9).contains(&moved),
        "leg 2 stopped after {moved} mm: {err}"
    );
}

#[test]
fn a_jammed_leg_faults_braked_and_moves_again_only_after_a_clear_and_a_fresh_press() {
    let emulator = Emulator::start(&["--config", SHIPPED, "--stuck", "2"]);
    let (code, report, err) = jog(
        &emulator.link,
        SHIPPED,
        &["--speed-mm-s", "1"],
        // `c` clears the fault (the key is up), `1` chooses leg 1.
        &keys(300, &[("3", b'+', 2500), ("c1", b'+', 800)]),
    );
    assert_eq!(code, Some(0), "{err}");
    // The board's stall monitor stops the jammed leg (0.3 mm of lead drives it at its
    // stall duty: 500 ms without 50 um of motion).
    let faults = report["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 1, "{report}");
    assert!(faults[0].as_str().unwrap().contains("stall"), "{report}");
    assert!(err.contains("stopped, braked: release the key"), "{err}");
    assert!(err.contains("fault cleared"), "{err}");
    assert_eq!(report["fault_latched"], false);
    let moved = moved_mm(&report);
    assert!(moved[2].abs() < 0.05, "the jammed leg 3 {moved:?}");
    assert!(
        moved[0] > 0.3,
        "leg 1 moved after the clear: {moved:?}\n{err}"
    );
}

#[test]
fn without_a_held_key_nothing_moves() {
    let emulator = Emulator::start(&["--config", SHIPPED]);
    let (code, report, err) = jog(
        &emulator.link,
        SHIPPED,
        &[],
        // A choice, and a direction key typed once (a press that never repeats).
        &[
            Key::Up(ms(300)),
            Key::Type("2"),
            Key::Up(ms(100)),
            Key::Type("+"),
            Key::Up(ms(900)),
        ],
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(report["jogs"].as_array().unwrap().is_empty(), "{report}");
    assert!(moved_mm(&report).iter().all(|m| m.abs() < 0.05), "{report}");
}

#[test]
fn simavr_the_real_firmware_jogs_a_leg() {
    if !simavr_built() {
        return;
    }
    let emulator = Emulator::start(&["--config", SHIPPED, "--simavr"]);
    let (code, report, err) = jog(
        &emulator.link,
        SHIPPED,
        &["--speed-mm-s", "1"],
        // The sketch boots and is configured in a few seconds; a key held from before
        // the prompt does not drive.
        &keys(4000, &[("5", b'+', 1500)]),
    );
    assert_eq!(code, Some(0), "{err}");
    let moved = moved_mm(&report);
    let driven = driven_s(&report);
    assert!(
        (moved[4] - driven).abs() < 0.15,
        "leg 5 {moved:?} in {driven} s"
    );
}

#[test]
fn bad_speeds_exit_2_before_the_port_is_opened() {
    for speed in ["0", "-1", "2.5", "NaN", "inf"] {
        let out = common::pcr(&[
            "board",
            "jog",
            "--config",
            SHIPPED,
            "--port",
            "/dev/null",
            "--speed-mm-s",
            speed,
        ]);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{speed}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
