//! `pcr emulate`: a client opens the announced pty like `/dev/ttyACM0` and talks to the
//! firmware's own logic; its fault flags; stopping it (and its simavr host) by signal.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{announced_link, configure_load_cells, repo, simavr_built, Emulator};

use std::io::{Read, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use pcr_link::{BoardLink, LinkSettings, Message};

fn quick() -> LinkSettings {
    LinkSettings {
        reset_grace: Duration::from_millis(300),
        ..LinkSettings::default()
    }
}

#[test]
fn the_announced_pty_answers_like_the_board() {
    let emulator = Emulator::start(&["--config", "config/gripper-pcr.toml"]);
    let (_link, ready) = BoardLink::open(&emulator.link, &quick()).expect("READY over the pty");
    assert_eq!(ready.actuator_count, 10);
}

#[test]
fn load_cells_report_the_forces_of_the_tip_wrench() {
    // A 3 N weight on the symmetric gripper PCR at home: 0.5 N on each leg's load cell.
    let emulator = Emulator::start(&[
        "--config",
        "config/gripper-pcr.toml",
        "--tip-wrench",
        "0,0,-3,0,0,0",
        "--load-cell-noise-n",
        "0",
        "--load-cell-repeatability-n",
        "0",
    ]);
    let (mut link, _) = BoardLink::open(&emulator.link, &quick()).expect("READY");
    configure_load_cells(&mut link);
    let deadline = Instant::now() + Duration::from_secs(10);
    let forces = loop {
        assert!(
            Instant::now() < deadline,
            "no telemetry with load-cell forces"
        );
        if let Some(frame) = link.recv(Duration::from_millis(200)).unwrap() {
            if let Message::Telemetry(t) = frame.message {
                if !t.force_mn.is_empty() {
                    break t.force_mn;
                }
            }
        }
    };
    assert!(forces.len() >= 6, "{forces:?}");
    for force_mn in &forces[..6] {
        assert!((f64::from(*force_mn) - 500.0).abs() <= 2.0, "{forces:?}");
    }
}

#[test]
fn load_cells_read_with_the_seeds_noise_by_default() {
    // 0.1 N of noise (95 %, so a standard deviation of 1/30 N) and the 0.15 N
    // repeatability offset: readings scatter about 0.5 N each, none exactly on it.
    let emulator = Emulator::start(&[
        "--config",
        "config/gripper-pcr.toml",
        "--tip-wrench",
        "0,0,-3,0,0,0",
    ]);
    let (mut link, _) = BoardLink::open(&emulator.link, &quick()).expect("READY");
    configure_load_cells(&mut link);
    let deadline = Instant::now() + Duration::from_secs(3);
    let mut samples: Vec<Vec<i16>> = Vec::new();
    while Instant::now() < deadline && samples.len() < 20 {
        if let Some(frame) = link.recv(Duration::from_millis(200)).unwrap() {
            if let Message::Telemetry(t) = frame.message {
                if t.force_mn.len() >= 6 {
                    samples.push(t.force_mn[..6].to_vec());
                }
            }
        }
    }
    assert!(samples.len() >= 10, "{} samples", samples.len());
    for cell in 0..6 {
        let readings: Vec<f64> = samples.iter().map(|s| f64::from(s[cell]) * 1e-3).collect();
        let mean = readings.iter().sum::<f64>() / readings.len() as f64;
        let sd = (readings.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / readings.len() as f64)
            .sqrt();
        assert!(
            (0.01..0.08).contains(&sd),
            "cell {cell}: sd {sd} N of {readings:?}"
        );
        assert!((mean - 0.5).abs() < 0.6, "cell {cell}: mean {mean} N");
    }
}

#[test]
fn load_cell_errors_that_are_not_numbers_exit_2_naming_the_flag() {
    for (flag, value) in [
        ("--load-cell-noise-n", "NaN"),
        ("--load-cell-repeatability-n", "-0.1"),
        ("--load-cell-drift-n-per-min", "inf"),
    ] {
        let setting = format!("{flag}={value}");
        let out = Command::new(env!("CARGO_BIN_EXE_pcr"))
            .args([
                "emulate",
                "--config",
                "config/gripper-pcr.toml",
                "--tip-wrench",
                "0,0,-3,0,0,0",
                &setting,
            ])
            .current_dir(repo())
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{setting}: {out:?}");
        let name = flag
            .trim_start_matches("--load-cell-")
            .split('-')
            .next()
            .unwrap();
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(name),
            "{out:?}"
        );
    }
}

