//! Bring-up procedures of a new actuator board, as logic without I/O (issue 13).
//!
//! The tools of `pcr board` talk to the board; what they decide lives here, where a test
//! can drive it with made-up readings: [`wiring`] plans the wiring check's steps and
//! turns what the pots showed into verdicts in words, each naming the configuration key
//! to change; [`pots`] turns the pots' readings at the end stops into calibration
//! points; [`jog`] maps the joint jog's keys to actuator moves; [`hold`] reads the
//! operator's enabling input, a key held on the terminal, and holds the fresh-press rule
//! every enabling input shares; [`jog_device`] reads a gamepad or a SpaceMouse as the
//! jog's enabling and driving input.
//!
//! Actuators are counted as on the gripper PCR's board: legs 0-5, then the jaw cables
//! 6-9, jaw `j` pulled by cables `6 + 2j` and `7 + 2j`.

pub mod hold;
pub mod jog;
pub mod jog_device;
pub mod pots;
pub mod wiring;

/// Legs on the board; the actuators after them are jaw cables.
pub const LEGS: usize = 6;

/// Actuators on the board: six legs and four jaw cables.
pub const ACTUATORS: usize = 10;

/// Actuator `i` as the operator reads it: legs 1-6, cables 1-4 (as in the seed's figures
/// and `pcrd`'s messages).
pub fn actuator_name(i: usize) -> String {
    match i.checked_sub(LEGS) {
        None => format!("leg {}", i + 1),
        Some(cable) => format!("cable {}", cable + 1),
    }
}
