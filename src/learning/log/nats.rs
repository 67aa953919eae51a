//! The NATS JetStream log: one stream, `FECHNER_LOG`, subjects
//! `fechner.log.<hex of the log name>`, file storage. Every replica appends
//! what it takes (a message per entry, [`Entry::encode`] as its payload) and
//! follows its libraries' subjects from the start (or its snapshot) in
//! stream order; the stream sequence is an entry's position. No replica
//! leads: the stream orders the appends, and every replica applies the same
//! entries in the same order.
//!
//! An append is acknowledged once the stream has stored it (the publish
//! acknowledgement), and retried with the same `Nats-Msg-Id` (the client's
//! idempotency key, or one made here) while the broker is away, so that the
//! stream's duplicate window (2 minutes) keeps a retried message from being
//! stored twice.

use super::{Entry, LogError};
use async_nats::jetstream::{self, consumer, stream};
use futures_util::StreamExt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The stream's name.
pub const STREAM: &str = "FECHNER_LOG";
/// Its subjects.
pub const SUBJECTS: &str = "fechner.log.>";
/// How long an append is retried while the broker does not acknowledge it.
pub const APPEND_DEADLINE: Duration = Duration::from_secs(8);

/// A connection to the stream.
#[derive(Clone)]
pub struct NatsLog {
    js: jetstream::Context,
    addr: String,
    replica: String,
    counter: Arc<AtomicU64>,
}

impl std::fmt::Debug for NatsLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "NatsLog({})", self.addr)
    }
}

/// The subject of log `name`.
pub fn subject(name: &str) -> String {
    let hex: String = name.bytes().map(|b| format!("{b:02x}")).collect();
    format!("fechner.log.{hex}")
}

