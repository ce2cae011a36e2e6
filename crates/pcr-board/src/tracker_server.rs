//! The emulated tracker as a PLUS-like OpenIGTLink server: a thread that, at the
//! tracker's rate, reads the plant's positions, solves the true robot for them (on this
//! thread, never in the board's step), and sends the two marker poses as TRANSFORMs of
//! two devices with the emulator's time as their timestamp, to every connected client.
//! A measurement that does not solve, or markers occluded from a set time on, send
//! nothing: the client sees the streams go stale, as with a real tracker.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::{self, JoinHandle};
use std::time::Duration;

use pcr_igtl::{DeviceName, EncodeError, PosePublisher, PublisherSettings, Timestamp};
use tokio::sync::oneshot;
use tokio::time::MissedTickBehavior;

use crate::run::{PlantProbe, PlantSample};
use crate::tracker::{EmulatedTracker, MarkerPoses, SolveCounts, TrackerError, MAX_RATE_HZ};

/// The H3-60's frame rate, of the order of 20 Hz: the default stream rate.
pub const DEFAULT_RATE_HZ: f64 = 20.0;
/// PLUS's name for the base marker's stream (`<From>To<To>`).
pub const DEFAULT_BASE_DEVICE: &str = "BaseMarkerToTracker";
/// PLUS's name for the tip marker's stream.
pub const DEFAULT_TIP_DEVICE: &str = "TipMarkerToTracker";

/// Where the tracker listens and what it streams.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerStreams {
    /// Address to listen on (`127.0.0.1:0` picks a free port).
    pub bind: SocketAddr,
    /// Measurements per second.
    pub rate_hz: f64,
    /// Device name of the base marker's TRANSFORMs.
    pub base_device: DeviceName,
    /// Device name of the tip marker's TRANSFORMs.
    pub tip_device: DeviceName,
    /// Emulator time (s) from which both markers are out of view: nothing is sent, the
    /// connection stays up (a fault to inject, like the board's muted telemetry).
    pub occluded_from_s: Option<f64>,
}

impl TrackerStreams {
    /// The defaults on `bind`: 20 Hz, [`DEFAULT_BASE_DEVICE`], [`DEFAULT_TIP_DEVICE`],
    /// never occluded.
    pub fn new(bind: SocketAddr) -> Result<Self, pcr_igtl::NameError> {
        Ok(Self {
            bind,
            rate_hz: DEFAULT_RATE_HZ,
            base_device: DeviceName::new(DEFAULT_BASE_DEVICE)?,
            tip_device: DeviceName::new(DEFAULT_TIP_DEVICE)?,
            occluded_from_s: None,
        })
    }
}

/// Where the tracker reads the plant: [`PlantProbe`] of a running emulator, or a test's
/// closure.
pub trait PlantSource: Send + 'static {
    /// The plant's positions now, with the emulator time they hold at.
    fn sample(&mut self) -> PlantSample;
}

impl PlantSource for PlantProbe {
    fn sample(&mut self) -> PlantSample {
        PlantProbe::sample(self)
    }
}

impl<F> PlantSource for F
where
    F: FnMut() -> PlantSample + Send + 'static,
{
    fn sample(&mut self) -> PlantSample {
        self()
    }
}

/// What the tracker did so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackerCounts {
    /// Measurements taken (one per period).
    pub samples: u64,
    /// Measurements sent (both markers).
    pub streamed: u64,
    /// Measurements not sent because the true robot did not solve (or the pose could not
    /// be encoded).
    pub unsolved: u64,
    /// Measurements not sent because the markers were occluded.
    pub occluded: u64,
    /// The true robot's solves.
    pub solves: SolveCounts,
    /// Clients accepted.
    pub clients: u64,
}

