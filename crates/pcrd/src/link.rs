//! The serial link to the actuator board, on its own threads (serialport is blocking).
//!
//! A session thread owns the port: it opens it (retrying with exponential backoff) and
//! then runs host sessions on it one after another (docs/protocol.md v2): each handshake
//! picks a fresh session id, says HELLO with it until a READY carrying it arrives, sends
//! CONFIG_BOARD, one CONFIG_ACTUATOR and one CONFIG_POSITIONING per actuator (each ACKed,
//! resent with a new seq when unanswered), and only then is the link `Up`. While up it
//! reads frames: TELEMETRY becomes the core's [`Telemetry`]; an unsolicited READY,
//! TELEMETRY of another session or board time running backwards means the board reset
//! or another host took it, which ends the session and starts the next handshake (a loop,
//! not a recursion); a read error or no frame for `lost_after_silent_ticks` ticks is link
//! loss, which closes the port. A writer thread sends what the tick hands it (setpoints,
//! BRAKE, FAULT_ACK) at once, so the tick never waits on the port: it `try_send`s into a
//! bounded queue that drops and counts when full.

use std::io::{ErrorKind, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard, TryLockError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pcr_config::session::{BoardSection, LinkSection};
use pcr_link::message::{
    ActuatorConfig, BoardConfig, ErrorReply, FaultAck, Faults, Hello, PositioningConfig, Ready,
};
use pcr_link::{
    encode, fresh_session_id, Decoder, DropCounts, Frame, Message, ResetDetector, ResetEvidence,
};
use pcr_teleop::board::CABLES;
use pcr_teleop::settings::ActuatorSettings;
use pcr_teleop::{LinkStatus, Setpoints, Telemetry};

use crate::board_frames::{
    actuator_configs, board_config, positioning_configs, setpoints_message, telemetry_sample, Homes,
};

/// Protocol version this daemon speaks (docs/protocol.md).
pub const PROTOCOL_VERSION: u8 = 2;

/// Everything the link needs to know, resolved from the config and command line.
#[derive(Debug, Clone)]
pub struct LinkOptions {
    /// Serial device or pty path.
    pub port: String,
    /// `[link]`.
    pub link: LinkSection,
    /// CONFIG_BOARD.
    pub board: BoardConfig,
    /// CONFIG_ACTUATOR, one per actuator (step limits from `[board.leg|cable] max_step_um`).
    pub actuators: Vec<ActuatorConfig>,
    /// CONFIG_POSITIONING, one per actuator.
    pub positioning: Vec<PositioningConfig>,
    /// Where home lies on each stroke.
    pub homes: Homes,
    /// The tick period (link loss is counted in ticks).
    pub tick: Duration,
    /// The daemon's clock origin (telemetry is stamped against it).
    pub origin: Instant,
}

impl LinkOptions {
    /// Options from the config sections.
    pub fn new(
        port: String,
        link: LinkSection,
        board: &BoardSection,
        actuators: &ActuatorSettings,
        cable_legs: &[usize; CABLES],
        tick: Duration,
        origin: Instant,
    ) -> Self {
        Self {
            port,
            link,
            board: board_config(board),
            actuators: actuator_configs(board, actuators),
            positioning: positioning_configs(board, cable_legs),
            homes: Homes::of(actuators),
            tick,
            origin,
        }
    }
}

/// Counters of the link, for status and record.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// Completed handshakes (READY for our new session id, then every CONFIG ACKed), the
    /// first one included. Incremented exactly once per completed handshake, in the same
    /// step that sets the status `Up`, and never otherwise: the core latches LinkLost
    /// whenever this changes while the link is up, which is how a board reset (or a
    /// takeover by another host) shorter than one tick is still caught.
    pub handshakes: u64,
    /// Link losses detected (read error or silence while up; the port is reopened).
    pub losses: u64,
    /// Sessions ended while up by a board reset or another host's session (unsolicited
    /// READY, TELEMETRY of another session id, board time going back); each one is
    /// followed by a new handshake on the same port.
    pub board_resets: u64,
    /// Valid frames received (any type, any state).
    pub frames_received: u64,
    /// HELLO frames sent.
    pub hellos_sent: u64,
    /// TELEMETRY frames received (and delivered) while up.
    pub telemetry: u64,
    /// SETPOINTS written to the port.
    pub setpoints_sent: u64,
    /// Setpoints the writer refused to encode (a target not finite, or not an i32 of
    /// micrometres): nothing was written for them.
    pub setpoints_refused: u64,
    /// BRAKE frames written to the port (the one at stop included).
    pub brakes_sent: u64,
    /// Outgoing messages dropped because the writer queue was full or the link not in a
    /// state to send them (SETPOINTS and FAULT_ACK need `Up`; BRAKE an open port whose
    /// board has sent READY).
    pub outgoing_dropped: u64,
    /// CONFIG_* frames resent because no ACK came within `command_timeout_ms`.
    pub config_retries: u64,
    /// ERROR replies from the board.
    pub board_errors: u64,
    /// FAULT frames from the board.
    pub board_faults: u64,
    /// Incoming frames dropped by the decoder (corrupted bytes), by reason.
    pub decode_drops: DropCounts,
}

