//! Nested JSON arrays of numbers (`[[[…]]]`) read straight into one flat,
//! row-major `Vec<f64>` with their shape checked, and written back the same
//! way: library files hold tens of millions of numbers, so no nested `Vec`s.

use crate::maths::rows::Row;
use serde::de::{self, DeserializeSeed, SeqAccess, Visitor};
use serde::ser::{SerializeSeq, Serializer};
use serde::{Deserialize, Deserializer, Serialize};
use std::fmt;

/// A rectangular 3-d array of finite numbers in row-major order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Flat3 {
    /// Lengths of the three levels.
    pub dims: [usize; 3],
    /// `dims[0] · dims[1] · dims[2]` numbers.
    pub data: Vec<f64>,
}

struct Level<'a> {
    depth: usize,
    dims: &'a mut [Option<usize>; 3],
    data: &'a mut Vec<f64>,
}

impl<'de> DeserializeSeed<'de> for Level<'_> {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for Level<'_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "an array nested {} deep", 3 - self.depth)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let mut len = 0usize;
        if self.depth == 2 {
            while let Some(x) = seq.next_element::<f64>()? {
                if !x.is_finite() {
                    return Err(de::Error::custom("numbers must be finite"));
                }
                self.data.push(x);
                len += 1;
            }
        } else {
            loop {
                let seed = Level {
                    depth: self.depth + 1,
                    dims: &mut *self.dims,
                    data: &mut *self.data,
                };
                if seq.next_element_seed(seed)?.is_none() {
                    break;
                }
                len += 1;
            }
        }
        match self.dims[self.depth] {
            None => self.dims[self.depth] = Some(len),
            Some(expected) if expected == len => {}
            Some(expected) => {
                return Err(de::Error::custom(format!(
                    "ragged array: an array at depth {} has {len} entries where an earlier one has {expected}",
                    self.depth + 1
                )))
            }
        }
        Ok(())
    }
}

impl<'de> Deserialize<'de> for Flat3 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let mut dims = [None; 3];
        let mut data = Vec::new();
        Level {
            depth: 0,
            dims: &mut dims,
            data: &mut data,
        }
        .deserialize(d)?;
        let outer = dims[0].unwrap_or(0);
        // An empty level hides the lengths below it.
        let d1 = if outer == 0 { 0 } else { dims[1].unwrap_or(0) };
        let d2 = if d1 == 0 { 0 } else { dims[2].unwrap_or(0) };
        Ok(Flat3 {
            dims: [outer, d1, d2],
            data,
        })
    }
}

/// Serializes `data` (row-major, `dims`) as nested arrays.
pub struct Nested<'a> {
    /// Lengths of the levels.
    pub dims: &'a [usize],
    /// The numbers.
    pub data: Row<'a>,
}

impl Serialize for Nested<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.dims {
            [] => s.serialize_seq(Some(0))?.end(),
            [n] => {
                let mut seq = s.serialize_seq(Some(*n))?;
                for i in 0..*n {
                    seq.serialize_element(&self.data.get(i))?;
                }
                seq.end()
            }
            [n, rest @ ..] => {
                let stride: usize = rest.iter().product();
                let mut seq = s.serialize_seq(Some(*n))?;
                for i in 0..*n {
                    seq.serialize_element(&Nested {
                        dims: rest,
                        data: self.data.slice(i * stride, (i + 1) * stride),
                    })?;
                }
                seq.end()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rectangular array round-trips and keeps its shape.
    #[test]
    fn round_trip() {
        let f: Flat3 = serde_json::from_str("[[[1,2],[3,4],[5,6]]]").unwrap();
        assert_eq!(f.dims, [1, 3, 2]);
        assert_eq!(f.data, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let text = serde_json::to_string(&Nested {
            dims: &f.dims,
            data: Row::F64(&f.data),
        })
        .unwrap();
        assert_eq!(text, "[[[1.0,2.0],[3.0,4.0],[5.0,6.0]]]");
    }

    /// Ragged arrays, wrong depth and non-numbers are refused.
    #[test]
    fn refuses_bad_shapes() {
        for bad in [
            "[[[1,2],[3]]]",
            "[[1,2]]",
            "[[[1,\"x\"]]]",
            "[[[1,null]]]",
            "[[[[1]]]]",
        ] {
            assert!(serde_json::from_str::<Flat3>(bad).is_err(), "{bad}");
        }
    }
}
