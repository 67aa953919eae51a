//! Learning while serving: transitions in, estimates out, as new versions.
//!
//! Agents post transitions `(s, a, r, s', done, prob?)` to a library; each
//! batch is stored in the library's log before it is acknowledged; an
//! applier folds the log, in order, into the library's estimate; at
//! deterministic points of the log a publisher makes the library of the
//! estimate and the service swaps it in as a new version. A restart loads
//! the last snapshot and replays the rest; replicas sharing one log (NATS
//! JetStream) apply the same entries in the same order, so that the same
//! version is the same library, byte for byte, on each.
//!
//! - [`transition`]: a batch read and checked against a library; records.
//! - [`counts`], [`td`], [`estimate`]: the estimators, pure (also what
//!   `fechner learn` runs).
//! - `log`: the log (embedded redb; NATS JetStream with the `nats` feature).
//! - `snapshot`: snapshot files.
//! - `runtime`: the applier and the publisher of one library.
//! - [`Learning`]: every learning library of a server, started from its log.

pub(crate) mod bytes;
pub mod counts;
pub mod estimate;
pub(crate) mod log;
pub(crate) mod runtime;
pub(crate) mod snapshot;
pub mod td;
pub mod transition;

use estimate::{Base, Settings};
use log::embedded::EmbeddedLog;
use log::{log_name, Appended, Entry, LogError};
use runtime::{Applier, Cadence, Install, Slot, Stats};
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};
use transition::BatchLimits;

/// Where the log is kept (`--log`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LogTarget {
    /// redb in the data directory.
    Embedded,
    /// A NATS JetStream stream on this server (`nats://HOST:PORT`).
    Nats(String),
}

impl LogTarget {
    /// Parses `embedded` or `nats://HOST:PORT`.
    ///
    /// # Errors
    /// Anything else.
    pub fn parse(text: &str) -> Result<LogTarget, String> {
        if text == "embedded" {
            Ok(LogTarget::Embedded)
        } else if let Some(rest) = text.strip_prefix("nats://") {
            if rest.is_empty() {
                Err("nats:// needs HOST:PORT, e.g. nats://127.0.0.1:4222".into())
            } else {
                Ok(LogTarget::Nats(rest.to_string()))
            }
        } else {
            Err(format!(
                "{text:?} is not a log: give embedded or nats://HOST:PORT"
            ))
        }
    }

    /// The label of metrics and summaries: `embedded` or `nats`.
    pub fn label(&self) -> &'static str {
        match self {
            LogTarget::Embedded => "embedded",
            LogTarget::Nats(_) => "nats",
        }
    }
}

/// Settings of learning (the `--learn…` flags).
#[derive(Debug, Clone)]
pub struct LearnSettings {
    /// Where snapshots (and the embedded log) live.
    pub data_dir: PathBuf,
    /// Where the log is.
    pub log: LogTarget,
    /// Publish after every this many transitions (0: never by count).
    pub publish_every: u64,
    /// Publish when this long has passed with transitions unpublished
    /// (zero: never by time), through a marker in the log.
    pub publish_interval: Duration,
    /// Snapshot at a publish point once this many transitions have been
    /// applied since the last one.
    pub snapshot_every: u64,
    /// How estimates are made.
    pub estimate: Settings,
    /// What a batch may hold.
    pub limits: BatchLimits,
}

/// Default transitions between versions (`--publish-every`).
pub const DEFAULT_PUBLISH_EVERY: u64 = 10_000;
/// Default seconds after which unpublished transitions are published
/// (`--publish-interval`).
pub const DEFAULT_PUBLISH_INTERVAL_SECS: u64 = 10;
/// Default transitions between snapshots (`--snapshot-every`).
pub const DEFAULT_SNAPSHOT_EVERY: u64 = 100_000;

/// The log of every learning library of one server.
#[derive(Debug, Clone)]
enum Log {
    Embedded(EmbeddedLog),
    #[cfg(feature = "nats")]
    Nats(Box<log::nats::NatsLog>),
}

/// One learning library: what it learns from, its log, its counters.
#[derive(Debug)]
pub struct Learner {
    id: String,
    log_name: String,
    base: Arc<Base>,
    stats: Arc<Stats>,
    log: Log,
    #[cfg_attr(not(feature = "nats"), allow(dead_code))]
    ranges: Arc<Mutex<BTreeMap<u64, Appended>>>,
    #[cfg_attr(not(feature = "nats"), allow(dead_code))]
    applied_position: tokio::sync::watch::Receiver<u64>,
    marker_pending: AtomicBool,
}

