//! The daemon from configuration to exit code: load and validate, start the solver,
//! the board (or its emulator), the link and the input, run the tick until the script
//! ends or a signal arrives, then stop motion and shut everything down.

use std::path::Path;
use std::time::{Duration, Instant};

use pcr_config::experiment::ExperimentHold;
use pcr_config::igtl::PosePublisherConfig;
use pcr_config::session::relative_to;
use pcr_config::{ConfigError, Session};
use pcr_teleop::input::playlist::{Hold, Playlist, PlaylistPlayer};
use pcr_teleop::Teleop;
use pcr_teleop::{IkStatus, InverseKinetostatics};
use tokio::sync::watch;

use crate::cli::{Args, EXIT_CONFIG, EXIT_OK, EXIT_RUNTIME};
use crate::daemon::{StopReason, TickLoop, TickObserver, TickStats};
use crate::experiment::{PosesWriter, Tally};
use crate::ik::{IkThread, ModelIk, Rods};
use crate::link::{Link, LinkOptions};
use crate::outcome::SessionOutcome;
use crate::record::{RecordOptions, TickRecorder};
use crate::replay::{RecordedSource, Replay, TICK_HZ_KEY};
use crate::sensing::ForceSensing;
use crate::slicer::SlicerPublisher;
use crate::sources::{InputSpec, InputSpecError, Source, SourceSettings};
use crate::status::{print_status, StatusLine};
use crate::stiffness::StiffnessDesigner;
use crate::tracker::Tracker;
use crate::zero_signal::{ZeroSignal, ZERO_SIGNAL};
use pcr_board::{
    ImperfectLoadCells, KinetostaticLoadCells, ScheduledWrench, SensorErrors, WrenchHandle,
};

/// A failure with the exit code it maps to.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// Bad configuration or command line: exit 2.
    #[error("{0}")]
    Config(String),
    /// Anything else: exit 1.
    #[error("{0}")]
    Runtime(String),
}

impl AppError {
    /// The process exit code.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Config(_) => EXIT_CONFIG,
            Self::Runtime(_) => EXIT_RUNTIME,
        }
    }
}

impl From<ConfigError> for AppError {
    fn from(e: ConfigError) -> Self {
        Self::Config(e.to_string())
    }
}

fn runtime(e: impl std::fmt::Display) -> AppError {
    AppError::Runtime(e.to_string())
}

/// A session whose input is a timeline rather than a device.
#[derive(Debug, Clone)]
pub enum TimedInput {
    /// A scripted session.
    Script(pcr_teleop::input::script::Timeline),
    /// The input of a recording.
    Replay(Replay),
    /// An experiment's playlist and the input that enables it (none in bench mode).
    Experiment(Playlist, Option<InputSpec>),
}

/// Everything loaded and checked before anything starts.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The robot's model parameters.
    pub params: pcr_model::params::RobotParams,
    /// The session sections.
    pub session: Session,
    /// The input source.
    pub input: InputSpec,
    /// The timeline when the input is a script or a replay.
    pub timed: Option<TimedInput>,
}

/// Loads the config, applies the command line and validates the result.
pub fn prepare(args: &Args) -> Result<Prepared, AppError> {
    let overrides = pcr_config::Overrides {
        tick_hz: args.tick_hz,
    };
    let (config, mut session) =
        pcr_config::load_session_with(&args.config, &overrides).map_err(|e| {
            match args.tick_hz {
                Some(hz) => AppError::Config(format!(
                    "with --tick-hz {}: {e}",
                    pcr_teleop::settings_error::Shown(hz)
                )),
                None => e.into(),
            }
        })?;
    if args.log_json {
        session.log.format = pcr_config::session::LogFormat::Json;
    }
    crate::stiffness::check_at_home(&args.config, &config.robot.params, &session.teleop)
        .map_err(AppError::Config)?;
    let input = match &args.input {
        Some(spec) => spec.clone(),
        None => configured_input(&args.config, &session)?,
    };
    let timed = match &input {
        InputSpec::Script(file) => Some(TimedInput::Script(pcr_config::load_timeline(file)?)),
        InputSpec::Replay(file) => Some(TimedInput::Replay(
            Replay::load(file).map_err(|e| AppError::Config(e.to_string()))?,
        )),
        InputSpec::Experiment(file) => Some(experiment_input(
            args,
            &session,
            &config.robot.params,
            file,
        )?),
        _ => None,
    };
    let replays_gamepad =
        matches!(&timed, Some(TimedInput::Replay(r)) if r.source == RecordedSource::Gamepad);
    let held_by_gamepad = matches!(
        &timed,
        Some(TimedInput::Experiment(_, Some(InputSpec::Gamepad)))
    );
    let needs_gamepad = input == InputSpec::Gamepad || replays_gamepad || held_by_gamepad;
    if needs_gamepad {
        session.load_gamepad()?;
    }
    if needs_gamepad && session.gamepad.is_none() {
        return Err(AppError::Config(format!(
            "{}: key `input.gamepad_mapping`: the gamepad input needs a mapping file",
            args.config.display()
        )));
    }
    Ok(Prepared {
        params: config.robot.params,
        session,
        input,
        timed,
    })
}

