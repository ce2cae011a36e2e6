//! The gamepad loop: follows one pad (the first connected), forwards its buttons,
//! connect and disconnect, and samples every axis each [`AXIS_SAMPLE`], since axis
//! events fire only on change and the core needs a full, fresh sample each tick.
//!
//! The loop is written against [`Pads`] (the next event within a timeout; an axis of
//! a pad now) so that it runs under test with a scripted fake: gilrs needs a real
//! device, and CI machines have no `/dev/input`. [`GilrsPads`] is the thin adapter.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use pcr_teleop::input::gamepad::{AxisId, ButtonId, GamepadEvent};

/// How often the thread samples every axis of the active pad.
pub const AXIS_SAMPLE: Duration = Duration::from_millis(10);

/// A pad event the loop acts on, from any gamepad library; `Id` names the pad.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PadEvent<Id> {
    /// Pad `Id` appeared.
    Connected(Id),
    /// Pad `Id` went away.
    Disconnected(Id),
    /// A button of pad `pad` changed.
    Button {
        /// The pad.
        pad: Id,
        /// Which button.
        button: ButtonId,
        /// True when pressed.
        pressed: bool,
    },
}

/// What the gamepad loop reads from a gamepad library.
pub trait Pads {
    /// A pad's identity.
    type Id: Copy + PartialEq;
    /// A pad already connected when the loop starts (no event announces it).
    fn first_connected(&self) -> Option<Self::Id>;
    /// The next event the loop acts on, waiting at most `timeout`; `None` when none
    /// came (events the loop does not use count as none).
    fn next_event(&mut self, timeout: Duration) -> Option<PadEvent<Self::Id>>;
    /// Axis `axis` of pad `pad` now, in [-1, 1]; `None` when the pad is gone.
    fn axis(&self, pad: Self::Id, axis: AxisId) -> Option<f64>;
}

/// Runs the loop over `pads` until `stop` is set, handing each event to `send`.
///
/// The axes are sampled on a fixed period whatever the events do: a stream of events
/// (a stick being moved reports at the device's rate) never holds the sampling or
/// the stop check back.
pub fn follow_pads<P: Pads>(pads: &mut P, stop: &AtomicBool, mut send: impl FnMut(GamepadEvent)) {
    let mut active = pads.first_connected();
    if active.is_some() {
        send(GamepadEvent::Connected);
    } else {
        tracing::info!("no gamepad connected yet");
    }
    let mut next_sample = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        if Instant::now() >= next_sample {
            if let Some(pad) = active {
                sample_axes(pads, pad, &mut send);
            }
            next_sample = Instant::now() + AXIS_SAMPLE;
        }
        let wait = next_sample.saturating_duration_since(Instant::now());
        if let Some(event) = pads.next_event(wait).and_then(|e| track(&mut active, e)) {
            send(event);
        }
    }
}

/// Opens the pads with `open` and follows them; a failure to open (no gamepad
/// support on this machine) is logged and leaves the command at stop, not an error.
pub fn run<P: Pads, E: std::fmt::Display>(
    open: impl FnOnce() -> Result<P, E>,
    stop: &AtomicBool,
    send: impl FnMut(GamepadEvent),
) {
    match open() {
        Ok(mut pads) => follow_pads(&mut pads, stop, send),
        Err(e) => tracing::warn!(%e, "no gamepad support: the command stays at stop"),
    }
}

fn sample_axes<P: Pads>(pads: &P, pad: P::Id, send: &mut impl FnMut(GamepadEvent)) {
    for axis in AxisId::ALL {
        if let Some(value) = pads.axis(pad, axis) {
            send(GamepadEvent::Axis { axis, value });
        }
    }
}

/// The event for the active pad, adopting the first pad that connects while none is
/// active; every other pad's events are ignored.
fn track<Id: Copy + PartialEq>(
    active: &mut Option<Id>,
    event: PadEvent<Id>,
) -> Option<GamepadEvent> {
    match event {
        PadEvent::Connected(pad) if active.is_none() => {
            *active = Some(pad);
            Some(GamepadEvent::Connected)
        }
        PadEvent::Disconnected(pad) if *active == Some(pad) => {
            *active = None;
            Some(GamepadEvent::Disconnected)
        }
        PadEvent::Button {
            pad,
            button,
            pressed,
        } if *active == Some(pad) => Some(GamepadEvent::Button { button, pressed }),
        _ => None,
    }
}

