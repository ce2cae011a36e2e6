//! A 60 s soak in the test suite: the `pcr-soak` driver runs the real `pcrd` binary
//! against the emulated board under the seeded operator and fault schedule, and the
//! referee finds no violation in a session that did something (engagements, setpoints,
//! faults injected and detected).
//!
//! `pcrd` is taken from the same target directory as `pcr-soak` (a workspace test run,
//! as `tools/test-all` does, builds every package's binaries); run
//! `cargo build -p pcrd` first when testing this crate alone.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use pcr_soak::logs::RunFiles;
use pcr_soak::referee::judge;

/// The seed: its first minute has two muted telemetries, an unplug, a reset and jams.
const SEED: u64 = 1;

fn config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml")
}

fn pcrd() -> PathBuf {
    let driver = Path::new(env!("CARGO_BIN_EXE_pcr-soak"));
    let pcrd = driver.with_file_name("pcrd");
    assert!(
        pcrd.exists(),
        "{} is missing: build it with `cargo build -p pcrd` (a workspace test run does)",
        pcrd.display()
    );
    pcrd
}

#[test]
fn a_sixty_second_soak_has_no_violation() {
    let out = std::env::temp_dir().join(format!("pcr-soak-test-{}", std::process::id()));
    let output = Command::new(env!("CARGO_BIN_EXE_pcr-soak"))
        .args(["--minutes", "1", "--seed", &SEED.to_string()])
        .arg("--config")
        .arg(config())
        .arg("--pcrd")
        .arg(pcrd())
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&output.stdout);
    let errors = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{report}\n{errors}");
    assert!(report.contains("violations      0"), "{report}");

    let judged = judge(&RunFiles::new(&out), &config()).unwrap();
    assert_eq!(judged.violation_count(), 0, "{judged}");
    assert!(judged.engagements >= 3, "{judged}");
    assert!(judged.setpoints.checked > 0, "{judged}");
    assert!(judged.ticks > 1000, "{judged}");
    let kinds = &judged.detection.kinds;
    let injected: u64 = kinds.values().map(|k| k.injected).sum();
    let detected: u64 = kinds.values().map(|k| k.detected).sum();
    assert!(injected >= 4 && detected >= 2, "{judged}");
    assert_eq!(judged.run.pcrd_exit_code, Some(0), "{judged}");
    std::fs::remove_dir_all(&out).unwrap();
}

/// The processes whose command line mentions `needle`.
fn processes_mentioning(needle: &str) -> Vec<i32> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return vec![];
    };
    entries
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<i32>().ok())
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains(needle))
        })
        .collect()
}

/// A driver killed outright (as a harness's timeout does) takes its `pcrd` with it: the
/// daemon must not outlive it holding the next run's board path.
#[test]
fn a_killed_driver_does_not_leave_its_daemon_running() {
    let out = std::env::temp_dir().join(format!("pcr-soak-kill-{}", std::process::id()));
    let mut driver = Command::new(env!("CARGO_BIN_EXE_pcr-soak"))
        .args(["--minutes", "1", "--seed", "3"])
        .arg("--config")
        .arg(config())
        .arg("--pcrd")
        .arg(pcrd())
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let record = out.join("soak.mcap").display().to_string();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let daemon = loop {
        let found: Vec<i32> = processes_mentioning(&record)
            .into_iter()
            .filter(|&pid| pid != std::process::id() as i32)
            .collect();
        if let [pid] = found[..] {
            break pid;
        }
        assert!(std::time::Instant::now() < deadline, "pcrd never started");
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    driver.kill().unwrap();
    driver.wait().unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while Path::new(&format!("/proc/{daemon}")).exists()
        && !std::fs::read_to_string(format!("/proc/{daemon}/stat"))
            .is_ok_and(|s| s.contains(") Z "))
    {
        assert!(
            std::time::Instant::now() < deadline,
            "pcrd {daemon} still runs 30 s after its driver died"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}
