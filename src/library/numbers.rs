//! The numbers of a library's arrays, kept in the precision of their file:
//! `f64` from JSON, `f32` or `f64` from safetensors. A library of 10^6
//! states stored in `f32` stays that size in memory, and a large
//! safetensors file is read in place (see [`Mapped`]).

use super::mapped::Mapped;
use crate::maths::rows::Row;

/// A flat, row-major array of finite numbers.
#[derive(Debug, Clone)]
pub enum Numbers {
    /// `f64` numbers.
    F64(Vec<f64>),
    /// `f32` numbers.
    F32(Vec<f32>),
    /// `f64` numbers read in place from a mapped file.
    MappedF64(Mapped<f64>),
    /// `f32` numbers read in place from a mapped file.
    MappedF32(Mapped<f32>),
}

/// Equal when they hold the same numbers in the same precision, wherever
/// they are stored.
impl PartialEq for Numbers {
    fn eq(&self, other: &Numbers) -> bool {
        self.as_row() == other.as_row()
    }
}

impl Numbers {
    /// How many numbers.
    pub fn len(&self) -> usize {
        self.as_row().len()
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
            Numbers::MappedF64(m) => Row::F64(m.as_slice()),
            Numbers::MappedF32(m) => Row::F32(m.as_slice()),
        }
    }

    /// Numbers `start..start + len` as a row (empty if out of range).
    pub fn row(&self, start: usize, len: usize) -> Row<'_> {
        self.as_row().slice(start, start.saturating_add(len))
    }

    /// Whether every number is finite.
    pub fn all_finite(&self) -> bool {
        match self.as_row() {
            Row::F64(v) => v.iter().all(|x| x.is_finite()),
            Row::F32(v) => v.iter().all(|x| x.is_finite()),
        }
    }

    /// Whether they are stored as `f32`.
    pub fn is_f32(&self) -> bool {
        matches!(self.as_row(), Row::F32(_))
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
