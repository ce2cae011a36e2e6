//! Operator input sources, each reduced to one [`OperatorCommand`] per tick.
//!
//! Every source is a sans-IO decoder plus a small state: the daemon feeds it bytes or
//! events with the monotonic time they arrived and asks it for a command at each tick.
//! Every source zeroes its command (deadman released, no motion) when its data is
//! older than its staleness timeout.

pub mod buttons;
pub mod gamepad;
pub mod playlist;
pub mod pose_stream;
pub mod script;
pub mod spacemouse;

use std::time::Duration;

use nalgebra::Isometry3;
use serde::Deserialize;

use crate::motion::Twist;
use crate::settings_error::{check_range, SettingsError};

/// What the operator asks for this tick, independent of the device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorCommand {
    /// Deadman / enable (or the clutch of a pose device): no motion unless true.
    pub enabled: bool,
    /// Requested end-effector motion.
    pub motion: Motion,
    /// Requested motion of each jaw.
    pub jaws: [JawCommand; 2],
    /// A request to clear a latched fault (acted on only while not enabled).
    pub clear_fault: bool,
    /// Move to the home pose at the jog speed instead of following `motion` (acted
    /// on only while enabled: the operator holds the deadman and this control).
    pub go_home: bool,
    /// Take the load cells' zero here (acted on only while the robot is idle, unloaded:
    /// [`crate::sensing::ZeroRequests`]).
    pub zero_forces: bool,
    /// Switch the passive stiffness mode (`[teleop.stiffness]`) on or off: each press
    /// (the rising edge of this control) toggles it; acted on with the commanded state
    /// seeded and no fault, whether the deadman is held or not.
    pub toggle_stiffness: bool,
}

impl OperatorCommand {
    /// The command of a source that has nothing to say: disabled, no motion, jaws held.
    pub fn stop() -> Self {
        Self {
            enabled: false,
            motion: Motion::Velocity(Twist::zero()),
            jaws: [JawCommand::Hold; 2],
            clear_fault: false,
            go_home: false,
            zero_forces: false,
            toggle_stiffness: false,
        }
    }
}

/// End-effector motion requested by a source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// A velocity (gamepad, SpaceMouse, script): integrated into the target each tick.
    Velocity(Twist),
    /// The absolute pose of a tracked device (haptic stylus, tracker) in its own frame;
    /// mapped relative to the clutch by [`pose_stream::Clutch`].
    DevicePose(Isometry3<f64>),
    /// A pose of the robot's base frame to move towards (an experiment's playlist,
    /// [`playlist`]): each tick the target steps along the straight line and the
    /// rotation's geodesic at these speeds, each capped at the jog speed
    /// (`[teleop] jog_speed_mm_s`, `jog_speed_deg_s`), as a move home does.
    Toward {
        /// Where to go.
        pose: Isometry3<f64>,
        /// Translation speed, m/s (capped at the jog speed).
        linear_m_s: f64,
        /// Rotation speed, rad/s (capped at the jog speed).
        angular_rad_s: f64,
    },
}

/// Requested motion of one jaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JawCommand {
    /// Keep the current angle.
    Hold,
    /// Turn at this rate, rad/s (positive opens: increases the jaw angle).
    Rate(f64),
    /// Go to this angle, rad (reached at the configured rate limit).
    Angle(f64),
}

/// Full-deflection speeds of a velocity device, per DOF, in operator units.
///
/// A normalised device reading of 1 on a DOF commands this speed. Defaults are a
/// comfortable start for the 12 mm, 42 mm-tall gripper robot (the seed leaves
/// scaling to the operator, Sec. 3.8.2).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityScales {
    /// Along x, mm/s. Default 2.
    #[serde(default = "default_linear_mm_s")]
    pub x_mm_s: f64,
    /// Along y, mm/s. Default 2.
    #[serde(default = "default_linear_mm_s")]
    pub y_mm_s: f64,
    /// Along z, mm/s. Default 2.
    #[serde(default = "default_linear_mm_s")]
    pub z_mm_s: f64,
    /// About x, deg/s. Default 10.
    #[serde(default = "default_angular_deg_s")]
    pub rx_deg_s: f64,
    /// About y, deg/s. Default 10.
    #[serde(default = "default_angular_deg_s")]
    pub ry_deg_s: f64,
    /// About z, deg/s. Default 10.
    #[serde(default = "default_angular_deg_s")]
    pub rz_deg_s: f64,
    /// Jaw opening/closing rate, deg/s. Default 45.
    #[serde(default = "default_jaw_deg_s")]
    pub jaw_deg_s: f64,
}

fn default_linear_mm_s() -> f64 {
    2.0
}
fn default_angular_deg_s() -> f64 {
    10.0
}
fn default_jaw_deg_s() -> f64 {
    45.0
}

impl Default for VelocityScales {
    fn default() -> Self {
        Self {
            x_mm_s: default_linear_mm_s(),
            y_mm_s: default_linear_mm_s(),
            z_mm_s: default_linear_mm_s(),
            rx_deg_s: default_angular_deg_s(),
            ry_deg_s: default_angular_deg_s(),
            rz_deg_s: default_angular_deg_s(),
            jaw_deg_s: default_jaw_deg_s(),
        }
    }
}

