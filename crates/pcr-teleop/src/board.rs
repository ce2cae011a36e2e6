//! The actuator board as the core sees it: telemetry in, setpoints out, link status,
//! and the actuators' strokes and speeds.
//!
//! All positions are displacements from the actuator's home position, in metres: for
//! legs exactly the `q` of the solver.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::ik::LEGS;
use crate::settings_error::{check_positive, check_range, SettingsError};

/// Number of jaw-cable actuators.
pub const CABLES: usize = 4;

/// The state of the serial link, as the daemon's link task reports it each tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkStatus {
    /// No port, or the port closed.
    Down,
    /// Port open, handshake (version check, CONFIG, ready frame) in progress.
    Handshaking,
    /// Handshake done: setpoints flow and telemetry is expected.
    Up,
}

/// One telemetry sample from the board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    /// Monotonic time the sample arrived.
    pub received_at: Duration,
    /// Measured leg positions, m from home.
    pub legs_m: [f64; LEGS],
    /// Measured cable actuator positions, m from home.
    pub cables_m: [f64; CABLES],
    /// Firmware fault flags; any bit set is a fault.
    pub fault_flags: u32,
}

/// The setpoints of one tick, in the order the board expects them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Setpoints {
    /// Tick sequence number, increasing by one per emitted setpoint.
    pub seq: u64,
    /// Leg setpoints, m from home (the solver's `q`).
    pub legs_m: [f64; LEGS],
    /// Cable actuator setpoints, m from home.
    pub cables_m: [f64; CABLES],
    /// The jaw angles these cables realise, rad.
    pub jaw_rad: [f64; 2],
}

/// Strokes and speeds of the L12 actuators.
///
/// Speeds are unverified (hardware.md: roughly 25 / 12 / 5 mm/s for the 50 / 100 /
/// 210:1 gears); the defaults take the slowest gear so that the per-tick step limit
/// never asks for more than the actuator can do.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorSettings {
    /// Leg actuator stroke, mm. Default 10 (seed Sec. 3.8.1).
    #[serde(default = "default_leg_stroke_mm")]
    pub leg_stroke_mm: f64,
    /// Position of leg home (q = 0) along the stroke, mm. Default 5 (mid-stroke).
    #[serde(default = "default_leg_home_mm")]
    pub leg_home_mm: f64,
    /// Cable actuator stroke, mm. Default 50 (seed Sec. 3.8.1).
    #[serde(default = "default_cable_stroke_mm")]
    pub cable_stroke_mm: f64,
    /// Position of cable home along the stroke, mm. Default 25 (mid-stroke).
    #[serde(default = "default_cable_home_mm")]
    pub cable_home_mm: f64,
    /// Leg actuator speed under load, mm/s. Default 5 (unverified).
    #[serde(default = "default_speed_mm_s")]
    pub leg_speed_mm_s: f64,
    /// Cable actuator speed under load, mm/s. Default 5 (unverified).
    #[serde(default = "default_speed_mm_s")]
    pub cable_speed_mm_s: f64,
}

fn default_leg_stroke_mm() -> f64 {
    10.0
}
fn default_leg_home_mm() -> f64 {
    5.0
}
fn default_cable_stroke_mm() -> f64 {
    50.0
}
fn default_cable_home_mm() -> f64 {
    25.0
}
fn default_speed_mm_s() -> f64 {
    5.0
}

impl Default for ActuatorSettings {
    fn default() -> Self {
        Self {
            leg_stroke_mm: default_leg_stroke_mm(),
            leg_home_mm: default_leg_home_mm(),
            cable_stroke_mm: default_cable_stroke_mm(),
            cable_home_mm: default_cable_home_mm(),
            leg_speed_mm_s: default_speed_mm_s(),
            cable_speed_mm_s: default_speed_mm_s(),
        }
    }
}

/// An allowed closed interval of displacement from home, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lowest allowed value.
    pub min: f64,
    /// Highest allowed value.
    pub max: f64,
}

impl Range {
    /// True when `value` lies in the interval (NaN never does).
    pub fn contains(&self, value: f64) -> bool {
        (self.min..=self.max).contains(&value)
    }
}

impl ActuatorSettings {
    /// Checks strokes are positive and homes lie on them.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_positive("leg_stroke_mm", self.leg_stroke_mm)?;
        check_range(
            "leg_home_mm",
            self.leg_home_mm,
            0.0,
            self.leg_stroke_mm,
            "a position on the leg stroke",
        )?;
        check_positive("cable_stroke_mm", self.cable_stroke_mm)?;
        check_range(
            "cable_home_mm",
            self.cable_home_mm,
            0.0,
            self.cable_stroke_mm,
            "a position on the cable stroke",
        )?;
        check_positive("leg_speed_mm_s", self.leg_speed_mm_s)?;
        check_positive("cable_speed_mm_s", self.cable_speed_mm_s)
    }

    /// The legs' allowed displacement from home, m.
    pub fn leg_range(&self) -> Range {
        stroke_range(self.leg_stroke_mm, self.leg_home_mm)
    }

    /// The cables' allowed displacement from home, m.
    pub fn cable_range(&self) -> Range {
        stroke_range(self.cable_stroke_mm, self.cable_home_mm)
    }
}

fn stroke_range(stroke_mm: f64, home_mm: f64) -> Range {
    Range {
        min: -home_mm * 1e-3,
        max: (stroke_mm - home_mm) * 1e-3,
    }
}
