//! The `pcrd` binary given a port that can never be a board (`/dev/null`: not a terminal,
//! a directory, a plain file) exits 1 at once naming the reason, instead of retrying it
//! forever like an unplugged cable.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml")
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scripts/hands-off.toml")
}

/// Runs pcrd on `port`; its exit code and stderr (killed and failed after 30 s).
fn run_on(port: &Path) -> (Option<i32>, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args(["--config", config().to_str().unwrap()])
        .args(["--port", port.to_str().unwrap()])
        .args(["--input", &format!("script:{}", script().display())])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("pcrd still retrying {} after 30 s", port.display());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    (status.code(), stderr)
}

#[test]
fn a_port_that_can_never_be_a_board_exits_1_with_the_reason() {
    let file = std::env::temp_dir().join(format!("pcrd-bad-port-{}", std::process::id()));
    std::fs::write(&file, b"not a board").unwrap();
    let cases = [
        (PathBuf::from("/dev/null"), "not a terminal"),
        (std::env::temp_dir(), "a directory"),
        (file.clone(), "not a character device"),
    ];
    for (port, reason) in cases {
        let (code, stderr) = run_on(&port);
        assert_eq!(code, Some(1), "{}: {stderr}", port.display());
        assert!(stderr.contains(reason), "{}: {stderr}", port.display());
        assert!(
            stderr.contains(port.to_str().unwrap()),
            "names the port: {stderr}"
        );
    }
    std::fs::remove_file(&file).unwrap();
}
