//! Operator input sources at the daemon's edge: each feeds one of pcr-teleop's sans-IO
//! decoders and yields an [`OperatorCommand`] per tick.
//!
//! Device I/O runs off the tick: the gamepad on its own OS thread (gilrs is not
//! async; the loop is in the `gamepad` submodule), spacenavd, the pose stream and
//! stdin as tokio tasks. They hand raw events to the tick through bounded channels
//! that drop and count when full; the tick drains them, stamps them with its clock
//! and asks the decoder for the command.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use pcr_teleop::input::gamepad::{Gamepad, GamepadEvent, GamepadMapping};
use pcr_teleop::input::pose_stream::{PoseStream, PoseStreamSettings};
use pcr_teleop::input::script::{ScriptPlayer, StepCommand, Timeline};
use pcr_teleop::input::spacemouse::{SpaceMouse, SpaceMouseSettings, SpnavEvent, SpnavFramer};
use pcr_teleop::OperatorCommand;
use tokio::io::{AsyncBufReadExt, AsyncRead, AsyncReadExt, BufReader};
use tokio::sync::mpsc;

use crate::replay::{RecordedSource, Replay, ReplayClock};

mod gamepad;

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
#[error("input `{0}`: expected gamepad, spacemouse, pose:[tcp:|udp:]ADDR (loopback), stdin, script:FILE or replay:FILE.mcap")]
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
}

/// Raw events that may queue between two ticks before new ones are dropped.
const INPUT_QUEUE: usize = 1024;

/// Counters of an input source.
#[derive(Debug, Default)]
pub struct InputCounters {
    /// Raw events dropped because the tick's queue was full.
    pub dropped: AtomicU64,
    /// Lines or packets the decoder refused.
    pub rejected: AtomicU64,
}

/// The decoder of the active source.
#[derive(Debug)]
enum Decoder {
    Script(ScriptPlayer),
    /// Replayed script steps: the step in force.
    Steps(Option<StepCommand>),
    Gamepad(Gamepad),
    SpaceMouse(SpaceMouse),
    Pose(PoseStream),
}