/// The playlist of `experiment:FILE` and its hold, checked: the session must read a
/// tracker (an experiment measures) and say where the poses go, and the hold must be a
/// live device.
fn experiment_input(
    args: &Args,
    session: &Session,
    params: &pcr_model::params::RobotParams,
    file: &Path,
) -> Result<TimedInput, AppError> {
    let config = args.config.display();
    if session.tracker.is_none() {
        return Err(AppError::Config(format!(
            "{config}: key `tracker.enabled`: an experiment measures with the tracker: enable [tracker]"
        )));
    }
    match &args.poses_out {
        None => {
            return Err(AppError::Config(
                "an experiment needs --poses-out FILE.csv for its measurements".into(),
            ))
        }
        // An experiment's measurements are never overwritten by the next one.
        Some(out) if out.exists() => {
            return Err(AppError::Config(format!(
                "--poses-out {}: the file exists; give a new name (an experiment never overwrites measurements)",
                out.display()
            )))
        }
        Some(_) => {}
    }
    let mut playlist = pcr_config::load_playlist(file)?;
    place_legs(&mut playlist, session, params, file)?;
    let hold = match &session.experiment {
        ExperimentHold::Bench { .. } => None,
        ExperimentHold::Input(text) => {
            let bad =
                |why: String| AppError::Config(format!("{config}: key `experiment.hold`: {why}"));
            let spec: InputSpec = text
                .parse()
                .map_err(|e: InputSpecError| bad(e.to_string()))?;
            if matches!(
                spec,
                InputSpec::Script(_) | InputSpec::Replay(_) | InputSpec::Experiment(_)
            ) {
                return Err(bad(format!(
                    "`{text}`: an experiment is held by an operator's device (gamepad, spacemouse, pose:ADDR, stdin)"
                )));
            }
            Some(spec)
        }
    };
    Ok(TimedInput::Experiment(playlist, hold))
}

/// Turns the playlist's poses given by their legs into poses with the session's model (a
/// forward solve from home each, as the robot would go there); a pose it cannot place, or
/// places over the strain limit, is a configuration error at its key.
fn place_legs(
    playlist: &mut Playlist,
    session: &Session,
    params: &pcr_model::params::RobotParams,
    file: &Path,
) -> Result<(), AppError> {
    if playlist.poses.iter().all(|p| p.legs_mm.is_none()) {
        return Ok(());
    }
    let (mut solver, home) =
        ModelIk::at_home_with(params.clone(), session.teleop.ik_model).map_err(runtime)?;
    let limit = session.teleop.gate.strain_limit;
    playlist
        .resolve_legs(&home, |legs_m| {
            let solved = solver.forward(legs_m);
            let strain = solved
                .outcome
                .max_strain
                .iter()
                .fold(0.0, |a: f64, b| a.max(*b));
            match solved.status {
                IkStatus::Converged if strain <= limit => Ok(solved.pose),
                IkStatus::Converged => Err(format!(
                    "the model puts these legs at {:.2} % strain, over the {:.2} % limit",
                    strain * 100.0,
                    limit * 100.0
                )),
                status => Err(format!(
                    "the model finds no pose for these legs ({status:?})"
                )),
            }
        })
        .map_err(|(index, why)| {
            let text = pcr_config::read_text(file).unwrap_or_default();
            let key = pcr_config::KeyError::new(&format!("pose[{index}].legs_mm"), why);
            AppError::from(pcr_config::error::locate(file, &text, key))
        })
}

