//! Blocking serial transport for tools and tests: opens a serial device or pseudo-terminal
//! and drives a [`Session`] on it from the calling thread (the daemon drives the same
//! session from its own threads, pcrd). Frames of the session come back from
//! [`BoardLink::recv`]; commands wait for their ACK.

use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

use crate::codec::{DropCounts, Frame};
use crate::frame::EncodeError;
use crate::message::{ActuatorConfig, BoardConfig, ErrorCode, Message, PositioningConfig, Ready};
use crate::port::{open_port, OpenError};
use crate::session::{
    CommandError, Configuration, Event, HandshakeError, LinkCounters, Loss, Retry, SendError,
    Session, SessionSettings, SessionState, DEFAULT_COMMAND_TRIES,
};

/// How the link opens and waits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkSettings {
    /// UART baud rate (ignored by pseudo-terminals).
    pub baud_rate: u32,
    /// After opening, listen this long for the boot READY of a board that resets on open
    /// before sending anything (bytes sent while the Mega's bootloader runs can keep it
    /// there); a boot READY ends the wait at once.
    pub reset_grace: Duration,
    /// Then send HELLO this often until READY arrives.
    pub hello_interval: Duration,
    /// Give up waiting for READY after this long (from opening).
    pub ready_timeout: Duration,
    /// Resend a CONFIG frame of [`BoardLink::configure`] after this long without its ACK.
    pub command_timeout: Duration,
    /// Tries of each CONFIG frame of [`BoardLink::configure`].
    pub command_tries: u32,
    /// No frame at all for this long is a lost link (a tool decides itself how long it
    /// waits for a frame: the default is long).
    pub silent_loss: Duration,
}

/// [`LinkSettings::silent_loss`] by default: an idle board sends TELEMETRY at least every
/// 100 ms, so ten seconds without any frame is a dead line even at several percent of
/// corrupted bytes.
pub const TOOL_SILENT_LOSS: Duration = Duration::from_secs(10);

impl Default for LinkSettings {
    /// Real hardware: 115200 baud, 2 s bootloader grace, HELLO every 250 ms, 5 s timeout,
    /// CONFIG resent after 100 ms (20 tries), lost after [`TOOL_SILENT_LOSS`] of silence.
    fn default() -> Self {
        let session = SessionSettings::default();
        Self {
            baud_rate: 115_200,
            reset_grace: session.reset_grace,
            hello_interval: session.hello_interval,
            ready_timeout: session.ready_timeout,
            command_timeout: session.command_timeout,
            command_tries: DEFAULT_COMMAND_TRIES,
            silent_loss: TOOL_SILENT_LOSS,
        }
    }
}

impl LinkSettings {
    fn session(&self) -> SessionSettings {
        SessionSettings {
            reset_grace: self.reset_grace,
            hello_interval: self.hello_interval,
            ready_timeout: self.ready_timeout,
            command_timeout: self.command_timeout,
            command_tries: self.command_tries,
            silent_loss: self.silent_loss,
        }
    }
}

/// What can go wrong on the link.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The device could not be opened.
    #[error(transparent)]
    Open {
        /// Why, and whether it is permanent.
        #[from]
        source: OpenError,
    },
    /// Reading or writing failed (e.g. the board was unplugged).
    #[error("serial I/O failed: {0}")]
    Io(#[from] std::io::Error),
    /// No READY for our session within the timeout.
    #[error("no READY for our session from the board within {0:?}")]
    ReadyTimeout(Duration),
    /// The handshake failed otherwise (a CONFIG never ACKed, a board that does not match).
    #[error("handshake failed: {0}")]
    Handshake(HandshakeError),
    /// The up link went silent.
    #[error("link lost: {0}")]
    Lost(Loss),
    /// No ACK or ERROR for a command within the timeout.
    #[error("no answer to frame {seq} within {waited:?}")]
    NoAnswer {
        /// Seq of the unanswered frame.
        seq: u16,
        /// How long we waited.
        waited: Duration,
    },
    /// The board refused a command.
    #[error("board refused frame {seq}: {code:?}")]
    Refused {
        /// Seq of the refused frame.
        seq: u16,
        /// The board's reason.
        code: ErrorCode,
    },
    /// The session could not send the message now.
    #[error(transparent)]
    Send(#[from] SendError),
    /// A message could not be encoded.
    #[error(transparent)]
    Encode(#[from] EncodeError),
}

impl From<HandshakeError> for LinkError {
    fn from(e: HandshakeError) -> Self {
        match e {
            HandshakeError::NoReady { waited, .. } => Self::ReadyTimeout(waited),
            HandshakeError::Refused { code, .. } => Self::Refused { seq: 0, code },
            other => Self::Handshake(other),
        }
    }
}

/// How long one read call may block, so deadlines are kept to within this.
const READ_SLICE: Duration = Duration::from_millis(5);

/// An open link to one board.
pub struct BoardLink {
    port: Box<dyn serialport::SerialPort>,
    session: Session,
    frames: VecDeque<Frame>,
    answers: VecDeque<Result<(), CommandError>>,
    ready: Option<Ready>,
    config_tries: u32,
}

impl std::fmt::Debug for BoardLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BoardLink")
            .field("port", &self.port.name())
            .field("session", &self.session)
            .finish_non_exhaustive()
    }
}

