//! A live view for Foxglove: a Foxglove WebSocket server (the `foxglove` crate's,
//! subprotocol `foxglove.sdk.v1`) with raw channels that mirror a log's — the same
//! topics, schemas, encodings, bytes and log times. Open it in Foxglove with *Open
//! connection → Foxglove WebSocket → `ws://localhost:PORT`*.
//!
//! Used by the daemon (`fpr-daemon --foxglove PORT`: its log thread hands each record
//! to it, off the control loop, [`crate::log`]) and by the simulator (`fpr fly --live`,
//! `fpr_sim::live`). [`Live`] owns the server and one raw channel per log channel, in its
//! own `foxglove::Context` (two live views in one process do not mix). The server sends
//! a message only to the clients subscribed to its topic (none: nothing is sent) and
//! drops messages for a client whose queue is full ([`Live::start`]'s backlog) rather
//! than wait for it.
//!
//! Not hand-written: the server and the protocol are the foxglove crate's (tokio), built
//! with this crate's `live` feature (default).

use foxglove::websocket::{Capability, ChannelView, Client, ServerListener};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Why the live server could not start.
#[derive(Debug)]
pub struct LiveError {
    /// The address asked for, `host:port`.
    pub address: String,
    /// The server's error (e.g. the port is in use).
    pub reason: String,
}

impl fmt::Display for LiveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "live view: cannot serve on {}: {}", self.address, self.reason)
    }
}

impl std::error::Error for LiveError {}

/// The live server and its channels (see the [module documentation](self)).
pub struct Live {
    ctx: Arc<Context>,
    subscriptions: Arc<Subscriptions>,
    server: Option<WebSocketServerHandle>,
    /// Indexed by the MCAP channel id of the log.
    channels: Vec<Option<Arc<RawChannel>>>,
}

impl fmt::Debug for Live {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Live")
            .field("port", &self.port())
            .finish_non_exhaustive()
    }
}

/// Counts the clients' subscriptions (the server's listener).
#[derive(Debug, Default)]
struct Subscriptions(AtomicUsize);

impl ServerListener for Subscriptions {
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        self.0.fetch_add(1, Ordering::Relaxed);
    }
    fn on_unsubscribe(&self, _client: Client, _channel: ChannelView) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

impl Live {
    /// Starts a server on `host:port` (`port` 0: any free port, see [`Live::port`]),
    /// named `fpr`, with the time capability (clients follow the flight's simulated
    /// time) and a backlog of `backlog` messages per client.
    pub fn start(host: &str, port: u16, backlog: usize) -> Result<Self, LiveError> {
        let ctx = Context::new();
        let subscriptions = Arc::new(Subscriptions::default());
        let server = WebSocketServer::new()
            .listener(subscriptions.clone())
            .name("fpr")
            .bind(host, port)
            .capabilities([Capability::Time])
            .message_backlog_size(backlog.max(1))
            .context(&ctx)
            .start_blocking()
            .map_err(|e| LiveError {
                address: format!("{host}:{port}"),
                reason: e.to_string(),
            })?;
        Ok(Self {
            ctx,
            subscriptions,
            server: Some(server),
            channels: Vec::new(),
        })
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, |s| s.port())
    }

    /// Connected clients.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    /// Subscriptions of the connected clients to channels (one per client and channel).
    pub fn subscriptions(&self) -> usize {
        self.subscriptions.0.load(Ordering::Relaxed)
    }

    /// Advertises the log channel `id` (`topic`, message `encoding`, schema `name`,
    /// `schema_encoding` and `data`, as written in the MCAP file).
    pub fn add_channel(
        &mut self,
        id: u16,
        topic: &str,
        encoding: &str,
        schema: (&str, &str, &[u8]),
    ) -> Result<(), LiveError> {
        let ch = ChannelBuilder::new(topic)
            .context(&self.ctx)
            .message_encoding(encoding)
            .schema(Schema::new(schema.0, schema.1, schema.2.to_vec()))
            .metadata(BTreeMap::new())
            .build_raw()
            .map_err(|e| LiveError {
                address: format!("port {}", self.port()),
                reason: format!("channel {topic}: {e}"),
            })?;
        let k = id as usize;
        if self.channels.len() <= k {
            self.channels.resize(k + 1, None);
        }
        self.channels[k] = Some(ch);
        Ok(())
    }

    /// Sends the message `data` of log channel `id`, log time `log_time_ns` (simulated
    /// time, ns), to the clients subscribed to it; and the time to every client.
    pub fn log(&self, id: u16, data: &[u8], log_time_ns: u64) {
        if let Some(Some(ch)) = self.channels.get(id as usize) {
            ch.log_with_meta(
                data,
                PartialMetadata {
                    log_time: Some(log_time_ns),
                },
            );
        }
    }

    /// Broadcasts the flight's simulated time, ns (the clients' playback clock).
    pub fn time(&self, ns: u64) {
        if let Some(s) = &self.server {
            s.broadcast_time(ns);
        }
    }

    /// Stops the server (also on drop), after the messages already queued are sent.
    pub fn stop(&mut self) {
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        self.stop();
    }
}
