//! The tracker client: a tokio task connected to an OpenIGTLink server (PLUS pushes the
//! TRANSFORMs of its tools unasked), keeping the newest pose of each configured stream
//! with its device timestamp and host receive time, and reconnecting with a bounded
//! backoff whenever the connection ends.
//!
//! A query never gets a pose without its age: [`StreamState::Fresh`] carries both, and a
//! pose older than the stale limit, or any pose while the connection is down, is not
//! handed out at all ([`StreamState::Stale`], [`StreamState::Lost`]).

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use nalgebra::Isometry3;
use tokio::io::AsyncReadExt;
use tokio::net::TcpStream;
use tokio::task::JoinHandle;
use tokio::time::{self, Instant};

use crate::codec::{Counts, Decoder, Received};
use crate::content::Message;
use crate::header::{DeviceName, Timestamp};

/// The port PLUS's OpenIGTLink server listens on by default.
pub const DEFAULT_PORT: u16 = 18944;
/// Bytes read from the socket at a time.
const READ_CHUNK: usize = 64 * 1024;

/// Delays between reconnection attempts: `initial` after a connection that delivered
/// poses, doubling after each failed attempt up to `max`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Backoff {
    /// First delay.
    pub initial: Duration,
    /// Largest delay.
    pub max: Duration,
}

impl Default for Backoff {
    /// 100 ms doubling to 2 s.
    fn default() -> Self {
        Self {
            initial: Duration::from_millis(100),
            max: Duration::from_secs(2),
        }
    }
}

impl Backoff {
    /// The delay after `current`.
    fn next(&self, current: Duration) -> Duration {
        (current * 2).min(self.max)
    }
}

/// What the client connects to and how it judges what it receives.
#[derive(Debug, Clone)]
pub struct TrackerSettings {
    /// The server, `host:port` (PLUS: port [`DEFAULT_PORT`]).
    pub server: String,
    /// Device names of the streams to keep (e.g. the base marker's and the tip marker's).
    pub streams: Vec<DeviceName>,
    /// A pose received longer ago than this is stale.
    pub stale_after: Duration,
    /// A connection that delivers no byte for this long is closed as dead (a half-open
    /// TCP connection never reports its end otherwise).
    pub silence_timeout: Duration,
    /// Limit on one connection attempt.
    pub connect_timeout: Duration,
    /// Delays between reconnection attempts.
    pub backoff: Backoff,
}

impl TrackerSettings {
    /// Settings for `streams` of `server`, stale after `stale_after`, with the default
    /// backoff, a 2 s connect timeout and a 5 s silence timeout.
    pub fn new(server: impl Into<String>, streams: Vec<DeviceName>, stale_after: Duration) -> Self {
        Self {
            server: server.into(),
            streams,
            stale_after,
            silence_timeout: Duration::from_secs(5),
            connect_timeout: Duration::from_secs(2),
            backoff: Backoff::default(),
        }
    }
}

/// The connection as the client last saw it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Link {
    /// Connected since then.
    Up {
        /// When the connection was made.
        since: Instant,
    },
    /// Not connected (not yet, or no longer), and why.
    Down {
        /// Why: the connect error, how the last connection ended.
        why: String,
        /// Since when.
        since: Instant,
    },
}

/// What is known of one stream at the moment of a query.
#[derive(Debug, Clone, PartialEq)]
pub enum StreamState {
    /// A pose received within the stale limit on a live connection.
    Fresh {
        /// The device frame in the tracker's reference frame (metres).
        pose: Isometry3<f64>,
        /// The device's timestamp of the pose.
        device_time: Timestamp,
        /// Host time since it was received.
        age: Duration,
    },
    /// The newest pose is older than the stale limit (the tool is out of view, or the
    /// server stopped sending it).
    Stale {
        /// The device's timestamp of the newest pose.
        device_time: Timestamp,
        /// Host time since it was received.
        age: Duration,
    },
    /// The connection is down.
    Lost {
        /// Why.
        why: String,
        /// For how long.
        down_for: Duration,
    },
    /// Connected, but no pose of this stream has arrived since the client started.
    NeverSeen,
    /// Not one of the configured streams.
    NotConfigured,
}

