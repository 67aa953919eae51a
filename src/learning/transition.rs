//! Logged transitions: a batch of `{"s", "a", "r", "s2", "done", "prob"?}`
//! read against a library (states and actions as labels or indices), every
//! item checked before any is taken, and the fixed-size record each one is
//! stored as in the log.

use crate::library::Library;
use crate::maths::policy::Action;
use crate::maths::InputError;
use serde::de::{self, Deserializer, Visitor};
use serde::Deserialize;
use std::fmt;

/// One transition, resolved against a library: indices, not labels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// The state it started in.
    pub s: u32,
    /// The action taken.
    pub a: u32,
    /// The reward.
    pub r: f64,
    /// The state it ended in.
    pub s2: u32,
    /// Whether the episode ended with it.
    pub done: bool,
    /// The probability the behaviour policy gave `a` at `s`, if logged.
    pub prob: Option<f64>,
}

/// Bytes of one stored transition: `s`, `a`, `s2` (u32), flags (u8: bit 0
/// `done`, bit 1 `prob` present), `r` and `prob` (f64), little-endian.
pub const RECORD_BYTES: usize = 4 + 4 + 4 + 1 + 8 + 8;

impl Transition {
    /// Appends the record of [`RECORD_BYTES`].
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.s.to_le_bytes());
        out.extend_from_slice(&self.a.to_le_bytes());
        out.extend_from_slice(&self.s2.to_le_bytes());
        out.push(u8::from(self.done) | (u8::from(self.prob.is_some()) << 1));
        out.extend_from_slice(&self.r.to_le_bytes());
        out.extend_from_slice(&self.prob.unwrap_or(0.0).to_le_bytes());
    }

    /// Reads one record; `None` if `bytes` is not one.
    pub fn decode(bytes: &[u8]) -> Option<Transition> {
        if bytes.len() != RECORD_BYTES {
            return None;
        }
        let u32_at = |i: usize| -> Option<u32> {
            Some(u32::from_le_bytes(bytes.get(i..i + 4)?.try_into().ok()?))
        };
        let f64_at = |i: usize| -> Option<f64> {
            Some(f64::from_le_bytes(bytes.get(i..i + 8)?.try_into().ok()?))
        };
        let flags = *bytes.get(12)?;
        Some(Transition {
            s: u32_at(0)?,
            a: u32_at(4)?,
            s2: u32_at(8)?,
            done: flags & 1 != 0,
            r: f64_at(13)?,
            prob: (flags & 2 != 0).then_some(f64_at(21)?),
        })
    }

    /// Whether the record fits a library of `n` states and `n_actions`
    /// actions (a log read back is checked so; it was checked when taken).
    pub fn fits(&self, n: usize, n_actions: usize) -> bool {
        (self.s as usize) < n
            && (self.s2 as usize) < n
            && (self.a as usize) < n_actions
            && self.r.is_finite()
            && match self.prob {
                None => true,
                Some(p) => p > 0.0 && p <= 1.0,
            }
    }
}

/// What a batch may hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchLimits {
    /// Most transitions in one batch.
    pub max_items: usize,
    /// Rewards outside `[lo, hi]` are refused (`--reward-bound`).
    pub reward_bound: Option<(f64, f64)>,
}

/// Default most transitions in one batch (`--learn-batch-limit`).
pub const DEFAULT_MAX_BATCH: usize = 10_000;

impl Default for BatchLimits {
    fn default() -> Self {
        BatchLimits {
            max_items: DEFAULT_MAX_BATCH,
            reward_bound: None,
        }
    }
}

/// A state or an action as sent: a label (string) or an index.
#[derive(Debug)]
enum Ref<'a> {
    Borrowed(&'a str),
    Owned(String),
    Index(u64),
}

