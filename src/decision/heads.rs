//! Value heads sent inline: one row of `V_γ` samples per candidate (a policy
//! or an action), as a [`Rows`] source with no subject.

use super::{Describe, Rows};
use crate::maths::policy::Action;
use crate::maths::rows::Row;

/// `p` rows of `m` heads, row-major, named by `names` (one per row).
#[derive(Debug, Clone, Copy)]
pub struct Heads<'a> {
    values: &'a [f64],
    m: usize,
    names: &'a [String],
}

impl<'a> Heads<'a> {
    /// The rows of `values` (`p · m` numbers, row after row), named by
    /// `names`; `p = names.len()`.
    pub fn new(values: &'a [f64], m: usize, names: &'a [String]) -> Self {
        Heads { values, m, names }
    }
}

impl Rows for Heads<'_> {
    fn count(&self) -> usize {
        self.names.len()
    }

    fn row(&self, i: usize) -> Row<'_> {
        let start = i * self.m;
        Row::F64(self.values.get(start..start + self.m).unwrap_or(&[]))
    }

    fn acts(&self, _: usize) -> bool {
        true
    }
}

impl Describe for Heads<'_> {
    fn subject(&self) -> &str {
        ""
    }

    fn name(&self, i: usize) -> &str {
        self.names.get(i).map(String::as_str).unwrap_or("")
    }

    fn action(&self, _: usize) -> Option<&Action> {
        None
    }

    fn action_name(&self, _: usize) -> Option<&str> {
        None
    }

    fn has_subject(&self) -> bool {
        false
    }
}
