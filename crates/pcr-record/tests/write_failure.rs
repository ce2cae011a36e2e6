//! When the file cannot be written (a full disk), the recorder says so at once, naming
//! the file and the cause, stops writing the file and keeps serving the live view:
//! the live view does not depend on the file. The full disk is a file-size limit
//! (RLIMIT_FSIZE with SIGXFSZ ignored: writes past it fail with EFBIG) on a child
//! process running this test's body with its output on pipes, which the limit does not
//! touch (the test's own stdout may be a file, a CI log).

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests

mod common;

use std::time::{Duration, Instant};

use common::live::{advertised, connect, next_data, subscribe, DEADLINE};
use nix::sys::resource::{setrlimit, Resource};
use nix::sys::signal::{signal, SigHandler, Signal};
use pcr_record::messages::{InputEvent, InputMsg};
use pcr_record::{LiveViewConfig, Recorder, RecorderConfig, Stamp};

/// A message that compresses badly (an excerpt of pseudo-random text), so the file
/// grows.
fn noisy(tick: u64) -> InputMsg {
    let mut x = tick.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let excerpt = (0..100)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            char::from(b'!' + (x % 90) as u8)
        })
        .collect();
    InputMsg {
        stamp: Stamp { tick, t_ns: tick },
        source: "test".into(),
        event: InputEvent::Rejected {
            reason: "noise".into(),
            excerpt,
        },
    }
}

/// Set in the child that runs [`file_fails_and_the_live_view_goes_on`].
const CHILD: &str = "PCR_RECORD_WRITE_FAILURE_CHILD";

#[test]
fn a_file_that_fails_is_reported_and_the_live_view_goes_on() {
    if std::env::var_os(CHILD).is_some() {
        return file_fails_and_the_live_view_goes_on();
    }
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "a_file_that_fails_is_reported_and_the_live_view_goes_on",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD, "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("1 passed"));
}

fn file_fails_and_the_live_view_goes_on() {
    let start = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.mcap");
    let rec = Recorder::start(RecorderConfig {
        path: Some(path.clone()),
        live_view: Some(LiveViewConfig { port: 0 }),
        flush_interval: Duration::from_millis(20),
        ..RecorderConfig::default()
    })
    .unwrap();
    let header = std::fs::metadata(&path).unwrap().len();
    // SAFETY: ignoring a signal installs no handler code.
    unsafe { signal(Signal::SIGXFSZ, SigHandler::SigIgn) }.unwrap();
    let limit = header + 16 * 1024;
    setrlimit(Resource::RLIMIT_FSIZE, limit, limit).unwrap();
    let mut socket = connect(rec.live_view_port().unwrap());
    let channel = advertised(&mut socket, "/pcr/input", start);
    subscribe(&mut socket, &channel, 1);

    let mut tick = 0;
    let why = loop {
        assert!(start.elapsed() < DEADLINE, "the file never failed");
        assert!(rec.record(&noisy(tick)));
        tick += 1;
        std::thread::sleep(Duration::from_millis(1));
        if let Some(why) = rec.failure() {
            break why;
        }
    };
    assert!(why.contains(path.to_str().unwrap()), "{why}");
    assert!(why.contains("File too large"), "{why}");
    // After the failure: the writer still takes messages (none dropped) and the live
    // view still delivers them.
    let failed_at = tick;
    let seen_after = loop {
        assert!(rec.record(&noisy(tick)));
        tick += 1;
        let (_, log_time, _) = next_data(&mut socket, start);
        if log_time > failed_at + 10 {
            break log_time;
        }
    };
    assert!(seen_after > failed_at);
    let stats = rec.finish().unwrap();
    assert_eq!(stats.dropped, 0);
    assert!(stats.failure.is_some_and(|f| f == why));
    assert!(std::fs::metadata(&path).unwrap().len() <= limit);
}
