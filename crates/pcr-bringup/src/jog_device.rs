//! The joint jog's enabling devices as logic without I/O: a gamepad or a SpaceMouse read
//! as the jog's enabling input (a deadman button held), its direction and its commands,
//! under the rules of the held key ([`crate::hold`]). Events come in with the time they
//! arrived, so every rule is tested on made-up timings.
//!
//! **Gamepad** (gilrs' names, as in the session's gamepad mapping file, which gives the
//! deadman, the clear-fault button, the deadzone and the staleness timeout):
//! - hold the mapping's `deadman` to enable;
//! - D-pad up moves out (a leg extends, a jaw opens), D-pad down in; without a D-pad button,
//!   the D-pad's axis, then the left stick up or down beyond the mapping's `deadzone`
//!   ([`DIRECTION_AXES`]);
//! - the right bumper (`RightTrigger`) or D-pad right chooses the next joint, the left
//!   bumper (`LeftTrigger`) or D-pad left the previous one ([`NEXT_BUTTONS`],
//!   [`PREVIOUS_BUTTONS`]; legs 1-6 then jaws 1-2, round the ends);
//! - the mapping's `clear_fault` (`Start` in the shipped mappings) clears a fault.
//!
//! A button that is the mapping's deadman or clear-fault button is only that. An axis
//! reading that is not a number is no deflection and does not count as the pad speaking;
//! readings beyond [-1, 1] are clamped. A connected pad whose reader is silent for
//! `stale_after_ms` (it samples every axis every 10 ms, so a live pad never is) brakes like
//! a stop: its deadman must be released and pressed again.
//!
//! **SpaceMouse** (spacenavd's button numbers, the session's `[input.spacemouse]`):
//! - hold a button with the `deadman` role (button 0 by default) to enable;
//! - the dominant axis of the six (the largest reading, after `invert`) beyond
//!   `deadband_counts` gives the direction: positive out, negative in; axes tied at the
//!   largest reading with opposite signs give none, and so does motion not refreshed for
//!   `static_timeout_ms` (spacenavd reports only while the puck is deflected);
//! - a press of a `clear_fault` button clears a fault, of any other button (the
//!   `fine_toggle` one, button 1 by default, included) chooses the next joint.
//!
//! **Both**: releasing the deadman brakes at once; a disconnect (the pad gone, spacenavd's
//! socket closed) forgets every button and axis: braked, and a release, so a press once the
//! device is back engages; after a stop (a refused step, a fault) only a release and a
//! fresh press engage; a deadman held when the jog starts engages only once released and
//! pressed again.

use std::time::Duration;

use pcr_teleop::input::buttons::{ButtonRole, HeldButtons};
use pcr_teleop::input::gamepad::{AxisId, ButtonId, GamepadEvent, GamepadMapping};
use pcr_teleop::input::spacemouse::{SpaceMouse, SpaceMouseSettings, SpnavEvent};

use crate::hold::Arming;
use crate::jog::{Direction, JogCommand};

/// An enabling device's deadman as the jog reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Enable {
    /// Up, or the device is gone.
    Up,
    /// Held.
    Held,
    /// The device stopped reporting: braked as by a stop, not known to be up.
    Silent,
}

/// A device that drives the jog: its events in; its deadman, direction and commands out.
pub trait JogDevice {
    /// The device's event, as pcr-teleop decodes it.
    type Event;
    /// Applies `event`, received at `now`.
    fn handle(&mut self, now: Duration, event: Self::Event);
    /// The device went away: every button up, every axis at rest.
    fn disconnect(&mut self);
    /// The deadman at `now`.
    fn enable(&self, now: Duration) -> Enable;
    /// The direction the device gives at `now`, if any.
    fn direction(&self, now: Duration) -> Option<Direction>;
    /// The commands given since the last call, in order.
    fn take_commands(&mut self) -> Vec<JogCommand>;
}

/// A [`JogDevice`] under the jog's deadman rules ([`Arming`]): engaged only while its
/// deadman is held by a press made after the start and after the last stop.
#[derive(Debug, Clone)]
pub struct DeviceJog<D> {
    device: D,
    arming: Arming,
}

