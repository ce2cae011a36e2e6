//! The joint jog: one leg, or one jaw's cable pair, moved at a capped speed while the
//! operator holds a direction key, every other actuator holding where it stands.
//!
//! Keys (one byte each, read from the terminal): `1`-`6` choose leg 1-6, `7` and `8` jaw 1
//! and 2 (its two cables in opposition, which turns the jaw); holding `+` (or `=`) moves
//! the choice out (a leg extends, a jaw opens), holding `-` (or `_`) moves it in; `c`
//! clears a board fault once the key is up; `q` quits. A leg carries the cables that run
//! through it: they get the leg's every step too, so the jaws keep their angles while the
//! leg moves (the board's followers hold cables relative to their legs, so a leg target
//! moved alone would turn the jaw).
//!
//! A gamepad or a SpaceMouse can drive the jog instead of the held key
//! ([`crate::jog_device`]): the same choices and fault clears arrive as [`JogCommand`]s,
//! from the device or from the terminal's keys ([`command_of_key`]).

use serde::Serialize;

use crate::{ACTUATORS, LEGS};

/// What one jog moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Joint {
    /// Leg 0-5 (with the cables that run through it).
    Leg(usize),
    /// Jaw 0-1: its cables `6 + 2j` (out) and `7 + 2j` (in), in opposition.
    Jaw(usize),
}

/// Which way a jog moves its joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// A leg extends, a jaw opens (its first cable pays out).
    Out,
    /// A leg retracts, a jaw closes.
    In,
}

impl Direction {
    /// +1 out, -1 in.
    pub fn sign(self) -> i32 {
        match self {
            Direction::Out => 1,
            Direction::In => -1,
        }
    }

    /// "+" / "-", as the keys.
    pub fn symbol(self) -> &'static str {
        match self {
            Direction::Out => "+",
            Direction::In => "-",
        }
    }
}

/// The bytes that jog while held: `+`, `=`, `-`, `_`.
pub const DIRECTION_KEYS: [u8; 4] = [b'+', b'=', b'-', b'_'];

/// The key that asks the board to clear its fault.
pub const CLEAR_KEY: u8 = b'c';

/// The direction a held byte jogs, if it is a direction key.
pub fn direction_of_key(byte: u8) -> Option<Direction> {
    match byte {
        b'+' | b'=' => Some(Direction::Out),
        b'-' | b'_' => Some(Direction::In),
        _ => None,
    }
}

/// What the operator asks of the jog besides driving: a choice of joint, or a fault clear.
/// The jog takes a choice only with the enabling input up, and a clear only then too.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JogCommand {
    /// Choose this joint.
    Choose(Joint),
    /// Choose the joint after the present one in [`Joint::ALL`] (the first when none is
    /// chosen), round to the first after the last.
    Next,
    /// Choose the joint before the present one (the last when none is chosen).
    Previous,
    /// Clear the board's latched fault.
    ClearFault,
}

impl JogCommand {
    /// The joint this command chooses when `current` is chosen; `None` for a clear.
    pub fn choice(self, current: Option<Joint>) -> Option<Joint> {
        let all = Joint::ALL;
        let at = current.and_then(|j| all.iter().position(|&a| a == j));
        match self {
            JogCommand::Choose(joint) => Some(joint),
            JogCommand::Next => Some(all[at.map_or(0, |i| (i + 1) % all.len())]),
            JogCommand::Previous => {
                Some(all[at.map_or(all.len() - 1, |i| (i + all.len() - 1) % all.len())])
            }
            JogCommand::ClearFault => None,
        }
    }
}

/// The command a terminal key gives, if any: `1`-`8` choose, `c` clears a fault.
pub fn command_of_key(byte: u8) -> Option<JogCommand> {
    match byte {
        CLEAR_KEY => Some(JogCommand::ClearFault),
        _ => joint_of_key(byte).map(JogCommand::Choose),
    }
}

/// The joint a byte chooses, if it is a choice key: `1`-`6` legs, `7`-`8` jaws.
pub fn joint_of_key(byte: u8) -> Option<Joint> {
    match byte {
        b'1'..=b'6' => Some(Joint::Leg(usize::from(byte - b'1'))),
        b'7' | b'8' => Some(Joint::Jaw(usize::from(byte - b'7'))),
        _ => None,
    }
}

impl Joint {
    /// Every joint on the gripper PCR's board, in the order the choice keys and a device's
    /// next/previous buttons go through them: legs 1-6, then jaws 1 and 2.
    pub const ALL: [Joint; 8] = [
        Joint::Leg(0),
        Joint::Leg(1),
        Joint::Leg(2),
        Joint::Leg(3),
        Joint::Leg(4),
        Joint::Leg(5),
        Joint::Jaw(0),
        Joint::Jaw(1),
    ];

    /// "leg 2", "jaw 1 (cables 1 and 2)".
    pub fn name(self) -> String {
        match self {
            Joint::Leg(i) => format!("leg {}", i + 1),
            Joint::Jaw(j) => format!("jaw {} (cables {} and {})", j + 1, 2 * j + 1, 2 * j + 2),
        }
    }

