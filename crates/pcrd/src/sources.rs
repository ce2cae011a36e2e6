//! Operator input sources at the daemon's edge: each feeds one of pcr-teleop's sans-IO
//! decoders and yields an [`OperatorCommand`] per tick.
//!
//! Device I/O runs off the tick: the gamepad on its own OS thread (gilrs is not
//! async; the loop is `pcr_devices::gamepad`'s), spacenavd, the pose stream and
//! stdin as tokio tasks. They hand raw events to the tick through bounded channels
//! that drop and count when full; the tick drains them, stamps them with its clock
//! and asks the decoder for the command.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use nalgebra::{Isometry3, Vector3};
use pcr_teleop::input::gamepad::{Gamepad, GamepadEvent, GamepadMapping};
use pcr_teleop::input::playlist::{CoreFeedback, PlaylistPlayer, PlaylistTick, Visit};
use pcr_teleop::input::pose_stream::{
    ForceFeedback, LineError, LineFramer, PoseStream, PoseStreamSettings,
};
use pcr_teleop::input::script::{ScriptPlayer, StepCommand, Timeline};
use pcr_teleop::input::spacemouse::{SpaceMouse, SpaceMouseSettings, SpnavEvent, SpnavFramer};
use pcr_teleop::{OperatorCommand, TeleopState};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::sync::{mpsc, watch};

use crate::replay::{RecordedSource, Replay, ReplayClock};
use pcr_devices::gamepad;

/// Which input drives the robot (`--input`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum InputSpec {
    /// A gamepad through gilrs.
    Gamepad,
    /// A SpaceMouse through spacenavd.
    SpaceMouse,
    /// Newline-delimited JSON poses on a loopback socket.
    Pose(PoseAddr),
    /// Newline-delimited JSON poses on standard input.
    Stdin,
    /// A scripted session (timeline file).
    Script(PathBuf),
    /// The input of a recording (MCAP file), replayed on its original timing.
    Replay(PathBuf),
    /// An experiment's playlist (TOML file), enabled by `[experiment]`'s hold or bench
    /// mode.
    Experiment(PathBuf),
}

/// Where a pose stream listens (loopback only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseAddr {
    /// `pose:HOST:PORT` or `pose:tcp:HOST:PORT`: one client at a time.
    Tcp(SocketAddr),
    /// `pose:udp:HOST:PORT`: one or more lines per datagram.
    Udp(SocketAddr),
}

/// A `--input` value that is not one of the forms.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("input `{0}`: expected gamepad, spacemouse, pose:[tcp:|udp:]ADDR (loopback), stdin, script:FILE, replay:FILE.mcap or experiment:FILE")]
pub struct InputSpecError(String);

impl FromStr for InputSpec {
    type Err = InputSpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || InputSpecError(s.to_owned());
        match s {
            "gamepad" => return Ok(Self::Gamepad),
            "spacemouse" => return Ok(Self::SpaceMouse),
            "stdin" => return Ok(Self::Stdin),
            _ => {}
        }
        if let Some(file) = s.strip_prefix("script:").filter(|f| !f.is_empty()) {
            return Ok(Self::Script(PathBuf::from(file)));
        }
        if let Some(file) = s.strip_prefix("replay:").filter(|f| !f.is_empty()) {
            return Ok(Self::Replay(PathBuf::from(file)));
        }
        if let Some(file) = s.strip_prefix("experiment:").filter(|f| !f.is_empty()) {
            return Ok(Self::Experiment(PathBuf::from(file)));
        }
        let addr = s.strip_prefix("pose:").ok_or_else(bad)?;
        let (udp, addr) = match addr.split_once(':') {
            Some(("udp", rest)) => (true, rest),
            Some(("tcp", rest)) => (false, rest),
            _ => (false, addr),
        };
        let addr: SocketAddr = addr.parse().map_err(|_| bad())?;
        if !addr.ip().is_loopback() {
            return Err(bad());
        }
        Ok(Self::Pose(if udp {
            PoseAddr::Udp(addr)
        } else {
            PoseAddr::Tcp(addr)
        }))
    }
}

/// A raw event from a device task.
#[derive(Debug, Clone)]
pub enum RawInput {
    /// A gamepad event.
    Gamepad(GamepadEvent),
    /// A spacenavd event.
    Spnav(SpnavEvent),
    /// The device (connection, stream) went away.
    Lost,
    /// One line of a pose stream.
    Line(String),
    /// A script step took effect.
    Script(StepCommand),
    /// Input refused at the edge or by the decoder (recorded so an auditor sees it).
    Rejected(RejectedInput),
}

