//! The soak driver: the emulated board in this process (a noisy line, the true plant
//! positions logged every 10 ms of board time), the real `pcrd` binary as a child on
//! the board's pty with a pose-stream input, the seeded operator on that input at
//! 50 Hz and the seeded fault schedule on the board; at the end pcrd is stopped with
//! SIGTERM and the run's files are left for the referee (see [`crate::logs`]).

use std::io::Write;
use std::net::{Ipv4Addr, TcpListener, TcpStream};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pcr_board::{BoardOptions, Emulator, EmulatorOptions, FaultOptions, LineFaults, Pacing};

use crate::faults::{command, schedule};
use crate::logs::{
    FaultEntry, JsonLines, LogError, OperatorAction, OperatorEntry, PlantSample, RunFiles, RunInfo,
};
use crate::operator::{Link, Operator, PERIOD_S};

/// The byte faults on each direction of the line, all run long: 0.02 % of bytes
/// corrupted, 0.01 % lost, 0.01 % delayed by 5 ms.
pub const LINE_FAULTS: LineFaults = LineFaults {
    drop_rate: 1e-4,
    corrupt_rate: 2e-4,
    delay_rate: 1e-4,
    delay_ms: 5.0,
};
/// Board time between plant samples, s.
pub const PLANT_PERIOD_S: f64 = 0.01;
/// When pcrd's resident set is first sampled, s (after start-up and a first fault).
pub const RSS_WARM_UP_S: f64 = 20.0;
/// Longest wait for pcrd to end after SIGTERM.
const STOP_TIMEOUT: Duration = Duration::from_secs(30);

/// What to run.
#[derive(Debug, Clone)]
pub struct SoakOptions {
    /// Length of the run, s.
    pub duration_s: f64,
    /// Seed of the operator, the fault schedule and the line's byte faults.
    pub seed: u64,
    /// The bench session (`config/gripper-pcr.toml`).
    pub config: PathBuf,
    /// The `pcrd` binary.
    pub pcrd: PathBuf,
    /// Directory for the run's files (created).
    pub out: PathBuf,
}