/// The active input source: its decoder and the queue its device task fills.
#[derive(Debug)]
pub struct Source {
    decoder: Decoder,
    events: Option<mpsc::Receiver<RawInput>>,
    replay: Option<ReplayClock>,
    counters: Arc<InputCounters>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// Raw events of the last drain, for the record.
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
        Self::with(Decoder::Script(ScriptPlayer::new(timeline)), None)
    }

    /// The replay of a recording's input on ticks of `period`, decoded as its
    /// source was.
    pub fn replay(
        replay: Replay,
        period: Duration,
        settings: &SourceSettings,
    ) -> Result<Self, SourceError> {
        let decoder = match replay.source {
            RecordedSource::Script => Decoder::Steps(None),
            RecordedSource::Gamepad => Decoder::Gamepad(Gamepad::new(
                settings
                    .gamepad
                    .clone()
                    .ok_or(SourceError::NoGamepadMapping)?,
            )),
            RecordedSource::SpaceMouse => {
                Decoder::SpaceMouse(SpaceMouse::new(settings.spacemouse.clone()))
            }
            RecordedSource::Pose => Decoder::Pose(PoseStream::new(settings.pose_stream.clone())),
        };
        let mut source = Self::with(decoder, None);
        source.replay = Some(ReplayClock::new(replay, period));
        Ok(source)
    }

    fn with(decoder: Decoder, events: Option<mpsc::Receiver<RawInput>>) -> Self {
        Self {
            decoder,
            events,
            replay: None,
            counters: Arc::new(InputCounters::default()),
            stop: Arc::new(AtomicBool::new(false)),
            thread: None,
            last_events: Vec::new(),
        }
    }

    /// Starts the device side of a live source (needs a tokio runtime).
    pub async fn live(spec: &InputSpec, settings: &SourceSettings) -> Result<Self, SourceError> {
        let (tx, rx) = mpsc::channel(INPUT_QUEUE);
        let mut source = match spec {
            InputSpec::Script(_) | InputSpec::Replay(_) => return Err(SourceError::NotLive),
            InputSpec::Gamepad => {
                let mapping = settings
                    .gamepad
                    .clone()
                    .ok_or(SourceError::NoGamepadMapping)?;
                Self::with(Decoder::Gamepad(Gamepad::new(mapping)), Some(rx))
            }
            InputSpec::SpaceMouse => Self::with(
                Decoder::SpaceMouse(SpaceMouse::new(settings.spacemouse.clone())),
                Some(rx),
            ),
            InputSpec::Pose(_) | InputSpec::Stdin => Self::with(
                Decoder::Pose(PoseStream::new(settings.pose_stream.clone())),
                Some(rx),
            ),
        };
        let feed = Feed {
            tx,
            counters: source.counters.clone(),
        };
        match spec {
            InputSpec::Gamepad => {
                let stop = source.stop.clone();
                let thread = std::thread::Builder::new()
                    .name("pcrd-gamepad".into())
                    .spawn(move || {
                        gamepad::run(gamepad::GilrsPads::open, &stop, |event| {
                            feed.send(RawInput::Gamepad(event));
                        });
                    })
                    .map_err(SourceError::Spawn)?;
                source.thread = Some(thread);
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
                tokio::spawn(tcp_task(listener, feed));
            }
            InputSpec::Pose(PoseAddr::Udp(addr)) => {
                let socket = tokio::net::UdpSocket::bind(addr).await.map_err(|source| {
                    SourceError::Bind {
                        addr: *addr,
                        source,
                    }
                })?;
                tokio::spawn(udp_task(socket, feed));
            }
            InputSpec::Stdin => {
                tokio::spawn(async move {
                    lines_task(tokio::io::stdin(), &feed).await;
                    feed.send(RawInput::Lost);
                });
            }
            InputSpec::Script(_) | InputSpec::Replay(_) => {}
        }
        Ok(source)
    }

    /// Starts a scripted or replayed session's timeline at `now` (once; nothing for
    /// a live device).
    pub fn start(&mut self, now: Duration) {
        if let Decoder::Script(player) = &mut self.decoder {
            player.start(now);
        }
        if let Some(replay) = &mut self.replay {
            replay.start();
        }
    }

    /// Feeds every raw event that arrived (or, for a script or replay, is due) to
    /// the decoder, stamped `now`; they are kept in [`Self::last_events`].
    pub fn drain(&mut self, now: Duration) {
        self.last_events.clear();
        if let Decoder::Script(player) = &mut self.decoder {
            if let Some(step) = player.newly_in_force(now) {
                self.last_events.push(RawInput::Script(step));
            }
        }
        if let Some(replay) = &mut self.replay {
            replay.advance();
        }
        while let Some(event) = self.replay.as_mut().and_then(ReplayClock::next_due) {
            self.decode(now, event);
        }
        while let Some(event) = self.events.as_mut().and_then(|e| e.try_recv().ok()) {
            self.decode(now, event);
        }
    }

    fn decode(&mut self, now: Duration, event: RawInput) {
        let accepted = match (&mut self.decoder, &event) {
            (Decoder::Steps(in_force), RawInput::Script(step)) => {
                *in_force = Some(*step);
                true
            }
            (Decoder::Gamepad(pad), RawInput::Gamepad(e)) => {
                pad.handle(now, *e);
                true
            }
            (Decoder::Gamepad(pad), RawInput::Lost) => {
                pad.handle(now, GamepadEvent::Disconnected);
                true
            }
            (Decoder::SpaceMouse(mouse), RawInput::Spnav(e)) => {
                mouse.handle(now, *e);
                true
            }
            (Decoder::SpaceMouse(mouse), RawInput::Lost) => {
                mouse.disconnect();
                true
            }
            (Decoder::Pose(stream), RawInput::Line(line)) => stream.handle_line(now, line).is_ok(),
            (Decoder::Pose(stream), RawInput::Lost) => {
                stream.disconnect();
                true
            }
            _ => false,
        };
        if !accepted {
            self.counters.rejected.fetch_add(1, Ordering::Relaxed);
        }
        self.last_events.push(event);
    }

    /// The source's command at `now` (stop once a script or replay has ended).
    pub fn command(&mut self, now: Duration) -> OperatorCommand {
        if self.is_finished(now) {
            return OperatorCommand::stop();
        }
        match &mut self.decoder {
            Decoder::Script(player) => player.command(now),
            Decoder::Steps(in_force) => {
                in_force.map_or_else(OperatorCommand::stop, |s| s.command())
            }
            Decoder::Gamepad(pad) => pad.command(now),
            Decoder::SpaceMouse(mouse) => mouse.command(now),
            Decoder::Pose(stream) => stream.command(now),
        }
    }

    /// True when a scripted or replayed session has run to its end (never for live
    /// devices).
    pub fn is_finished(&self, now: Duration) -> bool {
        match (&self.decoder, &self.replay) {
            (_, Some(replay)) => replay.is_finished(),
            (Decoder::Script(player), None) => player.is_finished(now),
            _ => false,
        }
    }

    /// True for a scripted or replayed session (it starts once the board is up).
    pub fn is_timed(&self) -> bool {
        matches!(self.decoder, Decoder::Script(_)) || self.replay.is_some()
    }

    /// Raw events dropped and decoder rejections so far.
    pub fn counts(&self) -> (u64, u64) {
        (
            self.counters.dropped.load(Ordering::Relaxed),
            self.counters.rejected.load(Ordering::Relaxed),
        )
    }
}

