//! The actuator board as the core sees it: telemetry in, setpoints out, link status,
//! and the actuators' strokes and speeds.
//!
//! All positions are displacements from the actuator's home position, in metres: for
//! legs exactly the `q` of the solver.

use std::time::Duration;

use serde::Serialize;

use crate::ik::LEGS;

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
    /// The board is driving its motors (state `running`); false while it brakes them
    /// (`idle`, `faulted`).
    pub driving: bool,
    /// The load cell of each leg, N (a rod in compression reads positive), when the
    /// board reports one for every leg.
    pub leg_forces_n: Option<[f64; LEGS]>,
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

    /// A *measured* `value` as the value to command: within `tolerance` outside the
    /// interval it is moved onto the nearer end, otherwise it is left as it is (inside,
    /// or too far outside to be a measurement's error: the gate then refuses it).
    pub fn settle(&self, value: f64, tolerance: f64) -> f64 {
        let widened = Range {
            min: self.min - tolerance,
            max: self.max + tolerance,
        };
        match widened.contains(value) {
            true => value.clamp(self.min, self.max),
            false => value,
        }
    }
}

/// How far outside its stroke a *measured* actuator may lie at start-up and still count
/// as at the stroke's end, m: the largest position-loop deadband the board configuration
/// allows (`[board.leg|cable] deadband_um` <= 100 um). The loop stops anywhere within its
/// deadband of a target, so an actuator parked on a stroke end by the gate can read a
/// hair beyond it; a start-up that refused it would lock the robot out until someone
/// moved the leg by hand (the soak found a leg at +5.004 mm of a 5 mm stroke end).
pub const STROKE_MEASUREMENT_TOLERANCE_M: f64 = 100e-6;

/// What the tick tells the board.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BoardCommand {
    /// Position control on these setpoints (SETPOINTS): holding while idle, following
    /// the operator while engaged.
    Drive(Setpoints),
    /// Brake every motor (BRAKE): before the commanded state is seeded from the
    /// measured one, and while a fault is latched.
    Brake,
}
