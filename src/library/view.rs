//! The decision JSON of contract §7, serialized straight from a [`Decision`]
//! and its library (no intermediate `Value`): the service and `fechner
//! decide` print the same bytes.

use super::{Decision, Library};
use crate::maths::discount::Order;
use crate::maths::policy::Action;
use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Serialize, Serializer};
use serde_json::Value;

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
    id: Option<&'a Value>,
}

impl<'a> DecisionView<'a> {
    /// The view of `decision` on `lib`, echoing `id` if given.
    pub fn new(lib: &'a Library, decision: &'a Decision, id: Option<&'a Value>) -> Self {
        DecisionView { lib, decision, id }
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
            map.serialize_entry("id", id)?;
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