/// A refused line or packet: why, and the start of what was received.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RejectedInput {
    /// Why it was refused (the decoder's or the framer's words).
    pub reason: String,
    /// The first [`EXCERPT_CHARS`] characters of it (empty for binary or over-long input).
    pub excerpt: String,
}

/// How much of a refused line is kept for the log and the record.
pub const EXCERPT_CHARS: usize = 120;

impl RejectedInput {
    /// A refusal of `text` for `reason`.
    pub fn new(reason: impl ToString, text: &str) -> Self {
        Self {
            reason: reason.to_string(),
            excerpt: text.chars().take(EXCERPT_CHARS).collect(),
        }
    }
}

/// Raw events that may queue between two ticks before new ones are dropped.
const INPUT_QUEUE: usize = 1024;

/// How often at most a refused input is logged (the others are counted and summed up
/// in the next log line).
const REJECTION_LOG_PERIOD: Duration = Duration::from_secs(1);

/// Counters of an input source, shared with its device task.
#[derive(Debug, Default)]
struct InputCounters {
    events: AtomicU64,
    dropped: AtomicU64,
    rejected: AtomicU64,
    losses: AtomicU64,
}

/// What an input source has seen so far: for the status line, the record and the
/// closing log line.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InputStats {
    /// Raw events the decoder accepted.
    pub events: u64,
    /// Raw events dropped because the tick's queue was full.
    pub dropped: u64,
    /// Lines or packets refused (framing, UTF-8, JSON, NaN, quaternion, order).
    pub rejected: u64,
    /// Times the device or its connection went away.
    pub losses: u64,
}

/// The decoder of a live device.
#[derive(Debug)]
enum DeviceDecoder {
    Gamepad(Gamepad),
    SpaceMouse(SpaceMouse),
    Pose(PoseStream),
}

impl DeviceDecoder {
    /// Feeds one raw event; why not, when it does not fit this device.
    fn decode(&mut self, now: Duration, event: &RawInput) -> Result<(), String> {
        match (self, event) {
            (Self::Gamepad(pad), RawInput::Gamepad(e)) => pad.handle(now, *e),
            (Self::Gamepad(pad), RawInput::Lost) => pad.handle(now, GamepadEvent::Disconnected),
            (Self::SpaceMouse(mouse), RawInput::Spnav(e)) => mouse.handle(now, *e),
            (Self::SpaceMouse(mouse), RawInput::Lost) => mouse.disconnect(),
            (Self::Pose(stream), RawInput::Line(line)) => {
                stream.handle_line(now, line).map_err(|e| e.to_string())?;
            }
            (Self::Pose(stream), RawInput::Lost) => stream.disconnect(),
            (_, RawInput::Rejected(r)) => return Err(r.reason.clone()),
            (_, other) => return Err(format!("not an event of this device: {other:?}")),
        }
        Ok(())
    }

    fn command(&mut self, now: Duration) -> OperatorCommand {
        match self {
            Self::Gamepad(pad) => pad.command(now),
            Self::SpaceMouse(mouse) => mouse.command(now),
            Self::Pose(stream) => stream.command(now),
        }
    }
}

/// A device's task or thread, stopped when the source is dropped.
#[derive(Debug)]
struct DeviceTask {
    events: mpsc::Receiver<RawInput>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// The force feedback line for a TCP pose-stream client, newest only.
    feedback: Option<watch::Sender<String>>,
}