/// gilrs behind [`Pads`]. This adapter is the untested part of the gamepad thread:
/// gilrs finds pads through evdev under `/dev/input` (and uinput to fake one), which
/// CI machines do not have, and its events cannot be built outside gilrs. It only
/// translates types; everything it feeds is tested through [`follow_pads`].
pub struct GilrsPads(gilrs::Gilrs);

impl GilrsPads {
    /// A gilrs context; fails, with gilrs' reason, where the platform has no gamepad
    /// support.
    pub fn open() -> Result<Self, String> {
        gilrs::Gilrs::new().map(Self).map_err(|e| e.to_string())
    }
}

impl Pads for GilrsPads {
    type Id = gilrs::GamepadId;

    fn first_connected(&self) -> Option<Self::Id> {
        self.0.gamepads().next().map(|(id, _)| id)
    }

    fn next_event(&mut self, timeout: Duration) -> Option<PadEvent<Self::Id>> {
        use gilrs::EventType as E;
        let event = self.0.next_event_blocking(Some(timeout))?;
        let pad = event.id;
        match event.event {
            E::Connected => Some(PadEvent::Connected(pad)),
            E::Disconnected => Some(PadEvent::Disconnected(pad)),
            E::ButtonPressed(b, _) | E::ButtonReleased(b, _) => Some(PadEvent::Button {
                pad,
                button: button_id(b)?,
                pressed: matches!(event.event, E::ButtonPressed(..)),
            }),
            _ => None,
        }
    }

    fn axis(&self, pad: Self::Id, axis: AxisId) -> Option<f64> {
        let pad = self.0.connected_gamepad(pad)?;
        Some(f64::from(pad.value(gilrs_axis(axis))))
    }
}

fn gilrs_axis(axis: AxisId) -> gilrs::Axis {
    use gilrs::Axis as A;
    match axis {
        AxisId::LeftStickX => A::LeftStickX,
        AxisId::LeftStickY => A::LeftStickY,
        AxisId::LeftZ => A::LeftZ,
        AxisId::RightStickX => A::RightStickX,
        AxisId::RightStickY => A::RightStickY,
        AxisId::RightZ => A::RightZ,
        AxisId::DPadX => A::DPadX,
        AxisId::DPadY => A::DPadY,
    }
}

fn button_id(button: gilrs::Button) -> Option<ButtonId> {
    use gilrs::Button as B;
    Some(match button {
        B::South => ButtonId::South,
        B::East => ButtonId::East,
        B::North => ButtonId::North,
        B::West => ButtonId::West,
        B::LeftTrigger => ButtonId::LeftTrigger,
        B::LeftTrigger2 => ButtonId::LeftTrigger2,
        B::RightTrigger => ButtonId::RightTrigger,
        B::RightTrigger2 => ButtonId::RightTrigger2,
        B::Select => ButtonId::Select,
        B::Start => ButtonId::Start,
        B::Mode => ButtonId::Mode,
        B::LeftThumb => ButtonId::LeftThumb,
        B::RightThumb => ButtonId::RightThumb,
        B::DPadUp => ButtonId::DPadUp,
        B::DPadDown => ButtonId::DPadDown,
        B::DPadLeft => ButtonId::DPadLeft,
        B::DPadRight => ButtonId::DPadRight,
        _ => return None,
    })
}

/// A scripted stand-in for a gamepad library, for the tests of the loop and of what it
/// feeds (the `fake` feature makes it public to other crates' tests).
#[cfg(any(test, feature = "fake"))]
pub mod fake {
    use std::collections::VecDeque;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::mpsc::{Receiver, Sender};
    use std::sync::Arc;
    use std::time::Duration;

    use pcr_teleop::input::gamepad::{AxisId, ButtonId};

    use super::{PadEvent, Pads};

    /// Pad `pad` presses (or releases) South.
    pub fn press(pad: u8, pressed: bool) -> Turn {
        Turn::Event(PadEvent::Button {
            pad,
            button: ButtonId::South,
            pressed,
        })
    }

    /// A turn that blocks until the test sends on the returned sender and then
    /// reports `then`; the returned receiver hears when it begins.
    pub fn wait(then: PadEvent<u8>) -> (Turn, Receiver<()>, Sender<()>) {
        let (entered, waiting) = std::sync::mpsc::channel();
        let (go, gone) = std::sync::mpsc::channel();
        let turn = Turn::Wait {
            entered,
            go: gone,
            then,
        };
        (turn, waiting, go)
    }

