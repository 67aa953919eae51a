//! The embedded log: a redb database, `log.redb` in the data directory.
//!
//! redb (a pure-Rust, crash-safe B-tree store with ACID transactions)
//! rather than a hand-written append file: a torn write at a crash, a
//! checksum per page and the atomic update of the log and its counters
//! together are its job, tested there. Tables:
//!
//! | table | key | value |
//! |---|---|---|
//! | `entries` | (log name, position) | the entry's bytes ([`Entry::encode`]) |
//! | `meta` | log name | (last position, last transition sequence) |
//! | `keys` | (log name, idempotency key) | (position, first sequence, last sequence) |
//!
//! One thread writes. It takes every append waiting when it is free, stores
//! them in one write transaction with [`Durability::Immediate`] (fsync on
//! commit), and only then acknowledges them and hands them to the
//! libraries' appliers, in position order: group commit, so that many small
//! concurrent batches cost one fsync. A transaction that fails (a full or
//! unwritable disk) stores nothing: every append in it is refused, and the
//! next one reopens the database.

use super::{Appended, Entry, LogError};
use redb::{Database, Durability, ReadableTable, TableDefinition};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};

const ENTRIES: TableDefinition<(&str, u64), &[u8]> = TableDefinition::new("entries");
const META: TableDefinition<&str, (u64, u64)> = TableDefinition::new("meta");
const KEYS: TableDefinition<(&str, &str), (u64, u64, u64)> = TableDefinition::new("keys");

/// Where an applier gets the entries of its log as they are committed:
/// `(position, entry)`, in position order.
pub type Sink = mpsc::Sender<(u64, Entry)>;

/// The reply to one append.
pub type Reply = tokio::sync::oneshot::Sender<Result<Appended, LogError>>;

enum Request {
    Append {
        name: String,
        entry: Entry,
        reply: Reply,
    },
    Register {
        name: String,
        sink: Sink,
    },
}

/// Most appends one transaction takes.
const GROUP_MAX: usize = 512;

/// The embedded log of one data directory.
#[derive(Debug, Clone)]
pub struct EmbeddedLog {
    tx: mpsc::Sender<Request>,
    db: Arc<Mutex<Option<Arc<Database>>>>,
    failure: Option<String>,
}

impl std::fmt::Debug for Request {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Request::Append { name, .. } => write!(f, "Append({name})"),
            Request::Register { name, .. } => write!(f, "Register({name})"),
        }
    }
}

fn open_db(path: &Path) -> Result<Database, String> {
    let db = Database::create(path).map_err(|e| e.to_string())?;
    // Make the tables, so that readers find them.
    let txn = db.begin_write().map_err(|e| e.to_string())?;
    {
        txn.open_table(ENTRIES).map_err(|e| e.to_string())?;
        txn.open_table(META).map_err(|e| e.to_string())?;
        txn.open_table(KEYS).map_err(|e| e.to_string())?;
    }
    txn.commit().map_err(|e| e.to_string())?;
    Ok(db)
}

impl EmbeddedLog {
    /// The log of `dir` (created if missing). Never fails: where the
    /// directory or the database cannot be opened, every append is refused
    /// with [`EmbeddedLog::unavailable`]'s reason.
    pub fn open(dir: &Path) -> EmbeddedLog {
        let path = dir.join("log.redb");
        let opened = std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create the data directory {}: {e}", dir.display()))
            .and_then(|()| {
                open_db(&path).map_err(|e| format!("cannot open the log {}: {e}", path.display()))
            });
        let (db, failure) = match opened {
            Ok(db) => (Some(Arc::new(db)), None),
            Err(e) => (None, Some(e)),
        };
        let db = Arc::new(Mutex::new(db));
        let (tx, rx) = mpsc::channel();
        let writer = Writer {
            db: Arc::clone(&db),
            path,
            failure: failure.clone(),
            counters: HashMap::new(),
            sinks: HashMap::new(),
        };
        let spawned = std::thread::Builder::new()
            .name("fechner-log".into())
            .spawn(move || writer.run(&rx));
        let failure = match spawned {
            Ok(_) => failure,
            Err(e) => Some(format!("cannot start the log writer: {e}")),
        };
        EmbeddedLog { tx, db, failure }
    }