/// The running tracker: a handle to its thread. Stop it with [`TrackerServer::stop`]
/// (dropping the handle stops it too, without the counts).
#[derive(Debug)]
pub struct TrackerServer {
    local_addr: SocketAddr,
    counts: Arc<Mutex<TrackerCounts>>,
    stop: Option<oneshot::Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for TrackerServer {
    fn drop(&mut self) {
        self.halt();
    }
}

impl TrackerServer {
    /// Binds `streams.bind` and starts measuring `source` with `tracker`.
    pub fn start(
        tracker: EmulatedTracker,
        source: impl PlantSource,
        streams: TrackerStreams,
    ) -> Result<Self, TrackerError> {
        let rate_ok = streams.rate_hz.is_finite() && streams.rate_hz > 0.0;
        if !rate_ok || streams.rate_hz > MAX_RATE_HZ {
            return Err(TrackerError::Rate(streams.rate_hz));
        }
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let settings = PublisherSettings::new(streams.bind, streams.base_device.clone());
        // Bound in the runtime's context without blocking on it: the caller may be on a
        // runtime of its own.
        let publisher = {
            let _context = runtime.enter();
            PosePublisher::bind(settings)?
        };
        let local_addr = publisher.local_addr();
        let counts = Arc::new(Mutex::new(TrackerCounts::default()));
        let (stop, stopped) = oneshot::channel();
        let stream = Stream {
            tracker,
            publisher,
            streams,
            counts: Arc::clone(&counts),
        };
        let thread = thread::Builder::new()
            .name("pcr-tracker".into())
            .spawn(move || runtime.block_on(stream.run(source, stopped)))?;
        Ok(Self {
            local_addr,
            counts,
            stop: Some(stop),
            thread: Some(thread),
        })
    }

    /// The address it listens on (the port chosen when bound to port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// What it did so far.
    pub fn counts(&self) -> TrackerCounts {
        *lock(&self.counts)
    }

    /// Stops the thread (closing every connection) and returns the final counts.
    pub fn stop(mut self) -> Result<TrackerCounts, TrackerError> {
        match self.halt() {
            true => Ok(self.counts()),
            false => Err(TrackerError::Panicked),
        }
    }

    /// Tells the thread to stop and waits for it; false if it had panicked.
    fn halt(&mut self) -> bool {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        self.thread
            .take()
            .is_none_or(|thread| thread.join().is_ok())
    }
}

/// The counts, also after a panic elsewhere (they hold no invariant a panic breaks).
fn lock(counts: &Mutex<TrackerCounts>) -> std::sync::MutexGuard<'_, TrackerCounts> {
    counts.lock().unwrap_or_else(PoisonError::into_inner)
}

/// What the tracker thread owns.
struct Stream {
    tracker: EmulatedTracker,
    publisher: PosePublisher,
    streams: TrackerStreams,
    counts: Arc<Mutex<TrackerCounts>>,
}

/// What one period's measurement came to.
enum Outcome {
    Streamed,
    Unsolved,
    Occluded,
}

impl Stream {
    /// One measurement per period until told to stop.
    async fn run(mut self, mut source: impl PlantSource, mut stopped: oneshot::Receiver<()>) {
        let mut ticks = tokio::time::interval(Duration::from_secs_f64(1.0 / self.streams.rate_hz));
        ticks.set_missed_tick_behavior(MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = &mut stopped => return,
                _ = ticks.tick() => {}
            }
            let outcome = self.measure_and_send(&source.sample());
            self.count(outcome);
        }
    }

    /// Measures the markers at `sample` and sends them, unless occluded or unsolved.
    fn measure_and_send(&mut self, sample: &PlantSample) -> Outcome {
        let occluded = self
            .streams
            .occluded_from_s
            .is_some_and(|from| sample.time_s >= from);
        if occluded {
            return Outcome::Occluded;
        }
        let time = Duration::try_from_secs_f64(sample.time_s)
            .ok()
            .and_then(Timestamp::from_duration);
        let (Some(time), Some(poses)) = (time, self.tracker.measure(&sample.positions_m)) else {
            return Outcome::Unsolved;
        };
        match self.send(&poses, time) {
            Ok(()) => Outcome::Streamed,
            Err(_) => Outcome::Unsolved,
        }
    }

    /// Both markers with one timestamp, as a tracker measures them in one frame.
    fn send(&self, poses: &MarkerPoses, time: Timestamp) -> Result<(), EncodeError> {
        self.publisher.publish(&poses.base, time)?;
        self.publisher
            .publish_as(&self.streams.tip_device, &poses.tip, time)?;
        Ok(())
    }

    fn count(&self, outcome: Outcome) {
        let mut counts = lock(&self.counts);
        counts.samples += 1;
        match outcome {
            Outcome::Streamed => counts.streamed += 1,
            Outcome::Unsolved => counts.unsolved += 1,
            Outcome::Occluded => counts.occluded += 1,
        }
        counts.solves = self.tracker.solve_counts();
        counts.clients = self.publisher.stats().accepted;
    }
}
