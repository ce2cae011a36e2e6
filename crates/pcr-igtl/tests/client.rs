//! The tracker client against a server made of our encoder and a tokio listener on
//! 127.0.0.1: fresh, stale, lost, never seen, reconnection, protocol errors, silence.
//! (The interop tests against pyigtl are in `pyigtl_interop.rs`.)

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::time::Duration;

use common::{at, close, eventually, name, pose, transform};
use nalgebra::Vector3;
use pcr_igtl::client::{NotFresh, TrackerSettings};
use pcr_igtl::{Backoff, Link, StreamState, TrackerClient};
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};

/// Generous bound on every wait: the tests never depend on a deadline being tight.
const LIMIT: Duration = Duration::from_secs(10);

fn settings(server: String, stale_after: Duration) -> TrackerSettings {
    let mut settings = TrackerSettings::new(server, vec![name("Base"), name("Tip")], stale_after);
    settings.backoff = Backoff {
        initial: Duration::from_millis(20),
        max: Duration::from_millis(200),
    };
    settings
}

async fn listener() -> (TcpListener, String) {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let address = listener.local_addr().unwrap().to_string();
    (listener, address)
}

async fn accept(listener: &TcpListener) -> TcpStream {
    tokio::time::timeout(LIMIT, listener.accept())
        .await
        .expect("client connects")
        .unwrap()
        .0
}

/// Waits until `stream` is lost for a reason that `why` accepts.
async fn assert_lost(client: &TrackerClient, stream: &str, why: impl Fn(&str) -> bool) {
    let lost = eventually(
        LIMIT,
        || matches!(client.stream(&name(stream)), StreamState::Lost { why: ref w, .. } if why(w)),
    )
    .await;
    assert!(lost, "{stream}: {:?}", client.stream(&name(stream)));
}

fn is_fresh(state: &StreamState) -> bool {
    matches!(state, StreamState::Fresh { .. })
}

#[tokio::test]
async fn keeps_the_newest_pose_of_each_stream_with_device_time_and_age() {
    let (listener, address) = listener().await;
    let client = TrackerClient::spawn(settings(address, Duration::from_secs(30)));
    let mut server = accept(&listener).await;
    assert!(eventually(LIMIT, || matches!(client.link(), Link::Up { .. })).await);
    assert_eq!(client.stream(&name("Tip")), StreamState::NeverSeen);
    assert_eq!(client.stream(&name("Other")), StreamState::NotConfigured);

    let base = pose(0.1, 0.2, 0.3, Vector3::z(), 0.5);
    let tip_old = pose(0.0, 0.0, 0.0, Vector3::x(), 0.1);
    let tip = pose(0.15, 0.25, 0.35, Vector3::y(), -0.3);
    let mut bytes = transform("Tip", 10.0, &tip_old);
    bytes.extend(transform("Base", 11.0, &base));
    bytes.extend(transform("Stranger", 11.0, &base));
    bytes.extend(transform("Tip", 11.5, &tip));
    server.write_all(&bytes).await.unwrap();

    assert!(eventually(LIMIT, || client.counts().decoded.accepted == 4).await);
    let StreamState::Fresh {
        pose: got,
        device_time,
        age,
    } = client.stream(&name("Tip"))
    else {
        panic!("{:?}", client.stream(&name("Tip")));
    };
    assert!(close(&got, &tip, 2e-6), "{got:?}");
    assert_eq!(device_time, at(11.5));
    assert!(age < Duration::from_secs(30));
    assert_eq!(client.counts().ignored, 1);
    assert_eq!(client.counts().connections, 1);

    let relative = client.tip_in_base(&name("Base"), &name("Tip")).unwrap();
    assert!(close(&relative.pose, &(base.inverse() * tip), 1e-5));
    assert_eq!(relative.device_skew, Duration::from_millis(500));
    assert!(relative.age < Duration::from_secs(30));
}

