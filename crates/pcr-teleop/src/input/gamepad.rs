//! Gamepads: abstract axis/button events, a TOML mapping to the six twist components
//! and the two jaws, deadzones, fine/coarse scaling and the deadman button.
//!
//! Axis and button names follow gilrs' standard layout so the daemon maps its events
//! one to one. Axis events only fire on change, so the daemon forwards a full axis
//! sample every tick; that is also what keeps the source fresh.

use std::time::Duration;

use serde::Deserialize;

use super::buttons::Toggle;
use super::check_fine_factor;
use super::{Freshness, Motion, OperatorCommand, VelocityScales};
use crate::settings_error::{check_range, SettingsError};

/// Analog axes of a standard gamepad (gilrs names), each reporting in [-1, 1].
#[allow(missing_docs)] // the names are the documentation: gilrs' standard layout
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum AxisId {
    LeftStickX,
    LeftStickY,
    LeftZ,
    RightStickX,
    RightStickY,
    RightZ,
    DPadX,
    DPadY,
}

const AXIS_COUNT: usize = 8;

impl AxisId {
    /// Every axis, in declaration order: what a daemon samples each period (axis
    /// events fire only on change).
    pub const ALL: [AxisId; AXIS_COUNT] = [
        AxisId::LeftStickX,
        AxisId::LeftStickY,
        AxisId::LeftZ,
        AxisId::RightStickX,
        AxisId::RightStickY,
        AxisId::RightZ,
        AxisId::DPadX,
        AxisId::DPadY,
    ];
}

/// Buttons of a standard gamepad (gilrs names: South is A on an Xbox pad, East B,
/// West X, North Y; LeftTrigger/RightTrigger are the bumpers, the *2 variants the
/// analog triggers read as buttons).
#[allow(missing_docs)] // the names are the documentation: gilrs' standard layout
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum ButtonId {
    South,
    East,
    North,
    West,
    LeftTrigger,
    LeftTrigger2,
    RightTrigger,
    RightTrigger2,
    Select,
    Start,
    Mode,
    LeftThumb,
    RightThumb,
    DPadUp,
    DPadDown,
    DPadLeft,
    DPadRight,
}

const BUTTON_COUNT: usize = 17;

/// One event from a gamepad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GamepadEvent {
    /// A gamepad appeared.
    Connected,
    /// The gamepad went away: the command is zeroed at once.
    Disconnected,
    /// An axis reading in [-1, 1] (values outside are clamped).
    Axis {
        /// Which axis.
        axis: AxisId,
        /// The reading.
        value: f64,
    },
    /// A button changed.
    Button {
        /// Which button.
        button: ButtonId,
        /// True when pressed.
        pressed: bool,
    },
}

/// How one DOF (or jaw) is driven: an axis, a pair of buttons, or both (summed and
/// clamped to [-1, 1]); optionally only while a `select` button is held.
///
/// The seed's six-button scheme (Sec. 3.8.2) is one `select` button per DOF with a
/// shared axis giving direction and speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Binding {
    /// Analog axis driving this DOF.
    pub axis: Option<AxisId>,
    /// Reverse the axis direction.
    #[serde(default)]
    pub invert: bool,
    /// Button giving +1 while held.
    pub positive: Option<ButtonId>,
    /// Button giving −1 while held.
    pub negative: Option<ButtonId>,
    /// When set, the DOF is active only while this button is held.
    pub select: Option<ButtonId>,
}

/// The bindings of the six twist components and the two jaws; any may be absent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bindings {
    /// Translation along x.
    pub x: Option<Binding>,
    /// Translation along y.
    pub y: Option<Binding>,
    /// Translation along z.
    pub z: Option<Binding>,
    /// Rotation about x.
    pub rx: Option<Binding>,
    /// Rotation about y.
    pub ry: Option<Binding>,
    /// Rotation about z.
    pub rz: Option<Binding>,
    /// Jaw 1 (positive opens).
    pub jaw1: Option<Binding>,
    /// Jaw 2 (positive opens).
    pub jaw2: Option<Binding>,
}