impl<D: JogDevice> DeviceJog<D> {
    /// `device`, not armed: a deadman held at the start must be released first.
    pub fn new(device: D) -> Self {
        Self {
            device,
            arming: Arming::new(),
        }
    }

    /// Applies the device's `event`, received at `now`.
    pub fn handle(&mut self, now: Duration, event: D::Event) {
        self.device.handle(now, event);
    }

    /// The device went away: braked, and counted as a release.
    pub fn disconnect(&mut self) {
        self.device.disconnect();
    }

    /// True if motion may go on at `now`.
    pub fn engaged(&mut self, now: Duration) -> bool {
        match self.device.enable(now) {
            Enable::Up => self.arming.engaged(false),
            Enable::Held => self.arming.engaged(true),
            Enable::Silent => {
                self.arming.stop();
                false
            }
        }
    }

    /// True if the deadman is held at `now`, engaged or not (to tell an operator who holds
    /// it through a stop to release it).
    pub fn held(&self, now: Duration) -> bool {
        self.device.enable(now) == Enable::Held
    }

    /// The direction at `now`, if any (motion needs it and [`DeviceJog::engaged`]).
    pub fn direction(&self, now: Duration) -> Option<Direction> {
        self.device.direction(now)
    }

    /// The commands given since the last call, in order.
    pub fn take_commands(&mut self) -> Vec<JogCommand> {
        self.device.take_commands()
    }

    /// Disengages until the deadman is released and pressed again.
    pub fn stop(&mut self) {
        self.arming.stop();
    }
}

/// Gamepad buttons that choose the next joint.
pub const NEXT_BUTTONS: [ButtonId; 2] = [ButtonId::RightTrigger, ButtonId::DPadRight];

/// Gamepad buttons that choose the previous joint.
pub const PREVIOUS_BUTTONS: [ButtonId; 2] = [ButtonId::LeftTrigger, ButtonId::DPadLeft];

/// The gamepad axes that give a direction when no D-pad button does, in order: the first
/// beyond the deadzone decides (up, positive in gilrs, is out).
pub const DIRECTION_AXES: [AxisId; 2] = [AxisId::DPadY, AxisId::LeftStickY];

const AXES: usize = AxisId::ALL.len();

/// A gamepad as the jog reads it (the module's documentation has the mapping).
#[derive(Debug, Clone)]
pub struct PadJog {
    deadman: ButtonId,
    clear_fault: Option<ButtonId>,
    deadzone: f64,
    stale_after: Duration,
    connected: bool,
    held: HeldButtons<ButtonId>,
    /// Each axis's last reading, in [-1, 1], by its slot in [`AxisId::ALL`].
    axes: [f64; AXES],
    /// When the pad last spoke.
    last_event: Duration,
    commands: Vec<JogCommand>,
}

impl PadJog {
    /// A pad not yet connected, read with `mapping`'s deadman, clear-fault button,
    /// deadzone and staleness timeout.
    pub fn new(mapping: &GamepadMapping) -> Self {
        Self {
            deadman: mapping.deadman,
            clear_fault: mapping.clear_fault,
            deadzone: mapping.deadzone,
            stale_after: Duration::from_millis(mapping.stale_after_ms),
            connected: false,
            held: HeldButtons::default(),
            axes: [0.0; AXES],
            last_event: Duration::ZERO,
            commands: Vec::new(),
        }
    }

    /// True for the deadman and the clear-fault button, which do nothing else.
    fn reserved(&self, button: ButtonId) -> bool {
        button == self.deadman || Some(button) == self.clear_fault
    }

    /// Held, and free to give a direction or a choice.
    fn free_and_held(&self, button: ButtonId) -> bool {
        !self.reserved(button) && self.held.is_held(button)
    }

    /// The command a press of `button` gives.
    fn command_of(&self, button: ButtonId) -> Option<JogCommand> {
        if button == self.deadman {
            None
        } else if Some(button) == self.clear_fault {
            Some(JogCommand::ClearFault)
        } else if NEXT_BUTTONS.contains(&button) {
            Some(JogCommand::Next)
        } else if PREVIOUS_BUTTONS.contains(&button) {
            Some(JogCommand::Previous)
        } else {
            None
        }
    }

