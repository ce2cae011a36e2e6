//! spacenavd's Unix socket, read blocking on a thread: its bytes cut into packets and
//! decoded by pcr-teleop's [`SpnavFramer`], the loss of the connection said, and the
//! socket reconnected every [`RETRY`] until the caller stops.
//!
//! The daemon reads the same socket as a tokio task; the bring-up jog, which runs no async
//! runtime, reads it here. Where the socket is, is decided once for both
//! ([`socket_path`]).

use std::io::{ErrorKind, Read};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use pcr_teleop::input::spacemouse::{SpnavEvent, SpnavFramer};

/// spacenavd's socket when neither `$SPNAV_SOCKET` nor the session names one.
pub const DEFAULT_SOCKET: &str = "/var/run/spnav.sock";

/// How long to wait before reconnecting to spacenavd after the connection went away.
pub const RETRY: Duration = Duration::from_secs(1);

/// How often a blocked read looks at the stop flag.
pub const POLL: Duration = Duration::from_millis(50);

/// The spacenavd socket: `$SPNAV_SOCKET`, else the configured one (the session's
/// `[input] spacenav_socket`), else [`DEFAULT_SOCKET`].
pub fn socket_path(configured: Option<PathBuf>) -> PathBuf {
    std::env::var_os("SPNAV_SOCKET")
        .map(PathBuf::from)
        .or(configured)
        .unwrap_or_else(|| PathBuf::from(DEFAULT_SOCKET))
}

/// What reading the socket gave, in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SpnavRead {
    /// A decoded event.
    Event(SpnavEvent),
    /// A packet that is no spacenavd event, or a packet cut off by the end of the
    /// connection, in words: dropped.
    Rejected(String),
    /// The connection went away (closed, or a read failed), in words: every button the
    /// device held is up now.
    Lost(String),
    /// The socket was connected again after a loss.
    Reconnected,
}

/// Reads `stream` until it ends, a read fails or `stop` is set, handing each packet's
/// event to `send`; a loss ends with [`SpnavRead::Lost`] (after a [`SpnavRead::Rejected`]
/// for a packet it cut off), a stop with nothing. A stream whose reads time out
/// (`WouldBlock`, `TimedOut`) is waited on, looking at `stop` after each timeout.
pub fn read_stream(stream: &mut impl Read, stop: &AtomicBool, send: &mut impl FnMut(SpnavRead)) {
    let mut framer = SpnavFramer::default();
    let mut buffer = [0u8; 512];
    let why = loop {
        if stop.load(Ordering::Relaxed) {
            return;
        }
        match stream.read(&mut buffer) {
            Ok(0) => break "spacenavd closed the connection".to_owned(),
            Ok(n) => {
                for event in framer.push(&buffer[..n]) {
                    send(match event {
                        Ok(event) => SpnavRead::Event(event),
                        Err(e) => SpnavRead::Rejected(format!("spacenavd: {e}")),
                    });
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) => {}
            Err(e) => break format!("reading spacenavd's socket failed: {e}"),
        }
    };
    if framer.pending_len() > 0 {
        send(SpnavRead::Rejected(format!(
            "spacenavd: the connection ended {} bytes into a packet",
            framer.pending_len()
        )));
    }
    send(SpnavRead::Lost(why));
}

/// Follows spacenavd on `socket` from the connection `first` (made by the caller, so that
/// an absent daemon is the caller's error to report) until `stop` is set: reads it with
/// [`read_stream`], and after a loss reconnects every [`RETRY`].
pub fn follow(
    socket: &Path,
    first: UnixStream,
    stop: &AtomicBool,
    mut send: impl FnMut(SpnavRead),
) {
    let mut stream = Some(first);
    while !stop.load(Ordering::Relaxed) {
        match stream.take() {
            Some(mut connected) => {
                // Without a timeout the read blocks until spacenavd speaks: the stop is
                // then seen at its next packet (or when the process ends).
                let _ = connected.set_read_timeout(Some(POLL));
                read_stream(&mut connected, stop, &mut send);
            }
            None => {
                wait_unless_stopped(RETRY, stop);
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                if let Ok(again) = UnixStream::connect(socket) {
                    send(SpnavRead::Reconnected);
                    stream = Some(again);
                }
            }
        }
    }
}

/// Sleeps `length` in [`POLL`] slices, returning early once `stop` is set.
fn wait_unless_stopped(length: Duration, stop: &AtomicBool) {
    let end = Instant::now() + length;
    while !stop.load(Ordering::Relaxed) {
        let left = end.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return;
        }
        std::thread::sleep(left.min(POLL));
    }
}

