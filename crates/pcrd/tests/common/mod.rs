//! What the daemon's tests share: a plant for the core with the Cosserat solver, and the
//! shipped gripper session run on the emulated board.

#![allow(dead_code)] // each test binary uses a different part
#![allow(clippy::expect_used)] // test setup: a scratch file that cannot be written aborts the test

use std::time::Duration;

use pcr_teleop::board::{BoardCommand, Telemetry, CABLES};
use pcr_teleop::ik::LEGS;

/// An actuator board whose actuators reach every setpoint at once and stop where they
/// are on BRAKE.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    /// Leg positions, m from home.
    pub legs_m: [f64; LEGS],
    /// Cable positions, m from home.
    pub cables_m: [f64; CABLES],
    /// Driving its motors (the last command was SETPOINTS).
    pub driving: bool,
}

impl Plant {
    /// What it reports at `now` (no load cells, no faults).
    pub fn telemetry(&self, now: Duration) -> Telemetry {
        Telemetry {
            received_at: now,
            legs_m: self.legs_m,
            cables_m: self.cables_m,
            fault_flags: 0,
            driving: self.driving,
            leg_forces_n: None,
        }
    }

    /// Takes the tick's board command.
    pub fn obey(&mut self, command: Option<BoardCommand>) {
        match command {
            Some(BoardCommand::Drive(setpoints)) => {
                self.driving = true;
                self.legs_m = setpoints.legs_m;
                self.cables_m = setpoints.cables_m;
            }
            Some(BoardCommand::Brake) => self.driving = false,
            None => {}
        }
    }
}

/// A scratch directory for the test `name`, and in it the shipped gripper session with
/// `sections` appended, as `file`: the directory, the session's path and its text.
pub fn gripper_session(
    name: &str,
    file: &str,
    sections: &str,
) -> (std::path::PathBuf, std::path::PathBuf, String) {
    let dir = std::env::temp_dir().join(format!("pcrd-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a scratch directory");
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let base =
        std::fs::read_to_string(repo.join("config/gripper-pcr.toml")).expect("the shipped session");
    let text = base + sections;
    let path = dir.join(file);
    std::fs::write(&path, &text).expect("the session written");
    (dir, path, text)
}

/// `pcrd --emulate` on `config` with the script `script`, recording to `recording`.
pub fn run_emulated(
    config: &std::path::Path,
    script: &std::path::Path,
    recording: &std::path::Path,
) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args(["--config".as_ref(), config.as_os_str()])
        .arg("--emulate")
        .arg("--input")
        .arg(format!("script:{}", script.display()))
        .arg("--record")
        .arg(recording)
        .output()
        .expect("pcrd runs")
}