/// A wrench of the wrong length, not finite, or beyond what the tubes can take at all
/// (`n E A`, as `pcr solve --wrench`) exits 2 naming the flag, before the board starts.
#[test]
fn a_malformed_wrench_exits_2() {
    for (flag, wrench, named) in [
        ("--tip-wrench", "0,0,-3", "expected 6 numbers"),
        (
            "--tip-wrench",
            "NaN,0,0,0,0,0",
            "every value must be a finite number",
        ),
        ("--tip-wrench", "0,0,-1e6,0,0,0", "must be below n*E*A"),
        (
            "--tip-wrench-at",
            "3:0,0,1e9,0,0,0",
            "--tip-wrench-at 3: |F| = 1.000e9 N",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_pcr"))
            .args(["emulate", "--config", "config/gripper-pcr.toml"])
            .arg(format!("{flag}={wrench}"))
            .current_dir(repo())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {wrench}: {stderr}");
        assert!(stderr.contains(named), "{stderr}");
    }
}

#[test]
fn invalid_fault_rates_are_refused() {
    let out = Command::new(env!("CARGO_BIN_EXE_pcr"))
        .args([
            "emulate",
            "--config",
            "config/gripper-pcr.toml",
            "--drop-rate",
            "1.5",
        ])
        .current_dir(repo())
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn injected_corruption_is_counted_by_the_board() {
    // Every byte on the line has a 2 % chance of flipped bits: most frames still get
    // through, and the board counts the damaged ones it dropped instead of acting on them.
    let emulator = Emulator::start(&[
        "--config",
        "config/gripper-pcr.toml",
        "--corrupt-rate",
        "0.02",
        "--fault-seed",
        "7",
    ]);
    let settings = LinkSettings {
        ready_timeout: Duration::from_secs(20),
        ..quick()
    };
    let (mut link, _) =
        BoardLink::open(&emulator.link, &settings).expect("READY despite corruption");
    for _ in 0..50 {
        link.send(&Message::Brake).unwrap();
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        assert!(
            Instant::now() < deadline,
            "no telemetry counting dropped frames"
        );
        if let Some(frame) = link.recv(Duration::from_millis(200)).unwrap() {
            if let Message::Telemetry(t) = frame.message {
                if t.rx_dropped > 0 {
                    break;
                }
            }
        }
    }
}

/// `pcr emulate` with its stderr kept for the closing line, started on a fresh `--link`.
struct Stoppable {
    child: Child,
    link: PathBuf,
}

impl Stoppable {
    fn start(name: &str, args: &[&str]) -> Self {
        let link = std::env::temp_dir().join(format!("pcr-cli-{name}-{}", std::process::id()));
        let mut child = Command::new(env!("CARGO_BIN_EXE_pcr"))
            .arg("emulate")
            .arg("--link")
            .arg(&link)
            .args(args)
            .current_dir(repo())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("pcr emulate starts");
        assert_eq!(announced_link(&mut child), link.display().to_string());
        assert!(link.exists(), "the link is there while it runs");
        Self { child, link }
    }

    fn pid(&self) -> i32 {
        i32::try_from(self.child.id()).unwrap()
    }

    fn signal(&self, signal: Signal) {
        kill(Pid::from_raw(self.pid()), signal).unwrap();
    }

    /// Waits (generously) for the exit; its status.
    fn exit_status(&mut self) -> std::process::ExitStatus {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            assert!(Instant::now() < deadline, "pcr emulate did not exit");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Everything it wrote on stderr (after it and every child holding the pipe exited).
    fn stderr(&mut self) -> String {
        let mut text = String::new();
        self.child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut text)
            .unwrap();
        text
    }
}

impl Drop for Stoppable {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// State and parent of process `pid` from /proc, None once it is gone.
fn proc_stat(pid: i32) -> Option<(char, i32)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let mut after_name = stat[stat.rfind(')')? + 1..].split_whitespace();
    let state = after_name.next()?.chars().next()?;
    Some((state, after_name.next()?.parse().ok()?))
}

/// Whether `pid` no longer runs (gone, or a zombie nobody has reaped yet).
fn has_exited(pid: i32) -> bool {
    proc_stat(pid).is_none_or(|(state, _)| state == 'Z')
}

/// The processes whose parent is `parent`.
fn children_of(parent: i32) -> Vec<i32> {
    let pids = std::fs::read_dir("/proc").unwrap().filter_map(|entry| {
        let name = entry.ok()?.file_name();
        name.to_str()?.parse::<i32>().ok()
    });
    pids.filter(|&pid| proc_stat(pid).is_some_and(|(_, ppid)| ppid == parent))
        .collect()
}

/// Waits (generously) until `pid` has exited.
fn assert_exits(pid: i32, what: &str) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while !has_exited(pid) {
        assert!(Instant::now() < deadline, "{what} (pid {pid}) still runs");
        std::thread::sleep(Duration::from_millis(20));
    }
}

const STOP_SIGNALS: [Signal; 3] = [Signal::SIGTERM, Signal::SIGINT, Signal::SIGHUP];

#[test]
fn a_stop_signal_stops_the_emulator_cleanly_and_removes_its_link() {
    for signal in STOP_SIGNALS {
        let mut emulator = Stoppable::start("stop", &["--config", "config/gripper-pcr.toml"]);
        emulator.signal(signal);
        let status = emulator.exit_status();
        assert_eq!(status.code(), Some(0), "{signal}: {status}");
        assert!(!emulator.link.exists(), "{signal}: the link is removed");
        let stderr = emulator.stderr();
        assert!(
            stderr.contains(&format!("{signal}: stopped; 0 connection(s)")),
            "{stderr}"
        );
    }
}

/// The ELF and the simavr host of `make -C firmware`, or None (skip) outside CI.
/// One simulated AVR at a time: each takes a good part of a core.
static ONE_SIMAVR: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// `pcr emulate --simavr` and the pid of its simavr host.
fn start_simavr(name: &str) -> (Stoppable, i32) {
    let emulator = Stoppable::start(name, &["--config", "config/gripper-pcr.toml", "--simavr"]);
    let hosts = children_of(emulator.pid());
    assert_eq!(hosts.len(), 1, "one simavr host: {hosts:?}");
    (emulator, hosts[0])
}

#[test]
fn simavr_a_stop_signal_stops_the_host_and_removes_the_link() {
    let _one = ONE_SIMAVR.lock().unwrap_or_else(|e| e.into_inner());
    if !simavr_built() {
        return;
    }
    for signal in STOP_SIGNALS {
        let (mut emulator, host) = start_simavr("simavr-stop");
        emulator.signal(signal);
        let status = emulator.exit_status();
        assert_exits(host, "the simavr host");
        assert_eq!(status.code(), Some(0), "{signal}: {status}");
        assert!(!emulator.link.exists(), "{signal}: the link is removed");
        let stderr = emulator.stderr();
        assert!(
            stderr.contains(&format!("{signal}: stopped the simavr host")),
            "{stderr}"
        );
    }
}

#[test]
fn simavr_the_host_exits_by_itself_when_pcr_emulate_is_killed() {
    let _one = ONE_SIMAVR.lock().unwrap_or_else(|e| e.into_inner());
    if !simavr_built() {
        return;
    }
    let (mut emulator, host) = start_simavr("simavr-kill");
    emulator.signal(Signal::SIGKILL);
    let status = emulator.exit_status();
    assert_eq!(status.signal(), Some(9), "{status}");
    assert_exits(host, "the orphaned simavr host");
    assert!(!emulator.link.exists(), "the host removed the link");
}

/// `pcr emulate ARGS`, which must exit by itself within a generous while.
fn run_to_exit(args: &[&str]) -> (Option<i32>, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_pcr"))
        .arg("emulate")
        .args(args)
        .current_dir(repo())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    while child.try_wait().unwrap().is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    if child.try_wait().unwrap().is_none() {
        // Not reading its stderr: a simavr host it started would hold the pipe open.
        let _ = child.kill();
        let _ = child.wait();
        panic!("pcr emulate {args:?} still runs after 30 s");
    }
    let status = child.wait().unwrap();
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
fn out_of_range_fault_rates_and_delays_are_refused_naming_the_flag() {
    for (flag, value) in [
        ("--delay-rate", "1.5"),
        ("--delay-rate", "nan"),
        ("--drop-rate", "-0.1"),
        ("--corrupt-rate", "inf"),
        ("--delay-ms", "-1"),
        ("--delay-ms", "inf"),
    ] {
        let (code, stderr) = run_to_exit(&["--config", "config/gripper-pcr.toml", flag, value]);
        assert_eq!(code, Some(2), "{flag} {value}: {stderr}");
        assert!(
            stderr.contains(&format!("invalid value '{value}' for '{flag}")),
            "{stderr}"
        );
    }
}

#[test]
fn fault_flags_are_refused_with_simavr_which_cannot_inject_them() {
    for flag in [
        ["--delay-rate", "0.5"],
        ["--drop-rate", "0.1"],
        ["--stuck", "2"],
        ["--tip-wrench", "0,0,-3,0,0,0"],
    ] {
        let mut args = vec!["--config", "config/gripper-pcr.toml", "--simavr"];
        args.extend(flag);
        let (code, stderr) = run_to_exit(&args);
        assert_eq!(code, Some(2), "{flag:?}: {stderr}");
        assert!(stderr.contains("cannot be used with"), "{stderr}");
    }
}

#[test]
fn delays_hold_back_the_bytes_both_ways_and_are_counted() {
    // Every byte stalls the line 200 ms: READY's first byte cannot come sooner.
    let mut emulator = Stoppable::start(
        "delay",
        &[
            "--config",
            "config/gripper-pcr.toml",
            "--delay-rate",
            "1",
            "--delay-ms",
            "200",
        ],
    );
    let opened = Instant::now();
    let mut port = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&emulator.link)
        .unwrap();
    port.write_all(&[0x55; 4]).unwrap();
    let mut first = [0u8; 1];
    port.read_exact(&mut first).unwrap();
    let waited = opened.elapsed();
    assert!(
        waited >= Duration::from_millis(200),
        "the first byte came after {waited:?}"
    );
    emulator.signal(Signal::SIGTERM);
    assert_eq!(emulator.exit_status().code(), Some(0));
    assert!(
        !emulator.link.exists(),
        "the link is removed with a client on it"
    );
    let stderr = emulator.stderr();
    let closing = stderr
        .lines()
        .find(|l| l.contains("SIGTERM: stopped"))
        .unwrap_or_else(|| panic!("{stderr}"));
    assert!(
        closing.contains("bytes to the board: 0 dropped, 0 corrupted, 4 delayed"),
        "{closing}"
    );
    let to_host: u64 = closing
        .split("to the host: 0 dropped, 0 corrupted, ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{closing}"));
    assert!(to_host > 0, "{closing}");
}

#[test]
fn the_cli_runs_the_emulator_without_the_daemon_crate() {
    let manifest = std::fs::read_to_string(repo().join("crates/pcr-cli/Cargo.toml")).unwrap();
    let manifest: toml_edit::DocumentMut = manifest.parse().unwrap();
    for table in ["dependencies", "dev-dependencies"] {
        assert!(
            manifest.get(table).and_then(|t| t.get("pcrd")).is_none(),
            "pcr-cli's [{table}] names pcrd"
        );
    }
}
