//! What every test of the `pcr` binary needs: the repository, the binary, scratch space.

#![allow(dead_code, clippy::expect_used, clippy::unwrap_used)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

/// The repository root (configs are given relative to it, as a lab user would).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs `pcr` with `args` from the repository root and waits for it.
pub fn pcr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pcr"))
        .args(args)
        .current_dir(repo())
        .output()
        .expect("pcr runs")
}

/// Fails the test with `pcr`'s stderr unless it exited 0.
pub fn assert_success(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Wires and calibrates the load cells of the board on `link` as `config/gripper-pcr.toml`
/// says (a board has none until a host sends CONFIG_LOAD_CELL; they stay across sessions).
pub fn configure_load_cells(link: &mut pcr_link::BoardLink) {
    let (_, session) = pcr_config::load_session(repo().join("config/gripper-pcr.toml")).unwrap();
    for cell in pcr_config::frames::load_cell_configs(&session.board) {
        let message = pcr_link::Message::ConfigLoadCell(cell);
        link.command(&message, std::time::Duration::from_secs(1))
            .expect("CONFIG_LOAD_CELL ACKed");
    }
}

/// A fresh scratch directory for test `name` of this process.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pcr-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The first line of `pcr emulate`'s stdout, `link: PATH`: the path.
pub fn announced_link(child: &mut Child) -> String {
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    first
        .strip_prefix("link: ")
        .unwrap_or_else(|| panic!("first line: {first:?}"))
        .trim()
        .to_owned()
}

/// `pcr emulate` as a child process, killed when dropped.
pub struct Emulator {
    /// The process.
    pub child: Child,
    /// The pty path it announced (`link: PATH`).
    pub link: String,
}

impl Emulator {
    /// Starts `pcr emulate ARGS` and waits for its `link:` line.
    pub fn start(args: &[&str]) -> Self {
        let mut child = spawn_emulator(args, Stdio::inherit());
        let link = announced_link(&mut child);
        Self { child, link }
    }

    /// Starts `pcr emulate ARGS --tracker ...` with stderr piped (its closing line) and
    /// waits for its two lines, `link: PATH` then `tracker: ADDR`: the address.
    pub fn start_with_tracker(args: &[&str]) -> (Self, std::net::SocketAddr) {
        let mut child = spawn_emulator(args, Stdio::piped());
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        let mut line = || {
            let mut text = String::new();
            stdout.read_line(&mut text).unwrap();
            text
        };
        let (first, second) = (line(), line());
        let field = |text: &str, prefix: &str| match text.strip_prefix(prefix) {
            Some(rest) => rest.trim().to_owned(),
            None => panic!("expected {prefix:?}, got {text:?}"),
        };
        let link = field(&first, "link: ");
        let tracker = field(&second, "tracker: ").parse().unwrap();
        (Self { child, link }, tracker)
    }
}

/// `pcr emulate ARGS` from the repository root with stdout piped.
fn spawn_emulator(args: &[&str], stderr: Stdio) -> Child {
    Command::new(env!("CARGO_BIN_EXE_pcr"))
        .arg("emulate")
        .args(args)
        .current_dir(repo())
        .stdout(Stdio::piped())
        .stderr(stderr)
        .spawn()
        .expect("pcr emulate starts")
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Whether the firmware's Mega 2560 ELF and simavr host are built: required in CI
/// (`CI=true`), else the simavr tests skip with a note.
pub fn simavr_built() -> bool {
    let firmware = repo().join("firmware");
    let built = [pcr_board::ELF_IN_FIRMWARE, pcr_board::HOST_IN_FIRMWARE]
        .iter()
        .all(|path| firmware.join(path).is_file());
    if !built && std::env::var("CI").as_deref() == Ok("true") {
        panic!("simavr tests need `make -C firmware` in CI");
    }
    if !built {
        eprintln!("SKIPPED (not in CI): no `make -C firmware` build");
    }
    built
}

/// `pcr ARGS` started from the repository root with every stream piped.
fn spawn_piped(args: &[&str]) -> Child {
    spawn_piped_with(args, &[])
}

/// `pcr ARGS` started from the repository root with every stream piped and `envs` set.
fn spawn_piped_with(args: &[&str], envs: &[(&str, &str)]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_pcr"))
        .args(args)
        .envs(envs.iter().copied())
        .current_dir(repo())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("pcr runs")
}

/// Runs `pcr` with `args` from the repository root, `input` on its stdin (closed after).
pub fn pcr_with_input(args: &[&str], input: &str) -> Output {
    use std::io::Write;
    let mut child = spawn_piped(args);
    let mut stdin = child.stdin.take().unwrap();
    // A child that exits before reading it all closes the pipe: not an error here.
    let _ = stdin.write_all(input.as_bytes());
    drop(stdin);
    child.wait_with_output().expect("pcr runs")
}

/// What the operator's key does on `pcr`'s stdin, in order ([`pcr_with_keys`]).
#[derive(Debug, Clone, Copy)]
pub enum Key {
    /// The space bar held for this long: a byte every 40 ms, as a terminal repeats a
    /// held key.
    HoldSpace(std::time::Duration),
    /// This key held for this long.
    Hold(u8, std::time::Duration),
    /// These keys typed once each.
    Type(&'static str),
    /// Up for this long: no byte.
    Up(std::time::Duration),
    /// Held until `pcr` exits (at most two minutes).
    HoldToTheEnd,
}

/// Runs `pcr` with `args` from the repository root while a thread plays `keys` on its
/// stdin, then closes it.
pub fn pcr_with_keys(args: &[&str], keys: &[Key]) -> Output {
    pcr_with_keys_and_env(args, &[], keys)
}

/// [`pcr_with_keys`] with the environment variables `envs` set for `pcr`.
pub fn pcr_with_keys_and_env(args: &[&str], envs: &[(&str, &str)], keys: &[Key]) -> Output {
    use std::io::Write;
    use std::time::{Duration, Instant};
    let mut child = spawn_piped_with(args, envs);
    let mut stdin = child.stdin.take().unwrap();
    let keys = keys.to_vec();
    let player = std::thread::spawn(move || {
        let repeat = Duration::from_millis(40);
        let hold = |stdin: &mut std::process::ChildStdin, byte: u8, length: Duration| -> bool {
            let end = Instant::now() + length;
            while Instant::now() < end {
                if stdin
                    .write_all(&[byte])
                    .and_then(|()| stdin.flush())
                    .is_err()
                {
                    return false; // pcr exited
                }
                std::thread::sleep(repeat);
            }
            true
        };
        for key in keys {
            let going = match key {
                Key::HoldSpace(length) => hold(&mut stdin, b' ', length),
                Key::Hold(byte, length) => hold(&mut stdin, byte, length),
                Key::Type(text) => stdin
                    .write_all(text.as_bytes())
                    .and_then(|()| stdin.flush())
                    .is_ok(),
                Key::Up(length) => {
                    std::thread::sleep(length);
                    true
                }
                Key::HoldToTheEnd => hold(&mut stdin, b' ', Duration::from_secs(120)),
            };
            if !going {
                return;
            }
        }
    });
    let out = child.wait_with_output().expect("pcr runs");
    player.join().unwrap();
    out
}

/// The home pose (every leg at q = 0) of the robot of `config`, as `pcr solve` finds it.
pub fn home_pose(config: &str) -> nalgebra::Isometry3<f64> {
    let out = pcr(&[
        "solve",
        "--config",
        config,
        "--q-mm",
        "0,0,0,0,0,0",
        "--json",
    ]);
    assert_success(&out);
    let solved: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let number = |v: &serde_json::Value| v.as_f64().unwrap();
    let p = &solved["pose"]["position_m"];
    let r = &solved["pose"]["rotation"];
    let rotation = nalgebra::Matrix3::from_fn(|i, j| number(&r[i][j]));
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(number(&p[0]), number(&p[1]), number(&p[2])),
        nalgebra::UnitQuaternion::from_matrix(&rotation),
    )
}

/// The `pcrd` built beside `pcr` (`pcr experiment run` runs it; the workspace's tests
/// build both).
pub fn pcrd_binary() -> PathBuf {
    let pcrd = Path::new(env!("CARGO_BIN_EXE_pcr")).with_file_name("pcrd");
    assert!(
        pcrd.is_file(),
        "{}: build pcrd (cargo build -p pcrd)",
        pcrd.display()
    );
    pcrd
}

/// `pcr solve --batch` of `targets` on the robot of `config`, each pose solved warm from
/// `home` (the line before it), in a file of test `name`: what `pcrd` reaches by moving
/// there continuously, where a batch jumping from one pose to the next (30 deg apart)
/// may stall. Every other output line is a target's solution.
pub fn solve_from_home(
    name: &str,
    config: &str,
    home: &nalgebra::Isometry3<f64>,
    targets: &[nalgebra::Isometry3<f64>],
) -> Output {
    let line = |pose: &nalgebra::Isometry3<f64>| {
        let (xyz, rot) = pcr_model::pose_to_mm_deg(pose);
        let pose: Vec<f64> = xyz.iter().chain(&rot).copied().collect();
        format!("{{\"pose\": {pose:?}}}\n")
    };
    let lines: String = targets.iter().flat_map(|t| [line(home), line(t)]).collect();
    let batch = scratch(name).join("targets.jsonl");
    std::fs::write(&batch, lines).unwrap();
    pcr(&[
        "solve",
        "--config",
        config,
        "--batch",
        batch.to_str().unwrap(),
    ])
}

/// `pcr experiment report TABLE --poses POSES --config CONFIG` and `more` flags, failing
/// the test unless it exits 0.
pub fn experiment_report(table: &str, poses: &Path, config: &Path, more: &[&str]) -> Output {
    let args = [
        "experiment",
        "report",
        table,
        "--poses",
        poses.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ];
    let out = pcr(&[&args[..], more].concat());
    assert_success(&out);
    out
}
