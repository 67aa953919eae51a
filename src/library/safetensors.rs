//! The safetensors encoding of `fechner.library/v1` (contract §5), written
//! and read by hand: 8 bytes of little-endian header length, a JSON header
//! naming each tensor's dtype, shape and byte range, then the raw
//! little-endian data.
//!
//! Tensors: `gammas` [m] F64; `values` [p, n, m] F32 or F64; optional
//! `timelines` [p, n, H] F32 or F64; `actions` [p, n] I32 (−1 where none,
//! the most probable action of a stochastic policy); optional
//! `action_probs` [p, n, A] F32 (rows of a policy's distribution; where a
//! row has more than one non-zero entry the policy is stochastic there).
//! `__metadata__` holds one key, `fechner`, a JSON string: the library
//! document without its arrays (format, name, description, states,
//! actions, policies as `[{"name"}]`, defaults, model, and `timelines:
//! {"horizon": H}` is implied by the tensor's shape).

use super::file::{RawDefaults, RawLibrary, RawPolicy, RawTimelines};
use super::flat::Flat3;
use super::Library;
use crate::maths::policy::Action;
use serde::Deserialize;
use serde_json::{json, Map, Value};
use std::io::Write;
use std::path::Path;

/// Largest header accepted (the metadata holds the model: allow 100 MiB).
const MAX_HEADER: u64 = 100 << 20;

/// Relative precision stated for values read as F32 when the file states
/// none: f32 rounding is 6e-8 relative.
pub const F32_PRECISION: f64 = 1e-7;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Meta {
    format: String,
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    description: Option<String>,
    states: Vec<String>,
    actions: Vec<String>,
    policies: Vec<MetaPolicy>,
    #[serde(default)]
    model: Option<Value>,
    #[serde(default)]
    defaults: Option<RawDefaults>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum MetaPolicy {
    Name(String),
    Object { name: String },
}

impl MetaPolicy {
    fn name(self) -> String {
        match self {
            MetaPolicy::Name(n) | MetaPolicy::Object { name: n } => n,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dtype {
    F64,
    F32,
    I32,
}

impl Dtype {
    fn size(self) -> usize {
        match self {
            Dtype::F64 => 8,
            Dtype::F32 | Dtype::I32 => 4,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Dtype::F64 => "F64",
            Dtype::F32 => "F32",
            Dtype::I32 => "I32",
        }
    }
}

struct Tensor {
    dtype: Dtype,
    shape: Vec<usize>,
    /// Byte range in the data section.
    begin: usize,
    end: usize,
}

/// Bytes read per step when tensors are streamed from a file (a multiple of 8).
const CHUNK: usize = 1 << 20;

/// Where tensor bytes come from: a slice of the whole file, or the file
/// itself, read tensor by tensor in chunks (so that the file is never held in
/// memory beside the arrays made from it).
enum Data<'a> {
    Slice(&'a [u8]),
    File {
        file: std::fs::File,
        /// Offset of the data section in the file.
        start: u64,
        buf: Vec<u8>,
    },
}

impl Data<'_> {
    /// Calls `f` on the tensor's bytes, in order, in pieces whose lengths are
    /// multiples of 8.
    fn each_chunk(&mut self, t: &Tensor, mut f: impl FnMut(&[u8])) -> Result<(), String> {
        match self {
            Data::Slice(data) => {
                f(data.get(t.begin..t.end).unwrap_or(&[]));
                Ok(())
            }
            Data::File { file, start, buf } => {
                use std::io::{Read, Seek, SeekFrom};
                file.seek(SeekFrom::Start(*start + t.begin as u64))
                    .map_err(|e| format!("cannot read: {e}"))?;
                let mut left = t.end - t.begin;
                buf.resize(CHUNK, 0);
                while left > 0 {
                    let n = left.min(CHUNK);
                    file.read_exact(&mut buf[..n])
                        .map_err(|e| format!("cannot read: {e}"))?;
                    f(&buf[..n]);
                    left -= n;
                }
                Ok(())
            }
        }
    }

    /// The tensor as f64s, and whether all are finite.
    fn floats(&mut self, t: &Tensor) -> Result<(Vec<f64>, bool), String> {
        let mut out = Vec::with_capacity((t.end - t.begin) / t.dtype.size());
        let dtype = t.dtype;
        self.each_chunk(t, |b| match dtype {
            Dtype::F64 => out.extend(
                b.chunks_exact(8)
                    .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])),
            ),
            Dtype::F32 => out.extend(
                b.chunks_exact(4)
                    .map(|c| f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]]))),
            ),
            Dtype::I32 => out.extend(
                b.chunks_exact(4)
                    .map(|c| f64::from(i32::from_le_bytes([c[0], c[1], c[2], c[3]]))),
            ),
        })?;
        let finite = out.iter().fold(true, |ok, x| ok & x.is_finite());
        Ok((out, finite))
    }

    fn ints(&mut self, t: &Tensor) -> Result<Vec<i32>, String> {
        let mut out = Vec::with_capacity((t.end - t.begin) / 4);
        self.each_chunk(t, |b| {
            out.extend(
                b.chunks_exact(4)
                    .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]])),
            )
        })?;
        Ok(out)
    }
}