impl Drop for DeviceTask {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// A replayed recording's decoder: script steps, or the recorded device's.
#[derive(Debug)]
enum ReplayDecoder {
    /// The script step in force.
    Steps(Option<StepCommand>),
    Device(DeviceDecoder),
}

/// What drives the robot: a live device, a script, or a recording's input.
#[derive(Debug)]
enum Kind {
    Live {
        decoder: DeviceDecoder,
        task: DeviceTask,
    },
    Script(ScriptPlayer),
    Replay {
        decoder: ReplayDecoder,
        clock: ReplayClock,
    },
    Experiment {
        player: PlaylistPlayer,
        /// The input whose deadman enables the playlist (none in bench mode).
        hold: Option<Box<Source>>,
        /// The core after the last tick.
        core: CoreFeedback,
    },
}

/// The active input source: what it is, its counters and its raw events of the last
/// drain.
#[derive(Debug)]
pub struct Source {
    kind: Kind,
    counters: Arc<InputCounters>,
    rejections_log: RateLimited,
    /// Raw events due this tick, before decoding (kept to reuse its allocation).
    due: Vec<RawInput>,
    /// Raw events of the last drain, for the record (refused ones as
    /// [`RawInput::Rejected`]).
    pub last_events: Vec<RawInput>,
}

/// What a source needs from the config.
#[derive(Debug, Clone)]
pub struct SourceSettings {
    /// The gamepad mapping (required for `gamepad`).
    pub gamepad: Option<GamepadMapping>,
    /// SpaceMouse settings.
    pub spacemouse: SpaceMouseSettings,
    /// spacenavd's socket.
    pub spacenav_socket: PathBuf,
    /// Pose stream settings.
    pub pose_stream: PoseStreamSettings,
}

/// Why a source could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// `gamepad` without a mapping.
    #[error("input gamepad needs [input] gamepad_mapping in the config")]
    NoGamepadMapping,
    /// A socket could not be bound.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// A script or a replay has no device, built with [`Source::script`] or
    /// [`Source::replay`].
    #[error("a script or replay has no device to start")]
    NotLive,
    /// A thread could not be spawned.
    #[error("cannot start the input thread: {0}")]
    Spawn(std::io::Error),
}

impl Source {
    /// A scripted session.
    pub fn script(timeline: Timeline) -> Self {
        Self::of(Kind::Script(ScriptPlayer::new(timeline)))
    }

    /// The replay of a recording's input on ticks of `period`, decoded as its
    /// source was.
    pub fn replay(
        replay: Replay,
        period: Duration,
        settings: &SourceSettings,
    ) -> Result<Self, SourceError> {
        let decoder = match replay.source {
            RecordedSource::Script => ReplayDecoder::Steps(None),
            RecordedSource::Gamepad => ReplayDecoder::Device(DeviceDecoder::Gamepad(Gamepad::new(
                gamepad_mapping(settings)?,
            ))),
            RecordedSource::SpaceMouse => ReplayDecoder::Device(DeviceDecoder::SpaceMouse(
                SpaceMouse::new(settings.spacemouse.clone()),
            )),
            RecordedSource::Pose => ReplayDecoder::Device(DeviceDecoder::Pose(PoseStream::new(
                settings.pose_stream.clone(),
            ))),
        };
        let clock = ReplayClock::new(replay, period);
        Ok(Self::of(Kind::Replay { decoder, clock }))
    }

    /// An experiment's playlist, enabled by the deadman of `hold` (a live source) or,
    /// with none, by the player's bench mode.
    pub fn experiment(player: PlaylistPlayer, hold: Option<Source>, home: Isometry3<f64>) -> Self {
        let counters = hold
            .as_ref()
            .map_or_else(Arc::default, |h| h.counters.clone());
        let core = CoreFeedback {
            state: TeleopState::Disconnected,
            target: home,
        };
        Self::with_counters(
            Kind::Experiment {
                player,
                hold: hold.map(Box::new),
                core,
            },
            counters,
        )
    }

    /// Tells an experiment's playlist where the core stands after a tick (nothing for
    /// other sources).
    pub fn observe_core(&mut self, state: TeleopState, target: Isometry3<f64>) {
        if let Kind::Experiment { core, .. } = &mut self.kind {
            *core = CoreFeedback { state, target };
        }
    }

    /// An experiment's playlist state after the last command (none for other sources).
    pub fn experiment_tick(&self) -> Option<PlaylistTick> {
        match &self.kind {
            Kind::Experiment { player, .. } => Some(player.tick()),
            _ => None,
        }
    }

    /// An experiment's visits in playing order (none for other sources).
    pub fn experiment_visits(&self) -> Option<&[Visit]> {
        match &self.kind {
            Kind::Experiment { player, .. } => Some(player.visits()),
            _ => None,
        }
    }

    /// True when a bench-mode experiment was ended by a fault.
    pub fn experiment_aborted(&self) -> bool {
        matches!(&self.kind, Kind::Experiment { player, .. } if player.is_aborted())
    }

    fn of(kind: Kind) -> Self {
        Self::with_counters(kind, Arc::default())
    }

