//! The service's counters, and their Prometheus text (format 0.0.4) for
//! `GET /metrics`.

use super::cache::WeightCache;
use super::route_stats::{Histogram, RouteTable, LATENCY_BUCKETS};
use crate::shard::{self, SHARDS};
use dashmap::DashMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Route label of requests no route matched.
pub const UNMATCHED: &str = "unmatched";

/// What asked for a reload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReloadTrigger {
    /// `POST /admin/reload`.
    Http,
    /// SIGHUP.
    Signal,
}

impl ReloadTrigger {
    const ALL: [ReloadTrigger; 2] = [ReloadTrigger::Http, ReloadTrigger::Signal];

    /// The `trigger` label.
    pub fn label(self) -> &'static str {
        match self {
            ReloadTrigger::Http => "http",
            ReloadTrigger::Signal => "signal",
        }
    }

    fn index(self) -> usize {
        match self {
            ReloadTrigger::Http => 0,
            ReloadTrigger::Signal => 1,
        }
    }
}

/// Reloads by trigger: `[trigger][0]` swapped in, `[trigger][1]` refused.
#[derive(Debug, Default)]
struct ReloadCounters {
    outcomes: [[AtomicU64; 2]; 2],
    /// Whether the last reload, of either trigger, was refused.
    last_failed: AtomicBool,
}

/// Decisions counted per policy of one library, plus those where no policy
/// acted. Kept in [`SHARDS`] rows, one per writing thread (see
/// [`crate::shard`]), summed when read: two worker threads deciding on the
/// same library do not write the same cache line.
#[derive(Debug)]
pub struct DecisionCounters {
    policies: Vec<String>,
    /// `rows[shard][p]`: decisions that chose policy p; at the number of
    /// policies, those where none acted; then padding to the next row.
    rows: Box<[Box<[AtomicU64]>]>,
}

/// Counters past a row's own, so that rows of different shards never share
/// a cache line (128 bytes, two lines on most machines, as the prefetcher
/// takes them in pairs).
const ROW_PADDING: usize = 16;

impl DecisionCounters {
    /// Counters for these policy names.
    pub fn new(policies: Vec<String>) -> Self {
        let width = policies.len() + 1 + ROW_PADDING;
        let rows = (0..SHARDS)
            .map(|_| (0..width).map(|_| AtomicU64::new(0)).collect())
            .collect();
        DecisionCounters { policies, rows }
    }

    /// Whether these counters are for exactly these policy names.
    pub fn fits(&self, policies: &[String]) -> bool {
        self.policies == policies
    }

    /// The writing thread's row.
    fn row(&self) -> &[AtomicU64] {
        self.rows.get(shard::slot()).map_or(&[], |r| &r[..])
    }