    fn speaking(&self, now: Duration) -> bool {
        self.connected && now.saturating_sub(self.last_event) <= self.stale_after
    }

    fn axis_direction(&self, axis: AxisId) -> Option<Direction> {
        let value = self.axes[axis as usize];
        match value.abs() > self.deadzone {
            true if value > 0.0 => Some(Direction::Out),
            true => Some(Direction::In),
            false => None,
        }
    }
}

impl JogDevice for PadJog {
    type Event = GamepadEvent;

    fn handle(&mut self, now: Duration, event: GamepadEvent) {
        match event {
            GamepadEvent::Connected => {
                self.disconnect();
                self.connected = true;
                self.last_event = now;
            }
            GamepadEvent::Disconnected => self.disconnect(),
            // Nothing of a pad not announced counts.
            _ if !self.connected => {}
            GamepadEvent::Axis { axis, value } => {
                let slot = axis as usize;
                match value.is_finite() {
                    true => {
                        self.axes[slot] = value.clamp(-1.0, 1.0);
                        self.last_event = now;
                    }
                    false => self.axes[slot] = 0.0,
                }
            }
            GamepadEvent::Button { button, pressed } => {
                self.last_event = now;
                if self.held.set(button, pressed) {
                    self.commands.extend(self.command_of(button));
                }
            }
        }
    }

    fn disconnect(&mut self) {
        self.connected = false;
        self.held.clear();
        self.axes = [0.0; AXES];
    }

    fn enable(&self, now: Duration) -> Enable {
        if !self.connected {
            Enable::Up
        } else if !self.speaking(now) {
            Enable::Silent
        } else if self.held.is_held(self.deadman) {
            Enable::Held
        } else {
            Enable::Up
        }
    }

    fn direction(&self, now: Duration) -> Option<Direction> {
        if !self.speaking(now) {
            return None;
        }
        let up = self.free_and_held(ButtonId::DPadUp);
        let down = self.free_and_held(ButtonId::DPadDown);
        match (up, down) {
            (true, false) => Some(Direction::Out),
            (false, true) => Some(Direction::In),
            (true, true) => None,
            (false, false) => DIRECTION_AXES
                .iter()
                .find_map(|&axis| self.axis_direction(axis)),
        }
    }

    fn take_commands(&mut self) -> Vec<JogCommand> {
        std::mem::take(&mut self.commands)
    }
}

/// A SpaceMouse as the jog reads it (the module's documentation has the mapping): the
/// teleoperation decoder ([`SpaceMouse`]) keeps its buttons and its fresh readings; the jog
/// judges them its own way.
#[derive(Debug, Clone)]
pub struct MouseJog {
    mouse: SpaceMouse,
    commands: Vec<JogCommand>,
}

impl MouseJog {
    /// A SpaceMouse at rest with nothing held, read with `settings`' dead band, inversions,
    /// static timeout and button roles.
    pub fn new(settings: &SpaceMouseSettings) -> Self {
        Self {
            mouse: SpaceMouse::new(settings.clone()),
            commands: Vec::new(),
        }
    }

    fn has_role(&self, button: u32, role: ButtonRole) -> bool {
        self.mouse
            .settings()
            .buttons
            .iter()
            .any(|a| a.button == button && a.role == role)
    }

    /// The command a press of `button` gives.
    fn command_of(&self, button: u32) -> Option<JogCommand> {
        if self.has_role(button, ButtonRole::Deadman) {
            None
        } else if self.has_role(button, ButtonRole::ClearFault) {
            Some(JogCommand::ClearFault)
        } else {
            Some(JogCommand::Next)
        }
    }
}

impl JogDevice for MouseJog {
    type Event = SpnavEvent;

    fn handle(&mut self, now: Duration, event: SpnavEvent) {
        if let SpnavEvent::Button {
            button,
            pressed: true,
        } = event
        {
            // A press of a button already held (reported again) commands nothing.
            if !self.mouse.is_held(button) {
                self.commands.extend(self.command_of(button));
            }
        }
        self.mouse.handle(now, event);
    }

