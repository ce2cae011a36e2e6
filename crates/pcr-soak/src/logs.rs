//! The files a soak run leaves, as JSON lines: the contract between the driver, which
//! writes them, and the referee, which reads nothing else (besides the recording and
//! pcrd's own log). Every time is the driver's wall clock in seconds since the run
//! started, so the plant, the operator and the fault schedule share one clock.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// The true rod positions of the emulated plant at one load-cell sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantSample {
    /// Board time, s (the emulator's own clock).
    pub board_s: f64,
    /// Driver wall time, s since the run started.
    pub wall_s: f64,
    /// Rod position of every actuator (legs 0-5, cables 6-9), m from its retracted end.
    pub positions_m: Vec<f64>,
}

/// What the operator did (its own truth, as it was sent).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "action", rename_all = "snake_case")]
pub enum OperatorAction {
    /// The TCP connection to the pose port was opened.
    Connected,
    /// The connection was closed (device loss).
    Disconnected,
    /// The clutch (deadman) was pressed.
    ClutchPressed,
    /// The clutch was released.
    ClutchReleased,
    /// A stylus button changed.
    Button {
        /// Button number.
        index: usize,
        /// True when pressed.
        pressed: bool,
    },
}

/// One operator action with its time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OperatorEntry {
    /// Driver wall time, s.
    pub wall_s: f64,
    /// What was done.
    #[serde(flatten)]
    pub action: OperatorAction,
}

/// A fault the driver injected into the emulated board.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum InjectedFault {
    /// The board resets (fresh READY, firmware state lost).
    Reset,
    /// The cable is pulled and put back after `replug_after_s`.
    Unplug {
        /// How long the cable stays out, s.
        replug_after_s: f64,
    },
    /// An actuator jams (`stuck`) or is freed.
    Stick {
        /// Actuator index.
        actuator: usize,
        /// Jammed when true.
        stuck: bool,
    },
    /// An actuator's speed is scaled (1.0 restores it).
    Slow {
        /// Actuator index.
        actuator: usize,
        /// Fraction of nominal speed.
        scale: f64,
    },
    /// Telemetry stops (`muted`) or resumes.
    MuteTelemetry {
        /// Withheld when true.
        muted: bool,
    },
}

/// One injected fault with its time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaultEntry {
    /// Driver wall time, s.
    pub wall_s: f64,
    /// What was injected.
    #[serde(flatten)]
    pub fault: InjectedFault,
}

/// The run's own facts, written by the driver at the end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// The seed of the operator and the fault schedule.
    pub seed: u64,
    /// Planned duration, s.
    pub duration_s: f64,
    /// pcrd's resident set after warm-up, bytes.
    pub rss_start_bytes: u64,
    /// When the first sample was taken, s.
    pub rss_start_s: f64,
    /// pcrd's resident set just before it was stopped, bytes.
    pub rss_end_bytes: u64,
    /// pcrd's exit code after SIGTERM (None: killed or no code).
    pub pcrd_exit_code: Option<i32>,
}

/// The file names of a run directory.
#[derive(Debug, Clone)]
pub struct RunFiles {
    /// The directory.
    pub dir: PathBuf,
}

impl RunFiles {
    /// The files of a run in `dir`.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }
    /// pcrd's recording.
    pub fn recording(&self) -> PathBuf {
        self.dir.join("soak.mcap")
    }
    /// The plant's true positions ([`PlantSample`] lines).
    pub fn plant(&self) -> PathBuf {
        self.dir.join("plant.jsonl")
    }
    /// The operator's actions ([`OperatorEntry`] lines).
    pub fn operator(&self) -> PathBuf {
        self.dir.join("operator.jsonl")
    }
    /// The injected faults ([`FaultEntry`] lines).
    pub fn faults(&self) -> PathBuf {
        self.dir.join("faults.jsonl")
    }
    /// pcrd's stderr (its JSON log).
    pub fn pcrd_log(&self) -> PathBuf {
        self.dir.join("pcrd.log")
    }
    /// The run's facts ([`RunInfo`], one JSON object).
    pub fn run_info(&self) -> PathBuf {
        self.dir.join("run.json")
    }
}

/// Why a log file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A line is not the expected JSON.
    #[error("{path}:{line}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Line number from 1.
        line: usize,
        /// The parse error.
        source: serde_json::Error,
    },
}

/// A JSON-lines file being written, one value per line.
pub struct JsonLines {
    path: PathBuf,
    out: BufWriter<File>,
}

impl JsonLines {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> Result<Self, LogError> {
        let file = File::create(path).map_err(|source| io_error(path, source))?;
        Ok(Self {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
        })
    }

    /// Appends one value.
    pub fn write<T: Serialize>(&mut self, value: &T) -> Result<(), LogError> {
        let result = serde_json::to_writer(&mut self.out, value)
            .map_err(std::io::Error::from)
            .and_then(|()| self.out.write_all(b"\n"));
        result.map_err(|source| io_error(&self.path, source))
    }

    /// Writes everything buffered to the file.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.out
            .flush()
            .map_err(|source| io_error(&self.path, source))
    }
}

/// Every value of a JSON-lines file (blank lines skipped).
pub fn read_lines<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>, LogError> {
    let file = File::open(path).map_err(|source| io_error(path, source))?;
    let mut values = Vec::new();
    for (number, line) in BufReader::new(file).lines().enumerate() {
        let line = line.map_err(|source| io_error(path, source))?;
        if line.trim().is_empty() {
            continue;
        }
        let value = serde_json::from_str(&line).map_err(|source| LogError::Json {
            path: path.to_path_buf(),
            line: number + 1,
            source,
        })?;
        values.push(value);
    }
    Ok(values)
}

fn io_error(path: &Path, source: std::io::Error) -> LogError {
    LogError::Io {
        path: path.to_path_buf(),
        source,
    }
}