    fn with_counters(kind: Kind, counters: Arc<InputCounters>) -> Self {
        Self {
            kind,
            counters,
            rejections_log: RateLimited::new(REJECTION_LOG_PERIOD),
            due: Vec::new(),
            last_events: Vec::new(),
        }
    }

    /// Starts the device side of a live source (needs a tokio runtime).
    pub async fn live(spec: &InputSpec, settings: &SourceSettings) -> Result<Self, SourceError> {
        let decoder = match spec {
            InputSpec::Script(_) | InputSpec::Replay(_) | InputSpec::Experiment(_) => {
                return Err(SourceError::NotLive)
            }
            InputSpec::Gamepad => DeviceDecoder::Gamepad(Gamepad::new(gamepad_mapping(settings)?)),
            InputSpec::SpaceMouse => {
                DeviceDecoder::SpaceMouse(SpaceMouse::new(settings.spacemouse.clone()))
            }
            InputSpec::Pose(_) | InputSpec::Stdin => {
                DeviceDecoder::Pose(PoseStream::new(settings.pose_stream.clone()))
            }
        };
        let (tx, events) = mpsc::channel(INPUT_QUEUE);
        let counters = Arc::new(InputCounters::default());
        let feed = Feed {
            tx,
            counters: counters.clone(),
        };
        let mut task = DeviceTask {
            events,
            stop: Arc::new(AtomicBool::new(false)),
            thread: None,
            feedback: None,
        };
        start_device(spec, settings, feed, &mut task).await?;
        Ok(Self::with_counters(Kind::Live { decoder, task }, counters))
    }

    /// Sends a TCP pose-stream client (the source's, or an experiment's hold) the force
    /// to render at `now`: the sensed tip force, `None` with no fresh estimate
    /// ([`ForceFeedback`]). Other sources have no one to send it to.
    pub fn feed_back(&self, now: Duration, force_n: Option<Vector3<f64>>) {
        match &self.kind {
            Kind::Live {
                decoder: DeviceDecoder::Pose(stream),
                task:
                    DeviceTask {
                        feedback: Some(feedback),
                        ..
                    },
            } => {
                feedback.send_replace(ForceFeedback::new(now, force_n, stream.settings()).line());
            }
            Kind::Experiment {
                hold: Some(hold), ..
            } => hold.feed_back(now, force_n),
            _ => {}
        }
    }

    /// Starts a scripted or replayed session's timeline at `now` (once; nothing for
    /// a live device).
    pub fn start(&mut self, now: Duration) {
        match &mut self.kind {
            Kind::Script(player) => player.start(now),
            Kind::Replay { clock, .. } => clock.start(),
            Kind::Live { .. } | Kind::Experiment { .. } => {}
        }
    }

    /// Feeds every raw event that arrived (or, for a script or replay, is due) to
    /// the decoder, stamped `now`; they are kept in [`Self::last_events`].
    pub fn drain(&mut self, now: Duration) {
        self.last_events.clear();
        // The buffer is kept between ticks: draining allocates only when a tick brings
        // more events than any before.
        let mut due = std::mem::take(&mut self.due);
        match &mut self.kind {
            Kind::Script(player) => due.extend(player.newly_in_force(now).map(RawInput::Script)),
            Kind::Replay { clock, .. } => {
                clock.advance();
                due.extend(std::iter::from_fn(|| clock.next_due()));
            }
            Kind::Live { task, .. } => {
                due.extend(std::iter::from_fn(|| task.events.try_recv().ok()))
            }
            Kind::Experiment { hold, .. } => {
                if let Some(hold) = hold {
                    hold.drain(now);
                    self.last_events.append(&mut hold.last_events);
                }
            }
        }
        for event in due.drain(..) {
            self.decode(now, event);
        }
        self.due = due;
    }

