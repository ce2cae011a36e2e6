//! A recording that cannot be written (the disk fills up mid-session) shows at once in
//! the log, naming the file and the cause, while the session goes on; at exit the
//! message names them again and the exit code is 1. The full disk is a file-size limit
//! (RLIMIT_FSIZE, with SIGXFSZ ignored) on the daemon: its writes past the limit fail
//! with EFBIG as they would with ENOSPC.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nix::sys::resource::{setrlimit, Resource};
use nix::sys::signal::{signal, SigHandler, Signal};

/// The recording may grow this much (the demo writes ~50 kB/s).
const FILE_LIMIT_BYTES: u64 = 120 * 1024;

#[test]
fn a_recording_that_fails_mid_session_is_reported_at_once_and_the_session_goes_on() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = std::env::temp_dir().join(format!("pcrd-rec-fail-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let record = dir.join("full-disk.mcap");
    let mut command = Command::new(env!("CARGO_BIN_EXE_pcrd"));
    command
        .args([
            "--config",
            root.join("config/gripper-pcr.toml").to_str().unwrap(),
        ])
        .args(["--emulate", "--log-json"])
        .args([
            "--input",
            &format!("script:{}", root.join("config/demo-session.toml").display()),
        ])
        .args(["--record", record.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    // SAFETY: between fork and exec only async-signal-safe calls (setrlimit, signal).
    unsafe {
        command.pre_exec(|| {
            setrlimit(Resource::RLIMIT_FSIZE, FILE_LIMIT_BYTES, FILE_LIMIT_BYTES)
                .map_err(std::io::Error::from)?;
            // An ignored signal stays ignored across exec: the write fails with EFBIG
            // instead of the kernel killing the process.
            signal(Signal::SIGXFSZ, SigHandler::SigIgn).map_err(std::io::Error::from)?;
            Ok(())
        });
    }
    let mut child = command.spawn().unwrap();
    let stderr = child.stderr.take().unwrap();
    let started = Instant::now();
    let mut lines = BufReader::new(stderr).lines();
    let failed_at = loop {
        let line = lines.next().expect("pcrd ended before reporting").unwrap();
        if line.contains("recording failed") {
            assert!(line.contains(record.to_str().unwrap()), "{line}");
            assert!(line.contains("File too large"), "{line}");
            break started.elapsed();
        }
        assert!(started.elapsed() < Duration::from_secs(60), "no report");
    };
    // The session goes on: state changes and ticks keep coming after the failure.
    let mut after: Vec<String> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(3);
    while Instant::now() < deadline {
        match lines.next() {
            Some(Ok(line)) => after.push(line),
            _ => break,
        }
    }
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    after.extend(lines.map_while(Result::ok));
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(1), "{after:#?}");
    assert!(
        failed_at < Duration::from_secs(25),
        "reported after {failed_at:?}, the demo lasts 30 s"
    );
    let closing = after
        .iter()
        .find(|l| l.contains("the recording is incomplete"))
        .unwrap_or_else(|| panic!("no closing message: {after:#?}"));
    assert!(closing.contains(record.to_str().unwrap()), "{closing}");
    let closing_counter_lines = after.iter().filter(|l| l.contains("link counters")).count();
    assert_eq!(
        closing_counter_lines, 1,
        "the session ran to its closing counters"
    );
    let on_disk = std::fs::metadata(&record).unwrap().len();
    assert!(on_disk <= FILE_LIMIT_BYTES, "{on_disk}");
}
