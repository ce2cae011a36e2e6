//! The emulated board behind a pseudo-terminal: a thread that paces the
//! sans-IO board to wall time (or lets it run free), moves bytes between it
//! and the pty, resets it when a client opens the port (the Mega's DTR
//! reset), and carries out fault-injection commands.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use crate::board::{BoardError, BoardOptions, EmulatedBoard, LoadCells};
use crate::faults::LineStats;
use crate::pty::{Input, Pty};

/// How board time relates to wall time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pacing {
    /// Board time follows wall time (what a client over the pty expects).
    WallClock,
    /// As fast as the host runs: for tests whose clients keep up.
    FreeRunning,
}

/// Options of an emulator session.
#[derive(Clone, Debug, PartialEq)]
pub struct EmulatorOptions {
    /// The board (plant, baud, faults).
    pub board: BoardOptions,
    /// Make this symlink point at the pty, so a client opens a fixed path.
    pub link: Option<PathBuf>,
    /// Time pacing.
    pub pacing: Pacing,
}

/// Things a running emulator can be told to do (fault injection at run time).
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    /// Reset the board now (fresh READY, lost state).
    Reset,
    /// Close the pty (unplug); after `replug_after` open a new one behind the
    /// same symlink (a client without a symlink cannot find the new pty).
    Unplug {
        /// How long the cable stays out; None: for good.
        replug_after: Option<Duration>,
    },
    /// Jam (true) or free (false) an actuator.
    Stick(usize, bool),
    /// Set an actuator's speed scale (0..1).
    Slow(usize, f64),
    /// Open (true) or reconnect (false) an actuator's pot wiper wire.
    OpenPotWire(usize, bool),
    /// Stop (true) or resume (false) sending telemetry.
    MuteTelemetry(bool),
}

/// Why the emulator stopped or could not start.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Building or resetting the board failed.
    #[error(transparent)]
    Board(#[from] BoardError),
    /// The pseudo-terminal failed.
    #[error("pseudo-terminal: {0}")]
    Pty(#[from] std::io::Error),
    /// The emulator thread panicked.
    #[error("the emulator thread panicked")]
    Panicked,
}

/// Counts of a finished session.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RunReport {
    /// Times a client opened the port (each reset the board).
    pub connections: u64,
    /// Board steps taken.
    pub steps: u64,
    /// What the injected faults did to the bytes from the host to the board.
    pub to_board: LineStats,
    /// What the injected faults did to the bytes from the board to the host.
    pub to_host: LineStats,
}

/// The plant's true actuator positions at one moment of board time.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlantSample {
    /// Board time, s (the emulator's clock: wall time since start when paced to it).
    pub time_s: f64,
    /// Every actuator's rod position from its retracted end, m, in board order.
    pub positions_m: Vec<f64>,
}

/// Reads the running emulator's plant from another thread: the positions as the board
/// thread last stepped them (every I/O period, 0.5 ms). What an instrument beside the
/// board (the emulated tracker) measures, without ever running in the board's step.
#[derive(Clone, Debug, Default)]
pub struct PlantProbe(Arc<Mutex<PlantSample>>);

impl PlantProbe {
    /// The newest sample (time 0 and no positions before the board's first step).
    pub fn sample(&self) -> PlantSample {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// Keeps the board's present time and plant positions.
    fn store(&self, board: &EmulatedBoard) {
        let sample = PlantSample {
            time_s: board.time_s(),
            positions_m: board.plant().positions_m(),
        };
        *self.0.lock().unwrap_or_else(PoisonError::into_inner) = sample;
    }
}

/// A running emulator thread.
pub struct Emulator {
    link: PathBuf,
    probe: PlantProbe,
    commands: Sender<Message>,
    thread: JoinHandle<Result<RunReport, RunError>>,
}

enum Message {
    Command(Command),
    Stop,
}

impl Emulator {
    /// Build the board, open the pty and start the emulator thread.
    pub fn start(
        options: &EmulatorOptions,
        load_cells: Option<Box<dyn LoadCells>>,
    ) -> Result<Self, RunError> {
        let board = EmulatedBoard::new(&options.board, load_cells)?;
        let pty = Pty::open(options.link.as_deref())?;
        let link = pty.link_path().to_path_buf();
        let (commands, inbox) = mpsc::channel();
        let probe = PlantProbe::default();
        probe.store(&board);
        let session = Session::new(board, pty, options, probe.clone());
        let thread = thread::Builder::new()
            .name("pcr-board".into())
            .spawn(move || session.run(&inbox))?;
        Ok(Self {
            link,
            probe,
            commands,
            thread,
        })
    }

    /// The path a client opens (the symlink if one was asked for, else the pty).
    pub fn link_path(&self) -> &Path {
        &self.link
    }

    /// A reader of the plant's true positions, for instruments on their own threads.
    pub fn plant_probe(&self) -> PlantProbe {
        self.probe.clone()
    }

    /// Hand the running board a command (ignored if it has stopped).
    pub fn send(&self, command: Command) {
        let _ = self.commands.send(Message::Command(command));
    }

    /// Stop the thread and return its counts (or the error that ended it).
    pub fn stop(self) -> Result<RunReport, RunError> {
        let _ = self.commands.send(Message::Stop);
        self.thread.join().map_err(|_| RunError::Panicked)?
    }

