//! The real firmware (the Mega 2560 ELF) in simavr: starts the host program
//! firmware/simavr (`pcr-simavr`) with the same plant parameters the native
//! emulator uses, and hands back the pty path it prints. The host is told this
//! process's id (`--parent-pid`) and exits when it dies, even by `kill -9`: an
//! orphaned simavr would otherwise run at half a core for ever.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

use crate::plant::{PlantConfig, PlantError};

/// Where `make -C firmware` leaves its outputs, relative to the firmware directory.
pub const HOST_IN_FIRMWARE: &str = "simavr/build/pcr-simavr";
/// The Mega ELF, relative to the firmware directory.
pub const ELF_IN_FIRMWARE: &str = "pcr_board/build/mega/pcr_board.elf";

/// How to run the firmware in simavr.
#[derive(Clone, Debug, PartialEq)]
pub struct SimavrOptions {
    /// The host program (firmware/simavr/build/pcr-simavr).
    pub host: PathBuf,
    /// The Mega ELF (firmware/pcr_board/build/mega/pcr_board.elf).
    pub elf: PathBuf,
    /// The plant, as for the native emulator.
    pub plant: PlantConfig,
    /// Make this symlink point at the pty.
    pub link: Option<PathBuf>,
}

impl SimavrOptions {
    /// Host and ELF at their `make -C firmware` places under `firmware_dir`.
    pub fn in_firmware_dir(firmware_dir: &Path, plant: PlantConfig, link: Option<PathBuf>) -> Self {
        Self {
            host: firmware_dir.join(HOST_IN_FIRMWARE),
            elf: firmware_dir.join(ELF_IN_FIRMWARE),
            plant,
            link,
        }
    }
}

/// Why simavr could not be started or controlled.
#[derive(Debug, thiserror::Error)]
pub enum SimavrError {
    /// The host program or the ELF is missing (run `make -C firmware`).
    #[error("{what} not found at {path} (build it with `make -C firmware`)")]
    Missing {
        /// "simavr host" or "firmware ELF".
        what: &'static str,
        /// Where it was looked for.
        path: PathBuf,
    },
    /// The plant configuration is invalid or its file could not be written.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// Starting or talking to the process failed.
    #[error("simavr host: {0}")]
    Io(#[from] std::io::Error),
    /// The host exited or printed something else before its `link:` line.
    #[error("simavr host did not announce its pty (first line: {0:?})")]
    NoLink(String),
    /// Signalling the host failed.
    #[error("simavr host: signal failed: {0}")]
    Signal(#[from] nix::Error),
}

/// A running simavr host.
pub struct SimavrBoard {
    child: Child,
    link: PathBuf,
    plant_file: PathBuf,
    _stdout: BufReader<ChildStdout>,
}

impl SimavrBoard {
    /// Write the plant file, start the host and wait for its `link:` line.
    ///
    /// The host exits (removing its link) when the thread that called this ends
    /// (Linux's parent-death signal follows the spawning thread): start it from the
    /// thread that outlives the board, e.g. `main`, or the test function that uses it.
    pub fn start(options: &SimavrOptions) -> Result<Self, SimavrError> {
        for (what, path) in [
            ("simavr host", &options.host),
            ("firmware ELF", &options.elf),
        ] {
            if !path.is_file() {
                return Err(SimavrError::Missing {
                    what,
                    path: path.clone(),
                });
            }
        }
        let params = options.plant.to_params()?;
        let plant_file = unique_temp_file("plant");
        params.save(&plant_file)?;
        let mut command = Command::new(&options.host);
        command
            .arg("--elf")
            .arg(&options.elf)
            .arg("--plant")
            .arg(&plant_file)
            .arg("--parent-pid")
            .arg(std::process::id().to_string());
        if let Some(link) = &options.link {
            command.arg("--link").arg(link);
        }
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()?;
        let Some(stdout) = child.stdout.take() else {
            let _ = child.kill();
            return Err(SimavrError::NoLink(String::new()));
        };
        let mut stdout = BufReader::new(stdout);
        let mut line = String::new();
        stdout.read_line(&mut line)?;
        let Some(link) = line.trim_end().strip_prefix("link: ").map(PathBuf::from) else {
            let _ = child.kill();
            let _ = child.wait();
            return Err(SimavrError::NoLink(line));
        };
        Ok(Self {
            child,
            link,
            plant_file,
            _stdout: stdout,
        })
    }

    /// The path a client opens.
    pub fn link_path(&self) -> &Path {
        &self.link
    }

    fn signal(&self, signal: Signal) -> Result<(), SimavrError> {
        let pid = i32::try_from(self.child.id()).map_err(|_| nix::Error::ESRCH)?;
        kill(Pid::from_raw(pid), signal)?;
        Ok(())
    }

    /// Pulse the AVR's reset (fresh READY, firmware state lost).
    pub fn reset(&self) -> Result<(), SimavrError> {
        self.signal(Signal::SIGUSR1)
    }

    /// The host's exit status once it has exited (reaping it), None while it runs:
    /// lets a caller watch for other events too.
    pub fn has_exited(&mut self) -> Result<Option<std::process::ExitStatus>, SimavrError> {
        Ok(self.child.try_wait()?)
    }

    /// Block until the host exits by itself.
    pub fn wait(mut self) -> Result<std::process::ExitStatus, SimavrError> {
        Ok(self.child.wait()?)
    }

    /// Stop the host (SIGTERM: it removes its link and exits) and reap it. A host that
    /// has already exited and been reaped is not signalled (its pid may be reused).
    pub fn stop(mut self) -> Result<std::process::ExitStatus, SimavrError> {
        if let Some(status) = self.child.try_wait()? {
            return Ok(status);
        }
        self.signal(Signal::SIGTERM)?;
        Ok(self.child.wait()?)
    }
}

impl Drop for SimavrBoard {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        let _ = std::fs::remove_file(&self.plant_file);
    }
}

fn unique_temp_file(stem: &str) -> PathBuf {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    std::env::temp_dir().join(format!("pcr-simavr-{stem}-{}-{n}.cfg", std::process::id()))
}
