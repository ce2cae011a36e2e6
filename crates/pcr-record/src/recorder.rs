//! The recorder: the tick hands it messages without blocking; a writer thread writes
//! them to the MCAP file and the live view, finishing a chunk about once a second.
//!
//! Motion matters more than the record: when writing the file fails (a full disk, a
//! removed drive) the writer stops writing the file, keeps what it wrote, reports the
//! failure at once ([`Recorder::failure`], naming the file and the cause) and goes on
//! serving the live view; the session is never stopped by its recording.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::channel::{Channel, Message, MESSAGE_ENCODING, SCHEMA_ENCODING};
use crate::error::RecordError;
use crate::live::{LiveView, LiveViewConfig};

/// Name of the MCAP metadata record holding the session's key/values.
pub const SESSION_METADATA: &str = "pcr.session";
/// MCAP profile of the recordings (none of the ROS ones: plain JSON channels).
pub const PROFILE: &str = "";

/// What to record where.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderConfig {
    /// The MCAP file to write (created or truncated); `None` records no file.
    pub path: Option<PathBuf>,
    /// The live view; `None` (the default) starts no server.
    pub live_view: Option<LiveViewConfig>,
    /// Messages that may wait for the writer; beyond that they are dropped and counted.
    pub queue_capacity: usize,
    /// How often the current chunk is finished and the file flushed.
    pub flush_interval: Duration,
    /// Key/values written as the `pcr.session` metadata record (config path, start
    /// time, versions, ...).
    pub session: BTreeMap<String, String>,
}

impl Default for RecorderConfig {
    /// No file, no live view, a queue of 4096 messages (several seconds at 25 Hz),
    /// flushed every second.
    fn default() -> Self {
        Self {
            path: None,
            live_view: None,
            queue_capacity: 4096,
            flush_interval: Duration::from_secs(1),
            session: BTreeMap::new(),
        }
    }
}

/// What a finished recorder wrote.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RecordStats {
    /// Messages written, per channel topic.
    pub written: BTreeMap<&'static str, u64>,
    /// Messages dropped because the queue was full (or the writer had stopped).
    pub dropped: u64,
    /// Why writing the file stopped before the end (file and cause), if it did: the
    /// messages counted in `written` up to then are in the file.
    pub failure: Option<String>,
}

impl RecordStats {
    /// Messages written on all channels.
    pub fn total_written(&self) -> u64 {
        self.written.values().sum()
    }
}

/// A message the writer thread serialises.
trait Encode: Send {
    fn encode(&self) -> serde_json::Result<Vec<u8>>;
}

impl<M: Message> Encode for M {
    fn encode(&self) -> serde_json::Result<Vec<u8>> {
        serde_json::to_vec(self)
    }
}

/// One message on its way to the writer thread.
struct Entry {
    channel: Channel,
    sequence: u32,
    t_ns: u64,
    message: Box<dyn Encode>,
}

/// Records messages to an MCAP file and/or the live view; see the crate docs.
pub struct Recorder {
    sender: Option<SyncSender<Entry>>,
    worker: Option<JoinHandle<Result<RecordStats, RecordError>>>,
    sequences: [AtomicU32; Channel::ALL.len()],
    dropped: Arc<AtomicU64>,
    failure: Failure,
    live_view_port: Option<u16>,
}

/// The file's write failure, set once by the writer thread, read by anyone.
type Failure = Arc<Mutex<Option<String>>>;

/// A handle that tells whether the recorder's file failed, for whoever shows the
/// operator the session's health (the status line); cheap to clone and to ask.
#[derive(Debug, Clone, Default)]
pub struct FailureProbe(Failure);

