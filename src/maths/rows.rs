//! Rows of numbers a value is read from, in the precision they are stored
//! in, and their dot products with `f64` weights.
//!
//! A value is `Σ_i row[i] · w[i]`: a timeline against Post-k weights, or
//! Laplace samples against inversion coefficients. Rows come from a library
//! file (`f64` from JSON, `f32` or `f64` from safetensors), from a request
//! (heads sent inline) or from a network; weights are always `f64`.

/// A row of `f64` or `f32` numbers.
///
/// # Examples
///
/// ```
/// use fechner::maths::rows::Row;
///
/// let g = [0.5f32, 0.25, 0.125];
/// assert_eq!(Row::F32(&g).dot(&[1.0, 1.0, 1.0]), 0.875);
/// // Weights shorter than the row count as zero past their end.
/// assert_eq!(Row::F64(&[1.0, 2.0, 3.0]).dot(&[1.0]), 1.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Row<'a> {
    /// Numbers stored as `f64`.
    F64(&'a [f64]),
    /// Numbers stored as `f32` (read as `f64` when multiplied).
    F32(&'a [f32]),
}

impl<'a> Row<'a> {
    /// Entries `start..end` (empty where that range is not in the row).
    pub fn slice(self, start: usize, end: usize) -> Row<'a> {
        match self {
            Row::F64(r) => Row::F64(r.get(start..end).unwrap_or(&[])),
            Row::F32(r) => Row::F32(r.get(start..end).unwrap_or(&[])),
        }
    }

    /// The number of entries.
    pub fn len(&self) -> usize {
        match self {
            Row::F64(r) => r.len(),
            Row::F32(r) => r.len(),
        }
    }

    /// Whether the row is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `Σ row[i] · w[i]` over the common length (see [`dot`]).
    pub fn dot(&self, w: &[f64]) -> f64 {
        match self {
            Row::F64(r) => dot(r, w),
            Row::F32(r) => dot(r, w),
        }
    }

    /// Entry `i` as `f64` (0 past the end).
    pub fn get(&self, i: usize) -> f64 {
        match self {
            Row::F64(r) => r.get(i).copied().unwrap_or(0.0),
            Row::F32(r) => r.get(i).copied().map_or(0.0, f64::from),
        }
    }

    /// The entries as `f64`.
    pub fn to_vec(&self) -> Vec<f64> {
        match self {
            Row::F64(r) => r.to_vec(),
            Row::F32(r) => r.iter().copied().map(f64::from).collect(),
        }
    }
}

/// `Σ a_i b_i` over the common length, in four interleaved partial sums so
/// that the compiler can keep them in vector registers (a plain `sum()` is one
/// dependent chain of additions). Term i always goes to partial sum i mod 4,
/// so trailing zero weights change no bit of the result: the server's
/// trimmed weights and `fechner decide`'s full ones give the same value.
pub fn dot<T: Copy + Into<f64>>(a: &[T], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            acc[i] += x[i].into() * y[i];
        }
    }
    for (i, (x, y)) in ra.iter().zip(rb).enumerate() {
        acc[i] += (*x).into() * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Trailing zero weights leave every bit of the value as it was.
    #[test]
    fn trailing_zeros_change_nothing() {
        let g: Vec<f64> = (0..37).map(|i| 1.0 / f64::from(i + 3)).collect();
        let w: Vec<f64> = (0..37)
            .map(|i| {
                if i < 22 {
                    0.1 * f64::from(i) + 0.37
                } else {
                    0.0
                }
            })
            .collect();
        let full = dot(&g, &w);
        for len in 22..=37 {
            assert_eq!(dot(&g, &w[..len]).to_bits(), full.to_bits(), "len {len}");
        }
    }

    /// An f32 row gives the value of the same numbers widened to f64.
    #[test]
    fn f32_rows_widen_exactly() {
        let g32: Vec<f32> = (0..29).map(|i| 1.0 / (i as f32 + 2.0)).collect();
        let g64: Vec<f64> = g32.iter().copied().map(f64::from).collect();
        let w: Vec<f64> = (0..29).map(|i| 0.3 + f64::from(i) * 0.01).collect();
        assert_eq!(
            Row::F32(&g32).dot(&w).to_bits(),
            Row::F64(&g64).dot(&w).to_bits()
        );
    }
}
