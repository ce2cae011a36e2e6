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