impl<'de: 'a, 'a> Deserialize<'de> for Ref<'a> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<'a>(std::marker::PhantomData<&'a ()>);
        impl<'de: 'a, 'a> Visitor<'de> for V<'a> {
            type Value = Ref<'a>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a label (string) or an index (integer >= 0)")
            }
            fn visit_borrowed_str<E: de::Error>(self, v: &'de str) -> Result<Ref<'a>, E> {
                Ok(Ref::Borrowed(v))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Ref<'a>, E> {
                Ok(Ref::Owned(v.to_string()))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Ref<'a>, E> {
                Ok(Ref::Index(v))
            }
        }
        d.deserialize_any(V(std::marker::PhantomData))
    }
}

impl Ref<'_> {
    fn label(&self) -> Option<&str> {
        match self {
            Ref::Borrowed(s) => Some(s),
            Ref::Owned(s) => Some(s),
            Ref::Index(_) => None,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Item<'a> {
    #[serde(borrow)]
    s: Ref<'a>,
    #[serde(borrow)]
    a: Ref<'a>,
    r: f64,
    #[serde(borrow)]
    s2: Ref<'a>,
    done: bool,
    #[serde(default)]
    prob: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Batch<'a> {
    #[serde(borrow)]
    transitions: Vec<Item<'a>>,
}

/// Why a batch was refused: syntax (not JSON at all) or anything else,
/// with the path of the item and field at fault.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BatchError {
    /// The body is not JSON.
    Syntax(String),
    /// JSON, but not a batch this library takes.
    Invalid(InputError),
}

impl From<InputError> for BatchError {
    fn from(e: InputError) -> Self {
        BatchError::Invalid(e)
    }
}

/// Reads `{"transitions": [...]}` against `lib`: every item is resolved
/// and checked, and the first problem refuses the whole batch (its path
/// names the item and the field, `transitions[3].a`).
///
/// States are labels, or indices below n; actions names, or indices. A
/// reward must be finite and inside `limits.reward_bound`; `prob` in
/// (0, 1]. For a library with a model, the action must be one the model
/// offers at `s` (so not at a terminal state).
///
/// # Errors
/// The first problem, as above; an empty batch, or one past
/// `limits.max_items`.
pub fn parse_batch(
    bytes: &[u8],
    lib: &Library,
    limits: &BatchLimits,
) -> Result<Vec<Transition>, BatchError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let batch: Batch<'_> = match serde_path_to_error::deserialize(&mut de) {
        Ok(b) => b,
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            return Err(match inner.classify() {
                serde_json::error::Category::Data => BatchError::Invalid(InputError::new(
                    if path == "." { String::new() } else { path },
                    inner.to_string(),
                )),
                _ => BatchError::Syntax(inner.to_string()),
            });
        }
    };
    de.end().map_err(|e| BatchError::Syntax(e.to_string()))?;
    if batch.transitions.is_empty() {
        return Err(InputError::new("transitions", "must hold at least one transition").into());
    }
    if batch.transitions.len() > limits.max_items {
        return Err(InputError::new(
            "transitions",
            format!(
                "{} transitions are more than this server takes in one batch ({}, --learn-batch-limit): split the batch",
                batch.transitions.len(),
                limits.max_items
            ),
        )
        .into());
    }
    let model = lib.model().map(|m| m.mdp());
    let mut out = Vec::with_capacity(batch.transitions.len());
    for (i, item) in batch.transitions.iter().enumerate() {
        let at = |field: &str| format!("transitions[{i}].{field}");
        let s = state(lib, &item.s, &at("s"))?;
        let s2 = state(lib, &item.s2, &at("s2"))?;
        let a = action(lib, &item.a, &at("a"))?;
        if !item.r.is_finite() {
            return Err(InputError::new(at("r"), "must be a finite number").into());
        }
        if let Some((lo, hi)) = limits.reward_bound {
            if !(lo..=hi).contains(&item.r) {
                return Err(InputError::new(
                    at("r"),
                    format!(
                        "reward {} is outside [{lo}, {hi}], the range this server takes (--reward-bound)",
                        item.r
                    ),
                )
                .into());
            }
        }
        if let Some(p) = item.prob {
            if !(p > 0.0 && p <= 1.0) {
                return Err(InputError::new(
                    at("prob"),
                    format!("must be a probability in (0, 1], got {p}"),
                )
                .into());
            }
        }
        if let Some(mdp) = model {
            let offered = mdp
                .transitions
                .get(s)
                .and_then(|t| t.get(a))
                .is_some_and(Option::is_some);
            if !offered {
                let why = if mdp.terminal.get(s).copied().unwrap_or(false) {
                    "the state is terminal: no action is taken there"
                } else {
                    "the library's model does not offer it there"
                };
                return Err(InputError::new(
                    at("a"),
                    format!(
                        "action {:?} is not available at state {:?}: {why}",
                        lib.actions()[a],
                        lib.states()[s]
                    ),
                )
                .into());
            }
        }
        out.push(Transition {
            s: index_u32(s),
            a: index_u32(a),
            r: item.r,
            s2: index_u32(s2),
            done: item.done,
            prob: item.prob,
        });
    }
    Ok(out)
}

