//! The live view's front door: accepts clients that speak `foxglove.sdk.v1` (current
//! Foxglove app releases) and those that offer only its older name,
//! `foxglove.websocket.v1` (Foxglove Studio releases before the rename, Lichtblick up
//! to at least 1.21, `@foxglove/ws-protocol` clients).
//!
//! The two are one protocol under two names (Foxglove's stated position, and why
//! Lichtblick and Flora support both by listing both names), but the Foxglove SDK's
//! server accepts only the new one. So the live view's public port is this gate: it
//! reads each client's WebSocket upgrade request (bounded in size and time), and for
//! a client offering only the old name it asks the SDK server (on an internal loopback
//! port) for the new one and answers the client in the old one; every byte after the
//! handshake passes unchanged in both directions. Other clients pass untouched.

use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The subprotocol the SDK server speaks.
pub const CURRENT: &str = "foxglove.sdk.v1";
/// Its earlier name, still offered by older clients.
pub const LEGACY: &str = "foxglove.websocket.v1";

/// The longest upgrade request or response head read (a browser's is under 2 KiB).
const MAX_HEAD_BYTES: usize = 16 * 1024;
/// How long a client may take to send its upgrade request.
const HEAD_TIMEOUT: Duration = Duration::from_secs(5);
/// Clients served at once; more are closed at once (each costs two threads).
pub const MAX_CLIENTS: usize = 16;
/// How often the accept loop looks at the stop flag.
const ACCEPT_POLL: Duration = Duration::from_millis(50);
const HEADER: &str = "sec-websocket-protocol";

