//! The live view: a Foxglove WebSocket client (subprotocol `foxglove.sdk.v1`) on 127.0.0.1 sees our channels advertised
//! with their JSON Schemas, subscribes, and receives the recorded messages.

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests

mod common;

use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::live::{advertised, connect, next_data, subscribe, DEADLINE};
use pcr_record::messages::{LinkState, StateKind, StateMsg};
use pcr_record::{Channel, LiveViewConfig, Recorder, RecorderConfig, Stamp};
use serde_json::Value;

#[test]
fn a_websocket_client_on_loopback_receives_recorded_messages() {
    let start = Instant::now();
    let rec = Arc::new(
        Recorder::start(RecorderConfig {
            live_view: Some(LiveViewConfig { port: 0 }),
            ..RecorderConfig::default()
        })
        .unwrap(),
    );
    let port = rec.live_view_port().expect("live view runs");
    assert_ne!(port, 0);

    let mut socket = connect(port);
    let channel = advertised(&mut socket, "/pcr/state", start);
    assert_eq!(channel["encoding"], "json");
    assert_eq!(channel["schemaName"], "pcr.State");
    assert_eq!(channel["schemaEncoding"], "jsonschema");
    let schema: Value = serde_json::from_str(channel["schema"].as_str().unwrap()).unwrap();
    assert_eq!(
        schema,
        serde_json::to_value(Channel::State.schema()).unwrap()
    );
    subscribe(&mut socket, &channel, 7);

    // Publish until the client has seen a message (subscription takes effect
    // asynchronously, so earlier messages may legitimately not reach it).
    let running = Arc::new(AtomicBool::new(true));
    let publisher = {
        let (rec, running) = (Arc::clone(&rec), Arc::clone(&running));
        std::thread::spawn(move || {
            let mut tick = 0;
            while running.load(Ordering::Relaxed) {
                rec.record(&StateMsg {
                    stamp: Stamp {
                        tick,
                        t_ns: 1_000 + tick,
                    },
                    state: StateKind::Engaged,
                    fault: None,
                    link: LinkState::Up,
                });
                tick += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
        })
    };
    let (subscription, log_time, payload) = next_data(&mut socket, start);
    running.store(false, Ordering::Relaxed);
    publisher.join().unwrap();

    assert_eq!(subscription, 7);
    let message: StateMsg = serde_json::from_slice(&payload).unwrap();
    assert_eq!(message.state, StateKind::Engaged);
    assert_eq!(log_time, message.stamp.t_ns);
    let rec = Arc::try_unwrap(rec).expect("publisher has finished");
    rec.finish().unwrap();
    // Finishing stops the server.
    while TcpStream::connect(("127.0.0.1", port)).is_ok() {
        assert!(
            start.elapsed() < DEADLINE,
            "live view still listening after finish"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_live_view_is_off_by_default() {
    let rec = Recorder::start(RecorderConfig::default()).unwrap();
    assert_eq!(rec.live_view_port(), None);
    rec.finish().unwrap();
}

#[test]
fn a_busy_port_is_a_clear_error() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let err = Recorder::start(RecorderConfig {
        live_view: Some(LiveViewConfig { port }),
        ..RecorderConfig::default()
    })
    .unwrap_err();
    assert!(matches!(err, pcr_record::RecordError::LiveView(_)), "{err}");
    assert!(err.to_string().contains(&port.to_string()), "{err}");
}

/// A recorder with only a live view, on a free port; that port.
fn live_only() -> (Recorder, u16) {
    let rec = Recorder::start(RecorderConfig {
        live_view: Some(LiveViewConfig { port: 0 }),
        ..RecorderConfig::default()
    })
    .unwrap();
    let port = rec.live_view_port().unwrap();
    (rec, port)
}

/// A client that offers only the protocol's older name, `foxglove.websocket.v1`
/// (Foxglove Studio before the rename, Lichtblick up to 1.21), is answered in that name
/// and gets the same advertisements and messages as a current one.
#[test]
fn a_client_offering_the_older_subprotocol_name_connects_and_receives_messages() {
    let start = Instant::now();
    let (rec, port) = live_only();
    let mut legacy = common::live::connect_with(port, "foxglove.websocket.v1");
    let mut current = connect(port);
    let channel = advertised(&mut legacy, "/pcr/state", start);
    assert_eq!(channel["schemaName"], "pcr.State");
    assert_eq!(
        advertised(&mut current, "/pcr/state", start)["id"],
        channel["id"]
    );
    subscribe(&mut legacy, &channel, 3);
    // Subscribing takes effect asynchronously: publish until a message arrives.
    let mut tick = 0;
    let payload = loop {
        rec.record(&StateMsg {
            stamp: Stamp { tick, t_ns: tick },
            state: StateKind::Idle,
            fault: None,
            link: LinkState::Up,
        });
        tick += 1;
        if let Some(tungstenite::Message::Binary(data)) = common::live::next(&mut legacy, start) {
            assert_eq!(data[0], 1, "message data");
            assert_eq!(u32::from_le_bytes(data[1..5].try_into().unwrap()), 3);
            break data[13..].to_vec();
        }
    };
    let message: StateMsg = serde_json::from_slice(&payload).unwrap();
    assert_eq!(message.state, StateKind::Idle);
    rec.finish().unwrap();
}

/// Hostile local clients: garbage, a head that never ends, and more connections than
/// the gate serves cost bounded resources, and a real client still connects after them.
#[test]
fn garbage_endless_heads_and_a_connection_flood_leave_the_live_view_serving() {
    use std::io::Write;
    let start = Instant::now();
    let (rec, port) = live_only();
    let mut garbage = TcpStream::connect(("127.0.0.1", port)).unwrap();
    garbage
        .write_all(b"\x00\xff not http at all\r\n\r\n")
        .unwrap();
    let mut endless = TcpStream::connect(("127.0.0.1", port)).unwrap();
    let _ = endless.write_all(&vec![b'a'; 64 * 1024]);
    let flood: Vec<TcpStream> = (0..2 * pcr_record::subprotocol::MAX_CLIENTS)
        .map(|_| TcpStream::connect(("127.0.0.1", port)).unwrap())
        .collect();
    drop(flood);
    drop((garbage, endless));
    // The flood's connections end when their clients close; then a client is served.
    let socket = loop {
        assert!(
            start.elapsed() < DEADLINE,
            "no client served after the flood"
        );
        let attempt = std::panic::catch_unwind(|| connect(port));
        if let Ok(socket) = attempt {
            break socket;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    drop(socket);
    rec.finish().unwrap();
}