impl Drop for Source {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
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
}

async fn lines_task(reader: impl AsyncRead + Unpin, feed: &Feed) {
    let mut lines = BufReader::new(reader).lines();
    while let Ok(Some(line)) = lines.next_line().await {
        if !line.trim().is_empty() {
            feed.send(RawInput::Line(line));
        }
    }
}

async fn tcp_task(listener: tokio::net::TcpListener, feed: Feed) {
    while let Ok((stream, peer)) = listener.accept().await {
        tracing::info!(%peer, "pose stream connected");
        lines_task(stream, &feed).await;
        tracing::warn!(%peer, "pose stream lost");
        feed.send(RawInput::Lost);
    }
}

async fn udp_task(socket: tokio::net::UdpSocket, feed: Feed) {
    let mut buffer = vec![0u8; 64 * 1024];
    while let Ok(n) = socket.recv(&mut buffer).await {
        let text = String::from_utf8_lossy(&buffer[..n]);
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            feed.send(RawInput::Line(line.to_owned()));
        }
    }
}

/// How long to wait before reconnecting to spacenavd.
const SPACENAV_RETRY: Duration = Duration::from_secs(1);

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
                            Err(_) => {
                                feed.counters.rejected.fetch_add(1, Ordering::Relaxed);
                            }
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

/// The spacenavd socket: `$SPNAV_SOCKET`, else the configured one, else the default.
pub fn spacenav_socket(configured: Option<PathBuf>) -> PathBuf {
    std::env::var_os("SPNAV_SOCKET")
        .map(PathBuf::from)
        .or(configured)
        .unwrap_or_else(|| PathBuf::from("/var/run/spnav.sock"))
}

#[cfg(test)]
mod tests {
    use super::gamepad::fake::{press, wait, FakePads, Turn};
    use super::gamepad::{follow_pads, PadEvent};
    use super::*;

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
        let (tx, rx) = mpsc::channel(INPUT_QUEUE);
        let mut source = Source::with(Decoder::Gamepad(Gamepad::new(mapping)), Some(rx));
        let feed = Feed {
            tx,
            counters: source.counters.clone(),
        };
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
        assert_eq!(source.counts(), (0, 0));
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
