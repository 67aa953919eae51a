//! The decision JSON of reference §7, written straight from a [`Decision`]
//! and what describes its candidates (no intermediate `Value`) by
//! [`DecisionView::write_json`]: keys as literals, numbers and escapes by
//! serde_json's own formatting. The service (decide, batch, episodes) and
//! `fechner decide` print its bytes; a test holds them to a `json!` oracle
//! built from the reference.

use super::jsontext::compact_json;
use super::{Decision, Describe};
use crate::maths::discount::Order;
use crate::maths::policy::Action;
use serde::{Serialize, Serializer};
use serde_json::value::RawValue;

/// `k` as JSON: a number, or `"exact"`.
#[derive(Debug, Clone, Copy)]
pub struct KJson(pub Order);

impl Serialize for KJson {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.0 {
            Order::Post(k) => s.serialize_u32(k.get()),
            Order::Exact => s.serialize_str("exact"),
        }
    }
}

/// The decision JSON of reference §7, borrowing from what describes it.
pub struct DecisionView<'a, D: Describe> {
    about: &'a D,
    decision: &'a Decision,
    id: Option<&'a RawValue>,
    version: Option<u64>,
}

impl<'a, D: Describe> DecisionView<'a, D> {
    /// The view of `decision` on the candidates `about` describes, echoing
    /// `id` if given: the client's JSON text as sent, less the whitespace
    /// between its tokens.
    pub fn new(about: &'a D, decision: &'a Decision, id: Option<&'a RawValue>) -> Self {
        DecisionView {
            about,
            decision,
            id,
            version: None,
        }
    }

    /// The view with `"version"` written after `values`: the version of
    /// the library the decision was made on (reference §7.3).
    #[must_use]
    pub fn with_version(mut self, version: u64) -> Self {
        self.version = Some(version);
        self
    }
}

impl<D: Describe> DecisionView<'_, D> {
    /// Appends the decision JSON to `out`: the bytes `serde_json::to_vec`
    /// gives for this view.
    pub fn write_json(&self, out: &mut Vec<u8>) {
        let (about, d) = (self.about, self.decision);
        let chosen = d.chosen;
        let action_of = |p: usize| {
            about
                .action(p)
                .and_then(Action::most_probable)
                .and_then(|a| about.action_name(a))
        };
        if about.has_subject() {
            out.extend_from_slice(b"{\"state\":");
            write_str(out, about.subject());
        } else {
            out.extend_from_slice(b"{\"index\":");
            match chosen {
                Some(p) => write_u64(out, p as u64),
                None => out.extend_from_slice(b"null"),
            }
        }
        out.extend_from_slice(b",\"policy\":");
        write_opt_str(out, chosen.map(|p| about.name(p)));
        out.extend_from_slice(b",\"action\":");
        write_opt_str(out, chosen.and_then(action_of));
        out.extend_from_slice(b",\"value\":");
        match d.chosen_value() {
            Some(v) => write_f64(out, v),
            None => out.extend_from_slice(b"null"),
        }
        out.extend_from_slice(b",\"k\":");
        match d.k {
            Order::Post(k) => write_u64(out, u64::from(k.get())),
            Order::Exact => out.extend_from_slice(b"\"exact\""),
        }
        out.extend_from_slice(b",\"values\":[");
        for (i, &(p, value)) in d.values.iter().enumerate() {
            if i > 0 {
                out.push(b',');
            }
            out.extend_from_slice(b"{\"policy\":");
            write_str(out, about.name(p));
            out.extend_from_slice(b",\"value\":");
            write_f64(out, value);
            out.extend_from_slice(b",\"action\":");
            write_opt_str(out, action_of(p));
            if let Some(Action::Stochastic(dist)) = about.action(p) {
                out.extend_from_slice(b",\"action_probs\":{");
                for (j, &(a, prob)) in dist.iter().enumerate() {
                    if j > 0 {
                        out.push(b',');
                    }
                    write_str(out, about.action_name(a).unwrap_or(""));
                    out.push(b':');
                    write_f64(out, prob);
                }
                out.push(b'}');
            }
            out.push(b'}');
        }
        out.push(b']');
        if let Some(b) = d.error_bound {
            out.extend_from_slice(b",\"error_bound\":");
            write_f64(out, b);
        }
        if let Some(version) = self.version {
            out.extend_from_slice(b",\"version\":");
            write_u64(out, version);
        }
        if let Some(id) = self.id {
            out.extend_from_slice(b",\"id\":");
            out.extend_from_slice(compact_json(id.get()).as_bytes());
        }
        out.push(b'}');
    }
}

/// Appends `v` as serde_json writes it. Writing into a `Vec` cannot fail,
/// and nothing serialized here can refuse (numbers and strings).
fn write_serialized<T: Serialize + ?Sized>(out: &mut Vec<u8>, v: &T) {
    let _infallible = serde_json::to_writer(&mut *out, v);
}

/// A float as serde_json writes it (`null` if not finite).
pub fn write_f64(out: &mut Vec<u8>, v: f64) {
    write_serialized(out, &v);
}

/// An integer as serde_json writes it.
pub fn write_u64(out: &mut Vec<u8>, k: u64) {
    write_serialized(out, &k);
}

/// A JSON string: copied between quotes when nothing in it needs escaping
/// (serde_json escapes exactly `"`, `\` and the controls below 0x20),
/// else escaped by serde_json.
pub fn write_str(out: &mut Vec<u8>, s: &str) {
    if s.bytes().all(|b| b >= 0x20 && b != b'"' && b != b'\\') {
        out.push(b'"');
        out.extend_from_slice(s.as_bytes());
        out.push(b'"');
    } else {
        write_serialized(out, s);
    }
}

fn write_opt_str(out: &mut Vec<u8>, s: Option<&str>) {
    match s {
        Some(s) => write_str(out, s),
        None => out.extend_from_slice(b"null"),
    }
}