impl VelocityScales {
    /// The twist (SI) for normalised per-DOF readings `unit` (each in [-1, 1]),
    /// multiplied by `factor` (the fine/coarse scale).
    pub fn twist(&self, unit: [f64; 6], factor: f64) -> Twist {
        let mm = 1e-3 * factor;
        let deg = 1f64.to_radians() * factor;
        Twist::from_components([
            unit[0] * self.x_mm_s * mm,
            unit[1] * self.y_mm_s * mm,
            unit[2] * self.z_mm_s * mm,
            unit[3] * self.rx_deg_s * deg,
            unit[4] * self.ry_deg_s * deg,
            unit[5] * self.rz_deg_s * deg,
        ])
    }

    /// The jaw rate, rad/s, multiplied by `factor`.
    pub fn jaw_rad_s(&self, factor: f64) -> f64 {
        self.jaw_deg_s.to_radians() * factor
    }

    /// Checks every speed is finite and not negative.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let keys = [
            ("x_mm_s", self.x_mm_s),
            ("y_mm_s", self.y_mm_s),
            ("z_mm_s", self.z_mm_s),
            ("rx_deg_s", self.rx_deg_s),
            ("ry_deg_s", self.ry_deg_s),
            ("rz_deg_s", self.rz_deg_s),
            ("jaw_deg_s", self.jaw_deg_s),
        ];
        keys.iter()
            .try_for_each(|(k, v)| check_range(k, *v, 0.0, f64::MAX, "a finite speed >= 0"))
    }
}

/// Tracks when a source last delivered data and whether that is still fresh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Freshness {
    timeout: Duration,
    last: Option<Duration>,
}

impl Freshness {
    /// A tracker that has seen nothing yet and calls data stale after `timeout`.
    pub fn new(timeout: Duration) -> Self {
        Self {
            timeout,
            last: None,
        }
    }

    /// Records data arriving at `now`.
    pub fn touch(&mut self, now: Duration) {
        self.last = Some(now);
    }

    /// Forgets all data (device disconnected).
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// True when data arrived no longer than the timeout before `now`.
    pub fn is_fresh(&self, now: Duration) -> bool {
        self.last
            .is_some_and(|t| now.saturating_sub(t) <= self.timeout)
    }
}

/// Picks the command to act on from several configured sources.
///
/// A single enabled source drives the robot. When none is enabled the result is
/// [`OperatorCommand::stop`] (keeping any fault-clear request). When more than one
/// source holds its deadman at once the operators disagree: nobody drives.
pub fn arbitrate(commands: &[OperatorCommand]) -> OperatorCommand {
    let clear_fault = commands.iter().any(|c| c.clear_fault);
    let mut enabled = commands.iter().filter(|c| c.enabled);
    match (enabled.next(), enabled.next()) {
        (Some(only), None) => *only,
        _ => OperatorCommand {
            clear_fault,
            ..OperatorCommand::stop()
        },
    }
}

/// Default fine-mode scale shared by the gamepad and SpaceMouse mappings: a fifth of the
/// coarse speed, fine enough for suturing-scale moves without a second slow button.
pub(crate) fn default_fine_factor() -> f64 {
    0.2
}

/// Checks a fine-mode scale: it must slow motion down (0 < factor <= 1), never reverse or
/// amplify it.
pub(crate) fn check_fine_factor(value: f64) -> Result<(), SettingsError> {
    check_range("fine_factor", value, 1e-6, 1.0, "a factor in (0, 1]")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moving(vx: f64) -> OperatorCommand {
        OperatorCommand {
            enabled: true,
            motion: Motion::Velocity(Twist::from_components([vx, 0.0, 0.0, 0.0, 0.0, 0.0])),
            ..OperatorCommand::stop()
        }
    }

    #[test]
    fn fine_factor_must_slow_motion_down() {
        assert!(check_fine_factor(default_fine_factor()).is_ok());
        assert!(check_fine_factor(1.0).is_ok());
        for bad in [0.0, -0.2, 1.5, f64::NAN] {
            assert_eq!(
                check_fine_factor(bad).map_err(|e| e.key),
                Err("fine_factor")
            );
        }
    }

    #[test]
    fn the_single_enabled_source_drives() {
        let chosen = arbitrate(&[OperatorCommand::stop(), moving(1.0)]);
        assert_eq!(chosen, moving(1.0));
    }

    #[test]
    fn two_enabled_sources_stop_the_robot() {
        let chosen = arbitrate(&[moving(1.0), moving(-1.0)]);
        assert_eq!(chosen, OperatorCommand::stop());
    }

    #[test]
    fn a_clear_request_survives_arbitration() {
        let clear = OperatorCommand {
            clear_fault: true,
            ..OperatorCommand::stop()
        };
        assert!(arbitrate(&[clear, OperatorCommand::stop()]).clear_fault);
    }

    #[test]
    fn freshness_expires_after_the_timeout() {
        let mut f = Freshness::new(Duration::from_millis(100));
        assert!(!f.is_fresh(Duration::ZERO));
        f.touch(Duration::from_millis(1000));
        assert!(f.is_fresh(Duration::from_millis(1100)));
        assert!(!f.is_fresh(Duration::from_millis(1101)));
        f.reset();
        assert!(!f.is_fresh(Duration::from_millis(1000)));
    }
}
