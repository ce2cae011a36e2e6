//! The held key on standard input that enables motion in the bring-up tools
//! (`pcr_bringup::hold` reads it).
//!
//! A thread reads standard input a byte at a time and passes each byte's arrival time on;
//! the end of input (or Ctrl-C, Ctrl-D, `q` on a terminal) ends it for good. On a terminal,
//! echo, line buffering and the signal keys are switched off while the tool runs, so a
//! held key repeats byte by byte and Ctrl-C is read as a stop rather than killing the tool
//! with a motor running (the board's watchdog would stop it, 200 ms later); the terminal is
//! restored on drop.

use std::io::Read;
use std::os::fd::AsFd;
use std::sync::mpsc::{self, Receiver, TryRecvError};
use std::time::{Duration, Instant};

use nix::sys::termios::{self, LocalFlags, SetArg, SpecialCharacterIndices, Termios};
use pcr_bringup::hold::{Deadman, Hold, HoldTiming};

/// Bytes that stop the tool when read: Ctrl-C, Ctrl-D, `q`.
const STOP_BYTES: [u8; 3] = [0x03, 0x04, b'q'];

/// What the reader thread saw.
pub(super) enum KeyEvent {
    /// A byte arrived at this instant.
    Byte(Instant, u8),
    /// The input ended.
    End,
}