/// Tensors by name, in header order.
type Named = Vec<(String, Tensor)>;

/// The header length from the first 8 bytes, checked against the file's
/// length.
fn header_len(first: &[u8], file_len: u64) -> Result<usize, String> {
    let len_bytes: [u8; 8] = first
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .ok_or("not a safetensors file: shorter than its 8-byte header length")?;
    let header_len = u64::from_le_bytes(len_bytes);
    if header_len > MAX_HEADER || header_len > file_len.saturating_sub(8) {
        return Err(format!(
            "not a safetensors file: header length {header_len} exceeds the file ({file_len} bytes)"
        ));
    }
    usize::try_from(header_len).map_err(|e| format!("not a safetensors file: {e}"))
}

/// Parses the header and locates every tensor, checking dtypes, shapes
/// against sizes, and byte ranges (inside the `data_len` bytes of data, not
/// overlapping).
fn parse(header_bytes: &[u8], data_len: usize) -> Result<(Map<String, Value>, Named), String> {
    let header: Map<String, Value> =
        serde_json::from_slice(header_bytes).map_err(|e| format!("bad safetensors header: {e}"))?;
    let mut metadata = Map::new();
    let mut tensors = Vec::new();
    let mut ranges: Vec<(usize, usize, String)> = Vec::new();
    for (name, entry) in header {
        if name == "__metadata__" {
            metadata = entry
                .as_object()
                .cloned()
                .ok_or("bad safetensors header: __metadata__ must be an object")?;
            continue;
        }
        let fail = |what: &str| format!("tensor {name:?}: {what}");
        let dtype = match entry.get("dtype").and_then(Value::as_str) {
            Some("F64") => Dtype::F64,
            Some("F32") => Dtype::F32,
            Some("I32") => Dtype::I32,
            Some(other) => return Err(fail(&format!("unsupported dtype {other:?}"))),
            None => return Err(fail("missing dtype")),
        };
        let shape: Vec<usize> = entry
            .get("shape")
            .and_then(Value::as_array)
            .ok_or_else(|| fail("missing shape"))?
            .iter()
            .map(|d| d.as_u64().and_then(|d| usize::try_from(d).ok()))
            .collect::<Option<_>>()
            .ok_or_else(|| fail("shape must be a list of non-negative integers"))?;
        let offsets: Vec<usize> = entry
            .get("data_offsets")
            .and_then(Value::as_array)
            .filter(|o| o.len() == 2)
            .ok_or_else(|| fail("data_offsets must be [begin, end]"))?
            .iter()
            .map(|d| d.as_u64().and_then(|d| usize::try_from(d).ok()))
            .collect::<Option<_>>()
            .ok_or_else(|| fail("data_offsets must be non-negative integers"))?;
        let (begin, end) = (offsets[0], offsets[1]);
        if begin > end || end > data_len {
            return Err(fail(&format!(
                "data_offsets [{begin}, {end}] fall outside the data ({data_len} bytes)"
            )));
        }
        let count = shape
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .and_then(|c| c.checked_mul(dtype.size()));
        if count != Some(end - begin) {
            return Err(fail(&format!(
                "{} bytes for shape {shape:?} of {}",
                end - begin,
                dtype.name()
            )));
        }
        ranges.push((begin, end, name.clone()));
        tensors.push((
            name,
            Tensor {
                dtype,
                shape,
                begin,
                end,
            },
        ));
    }
    ranges.sort();
    for w in ranges.windows(2) {
        if w[1].0 < w[0].1 {
            return Err(format!("tensors {:?} and {:?} overlap", w[0].2, w[1].2));
        }
    }
    Ok((metadata, tensors))
}

