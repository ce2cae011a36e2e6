//! The link's threads against the emulated board over a pty.

use super::*;
use pcr_board::Command;

fn wait_for(link: &Link, what: &str, done: impl Fn(&LinkSnapshot) -> bool) -> LinkSnapshot {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let snapshot = link.snapshot();
        if done(&snapshot) {
            return snapshot;
        }
        assert!(Instant::now() < deadline, "{what}: {snapshot:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn hold() -> Setpoints {
    Setpoints {
        seq: 1,
        legs_m: [0.0; 6],
        cables_m: [0.0; CABLES],
        jaw_rad: [0.0; 2],
    }
}

fn shipped() -> pcr_config::Session {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml");
    pcr_config::load_session(path).unwrap().1
}

fn options(session: &pcr_config::Session, port: String) -> LinkOptions {
    let mut link_section = session.link.clone();
    link_section.reset_grace_ms = 0;
    LinkOptions::new(
        port,
        link_section,
        &session.board,
        &session.teleop.actuators,
        &session.teleop.gripper.cable_legs,
        Instant::now(),
    )
}

/// Against the emulated board: a session id per handshake, non-finite setpoints refused
/// and counted, BRAKE written, a board reset caught as a new handshake, BRAKE at stop.
#[test]
fn sessions_refused_setpoints_brake_and_reset_against_the_emulated_board() {
    let session = shipped();
    let emulator =
        pcr_board::emulate::start(&session.teleop.gripper, session.link.baud, None).unwrap();
    let link = Link::start(options(
        &session,
        emulator.link_path().display().to_string(),
    ))
    .unwrap();
    let up = wait_for(&link, "link up", |s| s.status == LinkStatus::Up);
    assert_eq!(up.counters.handshakes, 1);
    assert_eq!(up.counters.hellos_sent, 1);
    assert_ne!(up.session_id, 0);
    let mut nan = hold();
    nan.legs_m[3] = f64::NAN;
    link.send_setpoints(nan);
    let refused = wait_for(&link, "refused", |s| s.counters.setpoints_refused == 1);
    assert_eq!(
        refused.counters.setpoints_sent, 0,
        "nothing written for NaN"
    );
    link.send_setpoints(hold());
    wait_for(&link, "sent", |s| s.counters.setpoints_sent == 1);
    link.brake();
    wait_for(&link, "brake", |s| s.counters.brakes_sent == 1);
    wait_for(&link, "telemetry", |s| s.counters.telemetry > 0);
    emulator.send(Command::Reset);
    let again = wait_for(&link, "new session", |s| {
        s.counters.handshakes == 2 && s.status == LinkStatus::Up
    });
    assert_eq!(again.counters.board_resets, 1);
    assert_ne!(again.session_id, up.session_id);
    let shares = link.shares.clone();
    link.stop();
    let counters = lock(&shares.driver).session.counters();
    assert_eq!(counters.brakes_sent, 2, "BRAKE at stop");
    assert_eq!(counters.losses, 0, "stopping is no loss");
    emulator.stop().unwrap();
}

/// A port that can never be a board is refused at start with the reason, not retried.
#[test]
fn a_port_that_can_never_be_a_board_is_an_error_at_start() {
    let session = shipped();
    for path in ["/dev/null", "/tmp"] {
        let error = Link::start(options(&session, path.into())).unwrap_err();
        assert!(
            error.to_string().contains("never") || error.to_string().contains("not a"),
            "{path}: {error}"
        );
    }
}

/// An absent port is retried, counted, and the link comes up once it appears.
#[test]
fn an_absent_port_is_retried_until_it_appears() {
    let session = shipped();
    let dir = std::env::temp_dir().join(format!("pcrd-link-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("board");
    let _ = std::fs::remove_file(&path);
    let link = Link::start(options(&session, path.display().to_string())).unwrap();
    let failing = wait_for(&link, "open failures", |s| s.open_failures >= 2);
    assert_eq!(failing.fatal, None);
    assert_eq!(failing.status, LinkStatus::Down);
    let emulator =
        pcr_board::emulate::start(&session.teleop.gripper, session.link.baud, None).unwrap();
    std::os::unix::fs::symlink(emulator.link_path(), &path).unwrap();
    wait_for(&link, "up once the port exists", |s| {
        s.status == LinkStatus::Up
    });
    link.stop();
    emulator.stop().unwrap();
    std::fs::remove_file(&path).unwrap();
}
