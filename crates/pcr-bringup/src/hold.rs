//! The enabling input of the bring-up tools: a key held down on the terminal.
//!
//! A terminal says nothing when a key goes up; it only repeats a held key's byte, after a
//! first delay (250-660 ms on common systems) at a steady rate (25-33 per second). So a
//! press is a first byte, a hold is the repeats that follow it, and a release is a repeat
//! that is late. Nothing moves on the first byte alone: motion starts with the first
//! repeat, so from then on a release is seen within [`HoldTiming::repeat_gap`] instead of
//! the long first delay. A pipe that writes a byte every few tens of milliseconds (a test,
//! or a foot switch wired as a keyboard) holds the same way.
//!
//! [`Deadman`] adds teleoperation's rule on top: nothing moves until the operator presses
//! after the tool is ready, and after a stop (a fault, the end of a phase that needs a new
//! start) only a fresh press moves again: a key held through the stop does not.
//!
//! Times are passed in as the [`Duration`] since any fixed start, so the logic runs on
//! made-up timings in tests.

use std::time::Duration;

/// How a held key repeats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HoldTiming {
    /// The longest wait from a press to its first repeat.
    pub first_repeat: Duration,
    /// The longest gap between repeats of a held key; a longer one is a release.
    pub repeat_gap: Duration,
}

impl Default for HoldTiming {
    /// 750 ms to the first repeat (the X server's 660 ms default, with margin) and 150 ms
    /// between repeats (the slowest common rate is 25 per second, 40 ms apart).
    fn default() -> Self {
        Self {
            first_repeat: Duration::from_millis(750),
            repeat_gap: Duration::from_millis(150),
        }
    }
}

/// The key as the tool reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    /// Up, or never pressed.
    Released,
    /// Pressed, waiting for the terminal's first repeat: not yet a hold.
    Pressed,
    /// Held: repeats are arriving.
    Held,
}

/// A key on the terminal, read from the times its bytes arrive.
#[derive(Debug, Clone)]
pub struct KeyHold {
    timing: HoldTiming,
    /// When the present press started and when its last byte came, if pressed.
    press: Option<Press>,
    /// The input ended (closed, or the terminal went away): released for good.
    ended: bool,
}

#[derive(Debug, Clone, Copy)]
struct Press {
    /// The key's byte.
    byte: u8,
    last: Duration,
    repeated: bool,
}

impl KeyHold {
    /// A key that is up, with `timing`.
    pub fn new(timing: HoldTiming) -> Self {
        Self {
            timing,
            press: None,
            ended: false,
        }
    }

    /// `byte` arrived at `now`: a repeat when that key is pressed, else a press of it (a
    /// terminal repeats only the key pressed last, so another byte means another key).
    pub fn key(&mut self, now: Duration, byte: u8) {
        if self.ended {
            return;
        }
        self.expire(now);
        let repeated = self.press.is_some_and(|p| p.byte == byte);
        self.press = Some(Press {
            byte,
            last: now,
            repeated,
        });
    }

    /// The byte of the key pressed or held, if any (as of the last [`KeyHold::state`]).
    pub fn byte(&self) -> Option<u8> {
        self.press.map(|p| p.byte)
    }

    /// The input ended: the key is released and stays so.
    pub fn end(&mut self) {
        self.ended = true;
        self.press = None;
    }

    /// True once the input ended.
    pub fn ended(&self) -> bool {
        self.ended
    }

    /// The key at `now`.
    pub fn state(&mut self, now: Duration) -> Hold {
        self.expire(now);
        match self.press {
            None => Hold::Released,
            Some(Press {
                repeated: false, ..
            }) => Hold::Pressed,
            Some(Press { repeated: true, .. }) => Hold::Held,
        }
    }

    /// Forgets a press whose next byte is late at `now`.
    fn expire(&mut self, now: Duration) {
        if let Some(press) = self.press {
            let allowed = match press.repeated {
                false => self.timing.first_repeat,
                true => self.timing.repeat_gap,
            };
            if now.saturating_sub(press.last) > allowed {
                self.press = None;
            }
        }
    }
}

/// Teleoperation's fresh-press rule over any enabling input read as held or not (the key
/// of [`Deadman`], a gamepad's or a SpaceMouse's deadman button in
/// [`crate::jog_device`]): an input engages only if it has been seen up since the start
/// or the last [`Arming::stop`], so one held at the start or through a stop moves nothing
/// until it is released and pressed again.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Arming {
    /// A release has been seen since the start or the last stop.
    armed: bool,
}

impl Arming {
    /// Not armed: the input must be seen up before it first engages.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether the input, `held` or not now, engages; seeing it up arms.
    pub fn engaged(&mut self, held: bool) -> bool {
        if !held {
            self.armed = true;
        }
        held && self.armed
    }

    /// Disengages until the input is seen up and pressed again.
    pub fn stop(&mut self) {
        self.armed = false;
    }

    /// True if a press now would engage (the input was seen up since the last stop).
    pub fn armed(&self) -> bool {
        self.armed
    }
}

/// The deadman rule over a [`KeyHold`]: engaged only while held, and only by a press that
/// began after the tool was ready or after its last [`Deadman::stop`] ([`Arming`]).
#[derive(Debug, Clone)]
pub struct Deadman {
    key: KeyHold,
    arming: Arming,
}