/// What a learning library's summary shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct LearningSummary {
    /// Transitions applied to the estimate.
    pub transitions_applied: u64,
    /// The last sequence number known to be in the log.
    pub last_sequence: u64,
    /// The sequence the version in service was made at.
    pub version_sequence: u64,
    /// `embedded` or `nats`.
    pub log: &'static str,
}

impl Learner {
    /// The shipped library and how it learns.
    pub fn base(&self) -> &Base {
        &self.base
    }

    /// The library id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The counters.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// Stores a batch; the sequence numbers it got once it is durable.
    ///
    /// # Errors
    /// The log could not store it: nothing of it was stored (for the
    /// embedded log; for NATS, a batch whose append timed out may have
    /// been stored: send it again with the same idempotency key).
    pub async fn append(&self, entry: Entry) -> Result<Appended, LogError> {
        let n = entry.len() as u64;
        let result = match &self.log {
            Log::Embedded(log) => log
                .append(&self.log_name, entry)
                .await
                .unwrap_or_else(|_| Err(LogError("the log writer has stopped".into()))),
            #[cfg(feature = "nats")]
            Log::Nats(log) => match log.append(&self.log_name, &entry).await {
                Ok((pos, duplicate)) => self
                    .range_of(pos)
                    .await
                    .map(|r| Appended { duplicate, ..r }),
                Err(e) => Err(e),
            },
        };
        match &result {
            Ok(range) => {
                if !range.duplicate {
                    self.stats.accepted.fetch_add(n, Ordering::Relaxed);
                }
                self.stats.saw_sequence(range.last);
            }
            Err(_) => {
                self.stats.log_failures.fetch_add(1, Ordering::Relaxed);
            }
        }
        result
    }

    /// The sequence range of the batch at `pos`, once the applier has it.
    #[cfg(feature = "nats")]
    async fn range_of(&self, pos: u64) -> Result<Appended, LogError> {
        let mut applied = self.applied_position.clone();
        let waited =
            tokio::time::timeout(runtime::APPLY_WAIT, applied.wait_for(|&p| p >= pos)).await;
        if !matches!(waited, Ok(Ok(_))) {
            return Err(LogError(format!(
                "the batch is in the log (position {pos}) but this replica has not applied it within {} s: it is catching up; send it again with the same Idempotency-Key",
                runtime::APPLY_WAIT.as_secs()
            )));
        }
        self.ranges
            .lock()
            .ok()
            .and_then(|r| r.get(&pos).copied())
            .ok_or_else(|| {
                LogError(format!(
                    "the batch at position {pos} is too old to say its sequence numbers"
                ))
            })
    }

    /// The summary's learning fields.
    pub fn summary(&self) -> LearningSummary {
        LearningSummary {
            transitions_applied: self.stats.applied.load(Ordering::Relaxed),
            last_sequence: self.stats.last_sequence.load(Ordering::Relaxed),
            version_sequence: self.stats.version_sequence.load(Ordering::Relaxed),
            log: match self.log {
                Log::Embedded(_) => "embedded",
                #[cfg(feature = "nats")]
                Log::Nats(_) => "nats",
            },
        }
    }

    /// Appends a publish marker if a version is due on time: transitions
    /// applied and not published, the last version older than `interval`.
    async fn maybe_mark(&self, interval: Duration) {
        let applied = self.stats.applied.load(Ordering::Relaxed);
        let published = self.stats.version_sequence.load(Ordering::Relaxed);
        let last = self.stats.last_publish_at.lock().ok().and_then(|t| *t);
        let old = last.is_none_or_elapsed(interval);
        if applied > published && old && !self.marker_pending.swap(true, Ordering::AcqRel) {
            let result = match &self.log {
                Log::Embedded(log) => log
                    .append(&self.log_name, Entry::Publish)
                    .await
                    .unwrap_or_else(|_| Err(LogError("stopped".into()))),
                #[cfg(feature = "nats")]
                Log::Nats(log) => {
                    log.append(&self.log_name, &Entry::Publish)
                        .await
                        .map(|_| Appended {
                            first: 0,
                            last: 0,
                            duplicate: false,
                        })
                }
            };
            if let Err(e) = result {
                tracing::warn!(library = %self.id, error = %e, "cannot append a publish marker");
            }
            // A marker counts as the last publish for the interval.
            if let Ok(mut at) = self.stats.last_publish_at.lock() {
                *at = Some(Instant::now());
            }
            self.marker_pending.store(false, Ordering::Release);
        }
    }
}