impl FailureProbe {
    /// Why writing the file failed (`file: cause`), once it has.
    pub fn failure(&self) -> Option<String> {
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("dropped", &self.dropped())
            .field("live_view_port", &self.live_view_port)
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Creates the file (with every channel and its schema, and the session metadata),
    /// starts the live view if configured, and spawns the writer thread.
    pub fn start(config: RecorderConfig) -> Result<Self, RecordError> {
        let file = match &config.path {
            Some(path) => Some(McapFile::create(path, &config.session)?),
            None => None,
        };
        let live = config.live_view.map(LiveView::start).transpose()?;
        let live_view_port = live.as_ref().map(LiveView::port);
        let (sender, receiver) = mpsc::sync_channel(config.queue_capacity.max(1));
        let dropped = Arc::new(AtomicU64::new(0));
        let failure = Failure::default();
        let sinks = Sinks {
            file,
            live,
            unencodable: Arc::clone(&dropped),
            failure: Arc::clone(&failure),
        };
        let interval = config.flush_interval;
        let worker = std::thread::Builder::new()
            .name("pcr-recorder".into())
            .spawn(move || sinks.run(&receiver, interval))
            .map_err(|e| RecordError::Writer(e.to_string()))?;
        Ok(Self {
            sender: Some(sender),
            worker: Some(worker),
            sequences: std::array::from_fn(|_| AtomicU32::new(0)),
            dropped,
            failure,
            live_view_port,
        })
    }

    /// Why writing the file failed (`file: cause`), once it has: the recorder then
    /// writes no more to the file and still serves the live view.
    pub fn failure(&self) -> Option<String> {
        self.failure_probe().failure()
    }

    /// A handle on [`Recorder::failure`] that outlives borrowing the recorder.
    pub fn failure_probe(&self) -> FailureProbe {
        FailureProbe(Arc::clone(&self.failure))
    }

    /// Queues a copy of `message` for its channel (the writer thread serialises it).
    /// Never blocks: when the queue is full (or the writer stopped on an error) the
    /// message is dropped, counted, and `false` returned. Its sequence number is taken
    /// either way, so a drop shows as a gap in the file.
    pub fn record<M: Message>(&self, message: &M) -> bool {
        let channel = M::CHANNEL;
        let sequence = self.sequences[channel.index()].fetch_add(1, Ordering::Relaxed);
        let queued = self.sender.as_ref().is_some_and(|sender| {
            let entry = Entry {
                channel,
                sequence,
                t_ns: message.t_ns(),
                message: Box::new(message.clone()),
            };
            match sender.try_send(entry) {
                Ok(()) => true,
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => false,
            }
        });
        if !queued {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        queued
    }

    /// Messages dropped so far (queue full, writer stopped, or not serialisable).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The port the live view listens on, when it runs.
    pub fn live_view_port(&self) -> Option<u16> {
        self.live_view_port
    }

    /// Writes everything queued, then the summary, index and footer, so the file is a
    /// complete MCAP; stops the live view.
    pub fn finish(mut self) -> Result<RecordStats, RecordError> {
        self.stop()
    }

    fn stop(&mut self) -> Result<RecordStats, RecordError> {
        drop(self.sender.take());
        let mut stats = match self.worker.take() {
            Some(worker) => worker
                .join()
                .map_err(|_| RecordError::Writer("panicked".into()))??,
            None => RecordStats::default(),
        };
        stats.dropped = self.dropped();
        stats.failure = self.failure();
        Ok(stats)
    }
}

impl Drop for Recorder {
    /// Finishes the file if [`Recorder::finish`] was not called (errors are lost then).
    fn drop(&mut self) {
        if self.worker.is_some() {
            // Nobody is left to report an error to.
            let _ = self.stop();
        }
    }
}

/// Where the writer thread puts messages. Dropping it stops the live view.
struct Sinks {
    /// `None` when no file was asked for, or after writing it failed.
    file: Option<McapFile>,
    live: Option<LiveView>,
    /// The recorder's drop counter: a message serde_json refuses is dropped too.
    unencodable: Arc<AtomicU64>,
    failure: Failure,
}

impl Sinks {
    /// The writer thread: writes until every sender is gone, flushing each `interval`.
    fn run(
        mut self,
        receiver: &Receiver<Entry>,
        interval: Duration,
    ) -> Result<RecordStats, RecordError> {
        let mut written = [0u64; Channel::ALL.len()];
        let mut next_flush = Instant::now() + interval;
        loop {
            let wait = next_flush.saturating_duration_since(Instant::now());
            match receiver.recv_timeout(wait) {
                Ok(entry) => match entry.message.encode() {
                    Ok(data) => {
                        if self.write(&entry, &data) {
                            written[entry.channel.index()] += 1;
                        }
                    }
                    Err(_) => {
                        self.unencodable.fetch_add(1, Ordering::Relaxed);
                    }
                },
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            if Instant::now() >= next_flush {
                let flushed = self.file.as_mut().map_or(Ok(()), McapFile::flush);
                self.fail_on(flushed);
                next_flush = Instant::now() + interval;
            }
        }
        drop(self.live.take());
        if let Some(file) = self.file.take() {
            file.finish()?;
        }
        let written = Channel::ALL
            .into_iter()
            .map(|c| (c.topic(), written[c.index()]))
            .collect();
        Ok(RecordStats {
            written,
            dropped: 0,
            failure: None,
        })
    }

    /// Publishes to the live view and writes to the file; true when it is in the file.
    fn write(&mut self, entry: &Entry, data: &[u8]) -> bool {
        if let Some(live) = &self.live {
            live.publish(entry.channel, entry.t_ns, data);
        }
        let Some(file) = &mut self.file else {
            return false;
        };
        let result = file.write(entry, data);
        self.fail_on(result)
    }

    /// On an error: stop writing the file (keeping what is in it) and report why.
    /// True when there was none.
    fn fail_on(&mut self, result: Result<(), RecordError>) -> bool {
        let Err(e) = result else {
            return true;
        };
        // Dropping the writer tries to finish the file; on a full disk that fails too,
        // and `recover` restores what the chunks already written hold.
        self.file = None;
        *self
            .failure
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(e.to_string());
        false
    }
}

/// An MCAP file being written.
struct McapFile {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channel_ids: [u16; Channel::ALL.len()],
}

impl McapFile {
    fn create(path: &Path, session: &BTreeMap<String, String>) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|e| RecordError::io(path, e))?;
        let failed = |source| RecordError::Write {
            path: path.to_path_buf(),
            source,
        };
        let mut writer = mcap::WriteOptions::new()
            .profile(PROFILE)
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .create(BufWriter::new(file))
            .map_err(failed)?;
        let mut channel_ids = [0u16; Channel::ALL.len()];
        for channel in Channel::ALL {
            let schema_id = writer
                .add_schema(
                    channel.schema_name(),
                    SCHEMA_ENCODING,
                    &channel.schema_json(),
                )
                .map_err(failed)?;
            channel_ids[channel.index()] = writer
                .add_channel(
                    schema_id,
                    channel.topic(),
                    MESSAGE_ENCODING,
                    &BTreeMap::new(),
                )
                .map_err(failed)?;
        }
        writer
            .write_metadata(&mcap::records::Metadata {
                name: SESSION_METADATA.into(),
                metadata: session.clone(),
            })
            .map_err(failed)?;
        // On disk at once: a crash before the first periodic flush still leaves a file
        // whose channels and schemas `recover` can read.
        writer.flush().map_err(failed)?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            channel_ids,
        })
    }

    fn write(&mut self, entry: &Entry, data: &[u8]) -> Result<(), RecordError> {
        let header = mcap::records::MessageHeader {
            channel_id: self.channel_ids[entry.channel.index()],
            sequence: entry.sequence,
            log_time: entry.t_ns,
            publish_time: entry.t_ns,
        };
        let written = self.writer.write_to_known_channel(&header, data);
        written.map_err(|source| self.error(source))
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        let flushed = self.writer.flush();
        flushed.map_err(|source| self.error(source))
    }

    fn error(&self, source: mcap::McapError) -> RecordError {
        RecordError::Write {
            path: self.path.clone(),
            source,
        }
    }

    fn finish(mut self) -> Result<(), RecordError> {
        let finished = self.writer.finish();
        finished.map_err(|source| self.error(source))?;
        self.writer
            .into_inner()
            .into_inner()
            .map_err(|e| RecordError::io(&self.path, e.into_error()))?
            .sync_all()
            .map_err(|e| RecordError::io(&self.path, e))
    }
}