    fn disconnect(&mut self) {
        self.mouse.disconnect();
    }

    fn enable(&self, _now: Duration) -> Enable {
        match self.mouse.deadman_held() {
            true => Enable::Held,
            false => Enable::Up,
        }
    }

    fn direction(&self, now: Duration) -> Option<Direction> {
        let raw = self.mouse.readings(now)?;
        let settings = self.mouse.settings();
        // In i64, so that i32::MIN has a magnitude and a negation.
        let readings = raw
            .iter()
            .zip(settings.invert)
            .map(|(&raw, invert)| match invert {
                true => -i64::from(raw),
                false => i64::from(raw),
            });
        let largest = readings.clone().map(i64::abs).max()?;
        if largest <= i64::from(settings.deadband_counts) {
            return None;
        }
        let mut signs = readings.filter(|r| r.abs() == largest).map(i64::signum);
        let first = signs.next()?;
        match signs.all(|s| s == first) {
            true if first > 0 => Some(Direction::Out),
            true => Some(Direction::In),
            false => None,
        }
    }

    fn take_commands(&mut self) -> Vec<JogCommand> {
        std::mem::take(&mut self.commands)
    }
}

#[cfg(test)]
mod tests {
    use pcr_teleop::input::buttons::ButtonAssignment;
    use pcr_teleop::input::gamepad::Bindings;
    use pcr_teleop::input::VelocityScales;

    use super::*;
    use crate::jog::Direction::{In, Out};

    fn ms(t: u64) -> Duration {
        Duration::from_millis(t)
    }

    /// The shipped Xbox mapping's roles: deadman the left trigger, Start clears.
    fn mapping(deadman: ButtonId) -> GamepadMapping {
        GamepadMapping {
            deadman,
            fine_toggle: Some(ButtonId::Select),
            clear_fault: Some(ButtonId::Start),
            go_home: None,
            zero_forces: None,
            toggle_stiffness: None,
            deadzone: 0.15,
            fine_factor: 0.2,
            stale_after_ms: 200,
            scale: VelocityScales::default(),
            bindings: Bindings::default(),
        }
    }

    fn button(button: ButtonId, pressed: bool) -> GamepadEvent {
        GamepadEvent::Button { button, pressed }
    }

    fn axis(axis: AxisId, value: f64) -> GamepadEvent {
        GamepadEvent::Axis { axis, value }
    }

    /// A connected pad under the jog's rules, looked at once with nothing held (armed).
    fn pad() -> DeviceJog<PadJog> {
        let mut jog = DeviceJog::new(PadJog::new(&mapping(ButtonId::LeftTrigger2)));
        jog.handle(ms(0), GamepadEvent::Connected);
        assert!(!jog.engaged(ms(0)));
        jog
    }

    #[test]
    fn the_pads_deadman_enables_the_dpad_and_the_stick_direct_and_a_release_brakes_at_once() {
        let mut jog = pad();
        jog.handle(ms(10), button(ButtonId::LeftTrigger2, true));
        assert!(jog.engaged(ms(10)));
        assert_eq!(jog.direction(ms(10)), None, "held, no direction");
        jog.handle(ms(20), button(ButtonId::DPadUp, true));
        assert_eq!(jog.direction(ms(20)), Some(Out));
        jog.handle(ms(30), button(ButtonId::DPadDown, true));
        assert_eq!(jog.direction(ms(30)), None, "both: neither");
        jog.handle(ms(40), button(ButtonId::DPadUp, false));
        assert_eq!(jog.direction(ms(40)), Some(In));
        jog.handle(ms(50), button(ButtonId::DPadDown, false));
        jog.handle(ms(60), axis(AxisId::LeftStickY, 0.5));
        assert_eq!(jog.direction(ms(60)), Some(Out));
        jog.handle(ms(70), axis(AxisId::LeftStickY, -0.16));
        assert_eq!(jog.direction(ms(70)), Some(In));
        jog.handle(ms(80), axis(AxisId::LeftStickY, 0.15));
        assert_eq!(jog.direction(ms(80)), None, "inside the deadzone");
        jog.handle(ms(90), axis(AxisId::DPadY, -1.0));
        jog.handle(ms(90), axis(AxisId::LeftStickY, 1.0));
        assert_eq!(jog.direction(ms(90)), Some(In), "the D-pad's axis first");
        jog.handle(ms(100), button(ButtonId::LeftTrigger2, false));
        assert!(!jog.engaged(ms(100)), "released: braked at once");
        assert!(!jog.held(ms(100)));
    }

