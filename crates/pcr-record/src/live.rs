//! The Foxglove live view: a WebSocket server on loopback publishing the recording's
//! channels, with the same JSON bytes and schemas as the file. The SDK's server listens
//! on an internal loopback port behind [`crate::subprotocol`]'s gate on the public one,
//! so that clients of both names of the protocol connect.

use std::sync::Arc;

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};

use crate::channel::{Channel, MESSAGE_ENCODING, SCHEMA_ENCODING};
use crate::error::RecordError;
use crate::subprotocol::Gate;

/// The only address the live view binds: it is for the operator's own machine.
pub const LOOPBACK: &str = "127.0.0.1";

/// Settings of the live view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LiveViewConfig {
    /// TCP port on 127.0.0.1; 0 picks a free one (see [`crate::Recorder::live_view_port`]).
    pub port: u16,
}

impl Default for LiveViewConfig {
    /// Foxglove's default WebSocket port.
    fn default() -> Self {
        Self { port: 8765 }
    }
}

/// A running live-view server and its channels.
pub(crate) struct LiveView {
    /// The public port's gate (stopped first when dropped: no new clients).
    gate: Option<Gate>,
    /// Owns the channels: they are removed from the server when it is dropped.
    _context: Arc<Context>,
    /// Taken when the view is dropped: the server stops then.
    server: Option<foxglove::WebSocketServerHandle>,
    channels: Vec<Arc<RawChannel>>,
}

impl LiveView {
    /// Starts the server and registers every channel.
    ///
    /// The SDK's blocking start panics inside an async context, so the server is started
    /// from a fresh thread; it then runs on the SDK's own runtime, whatever the caller's.
    pub(crate) fn start(config: LiveViewConfig) -> Result<Self, RecordError> {
        std::thread::Builder::new()
            .name("pcr-live-view-start".into())
            .spawn(move || Self::start_here(config))
            .map_err(|e| RecordError::LiveView(format!("cannot spawn: {e}")))?
            .join()
            .map_err(|_| RecordError::LiveView("the start thread panicked".into()))?
    }

    fn start_here(config: LiveViewConfig) -> Result<Self, RecordError> {
        let context = Context::new();
        let channels = Channel::ALL
            .into_iter()
            .map(|channel| {
                ChannelBuilder::new(channel.topic())
                    .message_encoding(MESSAGE_ENCODING)
                    .schema(Schema::new(
                        channel.schema_name(),
                        SCHEMA_ENCODING,
                        channel.schema_json(),
                    ))
                    .context(&context)
                    .build_raw()
                    .map_err(|e| RecordError::LiveView(format!("{}: {e}", channel.topic())))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let public = std::net::TcpListener::bind((LOOPBACK, config.port))
            .map_err(|e| RecordError::LiveView(format!("{LOOPBACK}:{}: {e}", config.port)))?;
        let server = WebSocketServer::new()
            .name("pcrd")
            .bind(LOOPBACK, 0)
            .context(&context)
            .start_blocking()
            .map_err(|e| RecordError::LiveView(format!("{LOOPBACK} (internal): {e}")))?;
        let internal = std::net::SocketAddr::from(([127, 0, 0, 1], server.port()));
        let gate = match Gate::start(public, internal) {
            Ok(gate) => gate,
            Err(e) => {
                // A dropped handle would leave the SDK's server running.
                drop(server.stop());
                return Err(RecordError::LiveView(format!(
                    "{LOOPBACK}:{}: {e}",
                    config.port
                )));
            }
        };
        Ok(Self {
            gate: Some(gate),
            _context: context,
            server: Some(server),
            channels,
        })
    }

    /// The public port.
    pub(crate) fn port(&self) -> u16 {
        self.gate.as_ref().map_or(0, Gate::port)
    }

    /// Publishes one message to the clients subscribed to `channel` (never blocks: the
    /// SDK drops the oldest messages of a slow client).
    pub(crate) fn publish(&self, channel: Channel, t_ns: u64, data: &[u8]) {
        if let Some(raw) = self.channels.get(channel.index()) {
            raw.log_with_meta(data, PartialMetadata::with_log_time(t_ns));
        }
    }
}

impl Drop for LiveView {
    /// Stops the server, disconnecting every client (a dropped handle alone would leave
    /// it running).
    fn drop(&mut self) {
        drop(self.gate.take());
        if let Some(server) = self.server.take() {
            drop(server.stop());
        }
    }
}
