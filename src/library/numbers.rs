//! The numbers of a library's arrays, kept in the precision of their file:
//! `f64` from JSON, `f32` or `f64` from safetensors. A library of 10^6
//! states stored in `f32` stays that size in memory.

use crate::maths::rows::Row;

/// A flat, row-major array of finite numbers.
#[derive(Debug, Clone, PartialEq)]
pub enum Numbers {
    /// `f64` numbers.
    F64(Vec<f64>),
    /// `f32` numbers.
    F32(Vec<f32>),
}

impl Numbers {
    /// How many numbers.
    pub fn len(&self) -> usize {
        match self {
            Numbers::F64(v) => v.len(),
            Numbers::F32(v) => v.len(),
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// All of them, as a row.
    pub fn as_row(&self) -> Row<'_> {
        match self {
            Numbers::F64(v) => Row::F64(v),
            Numbers::F32(v) => Row::F32(v),
        }
    }

    /// Numbers `start..start + len` as a row (empty if out of range).
    pub fn row(&self, start: usize, len: usize) -> Row<'_> {
        self.as_row().slice(start, start.saturating_add(len))
    }

    /// Whether every number is finite.
    pub fn all_finite(&self) -> bool {
        match self {
            Numbers::F64(v) => v.iter().all(|x| x.is_finite()),
            Numbers::F32(v) => v.iter().all(|x| x.is_finite()),
        }
    }

    /// Whether they are stored as `f32`.
    pub fn is_f32(&self) -> bool {
        matches!(self, Numbers::F32(_))
    }

    /// The numbers as `f64` (a copy).
    pub fn to_f64(&self) -> Vec<f64> {
        self.as_row().to_vec()
    }
}

impl From<Vec<f64>> for Numbers {
    fn from(v: Vec<f64>) -> Self {
        Numbers::F64(v)
    }
}

impl From<Vec<f32>> for Numbers {
    fn from(v: Vec<f32>) -> Self {
        Numbers::F32(v)
    }
}