#[derive(Debug, Default)]
struct Shared {
    status: Option<LinkStatus>,
    /// A port is open and the board on it has sent a READY: BRAKE may be written.
    board_ready: bool,
    session_id: u32,
    telemetry: Option<Telemetry>,
    last_board_frame: Option<pcr_link::message::Telemetry>,
    counters: LinkCounters,
    last_error: Option<String>,
}

/// What the tick reads from the link each tick.
#[derive(Debug, Clone)]
pub struct LinkSnapshot {
    /// Link status now.
    pub status: LinkStatus,
    /// Telemetry of the current session that arrived since the previous snapshot (the
    /// newest); never one of an earlier session.
    pub telemetry: Option<Telemetry>,
    /// The raw frame of that telemetry, for the record.
    pub board_frame: Option<pcr_link::message::Telemetry>,
    /// Session id of the last completed handshake (0 before the first).
    pub session_id: u32,
    /// Counters.
    pub counters: LinkCounters,
    /// The last link error, if any.
    pub last_error: Option<String>,
}

enum Outgoing {
    Setpoints(Setpoints),
    Brake,
    FaultAck,
}

struct Writer {
    port: Box<dyn serialport::SerialPort>,
    seq: u16,
}

impl Writer {
    fn send(&mut self, message: &Message) -> std::io::Result<()> {
        let wire = encode(self.seq, message)
            .map_err(|e| std::io::Error::new(ErrorKind::InvalidInput, e.to_string()))?;
        self.port.write_all(&wire)?;
        self.seq = self.seq.wrapping_add(1);
        Ok(())
    }
}

type WriterSlot = Arc<Mutex<Option<Writer>>>;

/// The running link: two threads and the state they share with the tick.
pub struct Link {
    shared: Arc<Mutex<Shared>>,
    writer: WriterSlot,
    outgoing: Option<SyncSender<Outgoing>>,
    /// Set first at stop: the writer thread writes nothing more, the final BRAKE is last.
    quiet: Arc<AtomicBool>,
    /// Set after the final BRAKE: the session thread closes the port and ends.
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Link").finish_non_exhaustive()
    }
}

/// Outgoing messages the tick may queue before the writer catches up.
const OUTGOING_QUEUE: usize = 4;
/// How long one blocking read may take (bounds stop and loss detection latency).
const READ_SLICE: Duration = Duration::from_millis(5);
/// Resends of an unanswered CONFIG_* before the handshake fails.
const CONFIG_RETRIES: u32 = 3;
/// Handshakes in a row that a READY in the middle of the configuration may restart.
const HANDSHAKE_ATTEMPTS: u32 = 3;
/// Longest wait at stop for the final BRAKE to be written.
const FINAL_BRAKE_WAIT: Duration = Duration::from_millis(100);

fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panicked holder leaves plain data behind; keep going with it.
    mutex
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl Link {
    /// Starts the session and writer threads; the link comes up by itself (watch
    /// [`LinkSnapshot::status`]) and reconnects by itself after losses.
    pub fn start(options: LinkOptions) -> std::io::Result<Self> {
        let shared = Arc::new(Mutex::new(Shared::default()));
        let quiet = Arc::new(AtomicBool::new(false));
        let stop = Arc::new(AtomicBool::new(false));
        let writer: WriterSlot = Arc::new(Mutex::new(None));
        let (outgoing, inbox) = mpsc::sync_channel(OUTGOING_QUEUE);
        let writer_thread = {
            let (writer, shared, quiet, homes) =
                (writer.clone(), shared.clone(), quiet.clone(), options.homes);
            std::thread::Builder::new()
                .name("pcrd-link-tx".into())
                .spawn(move || write_loop(&inbox, &writer, &shared, &quiet, &homes))?
        };
        let session_thread = {
            let (shared, writer, stop) = (shared.clone(), writer.clone(), stop.clone());
            std::thread::Builder::new()
                .name("pcrd-link".into())
                .spawn(move || Session::new(options, shared, writer, stop).run())?
        };
        Ok(Self {
            shared,
            writer,
            outgoing: Some(outgoing),
            quiet,
            stop,
            threads: vec![session_thread, writer_thread],
        })
    }

    /// The link's state now; takes the telemetry that arrived since the last call (so a
    /// tick sees each sample once). Never blocks on the port.
    pub fn snapshot(&self) -> LinkSnapshot {
        let mut shared = lock(&self.shared);
        LinkSnapshot {
            status: shared.status.unwrap_or(LinkStatus::Down),
            telemetry: shared.telemetry.take(),
            board_frame: shared.last_board_frame.take(),
            session_id: shared.session_id,
            counters: shared.counters,
            last_error: shared.last_error.clone(),
        }
    }

    /// Queues setpoints for the board. Written only while `Up`; dropped and counted
    /// (`outgoing_dropped`) when the queue is full or the link is not up, refused and
    /// counted (`setpoints_refused`) when a target has no micrometre value.
    pub fn send_setpoints(&self, setpoints: Setpoints) {
        self.queue(Outgoing::Setpoints(setpoints));
    }

    /// Queues a BRAKE: the board brakes every motor at once (`running` goes `idle`). Written
    /// whenever a port is open and its board has sent READY, up or still handshaking, so
    /// the tick can brake a board it has no session with; dropped and counted otherwise.
    pub fn brake(&self) {
        self.queue(Outgoing::Brake);
    }

    /// Queues a FAULT_ACK clearing every latched board fault (written only while `Up`).
    pub fn acknowledge_faults(&self) {
        self.queue(Outgoing::FaultAck);
    }

    fn queue(&self, message: Outgoing) {
        let Some(outgoing) = &self.outgoing else {
            return;
        };
        match outgoing.try_send(message) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                lock(&self.shared).counters.outgoing_dropped += 1;
            }
        }
    }

    /// Stops the link: if a port is open, writes one BRAKE as the last frame (waiting at
    /// most ~100 ms for the port), then closes the port and joins both threads. Anything
    /// still queued is not written. Dropping the link does the same.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if self.threads.is_empty() {
            return;
        }
        self.quiet.store(true, Ordering::SeqCst);
        self.final_brake();
        self.stop.store(true, Ordering::SeqCst);
        self.outgoing = None;
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
    }

    /// Writes one BRAKE if a port is open, waiting at most [`FINAL_BRAKE_WAIT`] for the
    /// writer (another thread may be in the middle of a write).
    fn final_brake(&self) {
        let deadline = Instant::now() + FINAL_BRAKE_WAIT;
        let mut slot = loop {
            match self.writer.try_lock() {
                Ok(slot) => break slot,
                Err(TryLockError::Poisoned(poisoned)) => break poisoned.into_inner(),
                Err(TryLockError::WouldBlock) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(TryLockError::WouldBlock) => {
                    lock(&self.shared).last_error = Some("stop: no BRAKE, port busy".into());
                    return;
                }
            }
        };
        let Some(writer) = slot.as_mut() else {
            return;
        };
        let result = writer.send(&Message::Brake);
        drop(slot);
        let mut shared = lock(&self.shared);
        match result {
            Ok(()) => shared.counters.brakes_sent += 1,
            Err(e) => shared.last_error = Some(format!("stop: BRAKE not written: {e}")),
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// May `message` be written now? SETPOINTS and FAULT_ACK only in a configured session,
/// BRAKE as soon as the board on the open port has sent READY.
fn allowed(message: &Outgoing, shared: &Shared) -> bool {
    match message {
        Outgoing::Brake => shared.board_ready,
        Outgoing::Setpoints(_) | Outgoing::FaultAck => shared.status == Some(LinkStatus::Up),
    }
}

fn write_loop(
    inbox: &Receiver<Outgoing>,
    writer: &WriterSlot,
    shared: &Arc<Mutex<Shared>>,
    quiet: &AtomicBool,
    homes: &Homes,
) {
    for message in inbox {
        // Checked under the writer lock: once stop holds it for the final BRAKE, nothing
        // queued before can follow it.
        let mut slot = lock(writer);
        if quiet.load(Ordering::SeqCst) {
            continue;
        }
        let Some(port) = slot.as_mut().filter(|_| allowed(&message, &lock(shared))) else {
            lock(shared).counters.outgoing_dropped += 1;
            continue;
        };
        let wire = match &message {
            Outgoing::Setpoints(s) => match setpoints_message(homes, s) {
                Ok(body) => Message::Setpoints(body),
                Err(e) => {
                    tracing::error!(%e, seq = s.seq, "setpoints refused");
                    let mut shared = lock(shared);
                    shared.counters.setpoints_refused += 1;
                    shared.last_error = Some(format!("setpoints refused: {e}"));
                    continue;
                }
            },
            Outgoing::Brake => Message::Brake,
            Outgoing::FaultAck => Message::FaultAck(FaultAck {
                clear_mask: Faults::ALL,
            }),
        };
        let result = port.send(&wire);
        drop(slot);
        let mut shared = lock(shared);
        match (result, &message) {
            (Ok(()), Outgoing::Setpoints(_)) => shared.counters.setpoints_sent += 1,
            (Ok(()), Outgoing::Brake) => shared.counters.brakes_sent += 1,
            (Ok(()), Outgoing::FaultAck) => {}
            // The session thread sees the loss on its next read and reconnects.
            (Err(e), _) => shared.last_error = Some(format!("write: {e}")),
        }
    }
}

/// Why the port's sessions ended.
enum End {
    /// Link lost while up: reopen at once.
    Lost(String),
    /// A handshake failed: reopen after the backoff.
    HandshakeFailed(String),
    /// [`Link::stop`].
    Stopped,
}

/// How one session ended.
enum Served {
    /// The board reset or serves another session: handshake again on this port.
    SessionEnded(String),
    /// The port's sessions are over.
    End(End),
}

/// How one handshake attempt ended, when it did not fail.
enum Attempt {
    /// Configured and up.
    Done,
    /// A READY arrived while configuring (the board reset or took another HELLO): the
    /// configuration sent so far no longer counts.
    Interrupted(String),
}

/// What came back for one command.
enum Answer {
    Acked,
    Silence,
    Ready(Ready),
}

struct Session {
    options: LinkOptions,
    shared: Arc<Mutex<Shared>>,
    writer: WriterSlot,
    stop: Arc<AtomicBool>,
    decoder: Decoder,
    detector: ResetDetector,
}

impl Session {
    fn new(
        options: LinkOptions,
        shared: Arc<Mutex<Shared>>,
        writer: WriterSlot,
        stop: Arc<AtomicBool>,
    ) -> Self {
        Self {
            options,
            shared,
            writer,
            stop,
            decoder: Decoder::new(),
            detector: ResetDetector::new(),
        }
    }

    fn stopped(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    fn set_status(&self, status: LinkStatus) {
        let mut shared = lock(&self.shared);
        if shared.status != Some(status) {
            tracing::info!(?status, port = %self.options.port, "link");
        }
        shared.status = Some(status);
    }

    fn fail(&self, error: String) {
        tracing::warn!(port = %self.options.port, %error, "link");
        lock(&self.shared).last_error = Some(error);
    }

    fn run(mut self) {
        let min = Duration::from_millis(self.options.link.reconnect_min_ms);
        let max = Duration::from_millis(self.options.link.reconnect_max_ms);
        let mut backoff = min;
        while !self.stopped() {
            self.set_status(LinkStatus::Down);
            let end = match self.open() {
                Ok(port) => self.serve_port(port),
                Err(error) => End::HandshakeFailed(error),
            };
            self.close_port();
            match end {
                End::Stopped => break,
                End::Lost(why) => {
                    backoff = min;
                    lock(&self.shared).counters.losses += 1;
                    self.fail(format!("link lost: {why}"));
                }
                End::HandshakeFailed(why) => {
                    self.fail(why);
                    self.sleep(backoff);
                    backoff = (backoff * 2).min(max);
                }
            }
        }
        self.close_port();
        self.set_status(LinkStatus::Down);
    }

    fn sleep(&self, total: Duration) {
        let until = Instant::now() + total;
        while !self.stopped() && Instant::now() < until {
            std::thread::sleep(READ_SLICE);
        }
    }

    /// Opens the port and hands a clone to the writer; the returned port is the reading end.
    fn open(&mut self) -> Result<Box<dyn serialport::SerialPort>, String> {
        let port = serialport::new(&self.options.port, self.options.link.baud)
            .timeout(READ_SLICE)
            .open()
            .map_err(|e| format!("cannot open {}: {e}", self.options.port))?;
        let writer = port
            .try_clone()
            .map_err(|e| format!("cannot clone {}: {e}", self.options.port))?;
        *lock(&self.writer) = Some(Writer {
            port: writer,
            seq: 0,
        });
        self.decoder.reset();
        Ok(port)
    }

    fn close_port(&self) {
        *lock(&self.writer) = None;
        lock(&self.shared).board_ready = false;
    }

    /// Sessions on one open port, one after another: handshake, serve until the session
    /// ends, handshake again (only the first one waits the reset grace).
    fn serve_port(&mut self, mut port: Box<dyn serialport::SerialPort>) -> End {
        let mut grace = true;
        loop {
            if let Err(error) = self.handshake(&mut port, grace) {
                return if self.stopped() {
                    End::Stopped
                } else {
                    End::HandshakeFailed(error)
                };
            }
            grace = false;
            match self.serve(&mut port) {
                Served::SessionEnded(why) => {
                    tracing::warn!(why, "board session ended: handshaking again");
                    lock(&self.shared).counters.board_resets += 1;
                }
                Served::End(end) => return end,
            }
        }
    }

    /// A full handshake; restarted (new session id, no grace) when a READY interrupts the
    /// configuration, at most [`HANDSHAKE_ATTEMPTS`] times.
    fn handshake(
        &mut self,
        port: &mut Box<dyn serialport::SerialPort>,
        grace: bool,
    ) -> Result<(), String> {
        let mut grace = grace;
        for _ in 0..HANDSHAKE_ATTEMPTS {
            match self.attempt_handshake(port, grace)? {
                Attempt::Done => return Ok(()),
                Attempt::Interrupted(why) => {
                    tracing::warn!(why, "handshake interrupted: starting over");
                    grace = false;
                }
            }
        }
        Err(format!(
            "handshake interrupted {HANDSHAKE_ATTEMPTS} times by READY"
        ))
    }

    /// HELLO with a fresh session id until its READY, then the configuration. Telemetry of
    /// the previous session is forgotten first, and none is delivered until `Up`.
    fn attempt_handshake(
        &mut self,
        port: &mut Box<dyn serialport::SerialPort>,
        grace: bool,
    ) -> Result<Attempt, String> {
        {
            let mut shared = lock(&self.shared);
            shared.status = Some(LinkStatus::Handshaking);
            shared.telemetry = None;
            shared.last_board_frame = None;
        }
        tracing::info!(port = %self.options.port, "link handshaking");
        let session_id = fresh_session_id();
        let ready = self.await_ready(port, session_id, grace)?;
        self.check_ready(&ready)?;
        if let Some(why) = self.configure(port)? {
            return Ok(Attempt::Interrupted(why));
        }
        self.detector = ResetDetector::for_session(session_id);
        {
            let mut shared = lock(&self.shared);
            shared.session_id = session_id;
            shared.counters.handshakes += 1;
            shared.status = Some(LinkStatus::Up);
        }
        tracing::info!(session_id, port = %self.options.port, "link up");
        Ok(Attempt::Done)
    }

    /// After the reset grace (when `grace`), HELLO every `hello_interval_ms` until a READY
    /// carrying `session_id` arrives. A READY of another session (the boot READY) shows
    /// the firmware runs: it ends the grace at once.
    fn await_ready(
        &mut self,
        port: &mut Box<dyn serialport::SerialPort>,
        session_id: u32,
        grace: bool,
    ) -> Result<Ready, String> {
        let link = self.options.link.clone();
        let start = Instant::now();
        let deadline = start + Duration::from_millis(link.ready_timeout_ms);
        let mut next_hello =
            start + Duration::from_millis(if grace { link.reset_grace_ms } else { 0 });
        let mut said_hello = false;
        loop {
            if self.stopped() {
                return Err("stopped".into());
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(format!(
                    "no READY for session {session_id:#010x} within {} ms",
                    link.ready_timeout_ms
                ));
            }
            if now >= next_hello {
                // A leading delimiter ends whatever half frame the board may hold.
                self.write_raw(&[0])?;
                self.send(&Message::Hello(Hello { session_id }))?;
                lock(&self.shared).counters.hellos_sent += 1;
                said_hello = true;
                next_hello = now + Duration::from_millis(link.hello_interval_ms);
            }
            for frame in self.read_frames(port)? {
                let Message::Ready(ready) = frame.message else {
                    continue;
                };
                lock(&self.shared).board_ready = true;
                if ready.session_id == session_id {
                    return Ok(ready);
                }
                if !said_hello {
                    next_hello = Instant::now();
                }
            }
        }
    }

    fn check_ready(&self, ready: &Ready) -> Result<(), String> {
        if ready.protocol_version != PROTOCOL_VERSION {
            return Err(format!(
                "board speaks protocol {}, this daemon {PROTOCOL_VERSION}",
                ready.protocol_version
            ));
        }
        if usize::from(ready.actuator_count) != self.options.actuators.len() {
            return Err(format!(
                "board has {} actuators, the config {}",
                ready.actuator_count,
                self.options.actuators.len()
            ));
        }
        tracing::info!(
            firmware = %format!("{}.{}.{}", ready.firmware_major, ready.firmware_minor, ready.firmware_patch),
            reset_cause = ready.reset_cause,
            session_id = ready.session_id,
            "board ready"
        );
        Ok(())
    }

    /// Every CONFIG the board needs in this session. `Ok(Some(why))` when a READY
    /// interrupted it.
    fn configure(
        &mut self,
        port: &mut Box<dyn serialport::SerialPort>,
    ) -> Result<Option<String>, String> {
        let mut commands = vec![Message::ConfigBoard(self.options.board)];
        commands.extend(
            self.options
                .actuators
                .iter()
                .map(|a| Message::ConfigActuator(*a)),
        );
        commands.extend(
            self.options
                .positioning
                .iter()
                .map(|p| Message::ConfigPositioning(*p)),
        );
        for command in commands {
            if let Some(ready) = self.command_with_retries(port, &command)? {
                return Ok(Some(format!(
                    "READY (session {:#010x}) during the configuration",
                    ready.session_id
                )));
            }
        }
        Ok(None)
    }

    /// Sends `message` until it is ACKed: resent with a new seq up to [`CONFIG_RETRIES`]
    /// times when no answer comes within `command_timeout_ms` (each resend counted).
    /// `Ok(Some(ready))` when a READY came instead.
    fn command_with_retries(
        &mut self,
        port: &mut Box<dyn serialport::SerialPort>,
        message: &Message,
    ) -> Result<Option<Ready>, String> {
        for attempt in 0..=CONFIG_RETRIES {
            if attempt > 0 {
                lock(&self.shared).counters.config_retries += 1;
            }
            match self.command(port, message)? {
                Answer::Acked => return Ok(None),
                Answer::Ready(ready) => return Ok(Some(ready)),
                Answer::Silence => {}
            }
        }
        Err(format!(
            "no ACK for message type {:#04x} after {} tries",
            message.msg_type(),
            CONFIG_RETRIES + 1
        ))
    }

    /// Sends `message` once and waits `command_timeout_ms` for its ACK (an ERROR for it
    /// fails the handshake).
    fn command(
        &mut self,
        port: &mut Box<dyn serialport::SerialPort>,
        message: &Message,
    ) -> Result<Answer, String> {
        let seq = self.next_seq();
        self.send(message)?;
        let deadline = Instant::now() + Duration::from_millis(self.options.link.command_timeout_ms);
        while Instant::now() < deadline {
            if self.stopped() {
                return Err("stopped".into());
            }
            for frame in self.read_frames(port)? {
                match frame.message {
                    Message::Ack(ack) if ack.acked_seq == seq => return Ok(Answer::Acked),
                    Message::Error(ErrorReply {
                        rejected_seq, code, ..
                    }) if rejected_seq == seq => {
                        return Err(format!("board refused {message:?}: {code:?}"))
                    }
                    Message::Ready(ready) => return Ok(Answer::Ready(ready)),
                    _ => {}
                }
            }
        }
        Ok(Answer::Silence)
    }

    fn next_seq(&self) -> u16 {
        lock(&self.writer).as_ref().map_or(0, |w| w.seq)
    }

    fn send(&self, message: &Message) -> Result<(), String> {
        match lock(&self.writer).as_mut() {
            Some(writer) => writer.send(message).map_err(|e| format!("write: {e}")),
            None => Err("port closed".into()),
        }
    }

    fn write_raw(&self, bytes: &[u8]) -> Result<(), String> {
        match lock(&self.writer).as_mut() {
            Some(writer) => writer
                .port
                .write_all(bytes)
                .map_err(|e| format!("write: {e}")),
            None => Err("port closed".into()),
        }
    }

    /// Reads for at most one slice; returns the valid frames (invalid ones are counted).
    fn read_frames(
        &mut self,
        port: &mut Box<dyn serialport::SerialPort>,
    ) -> Result<Vec<Frame>, String> {
        let mut buffer = [0u8; 512];
        let n = match port.read(&mut buffer) {
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
                ) =>
            {
                0
            }
            Err(e) => return Err(format!("read: {e}")),
        };
        let frames: Vec<Frame> = self
            .decoder
            .feed(&buffer[..n])
            .filter_map(Result::ok)
            .collect();
        let mut shared = lock(&self.shared);
        shared.counters.decode_drops = self.decoder.drops();
        shared.counters.frames_received += frames.len() as u64;
        drop(shared);
        Ok(frames)
    }

    /// Reads frames while up, until the session ends, the link is lost or stop.
    fn serve(&mut self, port: &mut Box<dyn serialport::SerialPort>) -> Served {
        let silent_limit = self.options.tick * self.options.link.lost_after_silent_ticks;
        let mut last_frame = Instant::now();
        loop {
            if self.stopped() {
                return Served::End(End::Stopped);
            }
            let frames = match self.read_frames(port) {
                Ok(frames) => frames,
                Err(e) => return Served::End(End::Lost(e)),
            };
            if !frames.is_empty() {
                last_frame = Instant::now();
            } else if last_frame.elapsed() > silent_limit {
                let why = format!("no frame for {} ms", silent_limit.as_millis());
                return Served::End(End::Lost(why));
            }
            for frame in frames {
                if let Some(evidence) = self.detector.observe(&frame.message) {
                    return Served::SessionEnded(describe(&evidence));
                }
                self.handle(frame);
            }
        }
    }

    /// One frame of the current session.
    fn handle(&mut self, frame: Frame) {
        match frame.message {
            Message::Telemetry(t) => {
                let received_at = self.options.origin.elapsed();
                let sample = telemetry_sample(&self.options.homes, &t, received_at);
                let mut shared = lock(&self.shared);
                shared.counters.telemetry += 1;
                shared.telemetry = sample.or(shared.telemetry);
                shared.last_board_frame = Some(t);
            }
            Message::Fault(f) => {
                tracing::warn!(
                    faults = f.faults.0,
                    actuators = f.actuator_mask,
                    "board fault"
                );
                lock(&self.shared).counters.board_faults += 1;
            }
            Message::Error(e) => {
                tracing::debug!(code = ?e.code, seq = e.rejected_seq, "board error");
                lock(&self.shared).counters.board_errors += 1;
            }
            _ => {}
        }
    }
}

/// Why a session ended, for the log and `last_error`.
fn describe(evidence: &ResetEvidence) -> String {
    match evidence {
        ResetEvidence::Ready(ready) => format!(
            "unsolicited READY (session {:#010x}, reset cause {:#04x})",
            ready.session_id, ready.reset_cause
        ),
        ResetEvidence::ClockWentBack { before_ms, now_ms } => {
            format!("board time went back from {before_ms} ms to {now_ms} ms")
        }
        ResetEvidence::OtherSession { ours, theirs } => {
            format!("telemetry of session {theirs:#010x}, ours is {ours:#010x}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pcr_board::Command;

    fn wait_for(link: &Link, what: &str, done: impl Fn(&LinkSnapshot) -> bool) -> LinkSnapshot {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let snapshot = link.snapshot();
            if done(&snapshot) {
                return snapshot;
            }
            assert!(Instant::now() < deadline, "{what}: {snapshot:?}");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn hold() -> Setpoints {
        Setpoints {
            seq: 1,
            legs_m: [0.0; 6],
            cables_m: [0.0; CABLES],
            jaw_rad: [0.0; 2],
        }
    }

    /// Against the emulated board: a session id per handshake, non-finite setpoints refused
    /// and counted, BRAKE written, a board reset caught as a new handshake, BRAKE at stop.
    #[test]
    fn sessions_refused_setpoints_brake_and_reset_against_the_emulated_board() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml");
        let (_, session) = pcr_config::load_session(path).unwrap();
        let emulator =
            pcr_board::emulate::start(&session.teleop.gripper, session.link.baud).unwrap();
        let mut link_section = session.link.clone();
        link_section.reset_grace_ms = 0;
        let link = Link::start(LinkOptions::new(
            emulator.link_path().display().to_string(),
            link_section,
            &session.board,
            &session.teleop.actuators,
            &session.teleop.gripper.cable_legs,
            Duration::from_millis(40),
            Instant::now(),
        ))
        .unwrap();
        let up = wait_for(&link, "link up", |s| s.status == LinkStatus::Up);
        assert_eq!(up.counters.handshakes, 1);
        assert_ne!(up.session_id, 0);
        let mut nan = hold();
        nan.legs_m[3] = f64::NAN;
        link.send_setpoints(nan);
        let refused = wait_for(&link, "refused", |s| s.counters.setpoints_refused == 1);
        assert_eq!(
            refused.counters.setpoints_sent, 0,
            "nothing written for NaN"
        );
        link.send_setpoints(hold());
        wait_for(&link, "sent", |s| s.counters.setpoints_sent == 1);
        link.brake();
        wait_for(&link, "brake", |s| s.counters.brakes_sent == 1);
        emulator.send(Command::Reset);
        let again = wait_for(&link, "new session", |s| {
            s.counters.handshakes == 2 && s.status == LinkStatus::Up
        });
        assert_eq!(again.counters.board_resets, 1);
        assert_ne!(again.session_id, up.session_id);
        let shared = link.shared.clone();
        link.stop();
        assert_eq!(lock(&shared).counters.brakes_sent, 2, "BRAKE at stop");
        emulator.stop().unwrap();
    }
}