    /// True once the emulator thread has ended (by itself only on an error), so that
    /// [`Emulator::wait`] returns at once: lets a caller watch for other events too.
    pub fn has_stopped(&self) -> bool {
        self.thread.is_finished()
    }

    /// Block until the emulator ends by itself (only on an error).
    pub fn wait(self) -> Result<RunReport, RunError> {
        self.thread.join().map_err(|_| RunError::Panicked)?
    }
}

/// Run an emulator until it fails: calls `on_link` with the path to open
/// first (the CLI prints `link: <path>`), then blocks.
pub fn run(
    options: &EmulatorOptions,
    load_cells: Option<Box<dyn LoadCells>>,
    on_link: impl FnOnce(&Path),
) -> Result<RunReport, RunError> {
    let emulator = Emulator::start(options, load_cells)?;
    on_link(emulator.link_path());
    emulator.wait()
}

/// Longest slice of board time run in one go (bounds catch-up after a stall).
const MAX_SLICE: Duration = Duration::from_millis(20);
/// Wall-clock period of the I/O loop.
const IO_PERIOD: Duration = Duration::from_micros(500);

struct Session {
    board: EmulatedBoard,
    pty: Option<Pty>,
    link: Option<PathBuf>,
    pacing: Pacing,
    connected: bool,
    replug_at: Option<Instant>,
    report: RunReport,
    probe: PlantProbe,
}

impl Session {
    fn new(board: EmulatedBoard, pty: Pty, options: &EmulatorOptions, probe: PlantProbe) -> Self {
        Self {
            board,
            pty: Some(pty),
            link: options.link.clone(),
            pacing: options.pacing,
            connected: false,
            replug_at: None,
            report: RunReport::default(),
            probe,
        }
    }

    fn run(mut self, inbox: &Receiver<Message>) -> Result<RunReport, RunError> {
        let start = Instant::now();
        let mut skipped_s = 0.0;
        loop {
            match inbox.try_recv() {
                Ok(Message::Stop) | Err(TryRecvError::Disconnected) => {
                    (self.report.to_board, self.report.to_host) = self.board.line_stats();
                    return Ok(self.report);
                }
                Ok(Message::Command(command)) => self.apply(command)?,
                Err(TryRecvError::Empty) => {}
            }
            self.replug_if_due()?;
            self.exchange_input()?;
            let target = match self.pacing {
                Pacing::WallClock => {
                    let behind = start.elapsed().as_secs_f64() - skipped_s - self.board.time_s();
                    if behind > MAX_SLICE.as_secs_f64() {
                        // The host stalled: skip ahead rather than race to catch up.
                        skipped_s += behind - MAX_SLICE.as_secs_f64();
                    }
                    start.elapsed().as_secs_f64() - skipped_s
                }
                Pacing::FreeRunning => self.board.time_s() + IO_PERIOD.as_secs_f64(),
            };
            let before = self.board.time_s();
            self.board.run_until(target)?;
            self.probe.store(&self.board);
            self.report.steps +=
                ((self.board.time_s() - before) / self.board.step_s()).round() as u64;
            self.exchange_output()?;
            if self.board.unplug_due() {
                self.board.unplug_done();
                self.unplug(None);
            }
            if self.pacing == Pacing::WallClock {
                thread::sleep(IO_PERIOD);
            }
        }
    }

    fn apply(&mut self, command: Command) -> Result<(), RunError> {
        match command {
            Command::Reset => self.board.reset()?,
            Command::Unplug { replug_after } => self.unplug(replug_after),
            Command::Stick(i, stuck) => self.board.set_stuck(i, stuck),
            Command::OpenPotWire(i, open) => self.board.set_pot_open(i, open),
            Command::Slow(i, scale) => self.board.set_speed_scale(i, scale),
            Command::MuteTelemetry(muted) => self.board.mute_telemetry(muted),
        }
        Ok(())
    }

    fn unplug(&mut self, replug_after: Option<Duration>) {
        self.pty = None;
        self.connected = false;
        self.replug_at = replug_after.map(|d| Instant::now() + d);
    }

    fn replug_if_due(&mut self) -> Result<(), RunError> {
        if self.replug_at.is_some_and(|t| Instant::now() >= t) {
            self.replug_at = None;
            self.pty = Some(Pty::open(self.link.as_deref())?);
        }
        Ok(())
    }

    fn exchange_input(&mut self) -> Result<(), RunError> {
        let Some(pty) = self.pty.as_mut() else {
            return Ok(());
        };
        match pty.read()? {
            Input::NoClient => {
                if self.connected {
                    pty.discard_pending();
                }
                self.connected = false;
            }
            Input::Bytes(bytes) => {
                if !self.connected {
                    // Opening the port pulses DTR: the Mega resets.
                    self.connected = true;
                    self.report.connections += 1;
                    pty.discard_pending();
                    self.board.reset()?;
                }
                self.board.host_write(&bytes);
            }
        }
        Ok(())
    }

    fn exchange_output(&mut self) -> Result<(), RunError> {
        let bytes = self.board.host_read();
        match self.pty.as_mut() {
            Some(pty) if self.connected => pty.write(&bytes)?,
            _ => {}
        }
        Ok(())
    }
}