#[cfg(test)]
mod tests {
    use std::io::Write;
    use std::os::unix::net::UnixListener;
    use std::sync::mpsc;
    use std::sync::Arc;

    use pcr_teleop::input::spacemouse::{encode_packet as packet, PACKET_LEN};

    use super::*;

    fn press(button: i32, pressed: bool) -> [u8; PACKET_LEN] {
        packet([if pressed { 1 } else { 2 }, button, 0, 0, 0, 0, 0, 0])
    }

    fn read_all(bytes: &[u8]) -> Vec<SpnavRead> {
        let mut read = Vec::new();
        read_stream(&mut &bytes[..], &AtomicBool::new(false), &mut |r| {
            read.push(r)
        });
        read
    }

    #[test]
    fn a_stream_is_decoded_to_its_end_and_its_end_is_a_loss() {
        let mut bytes = press(0, true).to_vec();
        bytes.extend_from_slice(&packet([7, 0, 0, 0, 0, 0, 0, 0]));
        bytes.extend_from_slice(&packet([0, 1, 2, 3, 4, 5, 6, 16]));
        let read = read_all(&bytes);
        assert_eq!(
            read,
            vec![
                SpnavRead::Event(SpnavEvent::Button {
                    button: 0,
                    pressed: true
                }),
                SpnavRead::Rejected("spacenavd: unknown spacenavd event type 7".into()),
                SpnavRead::Event(SpnavEvent::Motion {
                    translation: [1, 2, 3],
                    rotation: [4, 5, 6],
                    period_ms: 16
                }),
                SpnavRead::Lost("spacenavd closed the connection".into()),
            ]
        );
    }

    #[test]
    fn a_packet_cut_off_by_the_end_is_rejected_before_the_loss() {
        let mut bytes = press(0, true).to_vec();
        bytes.extend_from_slice(&press(0, false)[..11]);
        let read = read_all(&bytes);
        assert_eq!(read.len(), 3, "{read:?}");
        assert_eq!(
            read[1],
            SpnavRead::Rejected("spacenavd: the connection ended 11 bytes into a packet".into())
        );
        assert!(matches!(read[2], SpnavRead::Lost(_)));
    }

    #[test]
    fn the_socket_is_followed_across_a_reconnection_until_the_stop() {
        let dir = std::env::temp_dir().join(format!("pcr-devices-spnav-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("spnav.sock");
        let _ = std::fs::remove_file(&path);
        let listener = UnixListener::bind(&path).unwrap();
        let server = std::thread::spawn(move || {
            for button in [3, 4] {
                let (mut client, _) = listener.accept().unwrap();
                client.write_all(&press(button, true)).unwrap();
                // Closed on drop: the next loop accepts the reconnection.
            }
        });
        let first = UnixStream::connect(&path).unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let (sender, heard) = mpsc::channel();
        let follower = {
            let stop = stop.clone();
            std::thread::spawn(move || follow(&path, first, &stop, |r| sender.send(r).unwrap()))
        };
        let mut read = Vec::new();
        while read.len() < 5 {
            read.push(heard.recv_timeout(Duration::from_secs(5)).unwrap());
        }
        stop.store(true, Ordering::Relaxed);
        follower.join().unwrap();
        server.join().unwrap();
        let button = |button| {
            SpnavRead::Event(SpnavEvent::Button {
                button,
                pressed: true,
            })
        };
        assert_eq!(read[0], button(3));
        assert!(matches!(read[1], SpnavRead::Lost(_)), "{read:?}");
        assert_eq!(read[2], SpnavRead::Reconnected);
        assert_eq!(read[3], button(4));
        assert!(matches!(read[4], SpnavRead::Lost(_)), "{read:?}");
    }
}
