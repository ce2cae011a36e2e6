//! The `pcrd` binary: configuration checks, exit codes, the README's main command and
//! the signals.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn config_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config")
}

fn pcrd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args(args)
        .output()
        .expect("pcrd runs")
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn scratch(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pcrd-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Mapping files are found relative to the config.
    for mapping in ["gamepad-xbox-analog.toml", "gamepad-seed-six-buttons.toml"] {
        std::fs::copy(config_dir().join(mapping), dir.join(mapping)).unwrap();
    }
    let file = dir.join(name);
    std::fs::write(&file, text).unwrap();
    file
}

fn gripper() -> String {
    std::fs::read_to_string(config_dir().join("gripper-pcr.toml")).unwrap()
}

#[test]
fn check_config_passes_on_every_shipped_config() {
    for name in ["gripper-pcr.toml", "prototype-406.toml", "sensing-145.toml"] {
        let out = pcrd(&["--config", path(&config_dir().join(name)), "--check-config"]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let demo = format!("script:{}", path(&config_dir().join("demo-session.toml")));
    let gripper = config_dir().join("gripper-pcr.toml");
    let out = pcrd(&[
        "--config",
        path(&gripper),
        "--input",
        &demo,
        "--check-config",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Exit code 2 and a message naming `file:line` and the key.
fn assert_config_error(args: &[&str], file: &Path, line: usize, key: &str) {
    let out = pcrd(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    let place = format!("{}:{line}:", file.display());
    assert!(stderr.contains(&place), "expected {place} in: {stderr}");
    assert!(
        stderr.contains(&format!("key `{key}`")),
        "expected key {key} in: {stderr}"
    );
}

#[test]
fn bad_configs_exit_2_naming_file_line_and_key() {
    let text = gripper().replace("strain_limit = 0.025", "strain_limit = 0.1");
    let file = scratch("strain.toml", &text);
    let line = text[..text.find("strain_limit = 0.1").unwrap()]
        .lines()
        .count()
        + 1;
    assert_config_error(
        &["--config", path(&file), "--check-config"],
        &file,
        line,
        "teleop.gate.strain_limit",
    );
    assert_config_error(
        &["--config", path(&file)],
        &file,
        line,
        "teleop.gate.strain_limit",
    );

    let text = gripper().replace("baud = 115200", "baud = 115200\nparity = \"none\"");
    let file = scratch("link.toml", &text);
    let line = text[..text.find("parity").unwrap()].lines().count() + 1;
    assert_config_error(
        &["--config", path(&file), "--check-config"],
        &file,
        line,
        "link.parity",
    );

    let script = scratch(
        "script.toml",
        "end_s = 1.0\n[[step]]\nat_s = 0.0\ndeadmen = true\n",
    );
    let input = format!("script:{}", path(&script));
    let gripper = config_dir().join("gripper-pcr.toml");
    assert_config_error(
        &[
            "--config",
            path(&gripper),
            "--input",
            &input,
            "--check-config",
        ],
        &script,
        4,
        "step[0].deadmen",
    );
}

/// Issue 9: each configuration that used to pass `--check-config` while switching a
/// safety check off (or past its bound) now exits 2 naming file, line and key. The
/// `nth` occurrence of the text is edited (the leg's `[board.leg]` comes first).
#[test]
fn dangerous_configs_exit_2_naming_file_line_and_key() {
    let dangerous = [
        (
            "telemetry_timeout_ms = 120",
            "telemetry_timeout_ms = 3600000",
            1,
            "teleop.telemetry_timeout_ms",
        ),
        (
            "tracking_error_ms = 80",
            "tracking_error_ms = 4000000000",
            1,
            "teleop.tracking_error_ms",
        ),
        (
            "leg_speed_mm_s = 5.0",
            "leg_speed_mm_s = 1e9",
            1,
            "teleop.actuators.leg_speed_mm_s",
        ),
        (
            "watchdog_ms = 200",
            "watchdog_ms = 10000",
            1,
            "board.watchdog_ms",
        ),
        (
            "tracking_time_ms = 1500",
            "tracking_time_ms = 0",
            1,
            "board.leg.tracking_time_ms",
        ),
        (
            "tracking_time_ms = 1500",
            "tracking_time_ms = 0",
            2,
            "board.cable.tracking_time_ms",
        ),
        (
            "stall_time_ms = 500",
            "stall_time_ms = 0",
            1,
            "board.leg.stall_time_ms",
        ),
        (
            "stall_time_ms = 500",
            "stall_time_ms = 0",
            2,
            "board.cable.stall_time_ms",
        ),
    ];
    for (k, (from, to, nth, key)) in dangerous.into_iter().enumerate() {
        let shipped = gripper();
        let (offset, _) = shipped.match_indices(from).nth(nth - 1).unwrap();
        let text = format!(
            "{}{to}{}",
            &shipped[..offset],
            &shipped[offset + from.len()..]
        );
        let line = text[..offset].lines().count() + 1;
        let file = scratch(&format!("dangerous-{k}.toml"), &text);
        assert_config_error(
            &["--config", path(&file), "--check-config"],
            &file,
            line,
            key,
        );
    }
}

#[test]
fn a_script_session_needs_no_gamepad_mapping_file_a_gamepad_session_does() {
    // The shipped session next to no mapping file: only the gamepad input needs it.
    let dir = std::env::temp_dir().join(format!("pcrd-cli-nopad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("gripper-pcr.toml");
    std::fs::write(&config, gripper()).unwrap();
    let demo = format!("script:{}", path(&config_dir().join("demo-session.toml")));
    let script = pcrd(&[
        "--config",
        path(&config),
        "--input",
        &demo,
        "--check-config",
    ]);
    assert_eq!(
        script.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&script.stderr)
    );
    let gamepad = pcrd(&[
        "--config",
        path(&config),
        "--input",
        "gamepad",
        "--check-config",
    ]);
    assert_eq!(gamepad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&gamepad.stderr);
    let missing = dir.join("gamepad-xbox-analog.toml");
    assert!(stderr.contains(path(&missing)), "{stderr}");
}

#[test]
fn a_bad_command_line_exits_2() {
    let gripper = config_dir().join("gripper-pcr.toml");
    let out = pcrd(&["--config", path(&gripper), "--input", "joystick"]);
    assert_eq!(out.status.code(), Some(2));
    let out = pcrd(&[
        "--config",
        path(&gripper),
        "--tick-hz",
        "0",
        "--check-config",
    ]);
    assert_eq!(out.status.code(), Some(2));
    // A huge rate is echoed readably, where the file's key is named.
    let out = pcrd(&[
        "--config",
        path(&gripper),
        "--tick-hz",
        "1e300",
        "--check-config",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("with --tick-hz 1.000e300:") && stderr.contains("1.000e300 is not a rate"),
        "{stderr}"
    );
}

#[test]
fn sigterm_stops_the_session_finishes_the_record_and_exits_0() {
    let gripper = config_dir().join("gripper-pcr.toml");
    let demo = format!("script:{}", path(&config_dir().join("demo-session.toml")));
    let record = scratch("sigterm.mcap", "");
    let child = Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args(["--config", path(&gripper), "--emulate", "--input", &demo])
        .args(["--record", path(&record)])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(3));
    let (code, stderr) = terminate(child);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(stderr.contains("SIGTERM"), "{stderr}");
    // The closing log lines carry the link's and the input's counters.
    let closing = |line: &str, fields: &[&str]| {
        stderr
            .lines()
            .any(|l| l.contains(line) && fields.iter().all(|f| l.contains(f)))
    };
    assert!(
        closing("link counters", &["telemetry", "crc_drops", "losses"]),
        "{stderr}"
    );
    assert!(
        closing("input counters", &["events", "rejected"]),
        "{stderr}"
    );
    assert_complete_recording(&record);
}

/// The recording is a finished MCAP file with every channel and no tick missing.
fn assert_complete_recording(file: &Path) -> pcr_record::RecordingSummary {
    let summary = pcr_record::summarize(file).expect("the recording reads");
    assert!(summary.complete, "{summary}");
    for topic in [
        "/pcr/state",
        "/pcr/target",
        "/pcr/ik",
        "/pcr/gate",
        "/pcr/setpoints",
        "/pcr/telemetry",
        "/pcr/command",
        "/pcr/link",
        "/pcr/input_stats",
        "/tf",
        "/scene",
    ] {
        let channel = summary
            .channel(topic)
            .unwrap_or_else(|| panic!("{topic}: {summary}"));
        assert!(channel.message_count > 0, "{topic}: {summary}");
    }
    let ticks = summary.ticks.clone().expect("ticks on /pcr/state");
    assert!(ticks.missing.is_empty(), "{summary}");
    summary
}

/// Runs an unattended session of `input` on the emulated board into `record`.
fn run_recorded(input: &str, record: &Path) {
    let gripper = config_dir().join("gripper-pcr.toml");
    let out = pcrd(&[
        "--config",
        path(&gripper),
        "--emulate",
        "--input",
        input,
        "--record",
        path(record),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("ScriptFinished"), "{stderr}");
    assert!(!stderr.contains("fault latched"), "{stderr}");
}

/// The README's main command, then the replay of its recording (one test: the demo
/// takes 30 s of wall time, and the replay needs its recording).
#[test]
fn the_readme_main_command_records_the_demo_and_its_replay_sends_the_same_setpoints() {
    let demo = format!("script:{}", path(&config_dir().join("demo-session.toml")));
    let record = scratch("demo.mcap", "");
    run_recorded(&demo, &record);
    let summary = assert_complete_recording(&record);
    let ticks = summary.ticks.unwrap();
    // 30 s at 25 Hz, and the handshake before the script starts.
    assert!(ticks.last - ticks.first >= 740, "{ticks:?}");
    assert_scene_draws_the_solved_rods(&record);
    assert_every_script_step_is_recorded_as_it_takes_effect(&record);

    let replayed = scratch("demo-replayed.mcap", "");
    run_recorded(&format!("replay:{}", path(&record)), &replayed);
    assert_complete_recording(&replayed);
    assert_same_setpoints_from_the_start(&record, &replayed);
}

/// The demo's steps on `/pcr/input`, one event each, on the tick it took effect (the
/// first at or after its time: the script runs on the clock).
fn assert_every_script_step_is_recorded_as_it_takes_effect(file: &Path) {
    use pcr_record::messages::{InputEvent, InputMsg};
    let timeline = pcr_config::load_timeline(config_dir().join("demo-session.toml")).unwrap();
    let inputs = read::<InputMsg>(file);
    assert_eq!(inputs.len(), timeline.steps.len());
    let first_tick = inputs[0].stamp.tick;
    let tick_time: std::collections::BTreeMap<u64, u64> =
        read::<pcr_record::messages::StateMsg>(file)
            .iter()
            .map(|s| (s.stamp.tick, s.stamp.t_ns))
            .collect();
    for (message, step) in inputs.iter().zip(&timeline.steps) {
        let InputEvent::ScriptStep {
            at_s,
            deadman,
            linear_m_s,
            angular_rad_s,
            jaw_rad,
            clear_fault,
            go_home,
            zero_forces,
            tip_wrench_n,
            ..
        } = &message.event
        else {
            panic!("not a script step: {message:?}");
        };
        assert_eq!(
            (*at_s, *deadman, *clear_fault, *go_home, *zero_forces),
            (
                step.at_s,
                step.deadman,
                step.clear_fault,
                step.go_home,
                step.zero_forces
            )
        );
        assert_eq!(*tip_wrench_n, step.tip_wrench_n);
        assert_eq!(*linear_m_s, step.linear_mm_s.map(|v| v * 1e-3));
        assert_eq!(*angular_rad_s, step.angular_deg_s.map(f64::to_radians));
        assert_eq!(*jaw_rad, step.jaw_deg.map(|j| j.map(f64::to_radians)));
        // On the first tick at or after its time from the start.
        let at_ns = (step.at_s * 1e9).round() as u64;
        let since_start = |tick: u64| tick_time[&tick] - tick_time[&first_tick];
        assert!(since_start(message.stamp.tick) >= at_ns, "{message:?}");
        if message.stamp.tick > first_tick {
            assert!(since_start(message.stamp.tick - 1) < at_ns, "{message:?}");
        }
    }
}

/// The tick a session's timeline starts on: the one after the first that ended idle.
fn start_tick(file: &Path) -> u64 {
    use pcr_record::messages::{StateKind, StateMsg};
    let states = read::<StateMsg>(file);
    let idle = states.iter().find(|s| s.state == StateKind::Idle).unwrap();
    idle.stamp.tick + 1
}

/// The replay commands what the original did, tick for tick from the start (the board
/// up and the robot read): the replay delivers each event on the tick (counted from the
/// start) it was recorded on, and the core, the solver and the gate are deterministic.
/// Each session starts from the position it measured, which differs between the two
/// by the pots' noise, so every leg, cable and jaw setpoint agrees with the original's
/// to within that difference at the start plus 30 um / 2 mrad (the same steps from two
/// starts a few um apart, cut by the gate where it bisects at a limit).
fn assert_same_setpoints_from_the_start(original: &Path, replayed: &Path) {
    use pcr_record::messages::{InputMsg, SetpointsMsg};
    let from_start = |file: &Path| -> Vec<([f64; 6], [f64; 4], [f64; 2])> {
        let start = start_tick(file);
        read::<SetpointsMsg>(file)
            .into_iter()
            .filter(|s| s.stamp.tick >= start)
            .map(|s| (s.legs_m, s.cables_m, s.jaw_rad))
            .collect()
    };
    let (a, b) = (from_start(original), from_start(replayed));
    assert_eq!(
        read::<InputMsg>(original).len(),
        read::<InputMsg>(replayed).len(),
        "the replay's own recording holds the replayed input"
    );
    assert_eq!(a.len(), b.len());
    let moved = a.iter().any(|s| s.0.iter().any(|q| q.abs() > 0.2e-3));
    assert!(moved, "the session moved the legs");
    let largest = |x: &[f64], y: &[f64]| {
        x.iter()
            .zip(y)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max)
    };
    let (a0, b0) = (&a[0], &b[0]);
    let start = [
        largest(&a0.0, &b0.0),
        largest(&a0.1, &b0.1),
        largest(&a0.2, &b0.2),
    ];
    assert!(start[0] < 50e-6, "the two starts differ by {start:?}");
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        let apart = [
            largest(&x.0, &y.0),
            largest(&x.1, &y.1),
            largest(&x.2, &y.2),
        ];
        let allowed = [start[0] + 30e-6, start[1] + 30e-6, start[2] + 2e-3];
        assert!(
            apart.iter().zip(&allowed).all(|(d, a)| d <= a),
            "setpoint {k} from the start: {apart:?} apart, {allowed:?} allowed"
        );
    }
}

/// Streams `seconds` of stylus samples at 50 Hz to pcrd's pose port: clutch up for
/// the first second, then held while the stylus moves +x at 10 mm/s; then hangs up.
fn stylus(addr: std::net::SocketAddr, seconds: f64) -> std::thread::JoinHandle<()> {
    use std::io::Write;
    std::thread::spawn(move || {
        let started = Instant::now();
        let mut stream = loop {
            match std::net::TcpStream::connect(addr) {
                Ok(stream) => break stream,
                Err(_) if started.elapsed() < Duration::from_secs(20) => {
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(e) => panic!("pcrd's pose port: {e}"),
            }
        };
        for k in 0..(seconds * 50.0) as u32 {
            let t_s = 0.02 * f64::from(k);
            let clutch = t_s >= 1.0;
            let x = if clutch { 10e-3 * (t_s - 1.0) } else { 0.0 };
            let line = format!(
                "{{\"t_s\":{t_s},\"position_m\":[{x},0.0,0.0],\"orientation_xyzw\":[0.0,0.0,0.0,1.0],\"clutch\":{clutch}}}\n"
            );
            if stream.write_all(line.as_bytes()).is_err() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    })
}

/// SIGTERM to `child`; its exit status and stderr.
fn terminate(mut child: std::process::Child) -> (Option<i32>, String) {
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let deadline = Instant::now() + Duration::from_secs(5);
    while child.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "pcrd did not stop on SIGTERM");
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_recorded_pose_stream_session_replays_into_the_same_setpoints() {
    use pcr_record::messages::{InputEvent, InputMsg};
    let gripper = config_dir().join("gripper-pcr.toml");
    let addr = {
        let probe = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        probe.local_addr().unwrap()
    };
    let record = scratch("pose.mcap", "");
    let child = Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args(["--config", path(&gripper), "--emulate"])
        .args([
            "--input",
            &format!("pose:{addr}"),
            "--record",
            path(&record),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    stylus(addr, 3.0).join().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let (code, stderr) = terminate(child);
    assert_eq!(code, Some(0), "{stderr}");
    assert_complete_recording(&record);
    let inputs = read::<InputMsg>(&record);
    assert!(inputs.len() >= 140, "{} input events", inputs.len());
    assert!(matches!(
        inputs.last().unwrap().event,
        InputEvent::SourceLost
    ));

    let replayed = scratch("pose-replayed.mcap", "");
    run_recorded(&format!("replay:{}", path(&record)), &replayed);
    assert_same_setpoints_from_the_start(&record, &replayed);
}

/// Files that never end, as the configuration, the script or the replay, exit 2 naming
/// the file instead of being read for ever.
#[test]
fn an_endless_file_given_as_any_input_exits_2() {
    let gripper = config_dir().join("gripper-pcr.toml");
    for args in [
        vec!["--config", "/dev/zero", "--check-config"],
        vec![
            "--config",
            path(&gripper),
            "--input",
            "script:/dev/zero",
            "--check-config",
        ],
        vec![
            "--config",
            path(&gripper),
            "--input",
            "replay:/dev/zero",
            "--check-config",
        ],
    ] {
        let out = pcrd(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains("/dev/zero"), "{stderr}");
    }
}

#[test]
fn replaying_what_is_not_a_pcrd_recording_exits_2() {
    let gripper = config_dir().join("gripper-pcr.toml");
    let not_mcap = scratch("not.mcap", "end_s = 1.0\n");
    // The MCAP magic, then no record.
    let damaged = scratch("damaged.mcap", "");
    std::fs::write(&damaged, b"\x89MCAP0\r\n and nothing else").unwrap();
    for (file, says) in [
        (&not_mcap, "not an MCAP file"),
        (&damaged, "no `/pcr/input` channel"),
    ] {
        let input = format!("replay:{}", path(file));
        for check in [true, false] {
            let mut args = vec!["--config", path(&gripper), "--emulate", "--input", &input];
            if check {
                args.push("--check-config");
            }
            let out = pcrd(&args);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{stderr}");
            assert!(
                stderr.contains(path(file)) && stderr.contains(says),
                "{stderr}"
            );
        }
    }
}

fn read<M: pcr_record::Message + serde::de::DeserializeOwned>(file: &Path) -> Vec<M> {
    pcr_record::read_messages(file).unwrap()
}

/// Every tick's `/scene` draws the six rods of the pose on `/pcr/target`: one line
/// strip per rod with a point per integration node, from the rod's base hole (moved
/// by its q where the model moves it) to its attachment point on the platform, in
/// the strain colour of the accepted solve.
fn assert_scene_draws_the_solved_rods(file: &Path) {
    use pcr_record::messages::{GateDecision, GateMsg, IkMsg, SetpointsMsg, TargetMsg};
    use pcr_record::wellknown::SceneUpdate;
    use std::collections::BTreeMap;

    let config = pcr_config::load(config_dir().join("gripper-pcr.toml")).unwrap();
    let robot = pcr_model::Robot::new(config.robot.params).unwrap();
    let nodes = robot.params().integration_steps + 1;
    let by_tick = |t: pcr_record::Stamp| t.tick;
    let targets: BTreeMap<u64, TargetMsg> = read::<TargetMsg>(file)
        .into_iter()
        .map(|m| (m.stamp.t_ns, m))
        .collect();
    let setpoints: BTreeMap<u64, SetpointsMsg> = read::<SetpointsMsg>(file)
        .into_iter()
        .map(|m| (by_tick(m.stamp), m))
        .collect();
    let accepted_strain: BTreeMap<u64, [f64; 6]> = read::<IkMsg>(file)
        .into_iter()
        .filter_map(|m| Some((by_tick(m.stamp), m.accepted?.solution.strain)))
        .collect();
    let commanded: Vec<u64> = read::<GateMsg>(file)
        .into_iter()
        .filter(|m| matches!(m.decision, GateDecision::StepAccepted { .. }))
        .map(|m| by_tick(m.stamp))
        .collect();
    let scenes = read::<SceneUpdate>(file);
    assert_eq!(scenes.len(), targets.len());
    let (mut checked, mut coloured, mut moved_m) = (0, 0, 0.0_f64);
    let mut home_tips = Vec::new();
    for scene in &scenes {
        let rods = scene.entities.iter().find(|e| e.id == "rods").unwrap();
        let target = &targets[&rods.timestamp.ns()];
        let tick = target.stamp.tick;
        assert_eq!(rods.lines.len(), 6, "tick {tick}");
        let [x, y, z, w] = target.pose.orientation_xyzw;
        let rotation =
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        let position = nalgebra::Vector3::from(target.pose.position_m);
        let q_m = setpoints.get(&tick).map_or([0.0; 6], |s| s.legs_m);
        for (i, line) in rods.lines.iter().enumerate() {
            assert_eq!(line.points.len(), nodes, "tick {tick} rod {i}");
            let at = |k: usize| {
                let p = line.points[k];
                nalgebra::Vector3::new(p.x, p.y, p.z)
            };
            let leg = pcr_model::LegState {
                q_m: q_m[i],
                tau_n: 0.0,
                gamma: [0.0; 5],
            };
            let base = robot.rod_start(i, &leg).0.position_m;
            assert!((at(0) - base).norm() < 1e-12, "tick {tick} rod {i} base");
            let attachment = position + rotation * robot.params().legs[i].attachment_m;
            // The solver's position tolerance, 1 um per component.
            let tip_error = (at(nodes - 1) - attachment).norm();
            assert!(
                tip_error < 2e-6,
                "tick {tick} rod {i}: tip {tip_error} m off"
            );
            if home_tips.len() < 6 {
                home_tips.push(at(nodes - 1));
            }
            moved_m = moved_m.max((at(nodes - 1) - home_tips[i]).norm());
        }
        if let (Some(strain), true) = (accepted_strain.get(&tick), commanded.contains(&tick)) {
            for (line, strain) in rods.lines.iter().zip(strain) {
                assert_eq!(line.color, pcr_record::scene::strain_color(*strain, 0.025));
            }
            coloured += 1;
        }
        checked += 1;
    }
    assert!(
        checked > 700 && coloured > 300,
        "{checked} scenes, {coloured} coloured"
    );
    // The drawing followed the platform.
    assert!(moved_m > 3e-3, "the rods' tips moved {moved_m} m");
}

/// `--tick-hz` goes through every check the file's rate does, cross-section ones
/// included: 100 Hz needs more uplink than 100000 baud carries, though 25 Hz does not
/// (the override skipped the cross checks before).
#[test]
fn a_tick_rate_the_link_cannot_carry_is_refused_from_the_command_line_too() {
    let slow = scratch(
        "slow-link.toml",
        &gripper().replace("baud = 115200", "baud = 100000"),
    );
    let at_25 = pcrd(&["--config", path(&slow), "--check-config"]);
    assert_eq!(at_25.status.code(), Some(0), "{at_25:?}");
    let at_100 = pcrd(&[
        "--config",
        path(&slow),
        "--tick-hz",
        "100",
        "--check-config",
    ]);
    let stderr = String::from_utf8_lossy(&at_100.stderr);
    assert_eq!(at_100.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--tick-hz 100") && stderr.contains("link.baud"),
        "{stderr}"
    );
    assert!(stderr.contains(path(&slow)), "{stderr}");
}
