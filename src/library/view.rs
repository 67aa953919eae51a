//! The decision JSON of contract §7, written straight from a [`Decision`]
//! and its library (no intermediate `Value`): the service and `fechner
//! decide` print the same bytes.
//!
//! Two writers give the same bytes: [`DecisionView`]'s `Serialize` (for
//! documents that embed a decision) and [`DecisionView::write_json`], the
//! hot path of decide and batch, which writes its keys as literals and
//! leaves only numbers and names to serde_json's formatting. A test holds
//! the second to the first.

use super::jsontext::compact_json;
use super::{Decision, Library};
use crate::maths::discount::Order;
use crate::maths::policy::Action;
use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Serialize, Serializer};
use serde_json::value::RawValue;
use std::borrow::Cow;

/// `k` as JSON: a number, or `"exact"`.
#[derive(Debug, Clone, Copy)]
pub struct KJson(pub Order);

impl Serialize for KJson {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.0 {
            Order::Post(k) => s.serialize_u32(k),
            Order::Exact => s.serialize_str("exact"),
        }
    }
}

/// The decision JSON of contract §7, borrowing from the library.
pub struct DecisionView<'a> {
    lib: &'a Library,
    decision: &'a Decision,
    id: Option<&'a RawValue>,
}

impl<'a> DecisionView<'a> {
    /// The view of `decision` on `lib`, echoing `id` if given: the client's
    /// JSON text as sent, less the whitespace between its tokens.
    pub fn new(lib: &'a Library, decision: &'a Decision, id: Option<&'a RawValue>) -> Self {
        DecisionView { lib, decision, id }
    }
}

impl DecisionView<'_> {
    /// Appends the decision JSON to `out`: the bytes `serde_json::to_vec`
    /// gives for this view.
    pub fn write_json(&self, out: &mut Vec<u8>) {
        let (lib, d) = (self.lib, self.decision);
        let chosen = d.chosen;
        out.extend_from_slice(b"{\"state\":");
        write_str(
            out,
            lib.states.get(d.state).map(String::as_str).unwrap_or(""),
        );
        out.extend_from_slice(b",\"policy\":");
        write_opt_str(
            out,
            chosen
                .and_then(|p| lib.policies.get(p))
                .map(|p| p.name.as_str()),
        );
        out.extend_from_slice(b",\"action\":");
        write_opt_str(
            out,
            chosen
                .and_then(|p| action_at(lib, p, d.state))
                .and_then(|a| action_name(lib, a.most_probable())),
        );
        out.extend_from_slice(b",\"value\":");
        match chosen.and_then(|p| d.values.iter().find(|(q, _)| *q == p)) {
            Some(&(_, v)) => write_f64(out, v),
            None => out.extend_from_slice(b"null"),
        }
        out.extend_from_slice(b",\"k\":");
        match d.k {
            Order::Post(k) => write_u32(out, k),
            Order::Exact => out.extend_from_slice(b"\"exact\""),
        }
        out.extend_from_slice(b",\"values\":[");
        for (i, &(p, value)) in d.values.iter().enumerate() {
            if i > 0 {
                out.push(b',');
            }
            let act = action_at(lib, p, d.state);
            out.extend_from_slice(b"{\"policy\":");
            write_str(
                out,
                lib.policies.get(p).map(|p| p.name.as_str()).unwrap_or(""),
            );
            out.extend_from_slice(b",\"value\":");
            write_f64(out, value);
            out.extend_from_slice(b",\"action\":");
            write_opt_str(out, act.and_then(|a| action_name(lib, a.most_probable())));
            if let Some(Action::Stochastic(dist)) = act {
                out.extend_from_slice(b",\"action_probs\":{");
                for (j, &(a, prob)) in dist.iter().enumerate() {
                    if j > 0 {
                        out.push(b',');
                    }
                    write_str(out, lib.actions.get(a).map(String::as_str).unwrap_or(""));
                    out.push(b':');
                    write_f64(out, prob);
                }
                out.push(b'}');
            }
            out.push(b'}');
        }
        out.push(b']');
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
fn write_f64(out: &mut Vec<u8>, v: f64) {
    write_serialized(out, &v);
}

fn write_u32(out: &mut Vec<u8>, k: u32) {
    write_serialized(out, &k);
}

/// A JSON string: copied between quotes when nothing in it needs escaping
/// (serde_json escapes exactly `"`, `\` and the controls below 0x20),
/// else escaped by serde_json.
fn write_str(out: &mut Vec<u8>, s: &str) {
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

fn action_at(lib: &Library, policy: usize, state: usize) -> Option<&Action> {
    lib.policies.get(policy)?.actions.get(state)
}

fn action_name(lib: &Library, action: Option<usize>) -> Option<&str> {
    action.and_then(|a| lib.actions.get(a)).map(String::as_str)
}

impl Serialize for DecisionView<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (lib, d) = (self.lib, self.decision);
        let chosen = d.chosen;
        let policy = chosen
            .and_then(|p| lib.policies.get(p))
            .map(|p| p.name.as_str());
        let action = chosen
            .and_then(|p| action_at(lib, p, d.state))
            .and_then(|a| action_name(lib, a.most_probable()));
        let value = chosen
            .and_then(|p| d.values.iter().find(|(q, _)| *q == p))
            .map(|(_, v)| *v);
        let mut map = s.serialize_map(None)?;
        map.serialize_entry(
            "state",
            lib.states.get(d.state).map(String::as_str).unwrap_or(""),
        )?;
        map.serialize_entry("policy", &policy)?;
        map.serialize_entry("action", &action)?;
        map.serialize_entry("value", &value)?;
        map.serialize_entry("k", &KJson(d.k))?;
        map.serialize_entry("values", &ValuesView { lib, decision: d })?;
        if let Some(id) = self.id {
            match compact_json(id.get()) {
                Cow::Borrowed(_) => map.serialize_entry("id", id)?,
                Cow::Owned(text) => {
                    let raw = RawValue::from_string(text).map_err(serde::ser::Error::custom)?;
                    map.serialize_entry("id", &raw)?;
                }
            }
        }
        map.end()
    }
}

struct ValuesView<'a> {
    lib: &'a Library,
    decision: &'a Decision,
}

impl Serialize for ValuesView<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (lib, d) = (self.lib, self.decision);
        let mut seq = s.serialize_seq(Some(d.values.len()))?;
        for &(p, value) in &d.values {
            let act = action_at(lib, p, d.state);
            seq.serialize_element(&PolicyValue {
                policy: lib.policies.get(p).map(|p| p.name.as_str()).unwrap_or(""),
                value,
                action: act.and_then(|a| action_name(lib, a.most_probable())),
                action_probs: match act {
                    Some(Action::Stochastic(dist)) => Some(Probs { lib, dist }),
                    _ => None,
                },
            })?;
        }
        seq.end()
    }
}

#[derive(Serialize)]
struct PolicyValue<'a> {
    policy: &'a str,
    value: f64,
    action: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    action_probs: Option<Probs<'a>>,
}

struct Probs<'a> {
    lib: &'a Library,
    dist: &'a [(usize, f64)],
}

impl Serialize for Probs<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.dist.len()))?;
        for &(a, p) in self.dist {
            map.serialize_entry(
                self.lib.actions.get(a).map(String::as_str).unwrap_or(""),
                &p,
            )?;
        }
        map.end()
    }
}