impl Deadman {
    /// A deadman that needs a release before its first engagement, so a key already held
    /// when the tool starts (or bytes typed before its prompt) moves nothing.
    pub fn new(timing: HoldTiming) -> Self {
        Self {
            key: KeyHold::new(timing),
            arming: Arming::new(),
        }
    }

    /// The key, to feed its bytes and its end.
    pub fn key_mut(&mut self) -> &mut KeyHold {
        &mut self.key
    }

    /// True if motion may go on at `now`.
    pub fn engaged(&mut self, now: Duration) -> bool {
        match self.key.state(now) {
            // An input that ended never arms again.
            Hold::Released if self.key.ended() => {
                self.arming.stop();
                false
            }
            Hold::Released => self.arming.engaged(false),
            Hold::Pressed => false,
            Hold::Held => self.arming.engaged(true),
        }
    }

    /// The byte of the key pressed or held, if any.
    pub fn byte(&self) -> Option<u8> {
        self.key.byte()
    }

    /// Disengages until the key is released and pressed again.
    pub fn stop(&mut self) {
        self.arming.stop();
    }

    /// True once the input ended: nothing can engage again.
    pub fn ended(&self) -> bool {
        self.key.ended()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(t: u64) -> Duration {
        Duration::from_millis(t)
    }

    /// A key pressed at `from` and repeated every `every` ms until `to`.
    fn hold(deadman: &mut Deadman, from: u64, to: u64, every: u64) {
        let mut t = from;
        while t <= to {
            deadman.key_mut().key(ms(t), b' ');
            t += every;
        }
    }

    #[test]
    fn a_press_holds_only_once_the_key_repeats_and_a_late_repeat_releases() {
        let mut key = KeyHold::new(HoldTiming::default());
        assert_eq!(key.state(ms(0)), Hold::Released);
        key.key(ms(0), b' ');
        assert_eq!(key.state(ms(700)), Hold::Pressed);
        key.key(ms(700), b' ');
        assert_eq!(key.state(ms(700)), Hold::Held);
        key.key(ms(740), b' ');
        assert_eq!(key.state(ms(890)), Hold::Held);
        assert_eq!(key.state(ms(891)), Hold::Released);
    }

    #[test]
    fn a_first_repeat_later_than_allowed_is_a_new_press() {
        let mut key = KeyHold::new(HoldTiming::default());
        key.key(ms(0), b' ');
        assert_eq!(key.state(ms(751)), Hold::Released);
        key.key(ms(800), b' ');
        assert_eq!(key.state(ms(800)), Hold::Pressed);
    }

    #[test]
    fn another_key_is_a_new_press_of_that_key() {
        let mut key = KeyHold::new(HoldTiming::default());
        key.key(ms(0), b'+');
        key.key(ms(40), b'+');
        assert_eq!((key.state(ms(40)), key.byte()), (Hold::Held, Some(b'+')));
        key.key(ms(80), b'-');
        assert_eq!((key.state(ms(80)), key.byte()), (Hold::Pressed, Some(b'-')));
        key.key(ms(120), b'-');
        assert_eq!((key.state(ms(120)), key.byte()), (Hold::Held, Some(b'-')));
    }

    #[test]
    fn the_end_of_input_releases_for_good() {
        let mut key = KeyHold::new(HoldTiming::default());
        key.key(ms(0), b' ');
        key.key(ms(40), b' ');
        key.end();
        key.key(ms(80), b' ');
        assert_eq!(key.state(ms(80)), Hold::Released);
        assert!(key.ended());
    }

    #[test]
    fn the_deadman_needs_a_release_before_its_first_engagement() {
        let mut deadman = Deadman::new(HoldTiming::default());
        // Held before the tool first looks: typed ahead, or a key held at start.
        hold(&mut deadman, 0, 400, 40);
        assert!(!deadman.engaged(ms(400)));
        assert!(!deadman.engaged(ms(420)));
        assert!(!deadman.engaged(ms(551)), "late repeat: released");
        hold(&mut deadman, 600, 1000, 40);
        assert!(deadman.engaged(ms(1000)));
    }

    #[test]
    fn after_a_stop_a_key_held_through_it_moves_nothing_until_pressed_again() {
        let mut deadman = Deadman::new(HoldTiming::default());
        assert!(!deadman.engaged(ms(0)));
        hold(&mut deadman, 10, 500, 40);
        assert!(deadman.engaged(ms(500)));
        deadman.stop();
        hold(&mut deadman, 530, 1000, 40);
        assert!(!deadman.engaged(ms(1000)));
        assert!(!deadman.engaged(ms(1200)), "released");
        hold(&mut deadman, 1300, 1400, 40);
        assert!(deadman.engaged(ms(1380)));
    }

    #[test]
    fn arming_needs_the_input_seen_up_after_the_start_and_after_each_stop() {
        let mut arming = Arming::new();
        assert!(!arming.engaged(true), "held at the start");
        assert!(!arming.engaged(false));
        assert!(arming.armed());
        assert!(arming.engaged(true));
        arming.stop();
        assert!(!arming.engaged(true), "held through the stop");
        assert!(!arming.engaged(false));
        assert!(arming.engaged(true), "a fresh press");
    }

    #[test]
    fn nothing_engages_after_the_input_ended() {
        let mut deadman = Deadman::new(HoldTiming::default());
        assert!(!deadman.engaged(ms(0)));
        deadman.key_mut().end();
        hold(&mut deadman, 10, 500, 40);
        assert!(!deadman.engaged(ms(500)));
        assert!(deadman.ended());
    }
}
