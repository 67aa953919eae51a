//! One learning library at run time: the applier (the log's entries, in
//! order, into the estimate, noting the publish points), the publisher (the
//! library of each publish point, installed as a new version, and the
//! snapshots), and their counters.
//!
//! Publish points are points of the log, so that a version is a pure
//! function of the shipped library and the log: after every
//! `publish_every`-th transition (by sequence number, inside a batch if it
//! falls there), and at each publish marker that follows a transition not
//! yet published. Version v is the v-th publish point. The publisher makes
//! the library of the newest point it is handed: a point reached while it is
//! busy replaces the one waiting (that version is then never served), so a
//! slow re-evaluation delays versions but never piles them up.

use super::estimate::{Base, Estimate};
use super::log::{Appended, Entry};
use super::snapshot::{self, Progress};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// A version ready to serve: what the publisher hands the service.
#[derive(Debug)]
pub struct Published {
    /// The library id.
    pub id: String,
    /// The version.
    pub version: u64,
    /// The transitions it was made from (its publish point).
    pub sequence: u64,
    /// The library.
    pub library: crate::library::Library,
}

/// Puts a version in service; `false` when the library it belongs to is no
/// longer served (a reload replaced it).
pub type Install = Arc<dyn Fn(Published) -> bool + Send + Sync>;

/// The counters of one learning library (read by the summary and metrics).
#[derive(Debug, Default)]
pub struct Stats {
    /// Transitions acknowledged by this process.
    pub accepted: AtomicU64,
    /// Transitions applied to the estimate.
    pub applied: AtomicU64,
    /// The last sequence number known to be in the log.
    pub last_sequence: AtomicU64,
    /// The version in service.
    pub version: AtomicU64,
    /// The sequence of the version in service.
    pub version_sequence: AtomicU64,
    /// Versions published by this process.
    pub publishes: AtomicU64,
    /// Appends refused because the log could not store them.
    pub log_failures: AtomicU64,
    /// Microseconds of the last re-evaluation, and their sum.
    pub last_publish_micros: AtomicU64,
    /// Sum of the re-evaluations' microseconds.
    pub publish_micros_sum: AtomicU64,
    /// When the last version was put in service.
    pub last_publish_at: Mutex<Option<Instant>>,
}

impl Stats {
    /// Notes `last` as a sequence number in the log.
    pub fn saw_sequence(&self, last: u64) {
        self.last_sequence.fetch_max(last, Ordering::Relaxed);
    }
}

/// A publish point handed to the publisher.
#[derive(Debug, Clone)]
pub struct Job {
    /// The version it makes.
    pub version: u64,
    /// Its sequence.
    pub sequence: u64,
    /// The estimate there.
    pub estimate: Estimate,
    /// Where the log stands there (what a snapshot of it records).
    pub progress: Progress,
    /// Whether to write a snapshot of it.
    pub snapshot: bool,
}

/// What the applier needs besides the estimate.
#[derive(Debug, Clone, Copy)]
pub struct Cadence {
    /// Publish after every this many transitions (0: never by count).
    pub publish_every: u64,
    /// Snapshot at a publish point once this many transitions have been
    /// applied since the last snapshot.
    pub snapshot_every: u64,
}

/// The estimate and where it stands in the log.
#[derive(Debug)]
pub struct Applier {
    base: Arc<Base>,
    estimate: Estimate,
    progress: Progress,
    cadence: Cadence,
    last_snapshot: u64,
    /// Position → sequence range of recent batches (for appends that learn
    /// their sequence numbers from the applier: the NATS log).
    ranges: Arc<Mutex<BTreeMap<u64, Appended>>>,
}

/// Recent batches whose ranges are kept for waiting appends.
const RANGES_KEPT: usize = 1 << 16;

impl Applier {
    /// The applier of `base` from its snapshot (if one fits) or from the
    /// start; the version of the snapshot, as a job, when it has one.
    pub fn start(
        base: Arc<Base>,
        cadence: Cadence,
        snapshot: Option<(Progress, Vec<u8>)>,
    ) -> (Applier, Option<Job>) {
        let restored = snapshot.and_then(|(p, bytes)| base.decode(&bytes).map(|e| (p, e)));
        let (progress, estimate) = match restored {
            Some((p, e)) => (p, e),
            None => (Progress::default(), base.fresh()),
        };
        let job = (progress.version > 0).then(|| Job {
            version: progress.version,
            sequence: progress.published_sequence,
            estimate: estimate.clone(),
            progress,
            snapshot: false,
        });
        let applier = Applier {
            base,
            estimate,
            last_snapshot: progress.sequence,
            progress,
            cadence,
            ranges: Arc::new(Mutex::new(BTreeMap::new())),
        };
        (applier, job)
    }

    /// Where replay starts: the first position not yet wholly applied.
    pub fn resume_position(&self) -> u64 {
        self.progress.resume_position
    }

    /// The progress now.
    pub fn progress(&self) -> Progress {
        self.progress
    }

    /// The ranges of recent batches by position.
    pub fn ranges(&self) -> Arc<Mutex<BTreeMap<u64, Appended>>> {
        Arc::clone(&self.ranges)
    }

