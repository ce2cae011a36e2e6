//! What drives `pcr board jog` (`--input`): the held key on the terminal ([`super::key`]),
//! a gamepad or a SpaceMouse.
//!
//! A device is read on its own thread by `pcr_devices` (the gamepad loop over gilrs that
//! `pcrd` runs too, or spacenavd's socket) and judged by `pcr_bringup::jog_device`: its
//! deadman enables, its D-pad, stick or puck gives the direction, its buttons choose the
//! joint and clear a fault. The terminal keeps its command keys (`1`-`8` choose, `c`
//! clears) and its quit keys (`q`, Ctrl-C, end of input) whatever the input, so the jog
//! can always be ended from where it was started.

use std::fmt::Display;
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, TryRecvError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use pcr_bringup::jog::{self, Direction, JogCommand, DIRECTION_KEYS};
use pcr_bringup::jog_device::{DeviceJog, JogDevice};
use pcr_devices::gamepad::{follow_pads, Pads};
use pcr_devices::spacenav::{self, SpnavRead};
use pcr_teleop::input::gamepad::GamepadEvent;
use pcr_teleop::input::spacemouse::SpnavEvent;

use super::key::{HeldKey, Holding, Telltale, Words};

/// The operator of a jog as the jog's loop asks it, once per tick.
pub(super) trait Operator {
    /// True if motion may go on now (the enabling input held by a fresh press); each
    /// change is said on stderr.
    fn engaged(&mut self) -> bool;
    /// The direction asked now, if any.
    fn direction(&mut self) -> Option<Direction>;
    /// The commands given since the last call, in order.
    fn commands(&mut self) -> Vec<JogCommand>;
    /// Disengages until the enabling input is released and pressed again.
    fn stop(&mut self);
    /// True once the jog is to end (quit, or the input is gone for good).
    fn ended(&mut self) -> bool;
    /// The enabling input in words ("key", "deadman").
    fn enabling(&self) -> &'static str;
    /// Packets or readings the device sent that were refused.
    fn rejected(&self) -> u64;
}

/// The held direction key on the terminal.
pub(super) struct KeyOperator(HeldKey);

impl KeyOperator {
    /// Starts reading the terminal: `+`/`-` (and `=`/`_`) hold, the other keys command.
    pub(super) fn start() -> Self {
        Self(HeldKey::start(Holding::Only(&DIRECTION_KEYS)))
    }
}

impl Operator for KeyOperator {
    fn engaged(&mut self) -> bool {
        self.0.engaged()
    }

    fn direction(&mut self) -> Option<Direction> {
        self.0.held_byte().and_then(jog::direction_of_key)
    }

    fn commands(&mut self) -> Vec<JogCommand> {
        terminal_commands(&mut self.0)
    }

    fn stop(&mut self) {
        self.0.stop();
    }

    fn ended(&mut self) -> bool {
        self.0.ended()
    }

    fn enabling(&self) -> &'static str {
        "key"
    }

    fn rejected(&self) -> u64 {
        0
    }
}

/// The command keys typed on `terminal` since the last look.
fn terminal_commands(terminal: &mut HeldKey) -> Vec<JogCommand> {
    terminal
        .commands()
        .into_iter()
        .filter_map(jog::command_of_key)
        .collect()
}