/// `[input] source`, a script path taken relative to the config file.
fn configured_input(config: &Path, session: &Session) -> Result<InputSpec, AppError> {
    let text = session.input.source.as_deref().unwrap_or("gamepad");
    let spec: InputSpec = text
        .parse()
        .map_err(|e| AppError::Config(format!("{}: key `input.source`: {e}", config.display())))?;
    Ok(match spec {
        InputSpec::Script(file) => InputSpec::Script(relative_to(config, &file)),
        InputSpec::Replay(file) => InputSpec::Replay(relative_to(config, &file)),
        InputSpec::Experiment(file) => InputSpec::Experiment(relative_to(config, &file)),
        other => other,
    })
}

/// Installs the tracing subscriber; logs go through a non-blocking writer so that
/// the tick never waits on stderr. Keep the guard alive until exit.
pub fn init_logging(session: &Session) -> tracing_appender::non_blocking::WorkerGuard {
    let (writer, guard) = tracing_appender::non_blocking(std::io::stderr());
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .or_else(|_| tracing_subscriber::EnvFilter::try_new(&session.log.filter))
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(writer);
    let installed = match session.log.format {
        pcr_config::session::LogFormat::Json => builder.json().try_init(),
        pcr_config::session::LogFormat::Text => builder.try_init(),
    };
    if let Err(e) = installed {
        eprintln!("pcrd: logging not installed: {e}");
    }
    guard
}

/// A started daemon: the tick loop and what it owns.
pub struct Daemon {
    tick: TickLoop,
    emulator: Option<pcr_board::Emulator>,
    printer: tokio::task::JoinHandle<()>,
}

impl std::fmt::Debug for Daemon {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Daemon")
            .field("tick", &self.tick)
            .finish_non_exhaustive()
    }
}

/// Where the board is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BoardPort {
    /// Start the emulated board in-process.
    Emulate,
    /// Open this port (`--port`), or `[link] port` when `None`.
    Port(Option<String>),
}

impl Daemon {
    /// Starts the solver, the board (or its emulator), the link and the input.
    pub async fn start(
        config: &Path,
        board: BoardPort,
        prepared: Prepared,
    ) -> Result<Self, AppError> {
        let Prepared {
            params,
            session,
            input,
            timed,
        } = prepared;
        let origin = Instant::now();
        let period = Duration::from_secs_f64(1.0 / session.teleop.tick_hz);
        let sensing = ForceSensing::start(
            params.clone(),
            &session.teleop.sensing,
            session.teleop.tick_hz,
            origin,
        )
        .map_err(runtime)?;
        let (load_cells, tip_load) = match board {
            BoardPort::Emulate => emulated_load_cells(&params, &session.teleop.sensing)?,
            BoardPort::Port(_) => (None, None),
        };
        let (solver, home) =
            ModelIk::at_home_with(params, session.teleop.ik_model).map_err(runtime)?;
        let designer =
            StiffnessDesigner::for_session(solver.robot(), &session.teleop).map_err(runtime)?;
        let solver = solver.with_stiffness(designer);
        let core = Teleop::new(session.teleop.clone(), home)
            .map_err(|e| AppError::Config(format!("[teleop]: {e}")))?;
        let mut rods = Rods::default();
        solver.sample_rods(&mut rods);
        let ik = IkThread::spawn(solver).map_err(runtime)?;
        let mut link_section = session.link.clone();
        let emulator = if board == BoardPort::Emulate {
            let emulator =
                pcr_board::emulate::start(&session.teleop.gripper, link_section.baud, load_cells)
                    .map_err(runtime)?;
            // The emulator resets the board when the port is first written (DTR): no
            // bootloader to wait for.
            link_section.reset_grace_ms = 0;
            Some(emulator)
        } else {
            None
        };
        let port = match (&emulator, board, &link_section.port) {
            (Some(emulator), _, _) => emulator.link_path().display().to_string(),
            (None, BoardPort::Port(Some(port)), _) => port,
            (None, _, Some(port)) => port.clone(),
            (None, _, None) => {
                return Err(AppError::Config(format!(
                    "{}: key `link.port`: no serial port (give --port, [link] port or --emulate)",
                    config.display()
                )))
            }
        };
        tracing::info!(%port, tick_hz = session.teleop.tick_hz, ?input, "pcrd starting");
        let link = Link::start(LinkOptions::new(
            port,
            link_section,
            &session.board,
            &session.teleop.actuators,
            &session.teleop.gripper.cable_legs,
            origin,
        ))
        .map_err(runtime)?;
        let settings = source_settings(&session);
        let source = match timed {
            Some(TimedInput::Script(timeline)) => Source::script(timeline),
            Some(TimedInput::Replay(replay)) => {
                Source::replay(replay, period, &settings).map_err(runtime)?
            }
            Some(TimedInput::Experiment(playlist, hold_spec)) => {
                let hold = match &hold_spec {
                    Some(spec) => Some(Source::live(spec, &settings).await.map_err(runtime)?),
                    None => None,
                };
                let mode = match session.experiment {
                    ExperimentHold::Bench {
                        linear_m_s,
                        angular_rad_s,
                    } => Hold::Bench {
                        linear_m_s,
                        angular_rad_s,
                    },
                    ExperimentHold::Input(_) => Hold::Held,
                };
                let jog = (
                    session.teleop.jog_speed_mm_s * 1e-3,
                    session.teleop.jog_speed_deg_s.to_radians(),
                );
                let player = PlaylistPlayer::new(&playlist, &home, mode, jog)
                    .map_err(|e| AppError::Config(format!("the playlist: {e}")))?;
                Source::experiment(player, hold, home)
            }
            None => Source::live(&input, &settings).await.map_err(runtime)?,
        };
        let (status, status_rx) = watch::channel(StatusLine::default());
        let printer = tokio::spawn(print_status(status_rx, session.teleop.gate.strain_limit));
        Ok(Self {
            tick: TickLoop {
                core,
                ik,
                link,
                source,
                period,
                origin,
                status,
                rods,
                spare_rods: Rods::default(),
                recording: None,
                tracker: session.tracker.as_ref().map(Tracker::spawn),
                sensing,
                tip_load,
                zero_signal: None,
            },
            emulator,
            printer,
        })
    }