    /// One turn of the script, taken by one `next_event` call.
    #[derive(Debug)]
    pub enum Turn {
        /// Nothing happens for the whole timeout.
        Quiet,
        /// An event, one millisecond after the call (a pad reporting at 1 kHz).
        Event(PadEvent<u8>),
        /// A pad's stick moves (no event: gilrs reports axis changes only as state).
        Stick(u8, f64),
        /// Tells the test the loop is waiting (`entered`), waits until the test says
        /// `go`, then reports `then`.
        Wait {
            /// Sent on when the wait begins.
            entered: Sender<()>,
            /// Received on to end the wait.
            go: Receiver<()>,
            /// The event that ends the wait.
            then: PadEvent<u8>,
        },
    }

    /// Pads `1..` whose `LeftStickX` is what the script last set (other axes read
    /// the pad number / 10); the script ends by setting the stop flag.
    #[derive(Debug)]
    pub struct FakePads {
        turns: VecDeque<Turn>,
        connected: Vec<u8>,
        sticks: Vec<(u8, f64)>,
        stop: Arc<AtomicBool>,
        /// `next_event` calls that began with the stop flag already set.
        pub calls_after_stop: usize,
    }

    impl FakePads {
        /// Pads `connected` at start, playing `turns`, then setting `stop`.
        pub fn new(connected: &[u8], turns: Vec<Turn>, stop: Arc<AtomicBool>) -> Self {
            Self {
                turns: turns.into(),
                connected: connected.to_vec(),
                sticks: Vec::new(),
                stop,
                calls_after_stop: 0,
            }
        }
    }

    impl Pads for FakePads {
        type Id = u8;

        fn first_connected(&self) -> Option<u8> {
            self.connected.first().copied()
        }

        fn next_event(&mut self, timeout: Duration) -> Option<PadEvent<u8>> {
            if self.stop.load(Ordering::Relaxed) {
                self.calls_after_stop += 1;
            }
            match self.turns.pop_front() {
                None => {
                    self.stop.store(true, Ordering::Relaxed);
                    None
                }
                Some(Turn::Quiet) => {
                    std::thread::sleep(timeout);
                    None
                }
                Some(Turn::Stick(pad, value)) => {
                    self.sticks.retain(|(p, _)| *p != pad);
                    self.sticks.push((pad, value));
                    None
                }
                Some(Turn::Wait { entered, go, then }) => {
                    let _ = entered.send(());
                    let _ = go.recv();
                    self.report(then)
                }
                Some(Turn::Event(event)) => {
                    std::thread::sleep(Duration::from_millis(1));
                    self.report(event)
                }
            }
        }

        fn axis(&self, pad: u8, axis: AxisId) -> Option<f64> {
            if !self.connected.contains(&pad) {
                return None;
            }
            let stick = self.sticks.iter().find(|(p, _)| *p == pad).map(|(_, v)| *v);
            Some(match axis {
                AxisId::LeftStickX => stick.unwrap_or(0.0),
                _ => f64::from(pad) / 10.0,
            })
        }
    }

