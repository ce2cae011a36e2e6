//! The `pcrd` binary against an emulated board it shares with other processes, as a
//! lab runs it: a daemon killed with SIGKILL mid-motion leaves the robot where it is
//! and the next daemon holds it there with nobody engaged; SIGTERM brakes the board at
//! once (BRAKE on the wire) instead of leaving it to the board's watchdog. Measured on
//! the plant's true rod positions.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use pcr_board::{BoardOptions, Emulator, EmulatorOptions, FaultOptions, Pacing};

/// The shipped `[board.leg] deadband_um` and `[board.cable] deadband_um`, m.
const DEADBAND_M: f64 = 10e-6;

fn config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml")
}

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pcrd-restart-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// True rod positions, one sample per 10 ms of board time, with the time taken.
type Samples = Arc<Mutex<Vec<(Instant, Vec<f64>)>>>;

/// An emulated board on a pty behind `link` whose true rod positions go to the result.
fn board(link: &Path) -> (Emulator, Samples) {
    let (_, session) = pcr_config::load_session(config()).unwrap();
    let plant = pcr_board::emulate::plant_for(&session.teleop.gripper).unwrap();
    let options = EmulatorOptions {
        board: BoardOptions {
            plant,
            baud: 115_200,
            faults: FaultOptions::default(),
            load_cell_period_s: 0.01,
        },
        link: Some(link.to_path_buf()),
        pacing: Pacing::WallClock,
    };
    let samples = Samples::default();
    let sink = samples.clone();
    let cells: Box<dyn pcr_board::LoadCells> = Box::new(move |positions_m: &[f64]| {
        sink.lock()
            .unwrap()
            .push((Instant::now(), positions_m.to_vec()));
        vec![None; positions_m.len()]
    });
    (Emulator::start(&options, Some(cells)).unwrap(), samples)
}

