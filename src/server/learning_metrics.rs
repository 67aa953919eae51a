//! The counters of learning as Prometheus text, appended to `GET /metrics`.

use super::metrics::escape;
use crate::learning::runtime::Stats;
use crate::learning::Learning;
use std::fmt::Write as _;
use std::sync::atomic::Ordering;

/// A learning library's figure of one family.
type Read = fn(&Stats) -> String;

fn count(c: &std::sync::atomic::AtomicU64) -> String {
    c.load(Ordering::Relaxed).to_string()
}

fn seconds(micros: &std::sync::atomic::AtomicU64) -> String {
    (micros.load(Ordering::Relaxed) as f64 / 1e6).to_string()
}

/// Every learning counter, by library.
pub fn render(learning: &Learning) -> String {
    let mut learners: Vec<_> = learning.learners().collect();
    learners.sort_by(|a, b| a.id().cmp(b.id()));
    let mut out = String::with_capacity(2048);
    let families: [(&str, &str, &str, Read); 10] = [
        (
            "fechner_learning_transitions_accepted_total",
            "counter",
            "Transitions this process acknowledged (durable in the log).",
            |s| count(&s.accepted),
        ),
        (
            "fechner_learning_transitions_applied_total",
            "counter",
            "Transitions applied to the estimate (the whole log's, in log order).",
            |s| count(&s.applied),
        ),
        (
            "fechner_learning_log_sequence",
            "gauge",
            "The last transition sequence number known to be in the log.",
            |s| count(&s.last_sequence),
        ),
        (
            "fechner_learning_version",
            "gauge",
            "The version in service.",
            |s| count(&s.version),
        ),
        (
            "fechner_learning_version_sequence",
            "gauge",
            "The sequence number the version in service was made at.",
            |s| count(&s.version_sequence),
        ),
        (
            "fechner_learning_lag_transitions",
            "gauge",
            "Transitions in the log not yet in the version in service.",
            |s| {
                let (last, at) = (&s.last_sequence, &s.version_sequence);
                last.load(Ordering::Relaxed)
                    .saturating_sub(at.load(Ordering::Relaxed))
                    .to_string()
            },
        ),
        (
            "fechner_learning_publishes_total",
            "counter",
            "Versions this process published.",
            |s| count(&s.publishes),
        ),
        (
            "fechner_learning_publish_seconds_sum",
            "counter",
            "Seconds spent making published versions (re-evaluation).",
            |s| seconds(&s.publish_micros_sum),
        ),
        (
            "fechner_learning_last_publish_seconds",
            "gauge",
            "Seconds the last published version took to make.",
            |s| seconds(&s.last_publish_micros),
        ),
        (
            "fechner_learning_log_failures_total",
            "counter",
            "Batches refused because the log could not store them (503).",
            |s| count(&s.log_failures),
        ),
    ];
    for (name, kind, help, read) in families {
        let _ = writeln!(out, "# HELP {name} {help}");
        let _ = writeln!(out, "# TYPE {name} {kind}");
        for l in &learners {
            let value = read(l.stats());
            let _ = writeln!(out, "{name}{{library=\"{}\"}} {value}", escape(l.id()));
        }
    }
    out
}