/// The running gate: its accept thread, stopped when dropped (clients already
/// connected keep their connection until either side closes it).
pub struct Gate {
    port: u16,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Gate {
    /// Listens on `listener` (the public port) and forwards each client to `server`.
    pub fn start(listener: TcpListener, server: SocketAddr) -> std::io::Result<Self> {
        let port = listener.local_addr()?.port();
        listener.set_nonblocking(true)?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("pcr-live-view-gate".into())
            .spawn(move || accept_loop(&listener, server, &flag))?;
        Ok(Self {
            port,
            stop,
            thread: Some(thread),
        })
    }

    /// The public port.
    pub fn port(&self) -> u16 {
        self.port
    }
}

impl Drop for Gate {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn accept_loop(listener: &TcpListener, server: SocketAddr, stop: &AtomicBool) {
    let clients = Arc::new(AtomicUsize::new(0));
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((client, peer)) => {
                if clients.fetch_add(1, Ordering::SeqCst) >= MAX_CLIENTS {
                    clients.fetch_sub(1, Ordering::SeqCst);
                    tracing::warn!(%peer, "live view: {MAX_CLIENTS} clients already, refused");
                    continue;
                }
                let count = Arc::clone(&clients);
                let spawned = std::thread::Builder::new()
                    .name("pcr-live-view-client".into())
                    .spawn(move || {
                        if let Err(e) = serve(client, server) {
                            tracing::debug!(%e, "live view client ended");
                        }
                        count.fetch_sub(1, Ordering::SeqCst);
                    });
                if let Err(e) = spawned {
                    clients.fetch_sub(1, Ordering::SeqCst);
                    tracing::warn!(%e, "live view: cannot serve a client");
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::sleep(ACCEPT_POLL),
            Err(e) => {
                tracing::warn!(%e, "live view: accept failed");
                std::thread::sleep(ACCEPT_POLL);
            }
        }
    }
}

/// One client: the handshake (renamed if needed), then bytes both ways until either
/// side closes.
fn serve(mut client: TcpStream, server: SocketAddr) -> std::io::Result<()> {
    client.set_nonblocking(false)?;
    client.set_read_timeout(Some(HEAD_TIMEOUT))?;
    let (head, rest) = read_head(&mut client)?;
    let (request, legacy) = rename_request(&head)?;
    let mut upstream = TcpStream::connect(server)?;
    upstream.write_all(&request)?;
    upstream.write_all(&rest)?;
    let (answer, early) = read_head(&mut upstream)?;
    let answer = match legacy {
        true => rename_response(&answer),
        false => answer,
    };
    client.write_all(&answer)?;
    client.write_all(&early)?;
    client.set_read_timeout(None)?;
    splice(client, upstream)
}

/// Copies each way on its own thread until one side closes, then closes both.
fn splice(client: TcpStream, upstream: TcpStream) -> std::io::Result<()> {
    let (mut client_rx, mut upstream_tx) = (client.try_clone()?, upstream.try_clone()?);
    let uplink = std::thread::Builder::new()
        .name("pcr-live-view-uplink".into())
        .spawn(move || {
            let _ = std::io::copy(&mut client_rx, &mut upstream_tx);
            let _ = upstream_tx.shutdown(Shutdown::Both);
            let _ = client_rx.shutdown(Shutdown::Both);
        })?;
    let (mut upstream_rx, mut client_tx) = (upstream, client);
    let _ = std::io::copy(&mut upstream_rx, &mut client_tx);
    let _ = client_tx.shutdown(Shutdown::Both);
    let _ = upstream_rx.shutdown(Shutdown::Both);
    let _ = uplink.join();
    Ok(())
}

/// Reads up to the end of an HTTP head (`\r\n\r\n`); the head, and any bytes read past
/// it.
fn read_head(stream: &mut TcpStream) -> std::io::Result<(Vec<u8>, Vec<u8>)> {
    let deadline = Instant::now() + HEAD_TIMEOUT;
    let mut buffer = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        if let Some(end) = find_head_end(&buffer) {
            let rest = buffer.split_off(end);
            return Ok((buffer, rest));
        }
        if buffer.len() > MAX_HEAD_BYTES || Instant::now() > deadline {
            return Err(std::io::Error::new(
                ErrorKind::InvalidData,
                "no WebSocket upgrade head within 16 KiB and 5 s",
            ));
        }
        let n = stream.read(&mut chunk)?;
        if n == 0 {
            return Err(ErrorKind::UnexpectedEof.into());
        }
        buffer.extend_from_slice(&chunk[..n]);
    }
}

fn find_head_end(bytes: &[u8]) -> Option<usize> {
    bytes
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .map(|i| i + 4)
}

/// The request to send the SDK server, and whether the client spoke only the legacy
/// name (which the request then replaces by the current one).
fn rename_request(head: &[u8]) -> std::io::Result<(Vec<u8>, bool)> {
    let mut headers = [httparse::EMPTY_HEADER; 64];
    let mut request = httparse::Request::new(&mut headers);
    let parsed = request
        .parse(head)
        .map_err(|e| std::io::Error::new(ErrorKind::InvalidData, e))?;
    if parsed.is_partial() {
        return Err(std::io::Error::new(ErrorKind::InvalidData, "partial head"));
    }
    let offered: Vec<&str> = request
        .headers
        .iter()
        .filter(|h| h.name.eq_ignore_ascii_case(HEADER))
        .filter_map(|h| std::str::from_utf8(h.value).ok())
        .flat_map(|v| v.split(',').map(str::trim))
        .collect();
    let legacy = offered.contains(&LEGACY) && !offered.iter().any(|p| p.starts_with(CURRENT));
    if !legacy {
        return Ok((head.to_vec(), false));
    }
    Ok((replace_header(head, CURRENT), true))
}

/// The SDK server's answer with the subprotocol named as the legacy client asked.
fn rename_response(head: &[u8]) -> Vec<u8> {
    replace_header(head, LEGACY)
}

/// `head` with every `Sec-WebSocket-Protocol` line replaced by one naming `protocol`.
fn replace_header(head: &[u8], protocol: &str) -> Vec<u8> {
    let text = String::from_utf8_lossy(head);
    let mut out = String::with_capacity(text.len());
    let mut replaced = false;
    for line in text.split_inclusive("\r\n") {
        let is_protocol = line
            .split_once(':')
            .is_some_and(|(name, _)| name.trim().eq_ignore_ascii_case(HEADER));
        match (is_protocol, replaced) {
            (true, false) => {
                out.push_str(&format!("Sec-WebSocket-Protocol: {protocol}\r\n"));
                replaced = true;
            }
            (true, true) => {}
            (false, _) => out.push_str(line),
        }
    }
    out.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEGACY_REQUEST: &str = "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\nsec-websocket-protocol: foxglove.websocket.v1\r\n\r\n";

    #[test]
    fn a_legacy_request_asks_for_the_current_name_and_others_pass_unchanged() {
        let (renamed, legacy) = rename_request(LEGACY_REQUEST.as_bytes()).unwrap();
        assert!(legacy);
        let text = String::from_utf8(renamed).unwrap();
        assert!(
            text.contains("Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n"),
            "{text}"
        );
        assert!(!text.contains("websocket.v1"), "{text}");
        assert!(text.ends_with("\r\n\r\n") && text.contains("Sec-WebSocket-Key"));
        let both = LEGACY_REQUEST.replace(
            "foxglove.websocket.v1",
            "foxglove.websocket.v1, foxglove.sdk.v1",
        );
        let (unchanged, legacy) = rename_request(both.as_bytes()).unwrap();
        assert!(!legacy);
        assert_eq!(unchanged, both.as_bytes());
        assert!(rename_request(b"not http\r\n\r\n").is_err());
    }

    #[test]
    fn the_answer_to_a_legacy_client_names_its_subprotocol() {
        let answer = "HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\nUpgrade: websocket\r\n\r\n";
        let renamed = String::from_utf8(rename_response(answer.as_bytes())).unwrap();
        assert_eq!(
            renamed,
            "HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\nUpgrade: websocket\r\n\r\n"
        );
    }
}