fn take(tensors: &mut Named, name: &str) -> Option<Tensor> {
    let i = tensors.iter().position(|(n, _)| n == name)?;
    Some(tensors.swap_remove(i).1)
}

fn expect(t: &Tensor, name: &str, dtypes: &[Dtype], shape: &[usize]) -> Result<(), String> {
    if !dtypes.contains(&t.dtype) {
        let names: Vec<&str> = dtypes.iter().map(|d| d.name()).collect();
        return Err(format!(
            "tensor {name:?}: dtype {} where {} is expected",
            t.dtype.name(),
            names.join(" or ")
        ));
    }
    if t.shape != shape {
        return Err(format!(
            "tensor {name:?}: shape {:?} where {shape:?} is expected",
            t.shape
        ));
    }
    Ok(())
}

impl Library {
    /// Parses and validates a library from safetensors bytes; `source` names
    /// it in errors.
    ///
    /// # Errors
    /// The source's name and the first problem (bad header, overlapping or
    /// out-of-range offsets, wrong dtype or shape, or any problem of the
    /// library itself).
    pub fn from_safetensors_slice(
        bytes: &[u8],
        source: &str,
    ) -> Result<Library, super::LibraryError> {
        let fail = |problem: String| super::LibraryError {
            source: source.to_string(),
            problem,
        };
        let n = header_len(bytes, bytes.len() as u64).map_err(fail)?;
        let header = bytes.get(8..8 + n).unwrap_or(&[]);
        let data = bytes.get(8 + n..).unwrap_or(&[]);
        Library::from_safetensors_parts(header, data.len(), Data::Slice(data), source)
    }

    /// Loads a safetensors library file, reading each tensor from the file
    /// straight into the library's arrays (the file is never in memory whole).
    ///
    /// # Errors
    /// As [`Library::from_safetensors_slice`], and failures to read.
    pub fn from_safetensors_file(
        path: &Path,
        source: &str,
    ) -> Result<Library, super::LibraryError> {
        use std::io::Read;
        let fail = |problem: String| super::LibraryError {
            source: source.to_string(),
            problem,
        };
        let mut file = std::fs::File::open(path).map_err(|e| fail(format!("cannot read: {e}")))?;
        let file_len = file
            .metadata()
            .map_err(|e| fail(format!("cannot read: {e}")))?
            .len();
        let mut first = [0u8; 8];
        let got = file
            .read(&mut first)
            .map_err(|e| fail(format!("cannot read: {e}")))?;
        let n = header_len(&first[..got], file_len).map_err(fail)?;
        let mut header = vec![0u8; n];
        file.read_exact(&mut header)
            .map_err(|e| fail(format!("cannot read: {e}")))?;
        let start = 8 + n as u64;
        let data_len =
            usize::try_from(file_len - start).map_err(|e| fail(format!("cannot read: {e}")))?;
        let data = Data::File {
            file,
            start,
            buf: Vec::new(),
        };
        Library::from_safetensors_parts(&header, data_len, data, source)
    }