    impl FakePads {
        fn report(&mut self, event: PadEvent<u8>) -> Option<PadEvent<u8>> {
            match event {
                PadEvent::Connected(pad) => self.connected.push(pad),
                PadEvent::Disconnected(pad) => self.connected.retain(|p| *p != pad),
                PadEvent::Button { .. } => {}
            }
            Some(event)
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::fake::{press, wait, FakePads, Turn};
    use super::*;

    /// Runs the loop over `turns` with pads `connected` at start; returns what it
    /// sent and the fake.
    fn follow(connected: &[u8], turns: Vec<Turn>) -> (Vec<GamepadEvent>, FakePads) {
        let stop = Arc::new(AtomicBool::new(false));
        let mut pads = FakePads::new(connected, turns, stop.clone());
        let mut sent = Vec::new();
        follow_pads(&mut pads, &stop, |e| sent.push(e));
        assert_eq!(
            pads.calls_after_stop, 0,
            "the loop went on after the stop flag"
        );
        (sent, pads)
    }

    /// The full axis samples in `sent`, each as its `LeftStickX` reading, checking
    /// that every sample is complete and in order.
    fn samples(sent: &[GamepadEvent]) -> Vec<f64> {
        let axes: Vec<(AxisId, f64)> = sent
            .iter()
            .filter_map(|e| match e {
                GamepadEvent::Axis { axis, value } => Some((*axis, *value)),
                _ => None,
            })
            .collect();
        assert_eq!(axes.len() % AxisId::ALL.len(), 0, "{axes:?}");
        axes.chunks(AxisId::ALL.len())
            .map(|sample| {
                let order: Vec<AxisId> = sample.iter().map(|(a, _)| *a).collect();
                assert_eq!(order, AxisId::ALL);
                sample[0].1
            })
            .collect()
    }

    #[test]
    fn the_axes_are_sampled_every_period_while_no_event_arrives() {
        let (sent, _) = follow(
            &[1],
            vec![
                Turn::Quiet,
                Turn::Quiet,
                Turn::Stick(1, 0.5),
                Turn::Quiet,
                Turn::Quiet,
            ],
        );
        assert_eq!(sent[0], GamepadEvent::Connected);
        let sticks = samples(&sent);
        // One sample at the start and at least one after each quiet period; the
        // samples after the stick moved read its new position.
        assert!(sticks.len() >= 5, "{sticks:?}");
        assert_eq!(sticks[0], 0.0);
        assert_eq!(sticks[sticks.len() - 2..], [0.5, 0.5]);
        assert!(sent.iter().all(|e| !matches!(
            e,
            GamepadEvent::Axis { axis: AxisId::RightZ, value } if *value != 0.1
        )));
    }

    #[test]
    fn a_stream_of_events_does_not_hold_the_sampling_back() {
        // 60 button events at 1 kHz: without a fixed sampling period the axes would
        // be sampled only once the stream paused.
        let turns = (0..60).map(|k| press(1, k % 2 == 0)).collect();
        let (sent, _) = follow(&[1], turns);
        let buttons = sent
            .iter()
            .filter(|e| matches!(e, GamepadEvent::Button { .. }))
            .count();
        assert_eq!(buttons, 60);
        let last_button = sent
            .iter()
            .rposition(|e| matches!(e, GamepadEvent::Button { .. }))
            .unwrap();
        let during = samples(&sent[..last_button]).len();
        assert!(during >= 4, "{during} samples during 60 ms of events");
    }

    #[test]
    fn the_active_pads_disconnect_is_forwarded_and_its_sampling_ends() {
        let (sent, _) = follow(
            &[1],
            vec![
                Turn::Quiet,
                Turn::Event(PadEvent::Disconnected(1)),
                Turn::Quiet,
                Turn::Quiet,
            ],
        );
        let gone = sent
            .iter()
            .position(|e| *e == GamepadEvent::Disconnected)
            .expect("Disconnected sent");
        assert!(!samples(&sent[..gone]).is_empty());
        assert_eq!(&sent[gone + 1..], &[]);
    }

    #[test]
    fn the_first_pad_to_connect_is_followed_and_every_other_pad_ignored() {
        let (sent, _) = follow(
            &[],
            vec![
                Turn::Quiet,
                Turn::Event(PadEvent::Connected(2)),
                Turn::Event(PadEvent::Connected(3)),
                press(3, true),
                Turn::Event(PadEvent::Disconnected(3)),
                press(2, true),
                Turn::Quiet,
            ],
        );
        assert_eq!(
            sent[0],
            GamepadEvent::Connected,
            "nothing before a pad connects"
        );
        let others: Vec<_> = sent
            .iter()
            .filter(|e| !matches!(e, GamepadEvent::Axis { .. }))
            .collect();
        assert_eq!(
            others,
            [
                &GamepadEvent::Connected,
                &GamepadEvent::Button {
                    button: ButtonId::South,
                    pressed: true
                }
            ]
        );
        // Every sample is pad 2's (its other axes read 0.2).
        assert!(!samples(&sent).is_empty());
        assert!(sent.iter().all(|e| match e {
            GamepadEvent::Axis { axis, value } => *axis == AxisId::LeftStickX || *value == 0.2,
            _ => true,
        }));
    }

    #[test]
    fn the_stop_flag_ends_the_thread_before_its_next_wait() {
        let stop = Arc::new(AtomicBool::new(false));
        // Events without a pause (a pad reporting at 1 kHz) for 2 s; the flag is set
        // while the loop waits in the first of them.
        let (wait, waiting, go) = wait(PadEvent::Connected(2));
        let mut turns = vec![wait];
        turns.extend((0..2000).map(|k| press(1, k % 2 == 0)));
        let mut pads = FakePads::new(&[1], turns, stop.clone());
        let thread = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                follow_pads(&mut pads, &stop, |_| {});
                pads
            })
        };
        waiting.recv().unwrap();
        stop.store(true, Ordering::Relaxed);
        go.send(()).unwrap();
        let pads = thread.join().unwrap();
        assert_eq!(pads.calls_after_stop, 0);
    }

    #[test]
    fn no_gamepad_support_sends_nothing_and_returns() {
        let stop = AtomicBool::new(false);
        let mut sent = Vec::new();
        run(
            || Err::<FakePads, _>("no udev here"),
            &stop,
            |e| sent.push(e),
        );
        assert!(sent.is_empty());
    }
}