    /// The emulated board, when `--emulate` started one (fault injection in tests).
    pub fn emulator(&self) -> Option<&pcr_board::Emulator> {
        self.emulator.as_ref()
    }

    /// Runs ticks until the script ends or `shutdown` resolves.
    pub async fn run(
        &mut self,
        observers: &mut [&mut dyn TickObserver],
        shutdown: impl std::future::Future<Output = ()>,
    ) -> StopReason {
        let reason = self.tick.run(observers, shutdown).await;
        tracing::info!(?reason, "stopping: braking the board");
        reason
    }

    /// Brakes the board and stops the link (a BRAKE written before the port closes,
    /// not the board's watchdog), then the status line and the emulator.
    pub async fn finish(self) -> Result<(), AppError> {
        let Self {
            tick,
            emulator,
            printer,
        } = self;
        let TickLoop { link, status, .. } = tick;
        link.stop();
        drop(status);
        let _ = printer.await;
        if let Some(emulator) = emulator {
            emulator.stop().map_err(runtime)?;
        }
        Ok(())
    }
}

/// Runs the session of `args` to its end; the exit code of how it went
/// ([`SessionOutcome::exit_code`]).
pub async fn run(
    args: &Args,
    prepared: Prepared,
    zero_signal: Option<ZeroSignal>,
) -> Result<u8, AppError> {
    let board = if args.emulate {
        BoardPort::Emulate
    } else {
        BoardPort::Port(args.port.clone())
    };
    let record = record_options(args, &prepared.session);
    let recording = record.path.is_some() || record.live_view_port.is_some();
    let strain_limit = prepared.session.teleop.gate.strain_limit;
    let source = format!("{:?}", prepared.input);
    let mut slicer = bind_publisher(prepared.session.pose_publisher.as_ref())?;
    let mut poses = match (&args.poses_out, &prepared.timed) {
        (Some(path), Some(TimedInput::Experiment(..))) => {
            Some(PosesWriter::create(path).map_err(|e| {
                AppError::Config(format!(
                    "--poses-out {}: cannot create it: {e}",
                    path.display()
                ))
            })?)
        }
        _ => None,
    };
    let mut daemon = match Daemon::start(&args.config, board, prepared).await {
        Ok(daemon) => daemon,
        Err(e) => {
            // The poses file was created empty for this session: nothing to keep.
            if let (Some(path), Some(poses)) = (&args.poses_out, poses) {
                poses.finish();
                let _ = std::fs::remove_file(path);
            }
            return Err(e);
        }
    };
    let mut recorder = match recording {
        true => Some(TickRecorder::start(record, strain_limit, source).map_err(runtime)?),
        false => None,
    };
    daemon.tick.recording = recorder.as_ref().map(TickRecorder::failure_probe);
    daemon.tick.zero_signal = zero_signal;
    if let (Some(recorder), Some(visits)) =
        (recorder.as_mut(), daemon.tick.source.experiment_visits())
    {
        recorder.record_experiment(visits);
    }
    if let (Some(poses), Some(visits)) = (poses.as_mut(), daemon.tick.source.experiment_visits()) {
        poses.set_visits(visits);
    }
    if let Some(port) = recorder.as_ref().and_then(TickRecorder::live_view_port) {
        tracing::info!(port, "live view on ws://127.0.0.1:{port}");
    }
    let mut stats = TickStats::new(daemon.tick.period);
    let mut outcome = SessionOutcome::default();
    let timed = daemon.tick.source.is_timed();
    let mut observers: Vec<&mut dyn TickObserver> = vec![&mut stats, &mut outcome];
    if let Some(recorder) = recorder.as_mut() {
        observers.push(recorder);
    }
    if let Some(slicer) = slicer.as_mut() {
        observers.push(slicer);
    }
    if let Some(poses) = poses.as_mut() {
        observers.push(poses);
    }
    let reason = daemon.run(&mut observers, shutdown_signal()).await;
    let (jitter, compute, ik) = (stats.jitter(), stats.compute(), stats.ik());
    tracing::info!(
        ticks = compute.count,
        jitter_p99_us = jitter.p99.as_micros(),
        jitter_max_us = jitter.max.as_micros(),
        compute_p50_us = compute.p50.as_micros(),
        compute_p99_us = compute.p99.as_micros(),
        ik_p50_us = ik.p50.as_micros(),
        ik_p99_us = ik.p99.as_micros(),
        "tick timing"
    );
    let link = daemon.tick.link.snapshot();
    if let Some(why) = &link.fatal {
        eprintln!("pcrd: {why}");
    }
    log_counters(&link, daemon.tick.source.stats());
    if let Some(sensing) = &daemon.tick.sensing {
        let s = sensing.snapshot();
        tracing::info!(
            zeroed = s.offsets_n.is_some(),
            failures = s.failures,
            superseded = s.superseded,
            daq_rejected = sensing.daq_rejected(),
            last_force_n = ?s.estimate.map(|e| <[f64; 3]>::from(e.wrench.force_n)),
            "force sensing"
        );
    }
    log_igtl_counters(daemon.tick.tracker.as_ref(), slicer.as_ref());
    let aborted = daemon.tick.source.experiment_aborted();
    daemon.finish().await?;
    let mut code = outcome.exit_code(reason, timed);
    if let Some(poses) = poses {
        code = code.max(close_experiment(poses.finish(), aborted));
    }
    if let Some(recorder) = recorder {
        let written = recorder.finish().map_err(runtime)?;
        tracing::info!(
            messages = written.total_written(),
            dropped = written.dropped,
            "recording finished"
        );
        if let Some(why) = written.failure {
            tracing::error!(%why, "the recording is incomplete");
            eprintln!("pcrd: the recording is incomplete: {why}");
            code = code.max(EXIT_RUNTIME);
        }
    }
    Ok(code)
}

