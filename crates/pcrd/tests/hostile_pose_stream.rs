//! The `pcrd` binary's pose-stream port tried as a hostile client would: a line that
//! never ends, binary bytes, NaN, a stretched quaternion, garbage, and a reconnect with
//! the clutch already held. The daemon stays small and on time, refuses and records
//! each bad line, keeps the connection, and moves only after a fresh clutch press.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::io::Write;
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use pcr_record::messages::{
    InputEvent, InputMsg, InputStatsMsg, LinkStatsMsg, StateKind, StateMsg,
};

fn config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml")
}

fn free_port() -> SocketAddr {
    let probe = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    probe.local_addr().unwrap()
}

fn connect(addr: SocketAddr) -> TcpStream {
    let started = Instant::now();
    loop {
        match TcpStream::connect(addr) {
            Ok(stream) => return stream,
            Err(_) if started.elapsed() < Duration::from_secs(30) => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => panic!("pcrd's pose port: {e}"),
        }
    }
}

/// Resident set size of `pid`, bytes.
fn rss_bytes(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).unwrap();
    let kib: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    kib * 1024
}

fn sample(t_s: f64, x_m: f64, clutch: bool) -> String {
    format!(
        "{{\"t_s\":{t_s},\"position_m\":[{x_m},0.0,0.0],\"orientation_xyzw\":[0.0,0.0,0.0,1.0],\"clutch\":{clutch}}}\n"
    )
}

/// Streams samples at 50 Hz for `seconds` from device time `t0_s`: the clutch as
/// `clutch(t)` and the stylus moving +x at 10 mm/s while it is held.
fn stream(link: &mut TcpStream, t0_s: f64, seconds: f64, clutch: impl Fn(f64) -> bool) {
    let mut x = 0.0;
    for k in 0..(seconds * 50.0) as u32 {
        let t = 0.02 * f64::from(k);
        let held = clutch(t);
        if held {
            x += 10e-3 * 0.02;
        }
        link.write_all(sample(t0_s + t, x, held).as_bytes())
            .unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn terminate(mut child: Child) -> Option<i32> {
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let deadline = Instant::now() + Duration::from_secs(10);
    while child.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "pcrd did not stop on SIGTERM");
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait().unwrap().code()
}

#[test]
fn hostile_pose_stream_lines_are_refused_recorded_and_cost_no_memory_and_a_held_clutch_needs_a_fresh_press(
) {
    let dir = std::env::temp_dir().join(format!("pcrd-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let record = dir.join("hostile.mcap");
    let addr = free_port();
    let child = Command::new(env!("CARGO_BIN_EXE_pcrd"))
        .args(["--config", config().to_str().unwrap(), "--emulate"])
        .args(["--input", &format!("pose:{addr}")])
        .args(["--record", record.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut link = connect(addr);
    // Let the board come up and the daemon settle before measuring.
    stream(&mut link, 0.0, 3.0, |_| false);
    let rss_before = rss_bytes(child.id());
    // 64 MiB without a newline: today's main buffered all of it.
    let chunk = vec![b'7'; 1 << 20];
    for _ in 0..64 {
        link.write_all(&chunk).unwrap();
    }
    let rss_after = rss_bytes(child.id());
    link.write_all(b"\n\xff\xfe not text\n").unwrap();
    link.write_all(
        sample(3.5, 0.0, false)
            .replace("0.0,0.0,0.0,1.0", "0.0,0.0,0.0,3.0")
            .as_bytes(),
    )
    .unwrap();
    link.write_all(b"{\"t_s\": NaN}\ngarbage\n").unwrap();
    // The same connection still drives: clutch released, then held for 1 s.
    stream(&mut link, 4.0, 2.0, |t| t >= 0.5);
    drop(link);
    std::thread::sleep(Duration::from_millis(300));
    // A new client connects with the clutch already held and keeps it held.
    let mut again = connect(addr);
    stream(&mut again, 10.0, 1.5, |_| true);
    drop(again);
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(terminate(child), Some(0));
    assert!(
        rss_after < rss_before + (16 << 20),
        "64 MiB line grew pcrd from {rss_before} to {rss_after} bytes"
    );

    let inputs: Vec<InputMsg> = pcr_record::read_messages(&record).unwrap();
    let reasons: Vec<String> = inputs
        .iter()
        .filter_map(|m| match &m.event {
            InputEvent::Rejected { reason, .. } => Some(reason.clone()),
            _ => None,
        })
        .collect();
    let says = |what: &str| reasons.iter().any(|r| r.contains(what));
    assert!(says("longer than"), "{reasons:?}");
    assert!(says("not UTF-8"), "{reasons:?}");
    assert!(says("norm"), "{reasons:?}");
    assert!(reasons.len() >= 5, "{reasons:?}");

    // The counters channels, once a second: the last input counters count every refusal
    // on /pcr/input; the link's show a clean line.
    let input_stats: Vec<InputStatsMsg> = pcr_record::read_messages(&record).unwrap();
    let last = input_stats.last().unwrap();
    assert_eq!(last.rejected, reasons.len() as u64, "{last:?}");
    assert!(last.events > 100 && last.losses >= 1, "{last:?}");
    assert!(
        input_stats.len() >= 8,
        "{} input stats in ~10 s",
        input_stats.len()
    );
    let link_stats: Vec<LinkStatsMsg> = pcr_record::read_messages(&record).unwrap();
    let link = link_stats.last().unwrap();
    assert!(
        link.telemetry > 0 && link.frames_received >= link.telemetry,
        "{link:?}"
    );
    assert!(link.setpoints_sent > 0 && link.handshakes == 1, "{link:?}");
    assert_eq!(link.decode_drops, Default::default(), "{link:?}");

    let states: Vec<StateMsg> = pcr_record::read_messages(&record).unwrap();
    assert!(
        states.iter().all(|s| s.state != StateKind::Fault),
        "no fault from bad input"
    );
    // Engaged while the first client held its clutch; the last engaged tick lies
    // before the second client's session (which never released its clutch).
    let first_lost = inputs
        .iter()
        .filter(|m| matches!(m.event, InputEvent::SourceLost))
        .map(|m| m.stamp.tick)
        .next()
        .unwrap();
    let engaged: Vec<u64> = states
        .iter()
        .filter(|s| s.state == StateKind::Engaged)
        .map(|s| s.stamp.tick)
        .collect();
    assert!(!engaged.is_empty(), "the first client engaged");
    assert!(
        engaged.iter().all(|&t| t < first_lost),
        "engaged after a reconnect with the clutch held: ticks {engaged:?}, lost at {first_lost}"
    );
}

/// The shipped stylus mapping can clear a fault (today a fault ended a pose-stream
/// session): button 0 with the clutch released; never with it held.
#[test]
fn the_shipped_pose_stream_mapping_clears_a_fault_with_the_clutch_released() {
    use pcr_teleop::input::pose_stream::PoseStream;
    let (_, session) = pcr_config::load_session(config()).unwrap();
    let mut stylus = PoseStream::new(session.input.pose_stream.clone());
    let line = |t_s: f64, clutch: bool| {
        sample(t_s, 0.0, clutch).replace("\"clutch\"", "\"buttons\":[true],\"clutch\"")
    };
    let now = Duration::from_secs(1);
    stylus.handle_line(now, &line(1.0, false)).unwrap();
    assert!(stylus.command(now).clear_fault);
    stylus.handle_line(now, &line(1.1, true)).unwrap();
    let clutched = stylus.command(now);
    assert!(!clutched.clear_fault && clutched.enabled);
}