    /// Counts one decision (`None`: no policy acted).
    pub fn record(&self, chosen: Option<usize>) {
        let n = self.policies.len();
        let slot = chosen.filter(|&p| p < n).unwrap_or(n);
        if let Some(c) = self.row().get(slot) {
            c.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Counts many decisions at once: `counts[p]` chose policy p, and the
    /// last entry (at the number of policies) counts those where none acted.
    pub fn record_counts(&self, counts: &[u64]) {
        let n = self.policies.len();
        let row = self.row();
        for (p, &k) in counts.iter().enumerate() {
            if k == 0 {
                continue;
            }
            if let Some(c) = row.get(p.min(n)) {
                c.fetch_add(k, Ordering::Relaxed);
            }
        }
    }

    /// Decisions counted at `slot` (a policy, or the number of policies for none).
    fn total(&self, slot: usize) -> u64 {
        self.rows
            .iter()
            .filter_map(|r| r.get(slot))
            .map(|c| c.load(Ordering::Relaxed))
            .sum()
    }
}

/// Every counter of the service.
#[derive(Debug, Default)]
pub struct Metrics {
    routes: RouteTable,
    errors: DashMap<&'static str, AtomicU64>,
    reloads: ReloadCounters,
}

impl Metrics {
    /// Counts one reload, swapped in (`ok`) or refused.
    pub fn record_reload(&self, trigger: ReloadTrigger, ok: bool) {
        self.reloads.outcomes[trigger.index()][usize::from(!ok)].fetch_add(1, Ordering::Relaxed);
        self.reloads.last_failed.store(!ok, Ordering::Relaxed);
    }

    /// Requests and latency by route and status.
    pub fn routes(&self) -> &RouteTable {
        &self.routes
    }

    /// Counts one request of route `route` (an index of [`Metrics::routes`]),
    /// answered with `status` after `nanos`, and its error kind.
    pub fn record(&self, route: usize, status: u16, nanos: u64, error: Option<&'static str>) {
        self.routes.record(route, status, nanos);
        if let Some(kind) = error {
            self.errors
                .entry(kind)
                .or_default()
                .fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// A label value as the exposition format writes it.
pub(super) fn escape(label: &str) -> String {
    label
        .replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

/// What `GET /metrics` shows beside the counters of [`Metrics`]: each
/// library in service (id and decision counters), the cache, the episodes.
pub struct Shown<'a> {
    /// `(id, decisions)` of each library in service.
    pub libraries: Vec<(&'a str, &'a DecisionCounters)>,
    /// The weight cache.
    pub cache: &'a WeightCache,
    /// Live episodes.
    pub live_episodes: usize,
}

/// Everything `GET /metrics` shows.
pub fn render(m: &Metrics, shown: &Shown<'_>) -> String {
    let (cache, live_episodes) = (shown.cache, shown.live_episodes);
    let mut out = String::with_capacity(4096);
    // One snapshot of every (route, status) histogram, sorted, for both families.
    let stats: Vec<(String, u16, Histogram)> = m
        .routes
        .snapshot()
        .into_iter()
        .map(|(r, status, h)| (escape(&r), status, h))
        .collect();

    let _ = writeln!(
        out,
        "# HELP fechner_requests_total HTTP requests answered, by route and status."
    );
    let _ = writeln!(out, "# TYPE fechner_requests_total counter");
    for (route, status, h) in &stats {
        let _ = writeln!(
            out,
            "fechner_requests_total{{route=\"{route}\",status=\"{status}\"}} {}",
            h.count()
        );
    }

    let _ = writeln!(
        out,
        "# HELP fechner_request_duration_seconds Time to answer a request, by route and status."
    );
    let _ = writeln!(out, "# TYPE fechner_request_duration_seconds histogram");
    for (route, status, h) in &stats {
        let labels = format!("route=\"{route}\",status=\"{status}\"");
        let mut below = 0;
        for (n, bound) in h.buckets.iter().zip(LATENCY_BUCKETS) {
            below += n;
            let _ = writeln!(
                out,
                "fechner_request_duration_seconds_bucket{{{labels},le=\"{bound}\"}} {below}"
            );
        }
        let count = h.count();
        let _ = writeln!(
            out,
            "fechner_request_duration_seconds_bucket{{{labels},le=\"+Inf\"}} {count}"
        );
        let _ = writeln!(
            out,
            "fechner_request_duration_seconds_sum{{{labels}}} {}",
            h.sum_nanos as f64 / 1e9
        );
        let _ = writeln!(
            out,
            "fechner_request_duration_seconds_count{{{labels}}} {count}"
        );
    }

    let _ = writeln!(out, "# HELP fechner_decisions_total Decisions made, by library and chosen policy (\"\" where none acted).");
    let _ = writeln!(out, "# TYPE fechner_decisions_total counter");
    for &(id, c) in &shown.libraries {
        let id = escape(id);
        for (p, name) in c.policies.iter().enumerate() {
            let _ = writeln!(
                out,
                "fechner_decisions_total{{library=\"{id}\",policy=\"{}\"}} {}",
                escape(name),
                c.total(p)
            );
        }
        let _ = writeln!(
            out,
            "fechner_decisions_total{{library=\"{id}\",policy=\"\"}} {}",
            c.total(c.policies.len())
        );
    }

    let _ = writeln!(
        out,
        "# HELP fechner_weight_cache_hits_total Weight vectors served from the cache."
    );
    let _ = writeln!(out, "# TYPE fechner_weight_cache_hits_total counter");
    let _ = writeln!(out, "fechner_weight_cache_hits_total {}", cache.hits());
    let _ = writeln!(
        out,
        "# HELP fechner_weight_cache_misses_total Weight vectors computed."
    );
    let _ = writeln!(out, "# TYPE fechner_weight_cache_misses_total counter");
    let _ = writeln!(out, "fechner_weight_cache_misses_total {}", cache.misses());
    let _ = writeln!(
        out,
        "# HELP fechner_weight_cache_entries Weight vectors held."
    );
    let _ = writeln!(out, "# TYPE fechner_weight_cache_entries gauge");
    let _ = writeln!(out, "fechner_weight_cache_entries {}", cache.len());

    let _ = writeln!(
        out,
        "# HELP fechner_live_episodes Episodes started and not yet ended."
    );
    let _ = writeln!(out, "# TYPE fechner_live_episodes gauge");
    let _ = writeln!(out, "fechner_live_episodes {live_episodes}");

    let _ = writeln!(out, "# HELP fechner_libraries Libraries in service.");
    let _ = writeln!(out, "# TYPE fechner_libraries gauge");
    let _ = writeln!(out, "fechner_libraries {}", shown.libraries.len());

    let _ = writeln!(
        out,
        "# HELP fechner_reloads_total Library reloads, by trigger and result (ok: swapped in; failed: refused, the old set kept)."
    );
    let _ = writeln!(out, "# TYPE fechner_reloads_total counter");
    for trigger in ReloadTrigger::ALL {
        for (i, result) in ["ok", "failed"].iter().enumerate() {
            let n = m.reloads.outcomes[trigger.index()][i].load(Ordering::Relaxed);
            let _ = writeln!(
                out,
                "fechner_reloads_total{{trigger=\"{}\",result=\"{result}\"}} {n}",
                trigger.label()
            );
        }
    }
    let _ = writeln!(
        out,
        "# HELP fechner_last_reload_successful 0 when the last reload was refused, else 1."
    );
    let _ = writeln!(out, "# TYPE fechner_last_reload_successful gauge");
    let _ = writeln!(
        out,
        "fechner_last_reload_successful {}",
        u8::from(!m.reloads.last_failed.load(Ordering::Relaxed))
    );

    let _ = writeln!(
        out,
        "# HELP fechner_log_lines_dropped_total Log lines dropped: the log's writer could not keep up, or failed."
    );
    let _ = writeln!(out, "# TYPE fechner_log_lines_dropped_total counter");
    let _ = writeln!(
        out,
        "fechner_log_lines_dropped_total {}",
        super::request_log::dropped()
    );

    let _ = writeln!(out, "# HELP fechner_errors_total Error responses, by kind.");
    let _ = writeln!(out, "# TYPE fechner_errors_total counter");
    let mut kinds: Vec<(&'static str, u64)> = m
        .errors
        .iter()
        .map(|e| (*e.key(), e.value().load(Ordering::Relaxed)))
        .collect();
    kinds.sort_unstable();
    for (kind, n) in kinds {
        let _ = writeln!(out, "fechner_errors_total{{kind=\"{kind}\"}} {n}");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decisions counted from many threads (so many rows) add up, and a
    /// policy past the names counts as none.
    #[test]
    fn decisions_add_up_across_threads() {
        let c = std::sync::Arc::new(DecisionCounters::new(vec!["a".into(), "b".into()]));
        let threads: Vec<_> = (0..2 * SHARDS)
            .map(|_| {
                let c = std::sync::Arc::clone(&c);
                std::thread::spawn(move || {
                    c.record(Some(1));
                    c.record(None);
                    c.record(Some(7));
                    c.record_counts(&[2, 0, 1]);
                })
            })
            .collect();
        for t in threads {
            assert!(t.join().is_ok());
        }
        let n = 2 * SHARDS as u64;
        assert_eq!((c.total(0), c.total(1), c.total(2)), (2 * n, n, 3 * n));
    }
}
