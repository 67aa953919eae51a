//! The counters of learning as Prometheus text, appended to `GET /metrics`.

use super::Learning;
use std::fmt::Write as _;
use std::sync::atomic::Ordering;

fn escape(label: &str) -> String {
    label
        .replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

/// Every learning counter, by library.
pub fn render(learning: &Learning) -> String {
    let mut learners: Vec<_> = learning.learners().collect();
    learners.sort_by(|a, b| a.id().cmp(b.id()));
    let mut out = String::with_capacity(2048);
    let families: [(&str, &str, &str); 10] = [
        (
            "fechner_learning_transitions_accepted_total",
            "counter",
            "Transitions this process acknowledged (durable in the log).",
        ),
        (
            "fechner_learning_transitions_applied_total",
            "counter",
            "Transitions applied to the estimate (the whole log's, in log order).",
        ),
        (
            "fechner_learning_log_sequence",
            "gauge",
            "The last transition sequence number known to be in the log.",
        ),
        (
            "fechner_learning_version",
            "gauge",
            "The version in service.",
        ),
        (
            "fechner_learning_version_sequence",
            "gauge",
            "The sequence number the version in service was made at.",
        ),
        (
            "fechner_learning_lag_transitions",
            "gauge",
            "Transitions in the log not yet in the version in service.",
        ),
        (
            "fechner_learning_publishes_total",
            "counter",
            "Versions this process published.",
        ),
        (
            "fechner_learning_publish_seconds_sum",
            "counter",
            "Seconds spent making published versions (re-evaluation).",
        ),
        (
            "fechner_learning_last_publish_seconds",
            "gauge",
            "Seconds the last published version took to make.",
        ),
        (
            "fechner_learning_log_failures_total",
            "counter",
            "Batches refused because the log could not store them (503).",
        ),
    ];
    for (name, kind, help) in families {
        let _ = writeln!(out, "# HELP {name} {help}");
        let _ = writeln!(out, "# TYPE {name} {kind}");
        for l in &learners {
            let s = l.stats();
            let last = s.last_sequence.load(Ordering::Relaxed);
            let at = s.version_sequence.load(Ordering::Relaxed);
            let value = match name {
                "fechner_learning_transitions_accepted_total" => {
                    s.accepted.load(Ordering::Relaxed).to_string()
                }
                "fechner_learning_transitions_applied_total" => {
                    s.applied.load(Ordering::Relaxed).to_string()
                }
                "fechner_learning_log_sequence" => last.to_string(),
                "fechner_learning_version" => s.version.load(Ordering::Relaxed).to_string(),
                "fechner_learning_version_sequence" => at.to_string(),
                "fechner_learning_lag_transitions" => last.saturating_sub(at).to_string(),
                "fechner_learning_publishes_total" => {
                    s.publishes.load(Ordering::Relaxed).to_string()
                }
                "fechner_learning_publish_seconds_sum" => {
                    (s.publish_micros_sum.load(Ordering::Relaxed) as f64 / 1e6).to_string()
                }
                "fechner_learning_last_publish_seconds" => {
                    (s.last_publish_micros.load(Ordering::Relaxed) as f64 / 1e6).to_string()
                }
                _ => s.log_failures.load(Ordering::Relaxed).to_string(),
            };
            let _ = writeln!(out, "{name}{{library=\"{}\"}} {value}", escape(l.id()));
        }
    }
    out
}