fn daemon(link: &Path, file: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args(["--config", config().to_str().unwrap()])
        .args(["--port", link.to_str().unwrap()])
        .args(["--input", &format!("script:{}", file.display())])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn wait(child: &mut Child, limit: Duration) -> ExitStatus {
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(
            started.elapsed() < limit,
            "pcrd did not end within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn latest(samples: &Samples) -> Vec<f64> {
    samples.lock().unwrap().last().unwrap().1.clone()
}

/// Waits until no actuator has moved for 300 ms; the positions.
fn at_rest(samples: &Samples) -> Vec<f64> {
    let mut last = latest(samples);
    for _ in 0..50 {
        std::thread::sleep(Duration::from_millis(300));
        let now = latest(samples);
        if now == last {
            return now;
        }
        last = now;
    }
    panic!("the robot never came to rest");
}

/// Waits until leg 1 has moved `distance_m` from `from`.
fn until_moved(samples: &Samples, from: &[f64], distance_m: f64, limit: Duration) {
    let started = Instant::now();
    while (latest(samples)[0] - from[0]).abs() < distance_m {
        assert!(started.elapsed() < limit, "the robot never moved");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The largest distance any actuator strays from `from` in the samples after `since`.
fn strayed_since(samples: &Samples, since: Instant, from: &[f64]) -> f64 {
    samples
        .lock()
        .unwrap()
        .iter()
        .filter(|(at, _)| *at >= since)
        .flat_map(|(_, x)| x.iter().zip(from).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max)
}

/// A script of `tests/scripts/`, shared with the end-to-end tests.
fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/scripts")
        .join(name)
}

#[test]
fn after_a_daemon_is_killed_mid_motion_the_next_one_holds_the_robot_where_it_is() {
    let link = scratch().join("board-kill");
    let (board, samples) = board(&link);
    std::thread::sleep(Duration::from_millis(100));
    let home = latest(&samples);
    let mut first = daemon(&link, &script("climb.toml"));
    until_moved(&samples, &home, 1e-3, Duration::from_secs(30));
    first.kill().unwrap();
    first.wait().unwrap();
    // The board's link watchdog brakes within 200 ms of the last setpoints.
    let left = at_rest(&samples);
    let since = Instant::now();
    let mut second = daemon(&link, &script("hands-off.toml"));
    let status = wait(&mut second, Duration::from_secs(30));
    assert!(status.success(), "{status:?}");
    let strayed = strayed_since(&samples, since, &left);
    assert!(
        strayed <= DEADBAND_M,
        "an actuator moved {:.1} um with nobody engaged",
        strayed * 1e6
    );
    assert!(
        (left[0] - home[0]).abs() > 1e-3,
        "leg 1 still away from home"
    );
    board.stop().unwrap();
}

#[test]
fn sigterm_brakes_the_board_at_once_rather_than_at_its_watchdog() {
    let link = scratch().join("board-term");
    let (board, samples) = board(&link);
    std::thread::sleep(Duration::from_millis(100));
    let home = latest(&samples);
    let mut daemon = daemon(&link, &script("climb.toml"));
    until_moved(&samples, &home, 1e-3, Duration::from_secs(30));
    let term = Command::new("kill")
        .args(["-TERM", &daemon.id().to_string()])
        .status()
        .unwrap();
    assert!(term.success());
    let status = wait(&mut daemon, Duration::from_secs(10));
    assert!(status.success(), "{status:?}");
    // Moving at 1.5 mm/s with its last setpoint ahead: left to its watchdog, the board
    // would drive on until 200 ms after the last setpoint (160-200 ms after pcrd's
    // exit); braked, it stands still from a few board steps after the exit (100 ms
    // allowed for a loaded machine).
    let settled = Instant::now() + Duration::from_millis(100);
    std::thread::sleep(Duration::from_millis(400));
    let stopped = samples
        .lock()
        .unwrap()
        .iter()
        .find(|(at, _)| *at >= settled)
        .unwrap()
        .1
        .clone();
    let strayed = strayed_since(&samples, settled, &stopped);
    assert!(
        strayed <= DEADBAND_M,
        "moved {:.1} um after pcrd exited",
        strayed * 1e6
    );
    board.stop().unwrap();
}

/// CI reads a scripted session's exit code: one whose board reset under it (a link
/// loss, latched as a fault) exits 3, one whose board never comes up exits 4 (after
/// `pcrd::daemon::START_DEADLINE`); both exited 0 before.
#[test]
fn a_scripted_session_that_lost_its_link_exits_3_and_one_that_never_started_exits_4() {
    let link = scratch().join("board-reset");
    let (board, samples) = board(&link);
    std::thread::sleep(Duration::from_millis(100));
    let home = latest(&samples);
    let mut faulted = daemon(&link, &script("climb.toml"));
    until_moved(&samples, &home, 0.5e-3, Duration::from_secs(30));
    board.send(pcr_board::Command::Reset);
    let status = wait(&mut faulted, Duration::from_secs(30));
    assert_eq!(status.code(), Some(3), "{status:?}");
    board.stop().unwrap();

    let nowhere = scratch().join("no-board-behind-this-path");
    let mut never = daemon(&nowhere, &script("climb.toml"));
    let status = wait(
        &mut never,
        pcrd::daemon::START_DEADLINE + Duration::from_secs(30),
    );
    assert_eq!(status.code(), Some(4), "{status:?}");
}

/// A port that turns into something that can never be a board while the daemon runs
/// (the board unplugged and a plain file left at its path) ends the session with exit 1
/// and the reason, instead of being retried forever.
#[test]
fn a_port_that_becomes_a_plain_file_on_reconnect_exits_1_with_the_reason() {
    use std::io::Read;
    let link = scratch().join("board-then-file");
    let (board, samples) = board(&link);
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/demo-session.toml");
    let mut daemon = Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args(["--config", config().to_str().unwrap()])
        .args(["--port", link.to_str().unwrap()])
        .args(["--input", &format!("script:{}", demo.display())])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Up and running: the plant has been sampled for a while with the daemon attached.
    std::thread::sleep(Duration::from_secs(3));
    assert!(!samples.lock().unwrap().is_empty());
    board.stop().unwrap();
    let _ = std::fs::remove_file(&link);
    std::fs::write(&link, b"not a board").unwrap();
    let status = wait(&mut daemon, Duration::from_secs(30));
    let mut stderr = String::new();
    daemon
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("not a character device") && stderr.contains(link.to_str().unwrap()),
        "{stderr}"
    );
}