/// Why a run could not be carried out.
#[derive(Debug, thiserror::Error)]
pub enum SoakError {
    /// The configuration did not load.
    #[error(transparent)]
    Config(#[from] pcr_config::ConfigError),
    /// The plant could not be built.
    #[error("the plant: {0}")]
    Plant(#[from] pcr_board::emulate::EmulateError),
    /// The emulator did not start or failed.
    #[error("the emulated board: {0}")]
    Board(#[from] pcr_board::RunError),
    /// A log could not be written.
    #[error(transparent)]
    Log(#[from] LogError),
    /// An OS operation failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// pcrd exited before the end of the run.
    #[error("pcrd exited early ({0}); its log is {1}")]
    PcrdExited(std::process::ExitStatus, PathBuf),
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> SoakError {
    let what = what.into();
    move |source| SoakError::Io { what, source }
}

/// Runs the soak; the run's facts (also written to `run.json`).
pub fn run(options: &SoakOptions) -> Result<RunInfo, SoakError> {
    std::fs::create_dir_all(&options.out).map_err(io(format!("creating {:?}", options.out)))?;
    let files = RunFiles::new(&options.out);
    let (_, session) = pcr_config::load_session(&options.config)?;
    let started = Instant::now();
    let link = options.out.join("board");
    let (plant_tx, plant_rx) = mpsc::channel::<PlantSample>();
    let plant_writer = spawn_plant_writer(&files.plant(), plant_rx)?;
    let board = start_board(
        &link,
        &session,
        options.seed,
        started,
        plant_tx,
        session.link.baud,
    )?;
    let port = free_port()?;
    let mut pcrd = spawn_pcrd(options, &files, &link, port)?;
    let stop = Arc::new(AtomicBool::new(false));
    let operator = spawn_operator(options.seed, port, started, &files, stop.clone())?;
    let injected = inject_faults(options, &board, started, &files, &mut pcrd);
    let rss_start = injected.as_ref().map_or((0, 0.0), |r| *r);
    let rss_end_bytes = rss_bytes(pcrd.id());
    stop.store(true, Ordering::SeqCst);
    let operator_result = operator.join();
    let exit = terminate(&mut pcrd)?;
    board.stop()?;
    join_writer(plant_writer)?;
    if let Ok(Err(e)) = operator_result {
        return Err(e);
    }
    injected?;
    let info = RunInfo {
        seed: options.seed,
        duration_s: options.duration_s,
        rss_start_bytes: rss_start.0,
        rss_start_s: rss_start.1,
        rss_end_bytes,
        pcrd_exit_code: exit,
    };
    let mut out = JsonLines::create(&files.run_info())?;
    out.write(&info)?;
    out.flush()?;
    Ok(info)
}

/// The emulated board on a pty behind `link`, its true positions sent to `plant`.
fn start_board(
    link: &Path,
    session: &pcr_config::Session,
    seed: u64,
    started: Instant,
    plant: mpsc::Sender<PlantSample>,
    baud: u32,
) -> Result<Emulator, SoakError> {
    let options = EmulatorOptions {
        board: BoardOptions {
            plant: pcr_board::emulate::plant_for(&session.teleop.gripper)?,
            baud,
            faults: FaultOptions {
                seed,
                to_board: LINE_FAULTS,
                to_host: LINE_FAULTS,
                ..FaultOptions::default()
            },
            load_cell_period_s: PLANT_PERIOD_S,
        },
        link: Some(link.to_path_buf()),
        pacing: Pacing::WallClock,
    };
    let mut samples = 0u64;
    let cells: Box<dyn pcr_board::LoadCells> = Box::new(move |positions_m: &[f64]| {
        let sample = PlantSample {
            board_s: samples as f64 * PLANT_PERIOD_S,
            wall_s: started.elapsed().as_secs_f64(),
            positions_m: positions_m
                .iter()
                .map(|x| (x * 1e9).round() / 1e9)
                .collect(),
        };
        samples += 1;
        // The writer ends only after the board has stopped.
        let _ = plant.send(sample);
        vec![None; positions_m.len()]
    });
    Ok(Emulator::start(&options, Some(cells))?)
}

fn spawn_plant_writer(
    path: &Path,
    samples: mpsc::Receiver<PlantSample>,
) -> Result<JoinHandle<Result<(), LogError>>, SoakError> {
    let mut out = JsonLines::create(path)?;
    std::thread::Builder::new()
        .name("soak-plant-log".into())
        .spawn(move || {
            for sample in samples {
                out.write(&sample)?;
            }
            out.flush()
        })
        .map_err(io("starting the plant log"))
}

fn join_writer(writer: JoinHandle<Result<(), LogError>>) -> Result<(), SoakError> {
    match writer.join() {
        Ok(result) => Ok(result?),
        Err(_) => Err(SoakError::Io {
            what: "the plant log".into(),
            source: std::io::Error::other("the writer thread panicked"),
        }),
    }
}

/// A loopback port nobody listens on now.
fn free_port() -> Result<u16, SoakError> {
    let listener =
        TcpListener::bind((Ipv4Addr::LOCALHOST, 0)).map_err(io("finding a free port"))?;
    Ok(listener
        .local_addr()
        .map_err(io("finding a free port"))?
        .port())
}

fn spawn_pcrd(
    options: &SoakOptions,
    files: &RunFiles,
    link: &Path,
    port: u16,
) -> Result<Child, SoakError> {
    let log = std::fs::File::create(files.pcrd_log()).map_err(io("creating pcrd's log"))?;
    let mut command = Command::new(&options.pcrd);
    // pcrd gets SIGTERM (brake, finish the record, exit) when this driver dies, however
    // it dies: a soak stopped by a harness or an operator must not leave a daemon
    // holding the next run's board path.
    // SAFETY: between fork and exec the closure only makes the prctl system call.
    unsafe {
        command.pre_exec(|| {
            nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM)
                .map_err(std::io::Error::from)
        });
    }
    command
        .arg("--config")
        .arg(&options.config)
        .arg("--port")
        .arg(link)
        .arg("--input")
        .arg(format!("pose:127.0.0.1:{port}"))
        .arg("--record")
        .arg(files.recording())
        .arg("--log-json")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .map_err(io(format!("starting {}", options.pcrd.display())))
}

/// Injects the schedule and samples pcrd's memory after warm-up; the sample (bytes,
/// s). Returns early if pcrd exits.
fn inject_faults(
    options: &SoakOptions,
    board: &Emulator,
    started: Instant,
    files: &RunFiles,
    pcrd: &mut Child,
) -> Result<(u64, f64), SoakError> {
    let mut log = JsonLines::create(&files.faults())?;
    let mut plan = schedule(options.seed, options.duration_s)
        .into_iter()
        .peekable();
    let warm_up_s = RSS_WARM_UP_S.min(options.duration_s / 3.0);
    let mut rss = None;
    loop {
        let now = started.elapsed().as_secs_f64();
        if now >= options.duration_s {
            break;
        }
        if let Some(status) = pcrd.try_wait().map_err(io("waiting for pcrd"))? {
            return Err(SoakError::PcrdExited(status, files.pcrd_log()));
        }
        if rss.is_none() && now >= warm_up_s {
            rss = Some((rss_bytes(pcrd.id()), now));
        }
        while let Some(p) = plan.next_if(|p| p.at_s <= now) {
            board.send(command(p.fault));
            log.write(&FaultEntry {
                wall_s: started.elapsed().as_secs_f64(),
                fault: p.fault,
            })?;
            log.flush()?;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    log.flush()?;
    Ok(rss.unwrap_or((0, 0.0)))
}

/// Resident set of `pid`, bytes (0 if it cannot be read).
pub fn rss_bytes(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|status| {
            let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
            line.split_whitespace().nth(1)?.parse::<u64>().ok()
        })
        .map_or(0, |kib| kib * 1024)
}

/// SIGTERM, then waits; the exit code (None if it had to be killed).
fn terminate(pcrd: &mut Child) -> Result<Option<i32>, SoakError> {
    let pid = nix::unistd::Pid::from_raw(i32::try_from(pcrd.id()).unwrap_or(i32::MAX));
    // It may have exited already; `wait` below tells.
    let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
    let since = Instant::now();
    while since.elapsed() < STOP_TIMEOUT {
        if let Some(status) = pcrd.try_wait().map_err(io("waiting for pcrd"))? {
            return Ok(status.code());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    pcrd.kill().map_err(io("killing pcrd"))?;
    pcrd.wait().map_err(io("waiting for pcrd"))?;
    Ok(None)
}

/// The operator's thread: one step every [`PERIOD_S`] until `stop`.
fn spawn_operator(
    seed: u64,
    port: u16,
    started: Instant,
    files: &RunFiles,
    stop: Arc<AtomicBool>,
) -> Result<JoinHandle<Result<(), SoakError>>, SoakError> {
    let mut log = JsonLines::create(&files.operator())?;
    std::thread::Builder::new()
        .name("soak-operator".into())
        .spawn(move || {
            let mut session = OperatorSession {
                operator: Operator::new(seed),
                port,
                started,
                stream: None,
            };
            let period = Duration::from_secs_f64(PERIOD_S);
            let mut next = Instant::now();
            while !stop.load(Ordering::SeqCst) {
                for action in session.step() {
                    log.write(&action)?;
                }
                next += period;
                match next.checked_duration_since(Instant::now()) {
                    Some(wait) => std::thread::sleep(wait),
                    // Late (a loaded machine): carry on from now, no burst.
                    None => next = Instant::now(),
                }
            }
            if session.stream.take().is_some() {
                log.write(&session.entry(OperatorAction::Disconnected))?;
            }
            log.flush()?;
            Ok(())
        })
        .map_err(io("starting the operator"))
}

/// The operator and its connection to pcrd's pose port.
struct OperatorSession {
    operator: Operator,
    port: u16,
    started: Instant,
    stream: Option<TcpStream>,
}

impl OperatorSession {
    fn entry(&self, action: OperatorAction) -> OperatorEntry {
        OperatorEntry {
            wall_s: self.started.elapsed().as_secs_f64(),
            action,
        }
    }

    /// One operator step: connection, sample, and the log entries of what was done.
    fn step(&mut self) -> Vec<OperatorEntry> {
        let step = self.operator.step();
        let mut done: Vec<OperatorEntry> = step.actions.iter().map(|&a| self.entry(a)).collect();
        match (step.link, self.stream.is_some()) {
            (Link::Closed, true) => {
                self.stream = None;
                done.push(self.entry(OperatorAction::Disconnected));
            }
            (Link::Open, false) => {
                // pcrd may not listen yet: try again next step.
                if let Ok(stream) = TcpStream::connect((Ipv4Addr::LOCALHOST, self.port)) {
                    let _ = stream.set_nodelay(true);
                    self.stream = Some(stream);
                    done.push(self.entry(OperatorAction::Connected));
                }
            }
            _ => {}
        }
        if let Some(stream) = self.stream.as_mut() {
            let t_s = self.started.elapsed().as_secs_f64();
            if stream
                .write_all(step.sample.to_line(t_s).as_bytes())
                .is_err()
            {
                self.stream = None;
                done.push(self.entry(OperatorAction::Disconnected));
            }
        }
        done
    }
}