/// A gamepad mapping, loadable from TOML (see `tests/data/gamepad-*.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GamepadMapping {
    /// The enable button: no motion unless held.
    pub deadman: ButtonId,
    /// Button switching between coarse (1×) and fine (`fine_factor`×) scaling.
    pub fine_toggle: Option<ButtonId>,
    /// Button asking to clear a latched fault.
    pub clear_fault: Option<ButtonId>,
    /// Button that, held with the deadman, moves the robot home at the jog speed.
    #[serde(default)]
    pub go_home: Option<ButtonId>,
    /// Button taking the load cells' zero while the robot is idle and unloaded (a
    /// session with `[teleop.sensing]`). Default: none.
    #[serde(default)]
    pub zero_forces: Option<ButtonId>,
    /// Button switching the passive stiffness mode on or off on each press (a session
    /// with `[teleop.stiffness]`). Default: none.
    #[serde(default)]
    pub toggle_stiffness: Option<ButtonId>,
    /// Axis readings with magnitude below this are zero; above it the reading is
    /// rescaled so output rises continuously from 0. Default 0.15.
    #[serde(default = "default_deadzone")]
    pub deadzone: f64,
    /// Speed factor in fine mode, in (0, 1]. Default 0.2.
    #[serde(default = "super::default_fine_factor")]
    pub fine_factor: f64,
    /// No event for this long makes the pad stale (zero command), ms. Default 200
    /// (five ticks at 25 Hz).
    #[serde(default = "default_stale_after_ms")]
    pub stale_after_ms: u64,
    /// Full-deflection speeds.
    #[serde(default)]
    pub scale: VelocityScales,
    /// What drives each DOF and jaw.
    pub bindings: Bindings,
}

fn default_deadzone() -> f64 {
    0.15
}
fn default_stale_after_ms() -> u64 {
    200
}

impl GamepadMapping {
    /// Checks ranges that serde cannot.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_range(
            "deadzone",
            self.deadzone,
            0.0,
            0.95,
            "a deadzone in [0, 0.95]",
        )?;
        crate::settings::check_stale_timeout("stale_after_ms", self.stale_after_ms)?;
        check_fine_factor(self.fine_factor)?;
        self.scale.validate().map_err(|e| e.within("scale"))
    }
}

/// The live state of one gamepad under a mapping.
#[derive(Debug, Clone)]
pub struct Gamepad {
    mapping: GamepadMapping,
    axes: [f64; AXIS_COUNT],
    buttons: [bool; BUTTON_COUNT],
    fine: Toggle,
    freshness: Freshness,
}

impl Gamepad {
    /// A disconnected pad using `mapping`.
    pub fn new(mapping: GamepadMapping) -> Self {
        let timeout = Duration::from_millis(mapping.stale_after_ms);
        Self {
            mapping,
            axes: [0.0; AXIS_COUNT],
            buttons: [false; BUTTON_COUNT],
            fine: Toggle::default(),
            freshness: Freshness::new(timeout),
        }
    }

    /// Applies one event received at `now`. Non-finite axis readings are dropped.
    pub fn handle(&mut self, now: Duration, event: GamepadEvent) {
        match event {
            GamepadEvent::Connected => self.freshness.touch(now),
            GamepadEvent::Disconnected => self.release_all(),
            GamepadEvent::Axis { axis, value } => {
                if value.is_finite() {
                    self.axes[axis as usize] = value.clamp(-1.0, 1.0);
                    self.freshness.touch(now);
                }
            }
            GamepadEvent::Button { button, pressed } => {
                self.buttons[button as usize] = pressed;
                if self.mapping.fine_toggle == Some(button) {
                    self.fine.update(pressed);
                }
                self.freshness.touch(now);
            }
        }
    }

    /// True when the fine scale is selected.
    pub fn is_fine(&self) -> bool {
        self.fine.is_on()
    }

    /// The command at `now`: stopped when stale, disconnected or the deadman is up.
    pub fn command(&self, now: Duration) -> OperatorCommand {
        if !self.freshness.is_fresh(now) {
            return OperatorCommand::stop();
        }
        let clear_fault = self.mapping.clear_fault.is_some_and(|b| self.held(b));
        let zero_forces = self.mapping.zero_forces.is_some_and(|b| self.held(b));
        let toggle_stiffness = self.mapping.toggle_stiffness.is_some_and(|b| self.held(b));
        if !self.held(self.mapping.deadman) {
            return OperatorCommand {
                clear_fault,
                zero_forces,
                toggle_stiffness,
                ..OperatorCommand::stop()
            };
        }
        let b = &self.mapping.bindings;
        let unit = [b.x, b.y, b.z, b.rx, b.ry, b.rz].map(|binding| self.value(binding));
        let factor = if self.is_fine() {
            self.mapping.fine_factor
        } else {
            1.0
        };
        let jaw_rate = self.mapping.scale.jaw_rad_s(factor);
        let jaws = [b.jaw1, b.jaw2].map(|binding| {
            let v = self.value(binding);
            if v == 0.0 {
                super::JawCommand::Hold
            } else {
                super::JawCommand::Rate(v * jaw_rate)
            }
        });
        OperatorCommand {
            enabled: true,
            motion: Motion::Velocity(self.mapping.scale.twist(unit, factor)),
            jaws,
            clear_fault: false,
            go_home: self.mapping.go_home.is_some_and(|b| self.held(b)),
            zero_forces: false,
            toggle_stiffness,
        }
    }