#[tokio::test]
async fn a_pose_older_than_the_limit_is_stale_and_never_handed_out() {
    let (listener, address) = listener().await;
    let client = TrackerClient::spawn(settings(address, Duration::from_millis(200)));
    let mut server = accept(&listener).await;
    let base = pose(0.1, 0.0, 0.0, Vector3::z(), 0.0);
    let mut bytes = transform("Base", 1.0, &base);
    bytes.extend(transform("Tip", 1.0, &base));
    server.write_all(&bytes).await.unwrap();
    assert!(eventually(LIMIT, || client.counts().decoded.accepted == 2).await);
    // Judged at a later instant it is stale, with its age.
    let later = tokio::time::Instant::now() + Duration::from_millis(500);
    let StreamState::Stale { age, device_time } = client.stream_at(&name("Base"), later) else {
        panic!("{:?}", client.stream_at(&name("Base"), later));
    };
    assert!(age >= Duration::from_millis(500));
    assert_eq!(device_time, at(1.0));
    // And after waiting, for real; the relative pose names the stale stream.
    assert!(
        eventually(LIMIT, || matches!(
            client.stream(&name("Base")),
            StreamState::Stale { .. }
        ))
        .await
    );
    let NotFresh { stream, state } = client.tip_in_base(&name("Base"), &name("Tip")).unwrap_err();
    assert_eq!(stream, name("Base"));
    assert!(matches!(state, StreamState::Stale { .. }));
    drop(server);
}

#[tokio::test]
async fn lost_when_the_server_closes_then_fresh_again_after_reconnecting() {
    let (listener, address) = listener().await;
    let client = TrackerClient::spawn(settings(address, Duration::from_secs(30)));
    let mut server = accept(&listener).await;
    server
        .write_all(&transform(
            "Tip",
            1.0,
            &pose(0.1, 0.0, 0.0, Vector3::z(), 0.0),
        ))
        .await
        .unwrap();
    assert!(eventually(LIMIT, || is_fresh(&client.stream(&name("Tip")))).await);
    drop(server);
    assert_lost(&client, "Tip", |why| why == "server closed the connection").await;

    // The client comes back by itself, and the new pose is the one served.
    let mut server = accept(&listener).await;
    let newer = pose(0.2, 0.0, 0.0, Vector3::z(), 0.0);
    server
        .write_all(&transform("Tip", 2.0, &newer))
        .await
        .unwrap();
    assert!(
        eventually(LIMIT, || matches!(
            client.stream(&name("Tip")),
            StreamState::Fresh { device_time, .. } if device_time == at(2.0)
        ))
        .await
    );
    assert_eq!(client.counts().connections, 2);
}

#[tokio::test]
async fn a_close_inside_a_message_and_garbage_are_reported_as_the_reason() {
    let (listener, address) = listener().await;
    let client = TrackerClient::spawn(settings(address, Duration::from_secs(30)));
    let mut server = accept(&listener).await;
    let bytes = transform("Tip", 1.0, &pose(0.0, 0.0, 0.0, Vector3::z(), 0.0));
    server.write_all(&bytes[..30]).await.unwrap();
    drop(server);
    assert_lost(&client, "Tip", |why| why.contains("inside a message")).await;

    let mut server = accept(&listener).await;
    server.write_all(&[0xFFu8; 100]).await.unwrap();
    assert_lost(&client, "Tip", |why| why.contains("malformed header")).await;
    // The client closed that connection itself and connects again.
    let _third = accept(&listener).await;
    assert!(eventually(LIMIT, || client.counts().connections == 3).await);
}

#[tokio::test]
async fn a_silent_connection_is_closed_as_dead() {
    let (listener, address) = listener().await;
    let mut settings = settings(address, Duration::from_millis(50));
    settings.silence_timeout = Duration::from_millis(300);
    let client = TrackerClient::spawn(settings);
    let _server = accept(&listener).await;
    assert_lost(&client, "Tip", |why| why.starts_with("no data for")).await;
}

#[tokio::test]
async fn no_server_is_lost_with_the_connect_error() {
    // A port that was free a moment ago: nothing listens there.
    let (listener, address) = listener().await;
    drop(listener);
    let client = TrackerClient::spawn(settings(address, Duration::from_secs(1)));
    assert_lost(&client, "Base", |why| why.starts_with("cannot connect")).await;
    assert_eq!(client.counts().connections, 0);
}