/// Library sizes are far below 2^32 (they are held in memory); saturate
/// rather than wrap all the same.
fn index_u32(i: usize) -> u32 {
    u32::try_from(i).unwrap_or(u32::MAX)
}

fn state(lib: &Library, r: &Ref<'_>, path: &str) -> Result<usize, InputError> {
    match r {
        Ref::Index(i) => usize::try_from(*i)
            .ok()
            .filter(|&i| i < lib.n_states())
            .ok_or_else(|| {
                InputError::new(
                    path,
                    format!(
                        "state index {i} is out of range: this library has {} states (0..={})",
                        lib.n_states(),
                        lib.n_states().saturating_sub(1)
                    ),
                )
            }),
        _ => {
            let label = r.label().unwrap_or("");
            lib.state_by_label(label).ok_or_else(|| {
                InputError::new(
                    path,
                    format!("unknown state {label:?}: {}", lib.state_hint()),
                )
            })
        }
    }
}

fn action(lib: &Library, r: &Ref<'_>, path: &str) -> Result<usize, InputError> {
    let actions = lib.actions();
    match r {
        Ref::Index(i) => usize::try_from(*i)
            .ok()
            .filter(|&i| i < actions.len())
            .ok_or_else(|| {
                InputError::new(
                    path,
                    format!(
                        "action index {i} is out of range: this library has {} actions (0..={})",
                        actions.len(),
                        actions.len().saturating_sub(1)
                    ),
                )
            }),
        _ => {
            let name = r.label().unwrap_or("");
            actions.iter().position(|a| a == name).ok_or_else(|| {
                InputError::new(
                    path,
                    format!(
                        "unknown action {name:?}: expected one of {}",
                        actions.join(", ")
                    ),
                )
            })
        }
    }
}

/// π(a | s) of a policy's action at a state: 1 or 0 for a deterministic
/// one, the distribution's entry for a stochastic one.
pub fn policy_prob(action: &Action, a: usize) -> f64 {
    match action {
        Action::None => 0.0,
        Action::Det(b) => f64::from(u8::from(*b == a)),
        Action::Stochastic(dist) => dist.iter().find(|&&(b, _)| b == a).map_or(0.0, |&(_, p)| p),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip() {
        for t in [
            Transition {
                s: 3,
                a: 1,
                r: -0.25,
                s2: 7,
                done: true,
                prob: Some(0.5),
            },
            Transition {
                s: u32::MAX,
                a: 0,
                r: 1e300,
                s2: 0,
                done: false,
                prob: None,
            },
        ] {
            let mut b = Vec::new();
            t.encode(&mut b);
            assert_eq!(b.len(), RECORD_BYTES);
            assert_eq!(Transition::decode(&b), Some(t));
        }
        assert_eq!(Transition::decode(&[0; 3]), None);
    }
}