    fn decode(&mut self, now: Duration, event: RawInput) {
        let decoded = match (&mut self.kind, &event) {
            (Kind::Script(_), RawInput::Script(_)) => Ok(()),
            (
                Kind::Replay {
                    decoder: ReplayDecoder::Steps(in_force),
                    ..
                },
                RawInput::Script(step),
            ) => {
                *in_force = Some(*step);
                Ok(())
            }
            (
                Kind::Replay {
                    decoder: ReplayDecoder::Steps(_),
                    ..
                },
                RawInput::Lost,
            ) => Ok(()),
            (
                Kind::Live { decoder, .. }
                | Kind::Replay {
                    decoder: ReplayDecoder::Device(decoder),
                    ..
                },
                event,
            ) => decoder.decode(now, event),
            (_, RawInput::Rejected(r)) => Err(r.reason.clone()),
            (_, other) => Err(format!("not an event of this source: {other:?}")),
        };
        let counters = &self.counters;
        let event = match decoded {
            Ok(()) if matches!(event, RawInput::Lost) => {
                counters.losses.fetch_add(1, Ordering::Relaxed);
                event
            }
            Ok(()) => {
                counters.events.fetch_add(1, Ordering::Relaxed);
                event
            }
            Err(reason) => {
                counters.rejected.fetch_add(1, Ordering::Relaxed);
                let rejected = match event {
                    RawInput::Rejected(r) => r,
                    RawInput::Line(line) => RejectedInput::new(reason, &line),
                    other => RejectedInput::new(reason, &format!("{other:?}")),
                };
                self.log_rejection(now, &rejected);
                RawInput::Rejected(rejected)
            }
        };
        self.last_events.push(event);
    }

    fn log_rejection(&mut self, now: Duration, rejected: &RejectedInput) {
        if let Some(suppressed) = self.rejections_log.admit(now) {
            tracing::warn!(
                reason = %rejected.reason,
                input = %rejected.excerpt,
                also_rejected_since_last_warning = suppressed,
                "input refused"
            );
        }
    }

    /// The source's command at `now` (stop once a script or replay has ended).
    pub fn command(&mut self, now: Duration) -> OperatorCommand {
        if self.is_finished(now) {
            return OperatorCommand::stop();
        }
        match &mut self.kind {
            Kind::Experiment { player, hold, core } => {
                let held = hold
                    .as_mut()
                    .map_or_else(OperatorCommand::stop, |h| h.command(now));
                player.command(now, &held, core)
            }
            Kind::Script(player) => player.command(now),
            Kind::Replay {
                decoder: ReplayDecoder::Steps(in_force),
                ..
            } => in_force.map_or_else(OperatorCommand::stop, |s| s.command()),
            Kind::Replay {
                decoder: ReplayDecoder::Device(decoder),
                ..
            }
            | Kind::Live { decoder, .. } => decoder.command(now),
        }
    }

    /// True when a scripted or replayed session has run to its end (never for live
    /// devices).
    pub fn is_finished(&self, now: Duration) -> bool {
        match &self.kind {
            Kind::Replay { clock, .. } => clock.is_finished(),
            Kind::Script(player) => player.is_finished(now),
            Kind::Experiment { player, .. } => player.is_finished(),
            Kind::Live { .. } => false,
        }
    }

    /// True for a scripted or replayed session (it starts once the board is up).
    pub fn is_timed(&self) -> bool {
        !matches!(self.kind, Kind::Live { .. })
    }

    /// The counters so far.
    pub fn stats(&self) -> InputStats {
        let c = &self.counters;
        InputStats {
            events: c.events.load(Ordering::Relaxed),
            dropped: c.dropped.load(Ordering::Relaxed),
            rejected: c.rejected.load(Ordering::Relaxed),
            losses: c.losses.load(Ordering::Relaxed),
        }
    }
}

fn gamepad_mapping(settings: &SourceSettings) -> Result<GamepadMapping, SourceError> {
    settings
        .gamepad
        .clone()
        .ok_or(SourceError::NoGamepadMapping)
}

/// Starts the task or thread that reads the device of `spec` into `feed`.
async fn start_device(
    spec: &InputSpec,
    settings: &SourceSettings,
    feed: Feed,
    task: &mut DeviceTask,
) -> Result<(), SourceError> {
    match spec {
        InputSpec::Gamepad => {
            let stop = task.stop.clone();
            let thread = std::thread::Builder::new()
                .name("pcrd-gamepad".into())
                .spawn(move || {
                    gamepad::run(gamepad::GilrsPads::open, &stop, |event| {
                        feed.send(RawInput::Gamepad(event));
                    });
                })
                .map_err(SourceError::Spawn)?;
            task.thread = Some(thread);
        }
        InputSpec::SpaceMouse => {
            tokio::spawn(spacenav_task(settings.spacenav_socket.clone(), feed));
        }
        InputSpec::Pose(PoseAddr::Tcp(addr)) => {
            let listener = tokio::net::TcpListener::bind(addr)
                .await
                .map_err(|source| SourceError::Bind {
                    addr: *addr,
                    source,
                })?;
            let (feedback, lines) = watch::channel(String::new());
            task.feedback = Some(feedback);
            tokio::spawn(tcp_task(listener, feed, lines));
        }
        InputSpec::Pose(PoseAddr::Udp(addr)) => {
            let socket =
                tokio::net::UdpSocket::bind(addr)
                    .await
                    .map_err(|source| SourceError::Bind {
                        addr: *addr,
                        source,
                    })?;
            tokio::spawn(udp_task(socket, feed));
        }
        InputSpec::Stdin => {
            tokio::spawn(async move {
                if let Err(e) = lines_task(tokio::io::stdin(), &feed).await {
                    tracing::warn!(%e, "stdin pose stream: read failed");
                }
                tracing::warn!("stdin pose stream ended");
                feed.send(RawInput::Lost);
            });
        }
        InputSpec::Script(_) | InputSpec::Replay(_) | InputSpec::Experiment(_) => {
            return Err(SourceError::NotLive)
        }
    }
    Ok(())
}