    fn from_safetensors_parts(
        header: &[u8],
        data_len: usize,
        mut data: Data<'_>,
        source: &str,
    ) -> Result<Library, super::LibraryError> {
        let fail = |problem: String| super::LibraryError {
            source: source.to_string(),
            problem,
        };
        let (metadata, mut tensors) = parse(header, data_len).map_err(fail)?;
        let meta_text = metadata
            .get("fechner")
            .and_then(Value::as_str)
            .ok_or_else(|| {
                fail("__metadata__ has no \"fechner\" document (a JSON string)".into())
            })?;
        let mut de = serde_json::Deserializer::from_str(meta_text);
        let meta: Meta = serde_path_to_error::deserialize(&mut de)
            .map_err(|e| fail(format!("__metadata__.fechner: {}: {}", e.path(), e.inner())))?;
        let (p, n, a) = (meta.policies.len(), meta.states.len(), meta.actions.len());

        let gammas_t =
            take(&mut tensors, "gammas").ok_or_else(|| fail("no tensor \"gammas\"".into()))?;
        let m = gammas_t.shape.first().copied().unwrap_or(0);
        expect(&gammas_t, "gammas", &[Dtype::F64], &[m]).map_err(fail)?;
        let values_t =
            take(&mut tensors, "values").ok_or_else(|| fail("no tensor \"values\"".into()))?;
        expect(&values_t, "values", &[Dtype::F32, Dtype::F64], &[p, n, m]).map_err(fail)?;
        let actions_t =
            take(&mut tensors, "actions").ok_or_else(|| fail("no tensor \"actions\"".into()))?;
        expect(&actions_t, "actions", &[Dtype::I32], &[p, n]).map_err(fail)?;
        let timelines_t = take(&mut tensors, "timelines");
        let h = timelines_t
            .as_ref()
            .and_then(|t| t.shape.get(2).copied())
            .unwrap_or(0);
        if let Some(t) = &timelines_t {
            expect(t, "timelines", &[Dtype::F32, Dtype::F64], &[p, n, h]).map_err(fail)?;
        }
        let probs_t = take(&mut tensors, "action_probs");
        if let Some(t) = &probs_t {
            expect(t, "action_probs", &[Dtype::F32], &[p, n, a]).map_err(fail)?;
        }
        if let Some((name, _)) = tensors.first() {
            return Err(fail(format!("unknown tensor {name:?}")));
        }
        let finite = |(xs, ok): (Vec<f64>, bool), what: &str| {
            if ok {
                Ok(xs)
            } else {
                Err(fail(format!("tensor {what:?}: numbers must be finite")))
            }
        };
        let gammas = finite(data.floats(&gammas_t).map_err(fail)?, "gammas")?;
        let values = finite(data.floats(&values_t).map_err(fail)?, "values")?;
        let actions = data.ints(&actions_t).map_err(fail)?;
        let probs = match &probs_t {
            Some(t) => Some(data.floats(t).map_err(fail)?.0),
            None => None,
        };
        let policies = meta
            .policies
            .into_iter()
            .enumerate()
            .map(|(i, mp)| RawPolicy {
                name: mp.name(),
                actions: (0..n)
                    .map(|s| {
                        let row = probs
                            .as_ref()
                            .map(|pr| &pr[(i * n + s) * a..(i * n + s + 1) * a]);
                        match row {
                            Some(row) if row.iter().filter(|&&x| x != 0.0).count() > 1 => {
                                let o: Map<String, Value> = row
                                    .iter()
                                    .enumerate()
                                    .filter(|(_, &x)| x != 0.0)
                                    .map(|(j, &x)| (j.to_string(), json!(x)))
                                    .collect();
                                Value::Object(o)
                            }
                            _ => match actions[i * n + s] {
                                x if x < 0 => Value::Null,
                                x => json!(x),
                            },
                        }
                    })
                    .collect(),
            })
            .collect();
        let timelines = match timelines_t {
            Some(t) => {
                let g = finite(data.floats(&t).map_err(fail)?, "timelines")?;
                Some(RawTimelines {
                    horizon: h,
                    g: Flat3 {
                        dims: [p, n, h],
                        data: g,
                    },
                })
            }
            None => None,
        };
        let mut defaults = meta.defaults;
        if values_t.dtype == Dtype::F32 {
            let d = defaults.get_or_insert(RawDefaults {
                k: None,
                horizon: None,
                precision: None,
            });
            d.precision.get_or_insert(F32_PRECISION);
        }
        let raw = RawLibrary {
            format: meta.format,
            name: meta.name,
            description: meta.description,
            states: meta.states,
            actions: meta.actions,
            policies,
            gammas,
            values: Flat3 {
                dims: [p, n, m],
                data: values,
            },
            timelines,
            model: meta.model,
            defaults,
        };
        Library::from_raw(raw).map_err(|e| fail(e.to_string()))
    }