    #[test]
    fn a_deadman_held_at_the_start_or_through_a_stop_engages_only_after_a_fresh_press() {
        let mut jog = DeviceJog::new(PadJog::new(&mapping(ButtonId::LeftTrigger2)));
        jog.handle(ms(0), GamepadEvent::Connected);
        jog.handle(ms(5), button(ButtonId::LeftTrigger2, true));
        assert!(!jog.engaged(ms(10)), "held before the jog first looked");
        assert!(jog.held(ms(10)));
        jog.handle(ms(20), button(ButtonId::LeftTrigger2, false));
        assert!(!jog.engaged(ms(20)));
        jog.handle(ms(30), button(ButtonId::LeftTrigger2, true));
        assert!(jog.engaged(ms(30)));
        jog.stop();
        assert!(!jog.engaged(ms(40)), "held through the stop");
        jog.handle(ms(50), button(ButtonId::LeftTrigger2, false));
        assert!(!jog.engaged(ms(50)));
        jog.handle(ms(60), button(ButtonId::LeftTrigger2, true));
        assert!(jog.engaged(ms(60)), "a fresh press after the stop");
    }

    #[test]
    fn a_disconnect_brakes_counts_as_a_release_and_forgets_every_button() {
        let mut jog = pad();
        jog.handle(ms(10), button(ButtonId::LeftTrigger2, true));
        jog.handle(ms(10), button(ButtonId::DPadUp, true));
        assert!(jog.engaged(ms(10)));
        jog.handle(ms(20), GamepadEvent::Disconnected);
        assert!(!jog.engaged(ms(20)));
        assert_eq!(jog.direction(ms(20)), None);
        // A press while gone does not count.
        jog.handle(ms(30), button(ButtonId::LeftTrigger2, true));
        assert!(!jog.engaged(ms(30)));
        jog.handle(ms(40), GamepadEvent::Connected);
        assert!(!jog.engaged(ms(40)), "the deadman was forgotten");
        assert_eq!(jog.direction(ms(40)), None, "so was the D-pad");
        jog.handle(ms(50), button(ButtonId::LeftTrigger2, true));
        assert!(jog.engaged(ms(50)), "the disconnect was a release");
    }

    #[test]
    fn a_silent_pad_brakes_and_needs_a_fresh_press() {
        let mut jog = pad();
        jog.handle(ms(10), button(ButtonId::LeftTrigger2, true));
        jog.handle(ms(10), axis(AxisId::LeftStickY, 1.0));
        for t in (20..=500).step_by(10) {
            jog.handle(ms(t), axis(AxisId::LeftStickY, 1.0));
        }
        assert!(jog.engaged(ms(700)), "200 ms of silence");
        assert_eq!(jog.direction(ms(700)), Some(Out));
        assert!(!jog.engaged(ms(701)), "silent for longer: braked");
        assert_eq!(jog.direction(ms(701)), None);
        // The pad speaks again, its deadman still held: a stop, not a release.
        jog.handle(ms(800), axis(AxisId::LeftStickY, 1.0));
        assert!(!jog.engaged(ms(800)));
        jog.handle(ms(810), button(ButtonId::LeftTrigger2, false));
        assert!(!jog.engaged(ms(810)));
        jog.handle(ms(820), button(ButtonId::LeftTrigger2, true));
        assert!(jog.engaged(ms(820)));
    }

