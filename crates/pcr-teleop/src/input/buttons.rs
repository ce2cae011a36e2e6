//! Button roles shared by the devices that number their buttons (SpaceMouse, pose
//! stream), and the fine/coarse toggle.

use serde::Deserialize;

use super::JawCommand;

/// What pressing a numbered button does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ButtonRole {
    /// Enable: motion only while held.
    Deadman,
    /// Switches between coarse and fine scaling on each press.
    FineToggle,
    /// Asks to clear a latched fault.
    ClearFault,
    /// Held with the deadman: moves the robot home at the jog speed.
    GoHome,
    /// Takes the load cells' zero while the robot is idle and unloaded.
    ZeroForces,
    /// Switches the passive stiffness mode on or off on each press.
    ToggleStiffness,
    /// Opens jaw 1 while held.
    OpenJaw1,
    /// Closes jaw 1 while held.
    CloseJaw1,
    /// Opens jaw 2 while held.
    OpenJaw2,
    /// Closes jaw 2 while held.
    CloseJaw2,
}

/// One button number with its role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ButtonAssignment {
    /// Button number as the device reports it (0-based).
    pub button: u32,
    /// What the button does.
    pub role: ButtonRole,
}

/// The roles that are active given which buttons are held.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ActiveRoles {
    /// A deadman button is held.
    pub deadman: bool,
    /// The fine-toggle button is held (edge detection is [`Toggle`]'s job).
    pub fine_toggle: bool,
    /// A clear-fault button is held.
    pub clear_fault: bool,
    /// A go-home button is held.
    pub go_home: bool,
    /// A zero-forces button is held.
    pub zero_forces: bool,
    /// A stiffness-toggle button is held (the core acts on its press).
    pub toggle_stiffness: bool,
    /// Per jaw: +1 opening, −1 closing, 0 neither or both.
    pub jaw_direction: [i8; 2],
}

impl ActiveRoles {
    /// Collects the roles of the held buttons; `is_held(n)` says whether button `n` is.
    pub fn from_held(assignments: &[ButtonAssignment], is_held: impl Fn(u32) -> bool) -> Self {
        let mut roles = Self::default();
        for a in assignments.iter().filter(|a| is_held(a.button)) {
            match a.role {
                ButtonRole::Deadman => roles.deadman = true,
                ButtonRole::FineToggle => roles.fine_toggle = true,
                ButtonRole::ClearFault => roles.clear_fault = true,
                ButtonRole::GoHome => roles.go_home = true,
                ButtonRole::ZeroForces => roles.zero_forces = true,
                ButtonRole::ToggleStiffness => roles.toggle_stiffness = true,
                ButtonRole::OpenJaw1 => roles.jaw_direction[0] += 1,
                ButtonRole::CloseJaw1 => roles.jaw_direction[0] -= 1,
                ButtonRole::OpenJaw2 => roles.jaw_direction[1] += 1,
                ButtonRole::CloseJaw2 => roles.jaw_direction[1] -= 1,
            }
        }
        roles
    }

    /// Jaw commands at `rate_rad_s` in the held directions.
    pub fn jaw_commands(&self, rate_rad_s: f64) -> [JawCommand; 2] {
        self.jaw_direction.map(|d| match d.signum() {
            0 => JawCommand::Hold,
            s => JawCommand::Rate(f64::from(s) * rate_rad_s),
        })
    }
}

/// The buttons of a device held now, whatever names them (a gamepad's button, a
/// SpaceMouse's number), fed its press and release events; a press of a button already
/// held (a repeated report) is no fresh press.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HeldButtons<B> {
    held: Vec<B>,
}

impl<B> Default for HeldButtons<B> {
    fn default() -> Self {
        Self { held: Vec::new() }
    }
}

impl<B: Copy + PartialEq> HeldButtons<B> {
    /// `button` went down (`pressed`) or up; true if that was a fresh press (it was up).
    pub fn set(&mut self, button: B, pressed: bool) -> bool {
        let was_held = self.is_held(button);
        self.held.retain(|&b| b != button);
        if pressed {
            self.held.push(button);
        }
        pressed && !was_held
    }

    /// True while `button` is held.
    pub fn is_held(&self, button: B) -> bool {
        self.held.contains(&button)
    }

    /// The buttons held, in the order they were pressed.
    pub fn iter(&self) -> impl Iterator<Item = B> + '_ {
        self.held.iter().copied()
    }

    /// Every button up (the device went away).
    pub fn clear(&mut self) {
        self.held.clear();
    }
}

/// A latch that flips on every press (rising edge) of a button.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Toggle {
    on: bool,
    was_held: bool,
}

impl Toggle {
    /// Feeds the button's current level; returns the toggled state.
    pub fn update(&mut self, held: bool) -> bool {
        if held && !self.was_held {
            self.on = !self.on;
        }
        self.was_held = held;
        self.on
    }

    /// The current state without feeding a new level.
    pub fn is_on(&self) -> bool {
        self.on
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn held_buttons_give_their_roles() {
        let map = [
            ButtonAssignment {
                button: 0,
                role: ButtonRole::Deadman,
            },
            ButtonAssignment {
                button: 1,
                role: ButtonRole::OpenJaw2,
            },
            ButtonAssignment {
                button: 2,
                role: ButtonRole::CloseJaw2,
            },
        ];
        let roles = ActiveRoles::from_held(&map, |b| b == 0 || b == 1);
        assert!(roles.deadman);
        assert_eq!(
            roles.jaw_commands(0.5),
            [JawCommand::Hold, JawCommand::Rate(0.5)]
        );
        let both = ActiveRoles::from_held(&map, |b| b == 1 || b == 2);
        assert!(!both.deadman);
        assert_eq!(both.jaw_commands(0.5), [JawCommand::Hold; 2]);
    }

    #[test]
    fn held_buttons_tell_a_fresh_press_from_a_repeated_report() {
        let mut held = HeldButtons::default();
        assert!(held.set(3u32, true));
        assert!(!held.set(3, true), "reported again while held");
        assert!(held.set(5, true));
        assert_eq!(held.iter().collect::<Vec<_>>(), [3, 5]);
        assert!(!held.set(3, false));
        assert!(!held.is_held(3) && held.is_held(5));
        assert!(held.set(3, true));
        held.clear();
        assert_eq!(held.iter().count(), 0);
    }

    #[test]
    fn toggle_flips_on_presses_only() {
        let mut t = Toggle::default();
        assert!(t.update(true));
        assert!(t.update(true));
        assert!(t.update(false));
        assert!(!t.update(true));
    }
}