/// What a device's reader thread hands on.
#[derive(Debug)]
pub(super) enum Input<E> {
    /// A decoded event of the device.
    Event(E),
    /// The device went away, in words: braked, every button up.
    Lost(String),
    /// A packet refused, in words.
    Rejected(String),
    /// Something to say, in words.
    Note(&'static str),
}

/// A device's reader thread: its inputs, each with when it arrived; dropping it asks the
/// thread to stop.
pub(super) struct Reader<E> {
    inputs: Receiver<(Instant, Input<E>)>,
    stop: Arc<AtomicBool>,
}

impl<E> Drop for Reader<E> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// The longest wait for a gamepad library to open and list its pads.
const OPEN_TIMEOUT: Duration = Duration::from_secs(5);

/// Opens the gamepads with `open` on a thread of their own (gilrs' context stays on the
/// thread that made it) and follows the first connected one until `stop` is set; why not,
/// when the library does not open, no pad is connected or the thread does not answer.
pub(super) fn open_gamepad<P, E>(
    open: impl FnOnce() -> Result<P, E> + Send + 'static,
    stop: Arc<AtomicBool>,
) -> Result<Reader<GamepadEvent>, String>
where
    P: Pads,
    E: Display,
{
    let (sender, inputs) = mpsc::channel();
    let (ready, opened) = mpsc::channel();
    let thread_stop = stop.clone();
    std::thread::Builder::new()
        .name("pcr-jog-gamepad".into())
        .spawn(move || {
            let mut pads = match open() {
                Ok(pads) => pads,
                Err(e) => {
                    let _ = ready.send(Err(format!("no gamepad support on this machine: {e}")));
                    return;
                }
            };
            if pads.first_connected().is_none() {
                let _ = ready.send(Err(
                    "no gamepad connected (plug one in, or jog with --input key)".to_owned(),
                ));
                return;
            }
            let _ = ready.send(Ok(()));
            follow_pads(&mut pads, &thread_stop, |event| {
                let note = match event {
                    GamepadEvent::Connected => Some("gamepad connected"),
                    GamepadEvent::Disconnected => {
                        Some("gamepad disconnected: braked (its deadman counts as released)")
                    }
                    _ => None,
                };
                if let Some(note) = note {
                    let _ = sender.send((Instant::now(), Input::Note(note)));
                }
                let _ = sender.send((Instant::now(), Input::Event(event)));
            });
        })
        .map_err(|e| format!("cannot start the gamepad's thread: {e}"))?;
    let reader = Reader { inputs, stop };
    match opened.recv_timeout(OPEN_TIMEOUT) {
        Ok(Ok(())) => Ok(reader),
        Ok(Err(why)) => Err(why),
        Err(_) => Err(format!(
            "the gamepad library did not answer within {} s",
            OPEN_TIMEOUT.as_secs()
        )),
    }
}

/// Connects to spacenavd on `socket` and follows it on a thread of its own (reconnecting
/// after a loss); why not, when nothing listens there.
pub(super) fn open_spacemouse(socket: &Path) -> Result<Reader<SpnavEvent>, String> {
    let stream = UnixStream::connect(socket).map_err(|e| {
        format!(
            "no spacenavd on {}: {e} (start spacenavd, or name its socket in $SPNAV_SOCKET or the session's [input] spacenav_socket)",
            socket.display()
        )
    })?;
    let stop = Arc::new(AtomicBool::new(false));
    let (sender, inputs) = mpsc::channel();
    let path = socket.to_owned();
    let thread_stop = stop.clone();
    std::thread::Builder::new()
        .name("pcr-jog-spacenav".into())
        .spawn(move || {
            spacenav::follow(&path, stream, &thread_stop, |read| {
                let input = match read {
                    SpnavRead::Event(event) => Input::Event(event),
                    SpnavRead::Rejected(why) => Input::Rejected(why),
                    SpnavRead::Lost(why) => Input::Lost(format!("{why}: reconnecting")),
                    SpnavRead::Reconnected => {
                        Input::Note("spacenavd connected again: press the deadman to go on")
                    }
                };
                let _ = sender.send((Instant::now(), input));
            });
        })
        .map_err(|e| format!("cannot start spacenavd's thread: {e}"))?;
    Ok(Reader { inputs, stop })
}

/// Starts reading standard input as the terminal of a device's jog: every key a command
/// (nothing holds), `q`, Ctrl-C and the end of input quit.
pub(super) fn terminal() -> HeldKey {
    HeldKey::start(Holding::Only(&[]))
}

/// A device's changes in words.
const DEVICE_WORDS: Words = Words {
    engaged: "deadman held: push a direction to drive",
    stopped: "stopped, braked: release the deadman and press it again to go on",
    released: "deadman released: braked (press and hold it again to go on)",
    unarmed:
        "deadman held since before the start or through a stop: release it and press again to drive",
};

/// A gamepad or a SpaceMouse ([`JogDevice`]) read from its [`Reader`], with the terminal
/// for commands and quitting.
pub(super) struct DeviceOperator<D: JogDevice> {
    jog: DeviceJog<D>,
    reader: Reader<D::Event>,
    terminal: HeldKey,
    start: Instant,
    telltale: Telltale,
    rejected: u64,
    /// The reader thread ended: nothing can engage again.
    gone: bool,
}

impl<D: JogDevice> DeviceOperator<D> {
    /// `device` fed by `reader`; `terminal` gives the command and quit keys (it holds
    /// nothing).
    pub(super) fn new(device: D, reader: Reader<D::Event>, terminal: HeldKey) -> Self {
        Self {
            jog: DeviceJog::new(device),
            reader,
            terminal,
            start: Instant::now(),
            telltale: Telltale::new(&DEVICE_WORDS),
            rejected: 0,
            gone: false,
        }
    }

