//! The service's counters, and their Prometheus text (format 0.0.4) for
//! `GET /metrics`.

use super::cache::WeightCache;
use dashmap::DashMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;

/// Upper bounds of the latency histogram, in seconds.
const LATENCY_BUCKETS: [f64; 12] = [
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.5, 1.0,
];

/// Route label of requests no route matched.
pub const UNMATCHED: &str = "unmatched";

/// Latency histogram of the requests of one route that got one status.
#[derive(Debug, Clone, Default)]
struct Histogram {
    buckets: [u64; LATENCY_BUCKETS.len()],
    count: u64,
    sum_seconds: f64,
}

impl Histogram {
    fn observe(&mut self, seconds: f64) {
        for (n, bound) in self.buckets.iter_mut().zip(LATENCY_BUCKETS) {
            if seconds <= bound {
                *n += 1;
            }
        }
        self.count += 1;
        self.sum_seconds += seconds;
    }
}

/// One route's histograms, by status.
#[derive(Debug, Default)]
struct RouteStats {
    by_status: Mutex<Vec<(u16, Histogram)>>,
}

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

/// Decisions counted per policy of one library, plus those where no policy acted.
#[derive(Debug)]
pub struct DecisionCounters {
    policies: Vec<String>,
    chosen: Vec<AtomicU64>,
    none: AtomicU64,
}

impl DecisionCounters {
    /// Counters for these policy names.
    pub fn new(policies: Vec<String>) -> Self {
        let chosen = policies.iter().map(|_| AtomicU64::new(0)).collect();
        DecisionCounters {
            policies,
            chosen,
            none: AtomicU64::new(0),
        }
    }

    /// Whether these counters are for exactly these policy names.
    pub fn fits(&self, policies: &[String]) -> bool {
        self.policies == policies
    }

    /// Counts one decision (`None`: no policy acted).
    pub fn record(&self, chosen: Option<usize>) {
        match chosen.and_then(|p| self.chosen.get(p)) {
            Some(c) => c.fetch_add(1, Ordering::Relaxed),
            None => self.none.fetch_add(1, Ordering::Relaxed),
        };
    }

    /// Counts many decisions at once: `counts[p]` chose policy p, and the
    /// last entry (at the number of policies) counts those where none acted.
    pub fn record_counts(&self, counts: &[u64]) {
        for (p, &n) in counts.iter().enumerate() {
            if n == 0 {
                continue;
            }
            match self.chosen.get(p) {
                Some(c) => c.fetch_add(n, Ordering::Relaxed),
                None => self.none.fetch_add(n, Ordering::Relaxed),
            };
        }
    }
}

/// Every counter of the service.
#[derive(Debug, Default)]
pub struct Metrics {
    routes: DashMap<String, RouteStats>,
    errors: DashMap<&'static str, AtomicU64>,
    reloads: ReloadCounters,
}

impl Metrics {
    /// Counts one reload, swapped in (`ok`) or refused.
    pub fn record_reload(&self, trigger: ReloadTrigger, ok: bool) {
        self.reloads.outcomes[trigger.index()][usize::from(!ok)].fetch_add(1, Ordering::Relaxed);
        self.reloads.last_failed.store(!ok, Ordering::Relaxed);
    }

    /// Counts one answered request: its route, status and latency, and its
    /// error kind if it failed.
    pub fn record(&self, route: &str, status: u16, seconds: f64, error: Option<&'static str>) {
        if !self.routes.contains_key(route) {
            self.routes.entry(route.to_string()).or_default();
        }
        if let Some(stats) = self.routes.get(route) {
            if let Ok(mut by) = stats.by_status.lock() {
                match by.iter_mut().find(|(s, _)| *s == status) {
                    Some((_, h)) => h.observe(seconds),
                    None => {
                        let mut h = Histogram::default();
                        h.observe(seconds);
                        by.push((status, h));
                    }
                }
            }
        }
        if let Some(kind) = error {
            self.errors
                .entry(kind)
                .or_default()
                .fetch_add(1, Ordering::Relaxed);
        }
    }
}

fn escape(label: &str) -> String {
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
    let mut routes: Vec<_> = m.routes.iter().map(|e| e.key().clone()).collect();
    routes.sort();

    // One snapshot of every (route, status) histogram, sorted, for both families.
    let mut stats: Vec<(String, u16, Histogram)> = Vec::new();
    for r in &routes {
        if let Some(route) = m.routes.get(r) {
            let by = route
                .by_status
                .lock()
                .map(|v| v.clone())
                .unwrap_or_default();
            stats.extend(by.into_iter().map(|(status, h)| (escape(r), status, h)));
        }
    }
    stats.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));

    let _ = writeln!(
        out,
        "# HELP fechner_requests_total HTTP requests answered, by route and status."
    );
    let _ = writeln!(out, "# TYPE fechner_requests_total counter");
    for (route, status, h) in &stats {
        let _ = writeln!(
            out,
            "fechner_requests_total{{route=\"{route}\",status=\"{status}\"}} {}",
            h.count
        );
    }

    let _ = writeln!(
        out,
        "# HELP fechner_request_duration_seconds Time to answer a request, by route and status."
    );
    let _ = writeln!(out, "# TYPE fechner_request_duration_seconds histogram");
    for (route, status, h) in &stats {
        let labels = format!("route=\"{route}\",status=\"{status}\"");
        for (n, bound) in h.buckets.iter().zip(LATENCY_BUCKETS) {
            let _ = writeln!(
                out,
                "fechner_request_duration_seconds_bucket{{{labels},le=\"{bound}\"}} {n}"
            );
        }
        let _ = writeln!(
            out,
            "fechner_request_duration_seconds_bucket{{{labels},le=\"+Inf\"}} {}",
            h.count
        );
        let _ = writeln!(
            out,
            "fechner_request_duration_seconds_sum{{{labels}}} {}",
            h.sum_seconds
        );
        let _ = writeln!(
            out,
            "fechner_request_duration_seconds_count{{{labels}}} {}",
            h.count
        );
    }

    let _ = writeln!(out, "# HELP fechner_decisions_total Decisions made, by library and chosen policy (\"\" where none acted).");
    let _ = writeln!(out, "# TYPE fechner_decisions_total counter");
    for &(id, c) in &shown.libraries {
        let id = escape(id);
        for (name, n) in c.policies.iter().zip(&c.chosen) {
            let _ = writeln!(
                out,
                "fechner_decisions_total{{library=\"{id}\",policy=\"{}\"}} {}",
                escape(name),
                n.load(Ordering::Relaxed)
            );
        }
        let _ = writeln!(
            out,
            "fechner_decisions_total{{library=\"{id}\",policy=\"\"}} {}",
            c.none.load(Ordering::Relaxed)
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