/// The closing log line of an experiment: what became of its visits; the exit code it
/// asks for (a runtime failure when the poses file could not be written, a faulted
/// session when a bench-mode fault ended it).
fn close_experiment((tally, failure): (Tally, Option<String>), aborted: bool) -> u8 {
    tracing::info!(
        measured = tally.measured,
        untracked = tally.untracked,
        unreachable = tally.unreachable,
        aborted,
        "experiment finished"
    );
    if let Some(why) = failure {
        eprintln!("pcrd: the poses file is incomplete: {why}");
        return EXIT_RUNTIME;
    }
    if aborted {
        eprintln!("pcrd: a fault ended the bench-mode experiment (nobody to clear it)");
        return crate::cli::EXIT_SESSION_FAULTED;
    }
    EXIT_OK
}

/// The in-process emulator's load cells, when the session reads them from the board
/// (`[teleop.sensing] source = "board"`): the model's leg forces with the seed's errors
/// (0.1 N noise, 0.15 N repeatability), unloaded until a script step hangs a tip wrench
/// through the returned handle.
fn emulated_load_cells(
    params: &pcr_model::params::RobotParams,
    sensing: &pcr_teleop::sensing::SensingSettings,
) -> Result<EmulatedLoadCells, AppError> {
    if sensing.source != pcr_teleop::sensing::LoadCellSource::Board {
        return Ok((None, None));
    }
    let cells =
        KinetostaticLoadCells::new(params.clone(), nalgebra::Vector6::zeros()).map_err(runtime)?;
    let scheduled = ScheduledWrench::new(cells, &[], EMULATED_LOAD_CELL_PERIOD_S);
    let handle = scheduled.handle();
    let imperfect = ImperfectLoadCells::new(
        scheduled,
        SensorErrors::SEED,
        EMULATED_LOAD_CELL_PERIOD_S,
        0,
    );
    Ok((Some(Box::new(imperfect)), Some(handle)))
}

