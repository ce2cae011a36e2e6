//! The optical tracker in the daemon (`[tracker]`): pcr-igtl's client of a PLUS server,
//! read once a tick into a [`TrackerReading`] that the recorder writes to `/pcr/tracker`
//! and the status line shows when a stream is not fresh.
//!
//! The tracker is a measurement (calibration, accuracy experiments), not a control
//! input: nothing in the tick depends on it, and a stale or lost tracker never brakes
//! the robot. It is never silently held either: a pose is only ever read with its age,
//! and a stream that goes stale or is lost is recorded, logged and shown as such.

use std::net::SocketAddr;

use pcr_config::igtl::TrackerConfig;
use pcr_igtl::{ClientCounts, DeviceName, StreamState, TrackerClient, TrackerSettings};

/// One stream at a tick.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamReading {
    /// Its device name.
    pub device: DeviceName,
    /// What the client knew of it.
    pub state: StreamState,
}

/// Both marker streams at a tick.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerReading {
    /// The server they come from.
    pub server: SocketAddr,
    /// The base marker.
    pub base: StreamReading,
    /// The tip marker.
    pub tip: StreamReading,
}

impl TrackerReading {
    /// The status line's words for the streams that are not fresh (`TRACKER BaseToTracker
    /// stale 0.3 s`), `None` while both are.
    pub fn trouble(&self) -> Option<String> {
        let words: Vec<String> = [&self.base, &self.tip]
            .into_iter()
            .filter_map(|stream| {
                not_fresh(&stream.state).map(|why| format!("{} {why}", stream.device))
            })
            .collect();
        (!words.is_empty()).then(|| format!("TRACKER {}", words.join(", ")))
    }
}

/// Why `state` has no pose, in words; `None` when fresh.
fn not_fresh(state: &StreamState) -> Option<String> {
    match state {
        StreamState::Fresh { .. } => None,
        StreamState::Stale { age, .. } => Some(format!("stale {:.1} s", age.as_secs_f64())),
        StreamState::Lost { why, .. } => Some(format!("lost: {why}")),
        StreamState::NeverSeen => Some("never seen".to_owned()),
        StreamState::NotConfigured => Some("not configured".to_owned()),
    }
}

/// The kinds of [`StreamState`], to log a stream's changes once rather than every tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Fresh,
    Stale,
    Lost,
    NeverSeen,
    NotConfigured,
}

fn kind(state: &StreamState) -> Kind {
    match state {
        StreamState::Fresh { .. } => Kind::Fresh,
        StreamState::Stale { .. } => Kind::Stale,
        StreamState::Lost { .. } => Kind::Lost,
        StreamState::NeverSeen => Kind::NeverSeen,
        StreamState::NotConfigured => Kind::NotConfigured,
    }
}

/// The running tracker client and what the last tick saw of each stream.
#[derive(Debug)]
pub struct Tracker {
    client: TrackerClient,
    server: SocketAddr,
    /// The base's and the tip's device names.
    devices: [DeviceName; 2],
    /// The kind of state each was last read in.
    seen: [Option<Kind>; 2],
}

/// Where the base and the tip are in [`Tracker`]'s arrays.
const BASE: usize = 0;
const TIP: usize = 1;

impl Tracker {
    /// Starts the client on the current tokio runtime; it connects and reconnects by
    /// itself.
    pub fn spawn(config: &TrackerConfig) -> Self {
        let settings = TrackerSettings::new(
            config.server.to_string(),
            vec![config.base.clone(), config.tip.clone()],
            config.stale_after,
        );
        tracing::info!(
            server = %config.server,
            base = %config.base,
            tip = %config.tip,
            stale_ms = config.stale_after.as_millis(),
            "tracker: connecting (a measurement: its loss does not brake the robot)"
        );
        Self {
            client: TrackerClient::spawn(settings),
            server: config.server,
            devices: [config.base.clone(), config.tip.clone()],
            seen: [None; 2],
        }
    }

    /// Both streams now; logs each stream's change of state (fresh, stale, lost, never
    /// seen) the first tick it shows.
    pub fn read(&mut self) -> TrackerReading {
        TrackerReading {
            server: self.server,
            base: self.stream(BASE),
            tip: self.stream(TIP),
        }
    }

    /// What the client received so far, for the closing log line.
    pub fn counts(&self) -> ClientCounts {
        self.client.counts()
    }

    /// Stream number `slot` ([`BASE`] or [`TIP`]), its change logged.
    fn stream(&mut self, slot: usize) -> StreamReading {
        let device = self.devices[slot].clone();
        let state = self.client.stream(&device);
        let now = kind(&state);
        if self.seen[slot] != Some(now) {
            self.seen[slot] = Some(now);
            match not_fresh(&state) {
                None => tracing::info!(%device, "tracker stream fresh"),
                Some(why) => tracing::warn!(%device, %why, "tracker stream has no pose"),
            }
        }
        StreamReading { device, state }
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use nalgebra::Isometry3;
    use pcr_igtl::Timestamp;

    use super::*;

    fn reading(base: StreamState, tip: StreamState) -> TrackerReading {
        let stream = |name: &str, state| StreamReading {
            device: DeviceName::new(name).unwrap_or_else(|e| panic!("{e}")),
            state,
        };
        TrackerReading {
            server: SocketAddr::from(([127, 0, 0, 1], 18944)),
            base: stream("BaseToTracker", base),
            tip: stream("TipToTracker", tip),
        }
    }

    #[test]
    fn the_status_line_names_every_stream_without_a_pose() {
        let fresh = StreamState::Fresh {
            pose: Isometry3::identity(),
            device_time: Timestamp::default(),
            age: Duration::from_millis(3),
        };
        assert_eq!(reading(fresh.clone(), fresh.clone()).trouble(), None);
        let stale = StreamState::Stale {
            device_time: Timestamp::default(),
            age: Duration::from_millis(1300),
        };
        assert_eq!(
            reading(stale, fresh).trouble().as_deref(),
            Some("TRACKER BaseToTracker stale 1.3 s")
        );
        let lost = || StreamState::Lost {
            why: "server closed the connection".into(),
            down_for: Duration::from_secs(2),
        };
        assert_eq!(
            reading(lost(), lost()).trouble().as_deref(),
            Some(
                "TRACKER BaseToTracker lost: server closed the connection, \
                 TipToTracker lost: server closed the connection"
            )
        );
        assert_eq!(
            reading(StreamState::NeverSeen, lost()).trouble().as_deref(),
            Some(
                "TRACKER BaseToTracker never seen, TipToTracker lost: server closed the connection"
            )
        );
    }
}