    fn release_all(&mut self) {
        self.axes = [0.0; AXIS_COUNT];
        self.buttons = [false; BUTTON_COUNT];
        self.freshness.reset();
    }

    fn held(&self, button: ButtonId) -> bool {
        self.buttons[button as usize]
    }

    /// The normalised reading of `binding` in [-1, 1].
    fn value(&self, binding: Option<Binding>) -> f64 {
        let Some(binding) = binding else { return 0.0 };
        if binding.select.is_some_and(|s| !self.held(s)) {
            return 0.0;
        }
        let axis = binding.axis.map_or(0.0, |a| {
            let v = apply_deadzone(self.axes[a as usize], self.mapping.deadzone);
            if binding.invert {
                -v
            } else {
                v
            }
        });
        let button = |b: Option<ButtonId>| {
            if b.is_some_and(|b| self.held(b)) {
                1.0
            } else {
                0.0
            }
        };
        (axis + button(binding.positive) - button(binding.negative)).clamp(-1.0, 1.0)
    }
}

/// Zero inside `deadzone`, then rising linearly to ±1 at full deflection.
fn apply_deadzone(value: f64, deadzone: f64) -> f64 {
    let magnitude = value.abs();
    if magnitude <= deadzone {
        0.0
    } else {
        value.signum() * (magnitude - deadzone) / (1.0 - deadzone)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::JawCommand;
    use approx::assert_relative_eq;

    const T0: Duration = Duration::from_millis(1000);

    fn mapping() -> GamepadMapping {
        GamepadMapping {
            deadman: ButtonId::RightTrigger2,
            fine_toggle: Some(ButtonId::Select),
            clear_fault: Some(ButtonId::Start),
            go_home: Some(ButtonId::North),
            zero_forces: Some(ButtonId::West),
            toggle_stiffness: Some(ButtonId::East),
            deadzone: 0.2,
            fine_factor: 0.25,
            stale_after_ms: 100,
            scale: VelocityScales::default(),
            bindings: Bindings {
                x: Some(Binding {
                    axis: Some(AxisId::LeftStickX),
                    ..Binding::default()
                }),
                y: Some(Binding {
                    axis: Some(AxisId::LeftStickY),
                    invert: true,
                    ..Binding::default()
                }),
                rz: Some(Binding {
                    positive: Some(ButtonId::RightTrigger),
                    negative: Some(ButtonId::LeftTrigger),
                    ..Binding::default()
                }),
                jaw1: Some(Binding {
                    positive: Some(ButtonId::DPadUp),
                    ..Binding::default()
                }),
                ..Bindings::default()
            },
        }
    }

    /// Feeds the pad one axis reading at T0.
    fn move_axis(pad: &mut Gamepad, axis: AxisId, value: f64) {
        pad.handle(T0, GamepadEvent::Axis { axis, value });
    }

    /// Feeds the pad one button change at T0.
    fn set_button(pad: &mut Gamepad, button: ButtonId, pressed: bool) {
        pad.handle(T0, GamepadEvent::Button { button, pressed });
    }

    fn engaged_pad() -> Gamepad {
        let mut pad = Gamepad::new(mapping());
        pad.handle(T0, GamepadEvent::Connected);
        set_button(&mut pad, ButtonId::RightTrigger2, true);
        pad
    }

    fn twist_of(c: OperatorCommand) -> [f64; 6] {
        match c.motion {
            Motion::Velocity(t) => t.components(),
            other => panic!("a gamepad commands velocities, not {other:?}"),
        }
    }

    #[test]
    fn full_deflection_commands_the_configured_speed() {
        let mut pad = engaged_pad();
        move_axis(&mut pad, AxisId::LeftStickX, 1.0);
        move_axis(&mut pad, AxisId::LeftStickY, -1.0);
        set_button(&mut pad, ButtonId::LeftTrigger, true);
        let c = pad.command(T0);
        assert!(c.enabled);
        let t = twist_of(c);
        assert_relative_eq!(t[0], 0.002);
        assert_relative_eq!(t[1], 0.002);
        assert_relative_eq!(t[5], -10f64.to_radians());
    }

    #[test]
    fn deadzone_suppresses_small_readings_and_rescales_the_rest() {
        let mut pad = engaged_pad();
        move_axis(&mut pad, AxisId::LeftStickX, 0.19);
        assert_eq!(twist_of(pad.command(T0))[0], 0.0);
        move_axis(&mut pad, AxisId::LeftStickX, 0.6);
        assert_relative_eq!(twist_of(pad.command(T0))[0], 0.002 * 0.5);
    }

    #[test]
    fn releasing_the_deadman_zeroes_the_command_at_once() {
        let mut pad = engaged_pad();
        move_axis(&mut pad, AxisId::LeftStickX, 1.0);
        set_button(&mut pad, ButtonId::RightTrigger2, false);
        assert_eq!(pad.command(T0), OperatorCommand::stop());
    }

    #[test]
    fn disconnect_zeroes_and_forgets_the_held_buttons() {
        let mut pad = engaged_pad();
        move_axis(&mut pad, AxisId::LeftStickX, 1.0);
        pad.handle(T0, GamepadEvent::Disconnected);
        assert_eq!(pad.command(T0), OperatorCommand::stop());
        pad.handle(T0, GamepadEvent::Connected);
        assert!(
            !pad.command(T0).enabled,
            "deadman must be pressed again after reconnect"
        );
    }

    #[test]
    fn every_axis_is_listed_once_in_its_slot() {
        for (slot, axis) in AxisId::ALL.iter().enumerate() {
            assert_eq!(*axis as usize, slot, "{axis:?}");
        }
    }

    #[test]
    fn a_silent_pad_goes_stale() {
        let mut pad = engaged_pad();
        move_axis(&mut pad, AxisId::LeftStickX, 1.0);
        assert!(pad.command(T0 + Duration::from_millis(100)).enabled);
        assert_eq!(
            pad.command(T0 + Duration::from_millis(101)),
            OperatorCommand::stop()
        );
    }

    #[test]
    fn fine_toggle_scales_motion_and_jaws() {
        let mut pad = engaged_pad();
        set_button(&mut pad, ButtonId::Select, true);
        set_button(&mut pad, ButtonId::Select, false);
        move_axis(&mut pad, AxisId::LeftStickX, 1.0);
        set_button(&mut pad, ButtonId::DPadUp, true);
        let c = pad.command(T0);
        assert_relative_eq!(twist_of(c)[0], 0.002 * 0.25);
        assert_eq!(c.jaws[0], JawCommand::Rate(45f64.to_radians() * 0.25));
        assert_eq!(c.jaws[1], JawCommand::Hold);
    }

    #[test]
    fn select_buttons_gate_a_shared_axis() {
        let mut m = mapping();
        m.bindings = Bindings {
            x: Some(Binding {
                axis: Some(AxisId::LeftStickY),
                select: Some(ButtonId::South),
                ..Binding::default()
            }),
            z: Some(Binding {
                axis: Some(AxisId::LeftStickY),
                select: Some(ButtonId::North),
                ..Binding::default()
            }),
            ..Bindings::default()
        };
        let mut pad = Gamepad::new(m);
        set_button(&mut pad, ButtonId::RightTrigger2, true);
        move_axis(&mut pad, AxisId::LeftStickY, 1.0);
        assert_eq!(twist_of(pad.command(T0)), [0.0; 6]);
        set_button(&mut pad, ButtonId::North, true);
        let t = twist_of(pad.command(T0));
        assert_eq!(t[0], 0.0);
        assert_relative_eq!(t[2], 0.002);
    }

    #[test]
    fn clear_fault_is_reported_without_the_deadman() {
        let mut pad = Gamepad::new(mapping());
        set_button(&mut pad, ButtonId::Start, true);
        let c = pad.command(T0);
        assert!(c.clear_fault && !c.enabled);
    }

    #[test]
    fn out_of_range_settings_are_rejected() {
        let mut m = mapping();
        m.deadzone = 1.0;
        assert_eq!(m.validate().map_err(|e| e.key), Err("deadzone"));
        let mut m = mapping();
        m.scale.rx_deg_s = f64::NAN;
        assert_eq!(m.validate().map_err(|e| e.key), Err("rx_deg_s"));
    }
}