    #[test]
    fn garbage_axis_readings_are_no_deflection_and_do_not_keep_the_pad_speaking() {
        let mut jog = pad();
        jog.handle(ms(10), button(ButtonId::LeftTrigger2, true));
        assert!(jog.engaged(ms(10)));
        jog.handle(ms(20), axis(AxisId::LeftStickY, 0.8));
        jog.handle(ms(30), axis(AxisId::LeftStickY, f64::NAN));
        assert_eq!(jog.direction(ms(30)), None, "NaN is no deflection");
        jog.handle(ms(40), axis(AxisId::LeftStickY, -0.8));
        jog.handle(ms(50), axis(AxisId::LeftStickY, f64::NEG_INFINITY));
        assert_eq!(jog.direction(ms(50)), None, "nor is an infinity");
        jog.handle(ms(60), axis(AxisId::LeftStickY, 7.0));
        assert_eq!(jog.direction(ms(60)), Some(Out), "clamped");
        // A pad sending nothing but NaN from t = 60 on goes silent.
        for t in (70..=400).step_by(10) {
            jog.handle(ms(t), axis(AxisId::LeftStickY, f64::NAN));
        }
        assert!(!jog.engaged(ms(261)));
    }

    #[test]
    fn the_pads_buttons_choose_and_clear_on_each_press() {
        let mut jog = pad();
        for (b, pressed) in [
            (ButtonId::RightTrigger, true),
            (ButtonId::RightTrigger, true), // a repeated report of the same press
            (ButtonId::RightTrigger, false),
            (ButtonId::RightTrigger, true),
            (ButtonId::LeftTrigger, true),
            (ButtonId::DPadRight, true),
            (ButtonId::DPadLeft, true),
            (ButtonId::Start, true),
            (ButtonId::South, true),
            (ButtonId::LeftTrigger2, true),
        ] {
            jog.handle(ms(10), button(b, pressed));
        }
        use JogCommand::{ClearFault, Next, Previous};
        assert_eq!(
            jog.take_commands(),
            vec![Next, Next, Previous, Next, Previous, ClearFault]
        );
        assert_eq!(jog.take_commands(), vec![]);
    }

    #[test]
    fn a_button_that_is_the_deadman_is_only_the_deadman() {
        let mut jog = DeviceJog::new(PadJog::new(&mapping(ButtonId::DPadUp)));
        jog.handle(ms(0), GamepadEvent::Connected);
        assert!(!jog.engaged(ms(0)));
        jog.handle(ms(10), button(ButtonId::DPadUp, true));
        assert!(jog.engaged(ms(10)));
        assert_eq!(jog.direction(ms(10)), None);
        let mut jog = DeviceJog::new(PadJog::new(&mapping(ButtonId::RightTrigger)));
        jog.handle(ms(0), GamepadEvent::Connected);
        jog.handle(ms(10), button(ButtonId::RightTrigger, true));
        assert_eq!(jog.take_commands(), vec![]);
    }

    #[test]
    fn a_pad_not_connected_moves_nothing() {
        let mut jog = DeviceJog::new(PadJog::new(&mapping(ButtonId::LeftTrigger2)));
        assert!(!jog.engaged(ms(0)));
        jog.handle(ms(10), button(ButtonId::LeftTrigger2, true));
        jog.handle(ms(10), button(ButtonId::RightTrigger, true));
        jog.handle(ms(10), axis(AxisId::LeftStickY, 1.0));
        assert!(!jog.engaged(ms(10)));
        assert_eq!(jog.direction(ms(10)), None);
        assert_eq!(jog.take_commands(), vec![]);
    }

    fn spnav_button(button: u32, pressed: bool) -> SpnavEvent {
        SpnavEvent::Button { button, pressed }
    }

    fn motion(t: [i32; 3], r: [i32; 3]) -> SpnavEvent {
        SpnavEvent::Motion {
            translation: t,
            rotation: r,
            period_ms: 16,
        }
    }

    /// A SpaceMouse with `settings` under the jog's rules, looked at once (armed).
    fn mouse(settings: &SpaceMouseSettings) -> DeviceJog<MouseJog> {
        let mut jog = DeviceJog::new(MouseJog::new(settings));
        assert!(!jog.engaged(ms(0)));
        jog
    }

