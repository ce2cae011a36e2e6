//! The `pcrd` binary: configuration checks, exit codes, the README's main command and
//! the signals.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn config_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config")
}

fn pcrd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args(args)
        .output()
        .expect("pcrd runs")
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn scratch(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pcrd-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Mapping files are found relative to the config.
    for mapping in ["gamepad-xbox-analog.toml", "gamepad-seed-six-buttons.toml"] {
        std::fs::copy(config_dir().join(mapping), dir.join(mapping)).unwrap();
    }
    let file = dir.join(name);
    std::fs::write(&file, text).unwrap();
    file
}

fn gripper() -> String {
    std::fs::read_to_string(config_dir().join("gripper-pcr.toml")).unwrap()
}

#[test]
fn check_config_passes_on_every_shipped_config() {
    for name in ["gripper-pcr.toml", "prototype-406.toml", "sensing-145.toml"] {
        let out = pcrd(&["--config", path(&config_dir().join(name)), "--check-config"]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let demo = format!("script:{}", path(&config_dir().join("demo-session.toml")));
    let gripper = config_dir().join("gripper-pcr.toml");
    let out = pcrd(&[
        "--config",
        path(&gripper),
        "--input",
        &demo,
        "--check-config",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Exit code 2 and a message naming `file:line` and the key.
fn assert_config_error(args: &[&str], file: &Path, line: usize, key: &str) {
    let out = pcrd(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    let place = format!("{}:{line}:", file.display());
    assert!(stderr.contains(&place), "expected {place} in: {stderr}");
    assert!(
        stderr.contains(&format!("key `{key}`")),
        "expected key {key} in: {stderr}"
    );
}

#[test]
fn bad_configs_exit_2_naming_file_line_and_key() {
    let text = gripper().replace("strain_limit = 0.025", "strain_limit = 0.1");
    let file = scratch("strain.toml", &text);
    let line = text[..text.find("strain_limit = 0.1").unwrap()]
        .lines()
        .count()
        + 1;
    assert_config_error(
        &["--config", path(&file), "--check-config"],
        &file,
        line,
        "teleop.gate.strain_limit",
    );
    assert_config_error(
        &["--config", path(&file)],
        &file,
        line,
        "teleop.gate.strain_limit",
    );

    let text = gripper().replace("baud = 115200", "baud = 115200\nparity = \"none\"");
    let file = scratch("link.toml", &text);
    let line = text[..text.find("parity").unwrap()].lines().count() + 1;
    assert_config_error(
        &["--config", path(&file), "--check-config"],
        &file,
        line,
        "link.parity",
    );

    let script = scratch(
        "script.toml",
        "end_s = 1.0\n[[step]]\nat_s = 0.0\ndeadmen = true\n",
    );
    let input = format!("script:{}", path(&script));
    let gripper = config_dir().join("gripper-pcr.toml");
    assert_config_error(
        &[
            "--config",
            path(&gripper),
            "--input",
            &input,
            "--check-config",
        ],
        &script,
        4,
        "step[0].deadmen",
    );
}

#[test]
fn a_bad_command_line_exits_2() {
    let gripper = config_dir().join("gripper-pcr.toml");
    let out = pcrd(&["--config", path(&gripper), "--input", "joystick"]);
    assert_eq!(out.status.code(), Some(2));
    let out = pcrd(&[
        "--config",
        path(&gripper),
        "--tick-hz",
        "0",
        "--check-config",
    ]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn sigterm_stops_the_session_finishes_the_record_and_exits_0() {
    let gripper = config_dir().join("gripper-pcr.toml");
    let demo = format!("script:{}", path(&config_dir().join("demo-session.toml")));
    let record = scratch("sigterm.mcap", "");
    let mut child = Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args(["--config", path(&gripper), "--emulate", "--input", &demo])
        .args(["--record", path(&record)])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(3));
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let deadline = Instant::now() + Duration::from_secs(5);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "pcrd did not stop on SIGTERM");
        std::thread::sleep(Duration::from_millis(50));
    };
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("SIGTERM"), "{stderr}");
    assert_complete_recording(&record);
}

/// The recording is a finished MCAP file with every channel and no tick missing.
fn assert_complete_recording(file: &Path) -> pcr_record::RecordingSummary {
    let summary = pcr_record::summarize(file).expect("the recording reads");
    assert!(summary.complete, "{summary}");
    for topic in [
        "/pcr/state",
        "/pcr/target",
        "/pcr/ik",
        "/pcr/gate",
        "/pcr/setpoints",
        "/pcr/telemetry",
        "/pcr/command",
        "/tf",
        "/scene",
    ] {
        let channel = summary
            .channel(topic)
            .unwrap_or_else(|| panic!("{topic}: {summary}"));
        assert!(channel.message_count > 0, "{topic}: {summary}");
    }
    let ticks = summary.ticks.clone().expect("ticks on /pcr/state");
    assert!(ticks.missing.is_empty(), "{summary}");
    summary
}

#[test]
fn the_readme_main_command_runs_the_demo_unattended_records_it_and_exits_0() {
    let gripper = config_dir().join("gripper-pcr.toml");
    let demo = format!("script:{}", path(&config_dir().join("demo-session.toml")));
    let record = scratch("demo.mcap", "");
    let out = pcrd(&[
        "--config",
        path(&gripper),
        "--emulate",
        "--input",
        &demo,
        "--record",
        path(&record),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("ScriptFinished"), "{stderr}");
    assert!(!stderr.contains("fault latched"), "{stderr}");
    let summary = assert_complete_recording(&record);
    let ticks = summary.ticks.unwrap();
    // 30 s at 25 Hz, and the handshake before the script starts.
    assert!(ticks.last - ticks.first >= 740, "{ticks:?}");
}