/// The in-process emulator's load cells and the hand that hangs loads on them.
type EmulatedLoadCells = (Option<Box<dyn pcr_board::LoadCells>>, Option<WrenchHandle>);

/// How often the in-process emulator reads its load cells, s (`pcr emulate`'s period).
const EMULATED_LOAD_CELL_PERIOD_S: f64 = 0.01;

/// The closing log line of the link's and the input's counters.
fn log_counters(link: &crate::link::LinkSnapshot, input: crate::sources::InputStats) {
    let c = &link.counters;
    tracing::info!(
        connects = c.connects,
        open_failures = link.open_failures,
        handshakes = c.handshakes,
        handshake_failures = c.handshake_failures,
        frames_received = c.frames_received,
        telemetry = c.telemetry,
        bad_frames = c.decode_drops.total(),
        crc_drops = c.decode_drops.crc,
        hellos_sent = c.hellos_sent,
        config_retries = c.config_retries,
        losses = c.losses,
        board_resets = c.board_resets,
        board_errors = c.board_errors,
        board_faults = c.board_faults,
        setpoints_sent = c.setpoints_sent,
        setpoints_refused = c.setpoints_refused,
        brakes_sent = c.brakes_sent,
        outgoing_dropped = c.outgoing_dropped + link.queue_dropped,
        write_failures = c.write_failures,
        "link counters"
    );
    tracing::info!(
        events = input.events,
        rejected = input.rejected,
        dropped = input.dropped,
        losses = input.losses,
        "input counters"
    );
}

/// The pose publisher of `[pose_publisher]`, listening before anything else starts (a
/// port it cannot have ends the session before the board is touched).
fn bind_publisher(
    config: Option<&PosePublisherConfig>,
) -> Result<Option<SlicerPublisher>, AppError> {
    config
        .map(|config| {
            SlicerPublisher::bind(config).map_err(|e| {
                AppError::Runtime(format!(
                    "pose_publisher: cannot listen on {}: {e}",
                    config.bind
                ))
            })
        })
        .transpose()
}

/// The closing log lines of the tracker client's and the pose publisher's counters,
/// for those that ran.
fn log_igtl_counters(tracker: Option<&Tracker>, slicer: Option<&SlicerPublisher>) {
    if let Some(tracker) = tracker {
        let c = tracker.counts();
        tracing::info!(
            connections = c.connections,
            accepted = c.decoded.accepted,
            dropped = c.decoded.dropped(),
            ignored = c.ignored,
            statuses = c.statuses,
            "tracker counters"
        );
    }
    if let Some(slicer) = slicer {
        let s = slicer.stats();
        tracing::info!(
            published = s.published,
            clients_accepted = s.accepted,
            clients_dropped_slow = s.dropped_slow,
            clients_disconnected = s.disconnected,
            "pose publisher counters"
        );
    }
}