/// The tip marker in the base marker's frame, from two fresh poses.
#[derive(Debug, Clone, PartialEq)]
pub struct RelativePose {
    /// base⁻¹ · tip (metres).
    pub pose: Isometry3<f64>,
    /// Age of the older of the two poses.
    pub age: Duration,
    /// Difference of their device timestamps (0 when the tracker measured both at once).
    pub device_skew: Duration,
}

/// Why no relative pose: one of the two streams is not fresh.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("stream {stream} is not fresh: {state:?}")]
pub struct NotFresh {
    /// The stream.
    pub stream: DeviceName,
    /// Its state.
    pub state: StreamState,
}

/// What the client received over its life, all connections together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ClientCounts {
    /// Decoder counts (accepted, dropped by reason).
    pub decoded: Counts,
    /// Connections made.
    pub connections: u64,
    /// Accepted TRANSFORMs of device names not configured.
    pub ignored: u64,
    /// Accepted STATUS messages.
    pub statuses: u64,
}

/// The newest pose of a stream.
#[derive(Debug, Clone, Copy)]
struct Latest {
    pose: Isometry3<f64>,
    device_time: Timestamp,
    received: Instant,
}

/// State shared by the task and the handle.
#[derive(Debug)]
struct Shared {
    link: Link,
    latest: BTreeMap<DeviceName, Option<Latest>>,
    counts: ClientCounts,
}

impl Shared {
    /// Keeps what `received` says.
    fn store(&mut self, received: Received, at: Instant) {
        match received.message {
            Message::Transform(pose) => match self.latest.get_mut(&received.header.device) {
                Some(slot) => {
                    *slot = Some(Latest {
                        pose,
                        device_time: received.header.timestamp,
                        received: at,
                    });
                }
                None => self.counts.ignored += 1,
            },
            Message::Status(status) => {
                self.counts.statuses += 1;
                tracing::debug!(?status, "STATUS from the tracker server");
            }
        }
    }
}

/// The client: a handle to the task that owns the connection. Dropping it ends the task.
#[derive(Debug)]
pub struct TrackerClient {
    shared: Arc<Mutex<Shared>>,
    stale_after: Duration,
    task: JoinHandle<()>,
}

impl Drop for TrackerClient {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl TrackerClient {
    /// Starts the client task on the current tokio runtime (panics outside one, as
    /// `tokio::spawn` does).
    pub fn spawn(settings: TrackerSettings) -> Self {
        let shared = Arc::new(Mutex::new(Shared {
            link: Link::Down {
                why: "not connected yet".into(),
                since: Instant::now(),
            },
            latest: settings.streams.iter().map(|s| (s.clone(), None)).collect(),
            counts: ClientCounts::default(),
        }));
        let stale_after = settings.stale_after;
        let task = tokio::spawn(run(settings, Arc::clone(&shared)));
        Self {
            shared,
            stale_after,
            task,
        }
    }

    /// The state of `stream` now.
    pub fn stream(&self, stream: &DeviceName) -> StreamState {
        self.stream_at(stream, Instant::now())
    }

    /// The state of `stream` at `now`.
    pub fn stream_at(&self, stream: &DeviceName, now: Instant) -> StreamState {
        let shared = lock(&self.shared);
        let latest = match shared.latest.get(stream) {
            None => return StreamState::NotConfigured,
            Some(latest) => latest,
        };
        if let Link::Down { why, since } = &shared.link {
            return StreamState::Lost {
                why: why.clone(),
                down_for: now.saturating_duration_since(*since),
            };
        }
        let Some(latest) = latest else {
            return StreamState::NeverSeen;
        };
        let age = now.saturating_duration_since(latest.received);
        if age > self.stale_after {
            StreamState::Stale {
                device_time: latest.device_time,
                age,
            }
        } else {
            StreamState::Fresh {
                pose: latest.pose,
                device_time: latest.device_time,
                age,
            }
        }
    }