impl BoardLink {
    /// Opens `path` (a serial device or a pty) and starts a session: after the reset
    /// grace, HELLO until the READY of a fresh session id. Nothing is configured: the
    /// board obeys no SETPOINTS until [`BoardLink::configure`] has run too.
    pub fn open(path: &str, settings: &LinkSettings) -> Result<(Self, Ready), LinkError> {
        let port = open_port(path, settings.baud_rate, READ_SLICE)?;
        let mut link = Self {
            port,
            session: Session::new(settings.session(), Configuration::default()),
            frames: VecDeque::new(),
            answers: VecDeque::new(),
            ready: None,
            config_tries: settings.command_tries.max(1),
        };
        link.session.connect(Instant::now(), true);
        let ready = link.until_up()?;
        Ok((link, ready))
    }

    /// Starts a new session with a fresh id on the open port (no grace). The board then
    /// needs [`BoardLink::configure`] again.
    pub fn handshake(&mut self) -> Result<Ready, LinkError> {
        self.session.connect(Instant::now(), false);
        self.frames.clear();
        self.until_up()
    }

    /// The id of the session the last handshake started.
    pub fn session_id(&self) -> u32 {
        self.session.session_id()
    }

    /// Sends the configuration the board needs in every session before it obeys SETPOINTS:
    /// CONFIG_BOARD, then one CONFIG_ACTUATOR per actuator and one CONFIG_POSITIONING per
    /// entry of `positioning` (none keeps the board's defaults), each ACKed, each resent on
    /// its own after `timeout` without an answer (the settings' `command_tries` tries).
    pub fn configure(
        &mut self,
        board: BoardConfig,
        actuators: &[ActuatorConfig],
        positioning: &[PositioningConfig],
        timeout: Duration,
    ) -> Result<(), LinkError> {
        let tries = self.config_tries;
        let commands = Configuration::new(board, actuators, positioning).commands;
        for command in commands {
            self.command_with(command, Retry { timeout, tries })?;
        }
        Ok(())
    }

    /// Sends `message` with the next sequence number; returns that number.
    pub fn send(&mut self, message: &Message) -> Result<u16, LinkError> {
        let seq = self.session.send(message)?;
        self.flush()?;
        Ok(seq)
    }

    /// The next frame of the session from the board, or `None` if none arrived within
    /// `timeout`. Invalid frames are dropped and counted (see [`BoardLink::drops`]).
    pub fn recv(&mut self, timeout: Duration) -> Result<Option<Frame>, LinkError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(frame) = self.frames.pop_front() {
                return Ok(Some(frame));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            self.step()?;
        }
    }

    /// Sends a command (CONFIG_*, SAVE_CONFIG, FAULT_ACK) once and waits up to `timeout`
    /// for its ACK. Frames that arrive meanwhile stay queued for [`BoardLink::recv`].
    pub fn command(&mut self, message: &Message, timeout: Duration) -> Result<(), LinkError> {
        self.command_with(message.clone(), Retry { timeout, tries: 1 })
    }

    /// Frames dropped on the way in, by reason.
    pub fn drops(&self) -> DropCounts {
        self.session.counters().decode_drops
    }

    /// Everything the session counted.
    pub fn counters(&self) -> LinkCounters {
        self.session.counters()
    }

    fn command_with(&mut self, message: Message, retry: Retry) -> Result<(), LinkError> {
        let seq = self.session.command(Instant::now(), message, retry)?;
        self.flush()?;
        let waited = retry.timeout * retry.tries;
        loop {
            if let Some(answer) = self.answers.pop_front() {
                return match answer {
                    Ok(()) => Ok(()),
                    Err(CommandError::Refused(code)) => Err(LinkError::Refused { seq, code }),
                    Err(_) => Err(LinkError::NoAnswer { seq, waited }),
                };
            }
            self.step()?;
        }
    }

    fn until_up(&mut self) -> Result<Ready, LinkError> {
        self.ready = None;
        loop {
            if let Some(ready) = self
                .ready
                .filter(|_| self.session.state() == SessionState::Up)
            {
                return Ok(ready);
            }
            self.step()?;
        }
    }

    /// One turn: write what the session has, read for at most a slice, feed the session
    /// the bytes and the time, take its events.
    fn step(&mut self) -> Result<(), LinkError> {
        self.flush()?;
        let mut buf = [0u8; 512];
        let n = match self.port.read(&mut buf) {
            Ok(n) => n,
            Err(e) if is_timeout(&e) => 0,
            Err(e) => {
                self.session.disconnected(&e.to_string());
                return Err(LinkError::Io(e));
            }
        };
        let now = Instant::now();
        self.session.receive(now, &buf[..n]);
        self.session.poll(now);
        self.flush()?;
        self.take_events()
    }

    fn flush(&mut self) -> Result<(), LinkError> {
        while let Some(bytes) = self.session.poll_transmit() {
            if let Err(e) = self.port.write_all(&bytes) {
                self.session.write_failed();
                return Err(LinkError::Io(e));
            }
        }
        Ok(())
    }

    fn take_events(&mut self) -> Result<(), LinkError> {
        while let Some(event) = self.session.poll_event() {
            match event {
                Event::Up { ready, .. } => self.ready = Some(ready),
                Event::Frame(frame) => self.frames.push_back(frame),
                Event::CommandDone { outcome, .. } => self.answers.push_back(outcome),
                Event::SessionEnded { .. } => {}
                Event::Lost(loss) => return Err(LinkError::Lost(loss)),
                Event::HandshakeFailed(e) => return Err(e.into()),
            }
        }
        Ok(())
    }
}

fn is_timeout(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
    )
}
