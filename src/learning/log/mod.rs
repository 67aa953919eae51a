//! The transition log: every batch a learning library takes, in one order,
//! durable before it is acknowledged. Two stores share one entry format:
//!
//! - [`embedded`]: a redb database in the data directory, written by one
//!   thread that commits every batch waiting at once (group commit);
//! - `nats` (feature `nats`): a NATS JetStream stream that several
//!   replicas append to and each applies whole, in stream order.
//!
//! An entry is a batch of transitions (with the client's idempotency key,
//! if it sent one) or a publish marker (a version is due on time). Its
//! position orders it within its library's log; transition sequence
//! numbers (1, 2, …) count the transitions of the log in that order.

pub mod embedded;
#[cfg(feature = "nats")]
pub mod nats;

use super::bytes::Reader;
use super::transition::{Transition, RECORD_BYTES};

/// Most bytes of an idempotency key.
pub const MAX_KEY_BYTES: usize = 128;

/// One entry of a library's log.
#[derive(Debug, Clone, PartialEq)]
pub enum Entry {
    /// Transitions taken in one request.
    Batch {
        /// The client's idempotency key: a batch sent again with the same
        /// key is acknowledged with the first one's sequence numbers and not
        /// stored again.
        key: Option<String>,
        /// The transitions, in the order sent.
        transitions: Vec<Transition>,
    },
    /// A version is due (`--publish-interval`): publish one here if there
    /// are transitions since the last.
    Publish,
}

const BATCH_TAG: u8 = 1;
const PUBLISH_TAG: u8 = 2;

impl Entry {
    /// The stored bytes: a tag; for a batch the key (u16 length, UTF-8),
    /// the count (u32) and the records.
    pub fn encode(&self) -> Vec<u8> {
        match self {
            Entry::Publish => vec![PUBLISH_TAG],
            Entry::Batch { key, transitions } => {
                let key = key.as_deref().unwrap_or("");
                let mut out = Vec::with_capacity(7 + key.len() + RECORD_BYTES * transitions.len());
                out.push(BATCH_TAG);
                let len = u16::try_from(key.len()).unwrap_or(0);
                out.extend_from_slice(&len.to_le_bytes());
                out.extend_from_slice(&key.as_bytes()[..usize::from(len)]);
                out.extend_from_slice(&(transitions.len() as u32).to_le_bytes());
                for t in transitions {
                    t.encode(&mut out);
                }
                out
            }
        }
    }

    /// Reads what [`Entry::encode`] wrote; `None` for anything else.
    pub fn decode(bytes: &[u8]) -> Option<Entry> {
        let mut r = Reader::new(bytes);
        match r.u8()? {
            PUBLISH_TAG => r.is_empty().then_some(Entry::Publish),
            BATCH_TAG => {
                let len = u16::from_le_bytes(r.take(2)?.try_into().ok()?);
                let key = std::str::from_utf8(r.take(usize::from(len))?).ok()?;
                let count = r.u32()? as usize;
                let mut transitions = Vec::with_capacity(count.min(1 << 20));
                for _ in 0..count {
                    transitions.push(Transition::decode(r.take(RECORD_BYTES)?)?);
                }
                r.is_empty().then(|| Entry::Batch {
                    key: (!key.is_empty()).then(|| key.to_string()),
                    transitions,
                })
            }
            _ => None,
        }
    }

    /// The transitions it holds (none for a marker).
    pub fn len(&self) -> usize {
        match self {
            Entry::Batch { transitions, .. } => transitions.len(),
            Entry::Publish => 0,
        }
    }

    /// Whether it holds no transition.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The sequence numbers a stored batch was given: `first..=last`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Appended {
    /// The first transition's.
    pub first: u64,
    /// The last transition's.
    pub last: u64,
    /// Whether the batch was in the log already (sent again with its key).
    pub duplicate: bool,
}

/// Why an append was not acknowledged: the log could not store it, and
/// nothing of it was stored (a 503 whose detail says why).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogError(pub String);

impl std::fmt::Display for LogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for LogError {}

/// The name of one library's log: its id and fingerprint, so that a
/// changed library file starts a log of its own.
pub fn log_name(id: &str, fingerprint: u64) -> String {
    format!("{id}.{fingerprint:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_round_trip() {
        let t = Transition {
            s: 1,
            a: 2,
            r: 0.5,
            s2: 3,
            done: false,
            prob: None,
        };
        for e in [
            Entry::Publish,
            Entry::Batch {
                key: None,
                transitions: vec![t; 3],
            },
            Entry::Batch {
                key: Some("k-1".into()),
                transitions: vec![t],
            },
        ] {
            assert_eq!(Entry::decode(&e.encode()), Some(e));
        }
        assert_eq!(Entry::decode(&[9]), None);
        assert_eq!(Entry::decode(&[1, 0, 0, 5, 0, 0, 0]), None);
    }
}