    #[test]
    fn the_mouses_button_enables_and_its_dominant_axis_beyond_the_dead_band_directs() {
        let mut jog = mouse(&SpaceMouseSettings::default());
        jog.handle(ms(10), spnav_button(0, true));
        assert!(jog.engaged(ms(10)));
        assert_eq!(jog.direction(ms(10)), None, "no motion yet");
        jog.handle(ms(20), motion([15, -15, 0], [0, 0, 15]));
        assert_eq!(jog.direction(ms(20)), None, "inside the dead band of 15");
        jog.handle(ms(30), motion([0, 0, -200], [50, 0, 0]));
        assert_eq!(jog.direction(ms(30)), Some(In));
        jog.handle(ms(40), motion([20, 0, 0], [0, 300, -100]));
        assert_eq!(jog.direction(ms(40)), Some(Out));
        jog.handle(ms(50), motion([100, -100, 0], [0; 3]));
        assert_eq!(jog.direction(ms(50)), None, "a tie of opposite signs");
        jog.handle(ms(60), motion([100, 100, 0], [0; 3]));
        assert_eq!(jog.direction(ms(60)), Some(Out), "a tie of one sign");
        jog.handle(ms(70), motion([i32::MIN, i32::MAX, 0], [0; 3]));
        assert_eq!(jog.direction(ms(70)), Some(In), "the extremes");
        assert_eq!(jog.direction(ms(170)), Some(In));
        assert_eq!(jog.direction(ms(171)), None, "not refreshed: at rest");
        jog.handle(ms(200), spnav_button(0, false));
        assert!(!jog.engaged(ms(200)), "released: braked at once");
    }

    #[test]
    fn the_mouses_inversions_apply_before_the_sign() {
        let settings = SpaceMouseSettings {
            invert: [false, false, true, false, false, false],
            ..SpaceMouseSettings::default()
        };
        let mut jog = mouse(&settings);
        jog.handle(ms(10), motion([0, 0, 300], [0; 3]));
        assert_eq!(jog.direction(ms(10)), Some(In));
    }

    #[test]
    fn the_mouses_disconnect_is_a_release_and_a_stop_needs_a_fresh_press() {
        let mut jog = mouse(&SpaceMouseSettings::default());
        jog.handle(ms(10), spnav_button(0, true));
        jog.handle(ms(10), motion([300, 0, 0], [0; 3]));
        assert!(jog.engaged(ms(10)));
        jog.disconnect();
        assert!(!jog.engaged(ms(20)));
        assert_eq!(jog.direction(ms(20)), None, "the motion was forgotten");
        jog.handle(ms(30), spnav_button(0, true));
        assert!(jog.engaged(ms(30)), "the disconnect was a release");
        jog.stop();
        jog.handle(ms(40), spnav_button(0, true));
        assert!(!jog.engaged(ms(40)), "held through the stop");
        jog.handle(ms(50), spnav_button(0, false));
        assert!(!jog.engaged(ms(50)));
        jog.handle(ms(60), spnav_button(0, true));
        assert!(jog.engaged(ms(60)));
        let mut jog = DeviceJog::new(MouseJog::new(&SpaceMouseSettings::default()));
        jog.handle(ms(0), spnav_button(0, true));
        assert!(!jog.engaged(ms(0)), "held at the start");
    }

    #[test]
    fn the_mouses_other_buttons_choose_the_next_joint_and_its_clear_button_clears() {
        let assign = |button, role| ButtonAssignment { button, role };
        let settings = SpaceMouseSettings {
            buttons: vec![
                assign(0, ButtonRole::Deadman),
                assign(1, ButtonRole::FineToggle),
                assign(2, ButtonRole::ClearFault),
            ],
            ..SpaceMouseSettings::default()
        };
        let mut jog = mouse(&settings);
        for (b, pressed) in [
            (0, true),
            (1, true),
            (1, true),
            (1, false),
            (7, true),
            (2, true),
        ] {
            jog.handle(ms(10), spnav_button(b, pressed));
        }
        use JogCommand::{ClearFault, Next};
        assert_eq!(jog.take_commands(), vec![Next, Next, ClearFault]);
        assert!(jog.held(ms(10)));
    }
}