/// Which bytes hold (the others are commands, kept for [`HeldKey::commands`]).
#[derive(Debug, Clone, Copy)]
pub(super) enum Holding {
    /// Any key holds.
    AnyKey,
    /// Only these bytes hold.
    Only(&'static [u8]),
}

/// The operator's held key, fed into a [`Deadman`].
pub(super) struct HeldKey {
    events: Receiver<KeyEvent>,
    holding: Holding,
    /// Bytes that do not hold, in order, not yet taken.
    commands: Vec<u8>,
    deadman: Deadman,
    start: Instant,
    /// The terminal's settings before we changed them, to restore on drop.
    restore: Option<Termios>,
    telltale: Telltale,
}

impl HeldKey {
    /// Starts reading standard input (switching a terminal to byte-at-a-time input);
    /// `holding` says which bytes are the held key.
    pub(super) fn start(holding: Holding) -> Self {
        let restore = raw_terminal();
        let (sender, events) = mpsc::channel();
        let key = Self::reading(holding, events, restore);
        std::thread::spawn(move || {
            let mut stdin = std::io::stdin().lock();
            let mut byte = [0u8; 1];
            loop {
                match stdin.read(&mut byte) {
                    Ok(1) if !STOP_BYTES.contains(&byte[0]) => {
                        if sender
                            .send(KeyEvent::Byte(Instant::now(), byte[0]))
                            .is_err()
                        {
                            return;
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    _ => {
                        let _ = sender.send(KeyEvent::End);
                        return;
                    }
                }
            }
        });
        key
    }

    /// A key read from `events`, restoring `restore` on drop.
    fn reading(holding: Holding, events: Receiver<KeyEvent>, restore: Option<Termios>) -> Self {
        Self {
            events,
            holding,
            commands: Vec::new(),
            deadman: Deadman::new(HoldTiming::default()),
            start: Instant::now(),
            restore,
            telltale: Telltale::new(&KEY_WORDS),
        }
    }

    /// A key fed by a test through the returned sender instead of standard input.
    #[cfg(test)]
    pub(super) fn fed(holding: Holding) -> (Self, mpsc::Sender<KeyEvent>) {
        let (sender, events) = mpsc::channel();
        (Self::reading(holding, events, None), sender)
    }

    /// True if motion may go on now: the key is held by a press made after the tool was
    /// ready (or after the last [`HeldKey::stop`]). Each change is said on stderr.
    pub(super) fn engaged(&mut self) -> bool {
        self.drain();
        let now = self.start.elapsed();
        let engaged = self.deadman.engaged(now);
        let held = self.deadman.key_mut().state(now) == Hold::Held;
        self.telltale.say(engaged, held);
        engaged
    }

    /// Disengages until the key is released and pressed again.
    pub(super) fn stop(&mut self) {
        self.deadman.stop();
    }

    /// The byte of the key held (or pressed), if any.
    pub(super) fn held_byte(&self) -> Option<u8> {
        self.deadman.byte()
    }

    /// The bytes read since the last call that are not the held key, in order.
    pub(super) fn commands(&mut self) -> Vec<u8> {
        self.drain();
        std::mem::take(&mut self.commands)
    }

    /// True once the input ended: nothing will engage again.
    pub(super) fn ended(&mut self) -> bool {
        self.drain();
        self.deadman.ended()
    }

    /// Waits up to `timeout` for the input to end or a byte to arrive (so a tool that
    /// only waits for a press does not spin).
    pub(super) fn wait(&mut self, timeout: Duration) {
        match self.events.recv_timeout(timeout) {
            Ok(event) => self.take(event),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => self.deadman.key_mut().end(),
        }
    }

    fn drain(&mut self) {
        loop {
            match self.events.try_recv() {
                Ok(event) => self.take(event),
                Err(TryRecvError::Empty) => return,
                Err(TryRecvError::Disconnected) => {
                    self.deadman.key_mut().end();
                    return;
                }
            }
        }
    }

    fn take(&mut self, event: KeyEvent) {
        match event {
            KeyEvent::Byte(at, byte) => match self.holding {
                Holding::Only(bytes) if !bytes.contains(&byte) => self.commands.push(byte),
                _ => {
                    let t = at.saturating_duration_since(self.start);
                    self.deadman.key_mut().key(t, byte);
                }
            },
            KeyEvent::End => self.deadman.key_mut().end(),
        }
    }
}

/// What an enabling input's changes are said with ([`Telltale`]).
pub(super) struct Words {
    /// It engaged.
    pub(super) engaged: &'static str,
    /// It disengaged while held: a stop.
    pub(super) stopped: &'static str,
    /// It was released.
    pub(super) released: &'static str,
    /// It is held but not armed (held since the start or through a stop).
    pub(super) unarmed: &'static str,
}

/// The held key's words.
const KEY_WORDS: Words = Words {
    engaged: "key held: driving",
    stopped: "stopped, braked: release the key and press it again to go on",
    released: "key released: braked (hold a key again to go on)",
    unarmed:
        "key held since before the prompt or through a stop: release it and press again to drive",
};

/// Says each change of an enabling input on stderr, once.
pub(super) struct Telltale {
    words: &'static Words,
    /// Engaged at the last look.
    was_engaged: bool,
    /// Held but not armed at the last look (said once per such hold).
    told_unarmed: bool,
}

impl Telltale {
    /// Nothing said yet, `words` to say it with.
    pub(super) fn new(words: &'static Words) -> Self {
        Self {
            words,
            was_engaged: false,
            told_unarmed: false,
        }
    }

    /// The input is `engaged` or not, and `held` or not, now: says what changed.
    pub(super) fn say(&mut self, engaged: bool, held: bool) {
        let unarmed = !engaged && held;
        match (self.was_engaged, engaged) {
            (false, true) => eprintln!("{}", self.words.engaged),
            (true, false) if held => eprintln!("{}", self.words.stopped),
            (true, false) => eprintln!("{}", self.words.released),
            (false, false) if unarmed && !self.told_unarmed => {
                eprintln!("{}", self.words.unarmed)
            }
            _ => {}
        }
        self.told_unarmed = unarmed;
        self.was_engaged = engaged;
    }
}

impl Drop for HeldKey {
    fn drop(&mut self) {
        if let Some(saved) = &self.restore {
            let _ = termios::tcsetattr(std::io::stdin().as_fd(), SetArg::TCSANOW, saved);
        }
    }
}

/// Switches a terminal on standard input to byte-at-a-time input without echo or signal
/// keys; the settings to restore, or `None` when standard input is no terminal.
fn raw_terminal() -> Option<Termios> {
    let stdin = std::io::stdin();
    let saved = termios::tcgetattr(stdin.as_fd()).ok()?;
    let mut raw = saved.clone();
    raw.local_flags
        .remove(LocalFlags::ICANON | LocalFlags::ECHO | LocalFlags::ISIG);
    raw.control_chars[SpecialCharacterIndices::VMIN as usize] = 1;
    raw.control_chars[SpecialCharacterIndices::VTIME as usize] = 0;
    termios::tcsetattr(stdin.as_fd(), SetArg::TCSANOW, &raw).ok()?;
    Some(saved)
}