impl NatsLog {
    /// Connects to the broker at `addr` (HOST:PORT) and makes the stream
    /// if it does not exist.
    ///
    /// # Errors
    /// The broker cannot be reached, or has no JetStream.
    pub async fn connect(addr: &str) -> Result<NatsLog, String> {
        let client = async_nats::ConnectOptions::new()
            .connection_timeout(Duration::from_secs(5))
            .retry_on_initial_connect()
            .connect(addr)
            .await
            .map_err(|e| format!("cannot connect to NATS at {addr}: {e}"))?;
        let js = jetstream::new(client);
        let config = stream::Config {
            name: STREAM.to_string(),
            subjects: vec![SUBJECTS.to_string()],
            storage: stream::StorageType::File,
            duplicate_window: Duration::from_secs(120),
            ..Default::default()
        };
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            match js.get_or_create_stream(config.clone()).await {
                Ok(_) => break,
                Err(e) if Instant::now() < deadline => {
                    tracing::warn!(error = %e, "the NATS stream is not ready; retrying");
                    tokio::time::sleep(Duration::from_millis(250)).await;
                }
                Err(e) => {
                    return Err(format!(
                        "NATS at {addr} has no usable JetStream stream {STREAM} (start nats-server with -js): {e}"
                    ))
                }
            }
        }
        let replica = crate::learning::bytes::random_hex();
        Ok(NatsLog {
            js,
            addr: addr.to_string(),
            replica,
            counter: Arc::new(AtomicU64::new(0)),
        })
    }

    /// The position of the last entry of log `name` (0 for none).
    ///
    /// # Errors
    /// The broker does not answer.
    pub async fn last_position(&self, name: &str) -> Result<u64, String> {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let stream = self.js.get_stream_no_info(STREAM).await;
            let got = match stream {
                Ok(s) => s.get_last_raw_message_by_subject(&subject(name)).await,
                Err(e) => {
                    if Instant::now() > deadline {
                        return Err(format!("cannot read the stream {STREAM}: {e}"));
                    }
                    tokio::time::sleep(Duration::from_millis(250)).await;
                    continue;
                }
            };
            match got {
                Ok(m) => return Ok(m.sequence),
                Err(e) if e.kind() == stream::LastRawMessageErrorKind::NoMessageFound => {
                    return Ok(0)
                }
                Err(e) if Instant::now() < deadline => {
                    tracing::warn!(error = %e, "cannot read the end of the log; retrying");
                    tokio::time::sleep(Duration::from_millis(250)).await;
                }
                Err(e) => return Err(format!("cannot read the end of log {name}: {e}")),
            }
        }
    }

    /// Appends `entry` to log `name`: its position once the stream has it,
    /// and whether it was there already (a duplicate of its `Nats-Msg-Id`).
    ///
    /// # Errors
    /// No acknowledgement within [`APPEND_DEADLINE`].
    pub async fn append(&self, name: &str, entry: &Entry) -> Result<(u64, bool), LogError> {
        let id = match entry {
            Entry::Batch { key: Some(k), .. } => format!("k:{name}:{k}"),
            _ => format!(
                "r:{}:{}",
                self.replica,
                self.counter.fetch_add(1, Ordering::Relaxed)
            ),
        };
        let payload = bytes::Bytes::from(entry.encode());
        let subject = subject(name);
        let deadline = Instant::now() + APPEND_DEADLINE;
        let mut last_error = String::new();
        while Instant::now() < deadline {
            let mut headers = async_nats::HeaderMap::new();
            headers.insert("Nats-Msg-Id", id.as_str());
            let sent = self
                .js
                .publish_with_headers(subject.clone(), headers, payload.clone())
                .await;
            let acked = match sent {
                Ok(ack) => tokio::time::timeout(Duration::from_secs(2), ack)
                    .await
                    .map_err(|_| "no acknowledgement within 2 s".to_string())
                    .and_then(|r| r.map_err(|e| e.to_string())),
                Err(e) => Err(e.to_string()),
            };
            match acked {
                Ok(ack) => return Ok((ack.sequence, ack.duplicate)),
                Err(e) => {
                    last_error = e;
                    tokio::time::sleep(Duration::from_millis(200)).await;
                }
            }
        }
        Err(LogError(format!(
            "the NATS log at {} did not acknowledge the batch within {} s ({last_error}); it may or may not be stored: send it again with the same Idempotency-Key",
            self.addr,
            APPEND_DEADLINE.as_secs()
        )))
    }

    /// Follows log `name` from position `from` on, sending each entry to
    /// `sink` in stream order, until `sink` is dropped. Reconnects, and
    /// starts again after the last position sent, whatever goes wrong.
    pub async fn follow(self, name: String, from: u64, sink: super::embedded::Sink) {
        let mut next = from.max(1);
        loop {
            match self.follow_once(&name, &mut next, &sink).await {
                Ok(()) => return,
                Err(e) => {
                    tracing::warn!(log = %name, error = %e, "following the NATS log failed; starting again");
                    tokio::time::sleep(Duration::from_millis(250)).await;
                }
            }
        }
    }

    /// One consumer's life: `Ok` when the sink is gone.
    async fn follow_once(
        &self,
        name: &str,
        next: &mut u64,
        sink: &super::embedded::Sink,
    ) -> Result<(), String> {
        let stream = self
            .js
            .get_stream_no_info(STREAM)
            .await
            .map_err(|e| e.to_string())?;
        let consumer = stream
            .create_consumer(consumer::pull::OrderedConfig {
                filter_subject: subject(name),
                deliver_policy: consumer::DeliverPolicy::ByStartSequence {
                    start_sequence: *next,
                },
                ..Default::default()
            })
            .await
            .map_err(|e| e.to_string())?;
        let mut messages = consumer.messages().await.map_err(|e| e.to_string())?;
        while let Some(msg) = messages.next().await {
            let msg = msg.map_err(|e| e.to_string())?;
            let pos = msg.info().map_err(|e| e.to_string())?.stream_sequence;
            if pos < *next {
                continue;
            }
            *next = pos + 1;
            match Entry::decode(&msg.payload) {
                Some(entry) => {
                    if sink.send((pos, entry)).is_err() {
                        return Ok(());
                    }
                }
                None => {
                    tracing::error!(log = %name, position = pos, "a log entry does not decode; passed over")
                }
            }
        }
        Err("the consumer ended".into())
    }
}
