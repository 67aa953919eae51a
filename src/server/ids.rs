//! Unguessable ids (episodes); the seeded generator is [`crate::maths::rng`].

use std::hash::{BuildHasher, Hasher};

/// 128 bits from the process's randomly keyed hasher, as 32 hex digits:
/// ids that a client cannot guess from another one.
pub fn random_id() -> String {
    let state = std::collections::hash_map::RandomState::new();
    let mut a = state.build_hasher();
    a.write_u64(0x5eed);
    let mut b = state.build_hasher();
    b.write_u64(a.finish());
    format!("{:016x}{:016x}", a.finish(), b.finish())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ids differ from one call to the next.
    #[test]
    fn ids_differ() {
        assert_ne!(random_id(), random_id());
    }
}