    /// Why the log could not be opened at start, if it could not: learning
    /// is then refused (503) until the server is restarted.
    pub fn unavailable(&self) -> Option<&str> {
        self.failure.as_deref()
    }

    fn db(&self) -> Result<Arc<Database>, String> {
        self.db
            .lock()
            .map_err(|_| "the log is unusable".to_string())?
            .clone()
            .ok_or_else(|| {
                self.failure
                    .clone()
                    .unwrap_or_else(|| "the log is not open".into())
            })
    }

    /// Hands the entries of log `name` committed from now on to `sink`.
    pub fn register(&self, name: &str, sink: Sink) {
        let _ = self.tx.send(Request::Register {
            name: name.to_string(),
            sink,
        });
    }

    /// The last position and transition sequence of log `name` (0, 0 for
    /// an empty one).
    ///
    /// # Errors
    /// The log cannot be read.
    pub fn last(&self, name: &str) -> Result<(u64, u64), String> {
        let db = self.db()?;
        let txn = db.begin_read().map_err(|e| e.to_string())?;
        let meta = txn.open_table(META).map_err(|e| e.to_string())?;
        Ok(meta
            .get(name)
            .map_err(|e| e.to_string())?
            .map_or((0, 0), |v| v.value()))
    }

    /// Calls `f` with every entry of log `name` at a position `>= from`, in
    /// order. An entry that does not decode is passed over (and logged).
    ///
    /// # Errors
    /// The log cannot be read.
    pub fn replay(
        &self,
        name: &str,
        from: u64,
        mut f: impl FnMut(u64, Entry),
    ) -> Result<(), String> {
        let db = self.db()?;
        let txn = db.begin_read().map_err(|e| e.to_string())?;
        let entries = txn.open_table(ENTRIES).map_err(|e| e.to_string())?;
        for item in entries
            .range((name, from)..=(name, u64::MAX))
            .map_err(|e| e.to_string())?
        {
            let (k, v) = item.map_err(|e| e.to_string())?;
            let pos = k.value().1;
            match Entry::decode(v.value()) {
                Some(e) => f(pos, e),
                None => tracing::error!(
                    log = name,
                    position = pos,
                    "a log entry does not decode; passed over"
                ),
            }
        }
        Ok(())
    }

    /// Appends `entry` to log `name`; the reply comes once it is durable
    /// (or refused, with nothing stored).
    pub fn append(
        &self,
        name: &str,
        entry: Entry,
    ) -> tokio::sync::oneshot::Receiver<Result<Appended, LogError>> {
        let (reply, rx) = tokio::sync::oneshot::channel();
        if let Some(f) = &self.failure {
            let _ = reply.send(Err(LogError(f.clone())));
            return rx;
        }
        if let Err(mpsc::SendError(Request::Append { reply, .. })) = self.tx.send(Request::Append {
            name: name.to_string(),
            entry,
            reply,
        }) {
            let _ = reply.send(Err(LogError("the log writer has stopped".into())));
        }
        rx
    }
}

struct Writer {
    db: Arc<Mutex<Option<Arc<Database>>>>,
    path: PathBuf,
    failure: Option<String>,
    /// (last position, last sequence) of each log touched, as committed.
    counters: HashMap<String, (u64, u64)>,
    sinks: HashMap<String, Sink>,
}

/// What one append of a group became.
enum Outcome {
    Stored { pos: u64, range: Appended },
    Duplicate(Appended),
}

impl Writer {
    fn run(mut self, rx: &mpsc::Receiver<Request>) {
        while let Ok(first) = rx.recv() {
            let mut group = Vec::new();
            let mut pending = Some(first);
            while let Some(req) = pending.take() {
                match req {
                    Request::Register { name, sink } => {
                        self.sinks.insert(name, sink);
                    }
                    Request::Append { name, entry, reply } => group.push((name, entry, reply)),
                }
                if group.len() < GROUP_MAX {
                    pending = rx.try_recv().ok();
                }
            }
            if !group.is_empty() {
                self.commit_group(group);
            }
        }
    }