/// Admits one event per period and counts the ones in between.
#[derive(Debug, Clone, Copy)]
struct RateLimited {
    period: Duration,
    last: Option<Duration>,
    suppressed: u64,
}

impl RateLimited {
    fn new(period: Duration) -> Self {
        Self {
            period,
            last: None,
            suppressed: 0,
        }
    }

    /// `Some(suppressed since the last admitted)` when an event at `now` may be logged.
    fn admit(&mut self, now: Duration) -> Option<u64> {
        if self
            .last
            .is_some_and(|last| now.saturating_sub(last) < self.period)
        {
            self.suppressed += 1;
            return None;
        }
        self.last = Some(now);
        Some(std::mem::take(&mut self.suppressed))
    }
}

/// The sending side of a source's queue.
#[derive(Debug, Clone)]
struct Feed {
    tx: mpsc::Sender<RawInput>,
    counters: Arc<InputCounters>,
}

impl Feed {
    fn send(&self, event: RawInput) {
        if self.tx.try_send(event).is_err() {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Hands over one line of the framer, refused ones as [`RawInput::Rejected`].
    fn line(&self, line: Result<&str, LineError>) {
        self.send(match line {
            Ok(text) => RawInput::Line(text.to_owned()),
            Err(e) => RawInput::Rejected(RejectedInput::new(e, "")),
        });
    }
}

/// Reads newline-delimited lines until the end of the stream (or a read error, which
/// is returned), each bounded in length and checked for UTF-8 ([`LineFramer`]), and
/// hands each to `each`: the pose stream's and the DAQ bridge's reader.
pub(crate) async fn read_lines(
    mut reader: impl AsyncRead + Unpin,
    mut each: impl FnMut(Result<&str, LineError>),
) -> std::io::Result<()> {
    let mut framer = LineFramer::default();
    let mut buffer = [0u8; 4096];
    loop {
        let n = reader.read(&mut buffer).await?;
        if n == 0 {
            framer.finish(&mut each);
            return Ok(());
        }
        framer.push(&buffer[..n], &mut each);
    }
}

/// [`read_lines`] into a source's queue.
async fn lines_task(reader: impl AsyncRead + Unpin, feed: &Feed) -> std::io::Result<()> {
    read_lines(reader, |line| feed.line(line)).await
}

async fn tcp_task(
    listener: tokio::net::TcpListener,
    feed: Feed,
    feedback: watch::Receiver<String>,
) {
    loop {
        let (stream, peer) = match listener.accept().await {
            Ok(accepted) => accepted,
            Err(e) => {
                // Out of file descriptors and the like: wait, then accept again.
                tracing::warn!(%e, "pose stream: accept failed");
                tokio::time::sleep(ACCEPT_RETRY).await;
                continue;
            }
        };
        tracing::info!(%peer, "pose stream connected");
        let (reader, writer) = stream.into_split();
        let writing = tokio::spawn(feedback_task(writer, feedback.clone()));
        match lines_task(reader, &feed).await {
            Ok(()) => tracing::warn!(%peer, "pose stream lost: the client closed the connection"),
            Err(e) => tracing::warn!(%peer, %e, "pose stream lost: read failed"),
        }
        writing.abort();
        feed.send(RawInput::Lost);
    }
}

/// Writes each new force feedback line to the client, newest only: a client that reads
/// slowly (or not at all) misses lines and never holds the tick or a backlog.
async fn feedback_task(mut writer: impl AsyncWrite + Unpin, mut lines: watch::Receiver<String>) {
    lines.mark_unchanged();
    while lines.changed().await.is_ok() {
        let mut line = lines.borrow_and_update().clone();
        line.push('\n');
        if writer.write_all(line.as_bytes()).await.is_err() {
            return;
        }
    }
}

/// How long the pose stream waits after a failed accept.
const ACCEPT_RETRY: Duration = Duration::from_millis(100);

async fn udp_task(socket: tokio::net::UdpSocket, feed: Feed) {
    let mut buffer = vec![0u8; 64 * 1024];
    loop {
        match socket.recv(&mut buffer).await {
            Ok(n) => {
                // A datagram is whole: a last line without a newline still counts.
                let mut framer = LineFramer::default();
                framer.push(&buffer[..n], |line| feed.line(line));
                framer.finish(|line| feed.line(line));
            }
            Err(e) => {
                tracing::warn!(%e, "pose stream: receive failed");
                tokio::time::sleep(ACCEPT_RETRY).await;
            }
        }
    }
}

/// How long to wait before reconnecting to spacenavd.
const SPACENAV_RETRY: Duration = pcr_devices::spacenav::RETRY;

async fn spacenav_task(socket: PathBuf, feed: Feed) {
    loop {
        match tokio::net::UnixStream::connect(&socket).await {
            Ok(mut stream) => {
                tracing::info!(socket = %socket.display(), "spacenavd connected");
                let mut framer = SpnavFramer::default();
                let mut buffer = [0u8; 512];
                while let Ok(n) = stream.read(&mut buffer).await {
                    if n == 0 {
                        break;
                    }
                    for event in framer.push(&buffer[..n]) {
                        match event {
                            Ok(e) => feed.send(RawInput::Spnav(e)),
                            Err(e) => feed.send(RawInput::Rejected(RejectedInput::new(
                                format!("spacenavd: {e}"),
                                "",
                            ))),
                        }
                    }
                }
                tracing::warn!("spacenavd connection lost");
                feed.send(RawInput::Lost);
            }
            Err(e) => tracing::debug!(socket = %socket.display(), %e, "no spacenavd"),
        }
        tokio::time::sleep(SPACENAV_RETRY).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pcr_devices::gamepad::fake::{press, wait, FakePads, Turn};
    use pcr_devices::gamepad::{follow_pads, PadEvent};

    #[test]
    fn a_gamepad_drives_the_command_until_its_disconnect_stops_it() {
        let mapping: GamepadMapping = toml::from_str(
            r#"
deadman = "South"
[bindings.x]
axis = "LeftStickX"
"#,
        )
        .unwrap();
        let (mut source, feed) = live_source(DeviceDecoder::Gamepad(Gamepad::new(mapping)));
        let (hold, waiting, go) = wait(PadEvent::Disconnected(1));
        let turns = vec![
            Turn::Stick(1, 0.8),
            press(1, true),
            Turn::Quiet,
            hold,
            Turn::Quiet,
        ];
        let stop = Arc::new(AtomicBool::new(false));
        let mut pads = FakePads::new(&[1], turns, stop.clone());
        let thread = std::thread::spawn(move || {
            follow_pads(&mut pads, &stop, |e| feed.send(RawInput::Gamepad(e)));
        });
        // Stick deflected, deadman held: the command moves along +x.
        waiting.recv().unwrap();
        let now = Duration::from_secs(1);
        source.drain(now);
        let moving = source.command(now);
        assert!(moving.enabled);
        assert!(
            matches!(moving.motion, pcr_teleop::input::Motion::Velocity(v) if v.linear.x > 0.0),
            "{moving:?}"
        );
        // The pad goes away: the very next command is a stop, well before staleness.
        go.send(()).unwrap();
        thread.join().unwrap();
        let then = now + Duration::from_millis(10);
        source.drain(then);
        assert!(source
            .last_events
            .iter()
            .any(|e| matches!(e, RawInput::Gamepad(GamepadEvent::Disconnected))));
        assert_eq!(source.command(then), OperatorCommand::stop());
        let stats = source.stats();
        assert_eq!((stats.dropped, stats.rejected, stats.losses), (0, 0, 0));
        assert!(stats.events >= 3, "{stats:?}");
    }

    /// A source around `decoder` fed by hand.
    fn live_source(decoder: DeviceDecoder) -> (Source, Feed) {
        let (tx, events) = mpsc::channel(INPUT_QUEUE);
        let task = DeviceTask {
            events,
            stop: Arc::new(AtomicBool::new(false)),
            thread: None,
            feedback: None,
        };
        let source = Source::of(Kind::Live { decoder, task });
        let feed = Feed {
            tx,
            counters: source.counters.clone(),
        };
        (source, feed)
    }

    const SAMPLE: &str = r#"{"t_s": 1.0, "position_m": [0.0, 0.0, 0.0], "orientation_xyzw": [0, 0, 0, 1], "clutch": false}"#;

    /// Hostile pose-stream bytes: an endless line, binary, NaN, a stretched quaternion
    /// and garbage are each refused (counted, kept as `Rejected` for the record) while
    /// the connection goes on and a good line after them is still read.
    #[tokio::test]
    async fn hostile_pose_stream_input_is_refused_counted_and_recorded_and_the_stream_goes_on() {
        let (mut source, feed) = live_source(DeviceDecoder::Pose(PoseStream::new(
            PoseStreamSettings::default(),
        )));
        let (mut client, server) = tokio::io::duplex(64 * 1024);
        let reader = tokio::spawn(async move { lines_task(server, &feed).await });
        use tokio::io::AsyncWriteExt;
        let endless = vec![b'{'; 1 << 20];
        client.write_all(&endless).await.unwrap();
        client.write_all(b"\n\xff\xfe{}\n").await.unwrap();
        client
            .write_all(SAMPLE.replace("0.0, 0.0, 0.0", "NaN, 0, 0").as_bytes())
            .await
            .unwrap();
        client.write_all(b"\n").await.unwrap();
        client
            .write_all(SAMPLE.replace("0, 0, 0, 1", "0, 0, 0, 3").as_bytes())
            .await
            .unwrap();
        client.write_all(b"\ngarbage\n").await.unwrap();
        client.write_all(SAMPLE.as_bytes()).await.unwrap();
        client.write_all(b"\n").await.unwrap();
        drop(client);
        reader.await.unwrap().unwrap();
        source.drain(Duration::from_secs(1));
        let stats = source.stats();
        assert_eq!(stats.rejected, 5, "{:?}", source.last_events);
        assert_eq!(stats.events, 1);
        let reasons: Vec<&str> = source
            .last_events
            .iter()
            .filter_map(|e| match e {
                RawInput::Rejected(r) => Some(r.reason.as_str()),
                _ => None,
            })
            .collect();
        assert!(reasons[0].contains("longer than"), "{reasons:?}");
        assert!(reasons[1].contains("not UTF-8"), "{reasons:?}");
        assert!(reasons[3].contains("norm"), "{reasons:?}");
        assert!(matches!(source.last_events.last(), Some(RawInput::Line(_))));
    }

    #[test]
    fn rejections_are_logged_at_most_once_a_period_with_the_count_in_between() {
        let mut limit = RateLimited::new(Duration::from_secs(1));
        let at = Duration::from_millis;
        assert_eq!(limit.admit(at(0)), Some(0));
        assert_eq!(limit.admit(at(10)), None);
        assert_eq!(limit.admit(at(999)), None);
        assert_eq!(limit.admit(at(1000)), Some(2));
        assert_eq!(limit.admit(at(3000)), Some(0));
    }

    #[test]
    fn input_specs_parse_and_refuse_non_loopback_addresses() {
        assert_eq!("gamepad".parse(), Ok(InputSpec::Gamepad));
        assert_eq!(
            "script:config/demo-session.toml".parse(),
            Ok(InputSpec::Script("config/demo-session.toml".into()))
        );
        assert_eq!(
            "pose:127.0.0.1:9000".parse(),
            Ok(InputSpec::Pose(PoseAddr::Tcp(
                "127.0.0.1:9000".parse().unwrap()
            )))
        );
        assert_eq!(
            "pose:udp:[::1]:9000".parse(),
            Ok(InputSpec::Pose(PoseAddr::Udp(
                "[::1]:9000".parse().unwrap()
            )))
        );
        assert!("pose:10.0.0.1:9000".parse::<InputSpec>().is_err());
        assert!("script:".parse::<InputSpec>().is_err());
        assert_eq!(
            "replay:run.mcap".parse(),
            Ok(InputSpec::Replay("run.mcap".into()))
        );
        assert!("replay:".parse::<InputSpec>().is_err());
        assert!("joystick".parse::<InputSpec>().is_err());
    }
}
