//! A Foxglove WebSocket client for the live-view tests (tungstenite, blocking).

use std::net::TcpStream;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

pub const DEADLINE: Duration = Duration::from_secs(20);

pub type Socket = tungstenite::WebSocket<TcpStream>;

/// A client of the live view on `port` speaking `foxglove.sdk.v1`.
pub fn connect(port: u16) -> Socket {
    connect_with(port, "foxglove.sdk.v1")
}

/// A client of the live view on `port` that offers only `subprotocol`; the server must
/// accept it.
pub fn connect_with(port: u16, subprotocol: &str) -> Socket {
    let stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut request = format!("ws://127.0.0.1:{port}")
        .into_client_request()
        .unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", subprotocol.parse().unwrap());
    let (socket, response) = tungstenite::client(request, stream).unwrap();
    assert_eq!(response.headers()["Sec-WebSocket-Protocol"], subprotocol);
    socket
}

/// The next message, `None` on a read timeout; panics past the deadline.
pub fn next(socket: &mut Socket, start: Instant) -> Option<Message> {
    assert!(
        start.elapsed() < DEADLINE,
        "live view: nothing within {DEADLINE:?}"
    );
    match socket.read() {
        Ok(message) => Some(message),
        Err(tungstenite::Error::Io(e))
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) =>
        {
            None
        }
        Err(e) => panic!("live view socket: {e}"),
    }
}

/// Waits for the advertisement of `topic` and returns that channel's JSON.
pub fn advertised(socket: &mut Socket, topic: &str, start: Instant) -> Value {
    loop {
        let Some(Message::Text(text)) = next(socket, start) else {
            continue;
        };
        let value: Value = serde_json::from_str(&text).unwrap();
        if value["op"] != "advertise" {
            continue;
        }
        let channels = value["channels"].as_array().unwrap();
        if let Some(channel) = channels.iter().find(|c| c["topic"] == topic) {
            return channel.clone();
        }
    }
}

/// Subscribes to `channel` (an advertised channel's JSON) as subscription `id`.
pub fn subscribe(socket: &mut Socket, channel: &Value, id: u32) {
    let subscribe =
        json!({"op": "subscribe", "subscriptions": [{"id": id, "channelId": channel["id"]}]});
    socket
        .send(Message::Text(subscribe.to_string().into()))
        .unwrap();
}

/// The next message data frame: (subscription id, log time, payload).
pub fn next_data(socket: &mut Socket, start: Instant) -> (u32, u64, Vec<u8>) {
    loop {
        let Some(Message::Binary(data)) = next(socket, start) else {
            continue;
        };
        // Message data: opcode 1, u32 subscription id, u64 log time, payload.
        assert_eq!(data[0], 1);
        let subscription = u32::from_le_bytes(data[1..5].try_into().unwrap());
        let log_time = u64::from_le_bytes(data[5..13].try_into().unwrap());
        return (subscription, log_time, data[13..].to_vec());
    }
}
