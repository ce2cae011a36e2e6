//! What the tests of the core with the daemon's Cosserat solver share: a plant.

#![allow(dead_code)] // each test binary uses a different part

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