    /// Applies the entry at `pos` (those before the resume point, or parts
    /// of it already applied, are passed over), calling `point` at each
    /// publish point.
    pub fn apply(&mut self, pos: u64, entry: &Entry, point: &mut impl FnMut(Job)) {
        if pos < self.progress.resume_position {
            return;
        }
        let skip = if pos == self.progress.resume_position {
            self.progress.resume_skip as usize
        } else {
            0
        };
        match entry {
            Entry::Batch { transitions, .. } => {
                let first = self.progress.sequence + 1;
                let len = transitions.len();
                for (i, t) in transitions.iter().enumerate().skip(skip) {
                    self.base.apply(&mut self.estimate, t);
                    self.progress.sequence += 1;
                    let every = self.cadence.publish_every;
                    if every > 0 && self.progress.sequence.is_multiple_of(every) {
                        let resume = if i + 1 == len {
                            (pos + 1, 0)
                        } else {
                            (pos, i as u64 + 1)
                        };
                        self.point(resume, point);
                    }
                }
                if len > skip {
                    if let Ok(mut r) = self.ranges.lock() {
                        let first = first.saturating_sub(skip as u64).max(1);
                        r.insert(
                            pos,
                            Appended {
                                first,
                                last: self.progress.sequence,
                                duplicate: false,
                            },
                        );
                        while r.len() > RANGES_KEPT {
                            r.pop_first();
                        }
                    }
                }
            }
            Entry::Publish => {
                if self.progress.sequence > self.progress.published_sequence {
                    self.point((pos + 1, 0), point);
                }
            }
        }
        self.progress.resume_position = pos + 1;
        self.progress.resume_skip = 0;
    }

    fn point(&mut self, (resume_position, resume_skip): (u64, u64), point: &mut impl FnMut(Job)) {
        self.progress.version += 1;
        self.progress.published_sequence = self.progress.sequence;
        let snapshot =
            self.progress.sequence - self.last_snapshot >= self.cadence.snapshot_every.max(1);
        if snapshot {
            self.last_snapshot = self.progress.sequence;
        }
        point(Job {
            version: self.progress.version,
            sequence: self.progress.sequence,
            estimate: self.estimate.clone(),
            progress: Progress {
                resume_position,
                resume_skip,
                ..self.progress
            },
            snapshot,
        });
    }
}

/// The publisher's inbox: the newest publish point not yet taken.
#[derive(Debug, Default)]
pub struct Slot {
    job: Mutex<Option<Job>>,
    ready: Condvar,
}

impl Slot {
    /// Hands `job` over, replacing one still waiting (whose snapshot, if it
    /// asked for one, is then taken of `job` instead).
    pub fn put(&self, mut job: Job) {
        if let Ok(mut slot) = self.job.lock() {
            if let Some(old) = slot.take() {
                job.snapshot |= old.snapshot;
            }
            *slot = Some(job);
            self.ready.notify_one();
        }
    }

    fn take(&self) -> Option<Job> {
        let mut slot = self.job.lock().ok()?;
        loop {
            if let Some(job) = slot.take() {
                return Some(job);
            }
            slot = self.ready.wait(slot).ok()?;
        }
    }
}

/// Makes and installs the library of `job`, counting the time it took.
pub fn publish_one(base: &Base, id: &str, job: &Job, install: &Install, stats: &Stats) -> bool {
    let started = Instant::now();
    match base.publish(&job.estimate) {
        Ok(library) => {
            let micros = u64::try_from(started.elapsed().as_micros()).unwrap_or(u64::MAX);
            let installed = install(Published {
                id: id.to_string(),
                version: job.version,
                sequence: job.sequence,
                library,
            });
            if installed {
                stats.version.store(job.version, Ordering::Relaxed);
                stats
                    .version_sequence
                    .store(job.sequence, Ordering::Relaxed);
                stats.publishes.fetch_add(1, Ordering::Relaxed);
                stats.last_publish_micros.store(micros, Ordering::Relaxed);
                stats
                    .publish_micros_sum
                    .fetch_add(micros, Ordering::Relaxed);
                if let Ok(mut at) = stats.last_publish_at.lock() {
                    *at = Some(Instant::now());
                }
                tracing::info!(
                    library = id,
                    version = job.version,
                    sequence = job.sequence,
                    seconds = started.elapsed().as_secs_f64(),
                    "version published"
                );
            }
            installed
        }
        Err(e) => {
            tracing::error!(library = id, version = job.version, error = %e, "the estimate could not be published");
            false
        }
    }
}

/// Runs the publisher of one library until its slot is dropped: each job's
/// library installed, then its snapshot written if it asks for one.
pub fn run_publisher(
    base: Arc<Base>,
    id: String,
    log_name: String,
    data_dir: PathBuf,
    slot: Arc<Slot>,
    install: Install,
    stats: Arc<Stats>,
) {
    while let Some(job) = slot.take() {
        publish_one(&base, &id, &job, &install, &stats);
        if job.snapshot {
            let mut bytes = Vec::new();
            base.encode(&job.estimate, &mut bytes);
            match snapshot::write(
                &data_dir,
                &log_name,
                base.fingerprint(),
                &job.progress,
                &bytes,
            ) {
                Ok(()) => {
                    tracing::debug!(library = %id, sequence = job.sequence, "snapshot written")
                }
                Err(e) => {
                    tracing::warn!(library = %id, error = %e, "cannot write the snapshot; the log is replayed from the last one that was")
                }
            }
        }
    }
}

/// How long an append that learns its sequence from the applier waits for it.
pub const APPLY_WAIT: Duration = Duration::from_secs(30);