trait Elapsed {
    fn is_none_or_elapsed(&self, d: Duration) -> bool;
}

impl Elapsed for Option<Instant> {
    fn is_none_or_elapsed(&self, d: Duration) -> bool {
        match self {
            None => true,
            Some(t) => t.elapsed() >= d,
        }
    }
}

/// Every learning library of a server.
#[derive(Debug)]
pub struct Learning {
    settings: LearnSettings,
    learners: HashMap<String, Arc<Learner>>,
    /// Libraries that cannot learn, and why.
    refused: HashMap<String, String>,
    /// Why the log is unavailable, if it is.
    failure: Option<String>,
}

impl Learning {
    /// Opens the log, and for each library that can learn recovers its
    /// estimate (snapshot, then the rest of its log), installs the version
    /// it is at through `install`, and starts its applier and publisher.
    /// Blocking: call it before serving, off the async threads (for NATS,
    /// `handle` runs the client).
    pub fn start(
        settings: LearnSettings,
        libraries: &[(String, Arc<crate::library::Library>)],
        install: Install,
        handle: &tokio::runtime::Handle,
    ) -> Learning {
        let mut out = Learning {
            settings: settings.clone(),
            learners: HashMap::new(),
            refused: HashMap::new(),
            failure: None,
        };
        let log = match &settings.log {
            LogTarget::Embedded => {
                let log = EmbeddedLog::open(&settings.data_dir);
                if let Some(f) = log.unavailable() {
                    out.failure = Some(f.to_string());
                }
                Log::Embedded(log)
            }
            #[cfg(feature = "nats")]
            LogTarget::Nats(addr) => match handle.block_on(log::nats::NatsLog::connect(addr)) {
                Ok(l) => Log::Nats(Box::new(l)),
                Err(e) => {
                    out.failure = Some(e);
                    return out;
                }
            },
            #[cfg(not(feature = "nats"))]
            LogTarget::Nats(_) => {
                out.failure = Some(
                    "this build has no NATS log (the nats feature): use --log embedded".into(),
                );
                return out;
            }
        };
        let _ = handle;
        if out.failure.is_some() {
            return out;
        }
        for (id, lib) in libraries {
            let base = match Base::new(Arc::clone(lib), settings.estimate) {
                Ok(b) => Arc::new(b),
                Err(e) => {
                    tracing::info!(library = %id, reason = %e, "this library does not learn");
                    out.refused.insert(id.clone(), e.to_string());
                    continue;
                }
            };
            match start_learner(id, base, &log, &settings, &install, handle) {
                Ok(l) => {
                    out.learners.insert(id.clone(), l);
                }
                Err(e) => {
                    tracing::error!(library = %id, error = %e, "cannot recover the library's log");
                    out.refused
                        .insert(id.clone(), format!("its log cannot be read: {e}"));
                }
            }
        }
        out
    }

    /// The settings.
    pub fn settings(&self) -> &LearnSettings {
        &self.settings
    }

    /// The learner of library `id`.
    ///
    /// # Errors
    /// Why it does not learn: the log is unavailable (503), or the library
    /// cannot (422), or there is no such library (`None` inside).
    pub fn learner(&self, id: &str) -> Result<&Arc<Learner>, Refusal> {
        if let Some(f) = &self.failure {
            return Err(Refusal::Unavailable(f.clone()));
        }
        match self.learners.get(id) {
            Some(l) => Ok(l),
            None => match self.refused.get(id) {
                Some(why) => Err(Refusal::Cannot(why.clone())),
                None => Err(Refusal::Unknown),
            },
        }
    }

    /// Every learner, by id.
    pub fn learners(&self) -> impl Iterator<Item = &Arc<Learner>> {
        self.learners.values()
    }

    /// Why the log is unavailable, if it is.
    pub fn failure(&self) -> Option<&str> {
        self.failure.as_deref()
    }

    /// Spawns, on the current runtime, the task that appends publish markers
    /// when versions are due on time (none when the interval is zero).
    pub fn spawn_timers(self: &Arc<Self>) {
        let interval = self.settings.publish_interval;
        if interval.is_zero() || self.learners.is_empty() {
            return;
        }
        let me = Arc::clone(self);
        tokio::spawn(async move {
            let mut tick = tokio::time::interval((interval / 4).max(Duration::from_millis(50)));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tick.tick().await;
                for l in me.learners.values() {
                    l.maybe_mark(interval).await;
                }
            }
        });
    }
}