    /// Writes the library as safetensors (values and timelines in F64).
    ///
    /// # Errors
    /// Those of the writer.
    pub fn write_safetensors<W: Write>(&self, mut w: W) -> std::io::Result<()> {
        let (p, n, m, a) = (
            self.policies.len(),
            self.n_states(),
            self.gammas.len(),
            self.actions.len(),
        );
        let doc =
            serde_json::to_string(&super::MetadataView(self)).map_err(std::io::Error::other)?;
        let stochastic = self.policies.iter().any(|pol| {
            pol.actions
                .iter()
                .any(|x| matches!(x, Action::Stochastic(_)))
        });

        let mut blobs: Vec<(&str, &str, Vec<usize>, Blob)> = Vec::new();
        blobs.push(("gammas", "F64", vec![m], Blob::F64(&self.gammas)));
        blobs.push(("values", "F64", vec![p, n, m], Blob::F64(&self.values)));
        if let Some(t) = &self.timelines {
            blobs.push(("timelines", "F64", vec![p, n, t.horizon], Blob::F64(&t.g)));
        }
        let actions: Vec<u8> = self
            .policies
            .iter()
            .flat_map(|pol| pol.actions.iter())
            .flat_map(|x| {
                x.most_probable()
                    .and_then(|i| i32::try_from(i).ok())
                    .unwrap_or(-1)
                    .to_le_bytes()
            })
            .collect();
        blobs.push(("actions", "I32", vec![p, n], Blob::Bytes(actions)));
        if stochastic {
            let mut probs = vec![0f32; p * n * a];
            for (i, pol) in self.policies.iter().enumerate() {
                for (s, x) in pol.actions.iter().enumerate() {
                    let row = &mut probs[(i * n + s) * a..(i * n + s + 1) * a];
                    match x {
                        Action::None => {}
                        Action::Det(j) => row[*j] = 1.0,
                        Action::Stochastic(d) => {
                            for &(j, pr) in d {
                                row[j] = pr as f32;
                            }
                        }
                    }
                }
            }
            let bytes = probs.iter().flat_map(|x| x.to_le_bytes()).collect();
            blobs.push(("action_probs", "F32", vec![p, n, a], Blob::Bytes(bytes)));
        }

        let mut header = Map::new();
        header.insert("__metadata__".into(), json!({"fechner": doc}));
        let mut offset = 0usize;
        for (name, dtype, shape, blob) in &blobs {
            let len = blob.len();
            header.insert(
                (*name).into(),
                json!({"dtype": dtype, "shape": shape, "data_offsets": [offset, offset + len]}),
            );
            offset += len;
        }
        let mut text = Value::Object(header).to_string().into_bytes();
        // Pad with spaces so that the data starts 8-byte aligned.
        while text.len() % 8 != 0 {
            text.push(b' ');
        }
        w.write_all(&(text.len() as u64).to_le_bytes())?;
        w.write_all(&text)?;
        for (_, _, _, blob) in &blobs {
            blob.write_to(&mut w)?;
        }
        Ok(())
    }
}

/// A tensor's data: f64s written little-endian in chunks (no copy of the
/// whole array), or bytes ready to write.
enum Blob<'a> {
    F64(&'a [f64]),
    Bytes(Vec<u8>),
}

impl Blob<'_> {
    fn len(&self) -> usize {
        match self {
            Blob::F64(xs) => xs.len() * 8,
            Blob::Bytes(b) => b.len(),
        }
    }

    fn write_to<W: Write>(&self, w: &mut W) -> std::io::Result<()> {
        match self {
            Blob::Bytes(b) => w.write_all(b),
            Blob::F64(xs) => {
                let mut buf = Vec::with_capacity(1 << 16);
                for chunk in xs.chunks(1 << 13) {
                    buf.clear();
                    for x in chunk {
                        buf.extend_from_slice(&x.to_le_bytes());
                    }
                    w.write_all(&buf)?;
                }
                Ok(())
            }
        }
    }
}