fn record_options(args: &Args, session: &Session) -> RecordOptions {
    let live_view = &session.live_view;
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("config".to_owned(), args.config.display().to_string());
    meta.insert("pcrd".to_owned(), env!("CARGO_PKG_VERSION").to_owned());
    meta.insert(TICK_HZ_KEY.to_owned(), session.teleop.tick_hz.to_string());
    RecordOptions {
        path: args.record.clone().or_else(|| session.record.path.clone()),
        live_view_port: args
            .live_view
            .or(live_view.enabled.then_some(live_view.port)),
        flush_interval: Duration::from_millis(session.record.flush_interval_ms),
        queue_capacity: session.record.queue_capacity,
        session: meta,
    }
}

fn source_settings(session: &Session) -> SourceSettings {
    SourceSettings {
        gamepad: session.gamepad.clone(),
        spacemouse: session.input.spacemouse.clone(),
        spacenav_socket: pcr_devices::spacenav::socket_path(session.input.spacenav_socket.clone()),
        pose_stream: session.input.pose_stream.clone(),
    }
}

/// `--check-config`: a robot-only file passes when its robot is valid; a session file
/// passes when every section, and the script or mapping it names, is valid.
fn check_config(args: &Args) -> u8 {
    let checked = pcr_config::load(&args.config)
        .map_err(AppError::from)
        .and_then(|config| match config.session {
            None => Ok(format!("robot `{}` only, no session", config.robot.name)),
            Some(_) => prepare(args).map(|p| {
                format!(
                    "session at {} Hz, input {:?}",
                    p.session.teleop.tick_hz, p.input
                )
            }),
        });
    match checked {
        Ok(what) => {
            println!("{}: ok: {what}", args.config.display());
            EXIT_OK
        }
        Err(e) => {
            eprintln!("pcrd: {e}");
            e.exit_code()
        }
    }
}

/// Resolves on SIGINT, SIGTERM, SIGHUP or SIGQUIT: each ends the session the same way
/// (brake the board, finish the recording, exit). Never resolves if the handlers cannot
/// be installed, which is logged.
async fn shutdown_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    let kinds = [
        ("SIGINT", SignalKind::interrupt()),
        ("SIGTERM", SignalKind::terminate()),
        ("SIGHUP", SignalKind::hangup()),
        ("SIGQUIT", SignalKind::quit()),
    ];
    let mut streams = Vec::with_capacity(kinds.len());
    for (name, kind) in kinds {
        match signal(kind) {
            Ok(stream) => streams.push((name, stream)),
            Err(e) => tracing::warn!(signal = name, %e, "cannot install a signal handler"),
        }
    }
    if streams.is_empty() {
        return std::future::pending().await;
    }
    let received = first_signal(&mut streams).await;
    tracing::info!(signal = received, "shutting down");
}

/// The name of the first of `streams` to deliver a signal.
async fn first_signal(streams: &mut [(&'static str, tokio::signal::unix::Signal)]) -> &'static str {
    std::future::poll_fn(|cx| {
        for (name, stream) in streams.iter_mut() {
            if stream.poll_recv(cx).is_ready() {
                return std::task::Poll::Ready(*name);
            }
        }
        std::task::Poll::Pending
    })
    .await
}

/// The whole program: parse, prepare, run; the exit code.
pub fn main_with(args: &Args) -> u8 {
    if args.check_config {
        return check_config(args);
    }
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("pcrd: cannot start the runtime: {e}");
            return EXIT_RUNTIME;
        }
    };
    // First of all: SIGUSR1 (`pcr zero-forces`) would otherwise end the daemon.
    let zero_signal = {
        let _runtime = runtime.enter();
        ZeroSignal::install()
    };
    let prepared = match prepare(args) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("pcrd: {e}");
            return e.exit_code();
        }
    };
    let _guard = init_logging(&prepared.session);
    let zero_signal = zero_signal
        .map_err(|e| {
            tracing::warn!(%e, "cannot handle {ZERO_SIGNAL}: `pcr zero-forces` would end this daemon");
        })
        .ok();
    match runtime.block_on(run(args, prepared, zero_signal)) {
        Ok(code) => code,
        Err(e) => {
            tracing::error!(%e, "pcrd failed");
            eprintln!("pcrd: {e}");
            e.exit_code()
        }
    }
}