    /// The `tip` stream's pose in the `base` stream's frame, both judged at one instant.
    pub fn tip_in_base(
        &self,
        base: &DeviceName,
        tip: &DeviceName,
    ) -> Result<RelativePose, NotFresh> {
        let now = Instant::now();
        let (base_pose, base_time, base_age) = self.fresh(base, now)?;
        let (tip_pose, tip_time, tip_age) = self.fresh(tip, now)?;
        Ok(RelativePose {
            pose: base_pose.inverse() * tip_pose,
            age: base_age.max(tip_age),
            device_skew: base_time.to_duration().abs_diff(tip_time.to_duration()),
        })
    }

    /// The fresh pose of `stream` at `now`, or why not.
    fn fresh(
        &self,
        stream: &DeviceName,
        now: Instant,
    ) -> Result<(Isometry3<f64>, Timestamp, Duration), NotFresh> {
        match self.stream_at(stream, now) {
            StreamState::Fresh {
                pose,
                device_time,
                age,
            } => Ok((pose, device_time, age)),
            state => Err(NotFresh {
                stream: stream.clone(),
                state,
            }),
        }
    }

    /// The connection as last seen.
    pub fn link(&self) -> Link {
        lock(&self.shared).link.clone()
    }

    /// What was received so far.
    pub fn counts(&self) -> ClientCounts {
        lock(&self.shared).counts
    }
}

/// The shared state, also after a panic elsewhere (it holds no invariant a panic breaks).
fn lock(shared: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    shared.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Connects, serves the connection until it ends, waits the backoff, forever.
async fn run(settings: TrackerSettings, shared: Arc<Mutex<Shared>>) {
    let mut delay = settings.backoff.initial;
    loop {
        let why = match time::timeout(
            settings.connect_timeout,
            TcpStream::connect(&settings.server),
        )
        .await
        {
            Err(_) => format!(
                "connecting to {} timed out after {:?}",
                settings.server, settings.connect_timeout
            ),
            Ok(Err(error)) => format!("cannot connect to {}: {error}", settings.server),
            Ok(Ok(stream)) => {
                {
                    let mut state = lock(&shared);
                    state.link = Link::Up {
                        since: Instant::now(),
                    };
                    state.counts.connections += 1;
                }
                tracing::info!(server = %settings.server, "tracker connected");
                let (why, delivered) = serve(stream, &settings, &shared).await;
                if delivered {
                    delay = settings.backoff.initial;
                }
                why
            }
        };
        tracing::warn!(server = %settings.server, %why, retry_in = ?delay, "tracker link down");
        lock(&shared).link = Link::Down {
            why,
            since: Instant::now(),
        };
        time::sleep(delay).await;
        delay = settings.backoff.next(delay);
    }
}

/// Reads and decodes one connection until it ends; returns why it ended and whether it
/// delivered any message.
async fn serve(
    mut stream: TcpStream,
    settings: &TrackerSettings,
    shared: &Mutex<Shared>,
) -> (String, bool) {
    let mut decoder = Decoder::new();
    let earlier = lock(shared).counts.decoded;
    let mut buffer = vec![0u8; READ_CHUNK];
    let why = loop {
        let n = match time::timeout(settings.silence_timeout, stream.read(&mut buffer)).await {
            Err(_) => break format!("no data for {:?}", settings.silence_timeout),
            Ok(Err(error)) => break format!("read: {error}"),
            Ok(Ok(0)) => {
                break match decoder.finish() {
                    Ok(()) => "server closed the connection".to_owned(),
                    Err(error) => format!("server closed the connection: {error}"),
                }
            }
            Ok(Ok(n)) => n,
        };
        let result = decoder.feed(&buffer[..n]);
        let at = Instant::now();
        let mut state = lock(shared);
        state.counts.decoded = earlier.plus(&decoder.counts());
        match result {
            Ok(messages) => messages.into_iter().for_each(|m| state.store(m, at)),
            Err(error) => break format!("protocol error: {error}"),
        }
    };
    (why, decoder.counts().accepted > 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_up_to_its_bound() {
        let backoff = Backoff {
            initial: Duration::from_millis(100),
            max: Duration::from_millis(500),
        };
        let mut delay = backoff.initial;
        let mut delays = Vec::new();
        for _ in 0..5 {
            delays.push(delay.as_millis());
            delay = backoff.next(delay);
        }
        assert_eq!(delays, [100, 200, 400, 500, 500]);
    }
}