    /// Feeds what the reader handed on into the device, each at its arrival time.
    fn drain(&mut self) {
        loop {
            match self.reader.inputs.try_recv() {
                Ok((at, input)) => {
                    let now = at.saturating_duration_since(self.start);
                    match input {
                        Input::Event(event) => self.jog.handle(now, event),
                        Input::Lost(why) => {
                            eprintln!("{why}: braked (the deadman counts as released)");
                            self.jog.disconnect();
                        }
                        Input::Rejected(why) => {
                            self.rejected += 1;
                            if self.rejected == 1 {
                                eprintln!("{why}: dropped (the report counts every refusal)");
                            }
                        }
                        Input::Note(words) => eprintln!("{words}"),
                    }
                }
                Err(TryRecvError::Empty) => return,
                Err(TryRecvError::Disconnected) => {
                    if !self.gone {
                        eprintln!("the input device's reader stopped: braked, the jog ends");
                    }
                    self.gone = true;
                    self.jog.disconnect();
                    return;
                }
            }
        }
    }

    fn now(&self) -> Duration {
        self.start.elapsed()
    }
}

impl<D: JogDevice> Operator for DeviceOperator<D> {
    fn engaged(&mut self) -> bool {
        self.drain();
        let now = self.now();
        let engaged = self.jog.engaged(now);
        self.telltale.say(engaged, self.jog.held(now));
        engaged
    }

    fn direction(&mut self) -> Option<Direction> {
        self.drain();
        self.jog.direction(self.now())
    }

    fn commands(&mut self) -> Vec<JogCommand> {
        self.drain();
        let mut commands = terminal_commands(&mut self.terminal);
        commands.extend(self.jog.take_commands());
        commands
    }

    fn stop(&mut self) {
        self.jog.stop();
    }

    fn ended(&mut self) -> bool {
        self.drain();
        self.gone || self.terminal.ended()
    }

    fn enabling(&self) -> &'static str {
        "deadman"
    }

    fn rejected(&self) -> u64 {
        self.rejected
    }
}

#[cfg(test)]
mod tests {
    use pcr_bringup::jog::Joint;
    use pcr_bringup::jog_device::PadJog;
    use pcr_devices::gamepad::fake::{wait, FakePads, Turn};
    use pcr_devices::gamepad::PadEvent;
    use pcr_teleop::input::gamepad::{ButtonId, GamepadMapping};

    use super::super::key::KeyEvent;
    use super::*;

    fn xbox() -> GamepadMapping {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../config/gamepad-xbox-analog.toml");
        match pcr_config::load_gamepad_mapping(path) {
            Ok(mapping) => mapping,
            Err(e) => panic!("the shipped mapping loads: {e}"),
        }
    }

    fn button(button: ButtonId, pressed: bool) -> Turn {
        Turn::Event(PadEvent::Button {
            pad: 1,
            button,
            pressed,
        })
    }