    /// The actuator moves of one jog step of `step_um` in `direction`: a leg and every
    /// cable that `cable_legs` (the leg each cable runs through) puts through it by the same
    /// amount; a jaw's first cable out and its second in by the step.
    pub fn moves(
        self,
        direction: Direction,
        step_um: i32,
        cable_legs: &[usize],
    ) -> Vec<(usize, i32)> {
        let d = direction.sign() * step_um;
        match self {
            Joint::Leg(leg) => std::iter::once((leg, d))
                .chain(
                    cable_legs
                        .iter()
                        .enumerate()
                        .filter(|&(_, &through)| through == leg)
                        .map(|(k, _)| (LEGS + k, d)),
                )
                .collect(),
            Joint::Jaw(jaw) => vec![(LEGS + 2 * jaw, d), (LEGS + 2 * jaw + 1, -d)],
        }
    }

    /// True if the joint exists on the gripper PCR's board.
    pub fn on_board(self) -> bool {
        match self {
            Joint::Leg(i) => i < LEGS,
            Joint::Jaw(j) => LEGS + 2 * j + 1 < ACTUATORS,
        }
    }
}

/// The target of a jog step from `from_um` toward `from_um + delta_um`, capped so that it
/// leads `measured_um` by at most `max_lead_um` in the step's direction (the rod is
/// waited for, not run away from).
pub fn led_target(from_um: i32, delta_um: i32, measured_um: i32, max_lead_um: i32) -> i32 {
    let wanted = from_um.saturating_add(delta_um);
    match delta_um.signum() {
        1 => wanted
            .min(measured_um.saturating_add(max_lead_um))
            .max(from_um),
        -1 => wanted
            .max(measured_um.saturating_sub(max_lead_um))
            .min(from_um),
        _ => from_um,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CABLE_LEGS: [usize; 4] = [0, 1, 3, 4];

    #[test]
    fn keys_choose_joints_and_directions() {
        assert_eq!(joint_of_key(b'1'), Some(Joint::Leg(0)));
        assert_eq!(joint_of_key(b'6'), Some(Joint::Leg(5)));
        assert_eq!(joint_of_key(b'8'), Some(Joint::Jaw(1)));
        assert_eq!(joint_of_key(b'9'), None);
        assert_eq!(direction_of_key(b'='), Some(Direction::Out));
        assert_eq!(direction_of_key(b'_'), Some(Direction::In));
        assert_eq!(direction_of_key(b'x'), None);
        assert!(DIRECTION_KEYS
            .iter()
            .all(|&k| direction_of_key(k).is_some()));
    }

    #[test]
    fn commands_choose_joints_in_order_round_the_ends() {
        use JogCommand::{ClearFault, Next, Previous};
        assert_eq!(Next.choice(None), Some(Joint::Leg(0)));
        assert_eq!(Previous.choice(None), Some(Joint::Jaw(1)));
        assert_eq!(Next.choice(Some(Joint::Leg(5))), Some(Joint::Jaw(0)));
        assert_eq!(Next.choice(Some(Joint::Jaw(1))), Some(Joint::Leg(0)));
        assert_eq!(Previous.choice(Some(Joint::Leg(0))), Some(Joint::Jaw(1)));
        assert_eq!(Previous.choice(Some(Joint::Leg(3))), Some(Joint::Leg(2)));
        assert_eq!(ClearFault.choice(Some(Joint::Leg(3))), None);
        assert_eq!(command_of_key(b'c'), Some(ClearFault));
        assert_eq!(
            command_of_key(b'7'),
            Some(JogCommand::Choose(Joint::Jaw(0)))
        );
        assert_eq!(command_of_key(b'+'), None);
        assert!(Joint::ALL.iter().all(|j| j.on_board()));
        for (byte, joint) in (b'1'..=b'8').zip(Joint::ALL) {
            assert_eq!(joint_of_key(byte), Some(joint));
        }
    }

    #[test]
    fn a_leg_carries_its_cables_and_a_jaw_moves_its_pair_in_opposition() {
        assert_eq!(
            Joint::Leg(1).moves(Direction::Out, 20, &CABLE_LEGS),
            vec![(1, 20), (7, 20)]
        );
        assert_eq!(
            Joint::Leg(2).moves(Direction::In, 20, &CABLE_LEGS),
            vec![(2, -20)]
        );
        assert_eq!(
            Joint::Jaw(1).moves(Direction::In, 20, &CABLE_LEGS),
            vec![(8, -20), (9, 20)]
        );
        assert_eq!(Joint::Jaw(0).name(), "jaw 1 (cables 1 and 2)");
        assert!(Joint::Jaw(1).on_board() && !Joint::Jaw(2).on_board());
    }

    #[test]
    fn the_target_waits_for_the_rod() {
        assert_eq!(led_target(1000, 20, 1000, 300), 1020);
        assert_eq!(led_target(1290, 20, 1000, 300), 1300);
        assert_eq!(led_target(1310, 20, 1000, 300), 1310, "never back");
        assert_eq!(led_target(1000, -20, 1000, 300), 980);
        assert_eq!(led_target(710, -20, 1000, 300), 700);
        assert_eq!(led_target(700, -20, 1000, 300), 700);
    }
}