/// Why a library takes no transitions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// The log cannot be used (a 503).
    Unavailable(String),
    /// This library cannot learn (a 422).
    Cannot(String),
    /// No such learning library.
    Unknown,
}

fn start_learner(
    id: &str,
    base: Arc<Base>,
    log: &Log,
    settings: &LearnSettings,
    install: &Install,
    handle: &tokio::runtime::Handle,
) -> Result<Arc<Learner>, String> {
    let name = log_name(id, base.fingerprint());
    let cadence = Cadence {
        publish_every: settings.publish_every,
        snapshot_every: settings.snapshot_every,
    };
    let snap = snapshot::read(&settings.data_dir, &name, base.fingerprint());
    let (mut applier, mut job) = Applier::start(Arc::clone(&base), cadence, snap);
    let stats = Arc::new(Stats::default());
    // The interval of --publish-interval counts from the start.
    if let Ok(mut at) = stats.last_publish_at.lock() {
        *at = Some(Instant::now());
    }
    let (feed_tx, feed_rx) = mpsc::channel::<(u64, Entry)>();
    let started = Instant::now();
    let from = applier.resume_position();
    match log {
        Log::Embedded(l) => {
            // Entries committed from now on come through the feed; those
            // replayed here as well are passed over by position.
            l.register(&name, feed_tx.clone());
            l.replay(&name, from, |pos, e| {
                applier.apply(pos, &e, &mut |j| job = Some(j));
            })?;
            let (_, last_seq) = l.last(&name)?;
            stats.saw_sequence(last_seq);
        }
        #[cfg(feature = "nats")]
        Log::Nats(l) => {
            let last = handle.block_on(l.last_position(&name))?;
            handle.spawn(l.clone().follow(name.clone(), from, feed_tx.clone()));
            while last > 0 && applier.progress().resume_position <= last {
                match feed_rx.recv_timeout(Duration::from_secs(60)) {
                    Ok((pos, e)) => applier.apply(pos, &e, &mut |j| job = Some(j)),
                    Err(_) => {
                        return Err(format!(
                            "the stream did not deliver up to position {last} within 60 s"
                        ))
                    }
                }
            }
        }
    }
    let _ = handle;
    drop(feed_tx);
    let progress = applier.progress();
    stats.applied.store(progress.sequence, Ordering::Relaxed);
    stats.saw_sequence(progress.sequence);
    if let Some(job) = &job {
        runtime::publish_one(&base, id, job, install, &stats);
    }
    tracing::info!(
        library = id,
        log = %name,
        version = progress.version,
        transitions = progress.sequence,
        seconds = started.elapsed().as_secs_f64(),
        "learning: log recovered"
    );
    let (applied_tx, applied_rx) =
        tokio::sync::watch::channel(progress.resume_position.saturating_sub(1));
    let ranges = applier.ranges();
    let slot = Arc::new(Slot::default());
    {
        let (base, id, name, dir, slot, install, stats) = (
            Arc::clone(&base),
            id.to_string(),
            name.clone(),
            settings.data_dir.clone(),
            Arc::clone(&slot),
            Arc::clone(install),
            Arc::clone(&stats),
        );
        std::thread::Builder::new()
            .name(format!("fechner-publish-{id}"))
            .spawn(move || runtime::run_publisher(base, id, name, dir, slot, install, stats))
            .map_err(|e| format!("cannot start the publisher: {e}"))?;
    }
    {
        let stats = Arc::clone(&stats);
        std::thread::Builder::new()
            .name(format!("fechner-apply-{id}"))
            .spawn(move || {
                while let Ok((pos, e)) = feed_rx.recv() {
                    applier.apply(pos, &e, &mut |j| slot.put(j));
                    let p = applier.progress();
                    stats.applied.store(p.sequence, Ordering::Relaxed);
                    stats.saw_sequence(p.sequence);
                    let _ = applied_tx.send(pos);
                }
            })
            .map_err(|e| format!("cannot start the applier: {e}"))?;
    }
    Ok(Arc::new(Learner {
        id: id.to_string(),
        log_name: name,
        base,
        stats,
        log: log.clone(),
        ranges,
        applied_position: applied_rx,
        marker_pending: AtomicBool::new(false),
    }))
}