    /// Waits until `check` holds of `operator` (the reader thread runs on its own time).
    fn until<O: Operator>(operator: &mut O, what: &str, check: impl Fn(&mut O) -> bool) {
        let end = Instant::now() + Duration::from_secs(5);
        while !check(operator) {
            assert!(Instant::now() < end, "never: {what}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn a_fake_pad_chooses_enables_directs_and_its_disconnect_brakes_until_a_fresh_press() {
        let stop = Arc::new(AtomicBool::new(false));
        let (first, entered_first, go_first) = wait(PadEvent::Button {
            pad: 1,
            button: ButtonId::RightTrigger,
            pressed: true,
        });
        let (gone, entered_gone, go_gone) = wait(PadEvent::Disconnected(1));
        let (back, entered_back, go_back) = wait(PadEvent::Connected(1));
        let (last, entered_last, go_last) = wait(PadEvent::Connected(2));
        let turns = vec![
            first,
            button(ButtonId::RightTrigger, false),
            button(ButtonId::LeftTrigger2, true),
            button(ButtonId::DPadUp, true),
            gone,
            back,
            button(ButtonId::LeftTrigger2, true),
            last,
        ];
        let fake_stop = stop.clone();
        let reader = match open_gamepad(
            move || Ok::<_, String>(FakePads::new(&[1], turns, fake_stop)),
            stop.clone(),
        ) {
            Ok(reader) => reader,
            Err(why) => panic!("the fake opens: {why}"),
        };
        let (terminal, keys) = HeldKey::fed(Holding::Only(&[]));
        // Silence is `a_silent_pad_brakes_and_needs_a_fresh_press`'s (pcr-bringup): here the
        // loop waits on the test, however long a loaded machine takes.
        let mapping = GamepadMapping {
            stale_after_ms: 60_000,
            ..xbox()
        };
        let mut operator = DeviceOperator::new(PadJog::new(&mapping), reader, terminal);
        // Looked at with nothing held: armed.
        entered_first.recv().ok();
        assert!(!operator.engaged());
        go_first.send(()).ok();
        // The right bumper chose the next joint; the deadman and the D-pad are held.
        entered_gone.recv().ok();
        until(&mut operator, "engaged", |o| o.engaged());
        assert_eq!(operator.direction(), Some(Direction::Out));
        let commands = operator.commands();
        assert_eq!(commands, vec![JogCommand::Next]);
        assert_eq!(commands[0].choice(None), Some(Joint::Leg(0)));
        // The terminal's keys command too.
        keys.send(KeyEvent::Byte(Instant::now(), b'8')).ok();
        until(&mut operator, "the terminal's choice", |o| {
            o.commands() == vec![JogCommand::Choose(Joint::Jaw(1))]
        });
        // Gone: braked at once, and no direction.
        go_gone.send(()).ok();
        entered_back.recv().ok();
        until(&mut operator, "braked", |o| !o.engaged());
        assert_eq!(operator.direction(), None);
        // Back, and the deadman pressed again: the disconnect was a release.
        go_back.send(()).ok();
        entered_last.recv().ok();
        until(&mut operator, "engaged again", |o| o.engaged());
        assert_eq!(operator.direction(), None, "the D-pad was forgotten");
        // A stop (a refused step, a fault) holds until a fresh press.
        operator.stop();
        assert!(!operator.engaged());
        assert!(!operator.ended());
        keys.send(KeyEvent::End).ok();
        until(&mut operator, "ended by the terminal", |o| o.ended());
        drop(operator);
        go_last.send(()).ok();
    }

    #[test]
    fn a_missing_pad_or_gamepad_support_is_said_not_a_panic() {
        let stop = Arc::new(AtomicBool::new(false));
        let fake_stop = stop.clone();
        let none = open_gamepad(
            move || Ok::<_, String>(FakePads::new(&[], vec![Turn::Quiet], fake_stop)),
            stop,
        );
        assert_eq!(
            none.err().as_deref(),
            Some("no gamepad connected (plug one in, or jog with --input key)")
        );
        let unsupported = open_gamepad(
            || Err::<FakePads, _>("no udev here"),
            Arc::new(AtomicBool::new(false)),
        );
        assert_eq!(
            unsupported.err().as_deref(),
            Some("no gamepad support on this machine: no udev here")
        );
    }

    #[test]
    fn an_absent_spacenavd_socket_is_said() {
        let path = std::env::temp_dir().join(format!("pcr-no-spnav-{}.sock", std::process::id()));
        let Err(why) = open_spacemouse(&path) else {
            panic!("nothing listens on {}", path.display());
        };
        assert!(why.starts_with("no spacenavd on "), "{why}");
        assert!(why.contains("$SPNAV_SOCKET"), "{why}");
    }
}