    fn database(&mut self) -> Result<Arc<Database>, String> {
        if let Some(f) = &self.failure {
            return Err(f.clone());
        }
        let mut slot = self
            .db
            .lock()
            .map_err(|_| "the log is unusable".to_string())?;
        if let Some(db) = slot.as_ref() {
            return Ok(Arc::clone(db));
        }
        // A failed commit dropped it: open it again.
        let db = Arc::new(
            open_db(&self.path)
                .map_err(|e| format!("cannot reopen the log {}: {e}", self.path.display()))?,
        );
        *slot = Some(Arc::clone(&db));
        Ok(db)
    }

    fn commit_group(&mut self, group: Vec<(String, Entry, Reply)>) {
        let result = self.write(&group);
        match result {
            Ok(outcomes) => {
                for ((name, entry, reply), outcome) in group.into_iter().zip(outcomes) {
                    match outcome {
                        Outcome::Stored { pos, range } => {
                            let _ = reply.send(Ok(range));
                            if let Some(sink) = self.sinks.get(&name) {
                                let _ = sink.send((pos, entry));
                            }
                        }
                        Outcome::Duplicate(range) => {
                            let _ = reply.send(Ok(range));
                        }
                    }
                }
            }
            Err(e) => {
                // Nothing was stored: forget the counters (they are read
                // again from the database), drop the database (reopened by
                // the next append) and refuse every append of the group.
                self.counters.clear();
                if let Ok(mut slot) = self.db.lock() {
                    *slot = None;
                }
                tracing::error!(error = %e, "the log could not store a group of appends");
                for (_, _, reply) in group {
                    let _ = reply.send(Err(LogError(e.clone())));
                }
            }
        }
    }

    fn write(&mut self, group: &[(String, Entry, Reply)]) -> Result<Vec<Outcome>, String> {
        let db = self.database()?;
        let map =
            |e: redb::Error| format!("the log {} cannot be written: {e}", self.path.display());
        let mut txn = db.begin_write().map_err(|e| map(e.into()))?;
        txn.set_durability(Durability::Immediate);
        let mut counters = self.counters.clone();
        let mut outcomes = Vec::with_capacity(group.len());
        {
            let mut entries = txn.open_table(ENTRIES).map_err(|e| map(e.into()))?;
            let mut meta = txn.open_table(META).map_err(|e| map(e.into()))?;
            let mut keys = txn.open_table(KEYS).map_err(|e| map(e.into()))?;
            for (name, entry, _) in group {
                if let Entry::Batch { key: Some(key), .. } = entry {
                    let seen = keys
                        .get((name.as_str(), key.as_str()))
                        .map_err(|e| map(e.into()))?
                        .map(|v| v.value());
                    if let Some((_, first, last)) = seen {
                        outcomes.push(Outcome::Duplicate(Appended {
                            first,
                            last,
                            duplicate: true,
                        }));
                        continue;
                    }
                }
                let (pos, seq) = match counters.get(name) {
                    Some(&c) => c,
                    None => meta
                        .get(name.as_str())
                        .map_err(|e| map(e.into()))?
                        .map_or((0, 0), |v| v.value()),
                };
                let pos = pos + 1;
                let range = Appended {
                    first: seq + 1,
                    last: seq + entry.len() as u64,
                    duplicate: false,
                };
                entries
                    .insert((name.as_str(), pos), entry.encode().as_slice())
                    .map_err(|e| map(e.into()))?;
                if let Entry::Batch { key: Some(key), .. } = entry {
                    keys.insert(
                        (name.as_str(), key.as_str()),
                        (pos, range.first, range.last),
                    )
                    .map_err(|e| map(e.into()))?;
                }
                meta.insert(name.as_str(), (pos, range.last))
                    .map_err(|e| map(e.into()))?;
                counters.insert(name.clone(), (pos, range.last));
                outcomes.push(Outcome::Stored { pos, range });
            }
        }
        txn.commit().map_err(|e| map(e.into()))?;
        self.counters = counters;
        Ok(outcomes)
    }
}
