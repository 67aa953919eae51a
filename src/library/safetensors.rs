//! The safetensors encoding of `fechner.library/v1` (reference §5), through
//! the `safetensors` crate (the format's own implementation): it parses and
//! checks the header (dtypes, shapes against byte sizes, contiguous
//! offsets) and writes files; this module maps tensors to a library.
//!
//! Tensors: `gammas` [m] F64; `values` [p, n, m] F32 or F64; optional
//! `timelines` [p, n, H] F32 or F64; `actions` [p, n] I32 (−1 where none,
//! the most probable action of a stochastic policy); optional
//! `action_probs` [p, n, A] F32 (rows of a policy's distribution; where a
//! row has more than one non-zero entry the policy is stochastic there).
//! `__metadata__` holds one key, `fechner`, a JSON string: the library
//! document without its arrays (format, name, description, states,
//! actions, policies as `[{"name"}]`, defaults, model; the timelines'
//! horizon is the tensor's last dimension).
//!
//! Values and timelines keep their dtype in memory. A file of at least
//! [`MAP_BYTES`] is mapped read-only and its values and timelines are read
//! in place (checked finite in parallel pieces, never copied); a smaller one
//! is read tensor by tensor straight into the library's arrays.

use super::file::{horizon_of, RawDefaults};
use super::mapped::{Mapped, MappedFile};
use super::{distribution, laplace_grid, Library, LibraryError, Numbers, Parts, Reading, FORMAT};
use crate::maths::policy::{Action, Policy};
use crate::maths::rows::Row;
use crate::maths::InputError;
use ::safetensors::tensor::{Metadata, TensorInfo};
use ::safetensors::{Dtype, View};
use serde::Deserialize;
use serde_json::Value;
use std::borrow::Cow;
use std::collections::HashMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;
use std::sync::Arc;

/// Largest header accepted (the metadata holds the model: allow 100 MiB).
const MAX_HEADER: u64 = 100 << 20;

/// Relative precision stated for values read as F32 when the file states
/// none: f32 rounding is 6e-8 relative.
pub const F32_PRECISION: f64 = 1e-7;

/// Tensors at least this large are read (or checked) in parallel pieces.
const PARALLEL_BYTES: usize = 64 << 20;

/// Threads to read or check `bytes` of a tensor with: one below
/// [`PARALLEL_BYTES`], else one per core (at most 8).
fn workers_for(bytes: usize) -> usize {
    if bytes >= PARALLEL_BYTES {
        std::thread::available_parallelism().map_or(1, |n| n.get().min(8))
    } else {
        1
    }
}

/// Files at least this large are mapped rather than read (below it, a copy
/// costs little and the file may change freely once loaded).
pub const MAP_BYTES: u64 = 64 << 20;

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
    fn name(&self) -> &str {
        match self {
            MetaPolicy::Name(n) | MetaPolicy::Object { name: n } => n,
        }
    }
}

/// Where tensor bytes come from: a slice holding the data section, the
/// file at the data section's offset, or the file mapped whole.
enum Data<'a> {
    Slice(&'a [u8]),
    File {
        path: &'a Path,
        start: u64,
    },
    Mapped {
        file: &'a Arc<MappedFile>,
        start: usize,
    },
}

/// The `len` bytes of `data` from `begin`.
fn bytes_at(data: &[u8], begin: usize, len: usize) -> Result<&[u8], String> {
    begin
        .checked_add(len)
        .and_then(|end| data.get(begin..end))
        .ok_or_else(|| "the data section is shorter than its header says".into())
}

impl Data<'_> {
    /// Fills `out` with the data section's bytes from `begin` on.
    fn read(&self, begin: usize, out: &mut [u8]) -> Result<(), String> {
        match self {
            Data::Slice(data) => {
                out.copy_from_slice(bytes_at(data, begin, out.len())?);
                Ok(())
            }
            Data::Mapped { file, start } => {
                let data = file.bytes().get(*start..).unwrap_or(&[]);
                out.copy_from_slice(bytes_at(data, begin, out.len())?);
                Ok(())
            }
            Data::File { path, start } => {
                let mut f = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
                f.seek(SeekFrom::Start(start + begin as u64))
                    .map_err(|e| format!("cannot read: {e}"))?;
                f.read_exact(out).map_err(|e| format!("cannot read: {e}"))
            }
        }
    }

    /// The tensor's numbers as `T`, read in parallel pieces when large, each
    /// piece checked by `ok` (finite) as it arrives.
    fn numbers<T: bytemuck::Pod + Send + Checked>(
        &self,
        name: &str,
        info: &TensorInfo,
    ) -> Result<Vec<T>, String> {
        let (begin, end) = info.data_offsets;
        let size = std::mem::size_of::<T>();
        let count = (end - begin) / size;
        let mut out = vec![T::zeroed(); count];
        let workers = workers_for(end - begin);
        let per = count.div_ceil(workers.max(1)).max(1);
        let bad = |what: String| format!("tensor {name:?}: {what}");
        let results: Vec<Result<(), String>> = std::thread::scope(|scope| {
            let handles: Vec<_> = out
                .chunks_mut(per)
                .enumerate()
                .map(|(i, piece)| {
                    scope.spawn(move || -> Result<(), String> {
                        self.read(begin + i * per * size, bytemuck::cast_slice_mut(piece))?;
                        #[cfg(target_endian = "big")]
                        for x in piece.iter_mut() {
                            bytemuck::bytes_of_mut(x).reverse();
                        }
                        if T::all_ok(piece) {
                            Ok(())
                        } else {
                            Err("numbers must be finite".into())
                        }
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| Err("a reader failed".into())))
                .collect()
        });
        for r in results {
            r.map_err(bad)?;
        }
        Ok(out)
    }

    /// A float tensor of dtype F32 or F64, kept in its dtype: read in place
    /// from a mapped file where its bytes allow, else copied.
    fn floats(&self, name: &str, info: &TensorInfo) -> Result<Numbers, String> {
        if let Data::Mapped { file, start } = self {
            let (begin, end) = info.data_offsets;
            let (begin, end) = (start + begin, start + end);
            let mapped = match info.dtype {
                Dtype::F32 => Mapped::new(file, begin, end).map(Numbers::MappedF32),
                _ => Mapped::new(file, begin, end).map(Numbers::MappedF64),
            };
            if let Some(numbers) = mapped {
                file.read_ahead(begin, end - begin);
                return match numbers.as_row() {
                    Row::F32(xs) => all_finite_parallel(xs),
                    Row::F64(xs) => all_finite_parallel(xs),
                }
                .then_some(numbers)
                .ok_or_else(|| format!("tensor {name:?}: numbers must be finite"));
            }
        }
        match info.dtype {
            Dtype::F32 => self.numbers::<f32>(name, info).map(Numbers::F32),
            _ => self.numbers::<f64>(name, info).map(Numbers::F64),
        }
    }
}

/// Whether every one of `xs` is acceptable, checked in parallel pieces
/// when they are large.
fn all_finite_parallel<T: Checked + Sync>(xs: &[T]) -> bool {
    let workers = workers_for(std::mem::size_of_val(xs));
    if workers <= 1 {
        return T::all_ok(xs);
    }
    let per = xs.len().div_ceil(workers).max(1);
    std::thread::scope(|scope| {
        let handles: Vec<_> = xs
            .chunks(per)
            .map(|piece| scope.spawn(move || T::all_ok(piece)))
            .collect();
        handles.into_iter().all(|h| h.join().unwrap_or(false))
    })
}

/// What every number of a tensor must be: floats finite, integers anything.
trait Checked: Sized {
    /// Whether every one of `xs` is acceptable.
    fn all_ok(xs: &[Self]) -> bool;
}

impl Checked for f32 {
    fn all_ok(xs: &[f32]) -> bool {
        // `fold` with `&` rather than `all`: no early exit, so it vectorises.
        xs.iter().fold(true, |ok, x| ok & x.is_finite())
    }
}

impl Checked for f64 {
    fn all_ok(xs: &[f64]) -> bool {
        xs.iter().fold(true, |ok, x| ok & x.is_finite())
    }
}

impl Checked for i32 {
    fn all_ok(_: &[i32]) -> bool {
        true
    }
}

/// The header of a file whose first bytes are `first` and whose length is
/// `file_len`: its length, checked against the file.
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

/// Names the first tensor whose bytes lie outside the data section, or two
/// tensors whose bytes overlap: the problems a file written by hand has most
/// often, said more plainly than "invalid offset".
fn check_ranges(header: &[u8], data_len: usize) -> Result<(), String> {
    let Ok(Value::Object(entries)) = serde_json::from_slice::<Value>(header) else {
        return Ok(());
    };
    let mut ranges: Vec<(u64, u64, &str)> = Vec::new();
    for (name, entry) in &entries {
        let offsets = entry.get("data_offsets").and_then(Value::as_array);
        let Some([Some(begin), Some(end)]) = offsets.map(|o| {
            [
                o.first().and_then(Value::as_u64),
                o.get(1).and_then(Value::as_u64),
            ]
        }) else {
            continue;
        };
        if begin > end || end > data_len as u64 {
            return Err(format!(
                "tensor {name:?}: data_offsets [{begin}, {end}] fall outside the data ({data_len} bytes)"
            ));
        }
        ranges.push((begin, end, name));
    }
    ranges.sort_unstable();
    for w in ranges.windows(2) {
        if w[1].0 < w[0].1 {
            return Err(format!("tensors {:?} and {:?} overlap", w[0].2, w[1].2));
        }
    }
    Ok(())
}

/// Parses and checks the header against a data section of `data_len` bytes.
/// The plainer account of bad ranges is looked for only when the header is
/// refused (the header of a large library holds its state labels: it is
/// parsed once where it is good).
fn parse_header(header: &[u8], data_len: usize) -> Result<Metadata, String> {
    let metadata: Metadata = serde_json::from_slice(header).map_err(|e| {
        check_ranges(header, data_len)
            .err()
            .unwrap_or_else(|| format!("bad safetensors header: {e}"))
    })?;
    if metadata.data_len() != data_len {
        check_ranges(header, data_len)?;
        return Err(format!(
            "bad safetensors header: its tensors cover {} bytes of data, the file holds {data_len}",
            metadata.data_len()
        ));
    }
    Ok(metadata)
}

/// Reads a safetensors library file.
pub(super) fn read_file(
    path: &Path,
    source: &str,
    reading: Reading,
) -> Result<Library, LibraryError> {
    let fail = |problem: String| LibraryError::new(source, problem);
    let mut file = std::fs::File::open(path).map_err(|e| fail(format!("cannot read: {e}")))?;
    let file_len = file
        .metadata()
        .map_err(|e| fail(format!("cannot read: {e}")))?
        .len();
    if reading == Reading::MapLarge && file_len >= MAP_BYTES {
        if let Ok(mapped) = MappedFile::open(path) {
            return read_mapped(&mapped, source);
        }
    }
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
    let metadata = parse_header(&header, data_len).map_err(fail)?;
    from_tensors(&metadata, &Data::File { path, start }).map_err(fail)
}

/// Reads a safetensors library from bytes.
pub(super) fn read_slice(bytes: &[u8], source: &str) -> Result<Library, LibraryError> {
    let fail = |problem: String| LibraryError::new(source, problem);
    let (metadata, start) = slice_header(bytes).map_err(fail)?;
    let data = bytes.get(start..).unwrap_or(&[]);
    from_tensors(&metadata, &Data::Slice(data)).map_err(fail)
}

/// Reads a safetensors library from a mapped file: its values and
/// timelines stay in the file.
fn read_mapped(file: &Arc<MappedFile>, source: &str) -> Result<Library, LibraryError> {
    let fail = |problem: String| LibraryError::new(source, problem);
    let (metadata, start) = slice_header(file.bytes()).map_err(fail)?;
    from_tensors(&metadata, &Data::Mapped { file, start }).map_err(fail)
}

/// The checked header of safetensors `bytes`, and where their data starts.
fn slice_header(bytes: &[u8]) -> Result<(Metadata, usize), String> {
    let n = header_len(bytes, bytes.len() as u64)?;
    let header = bytes.get(8..8 + n).unwrap_or(&[]);
    let data_len = bytes.len().saturating_sub(8 + n);
    Ok((parse_header(header, data_len)?, 8 + n))
}

fn need<'m>(t: Option<&'m TensorInfo>, name: &str) -> Result<&'m TensorInfo, String> {
    t.ok_or_else(|| format!("no tensor {name:?}"))
}

fn expect<'m>(
    tensors: &HashMap<String, &'m TensorInfo>,
    name: &str,
    dtypes: &[Dtype],
    shape: &[usize],
) -> Result<Option<&'m TensorInfo>, String> {
    let Some(t) = tensors.get(name).copied() else {
        return Ok(None);
    };
    if !dtypes.contains(&t.dtype) {
        let names: Vec<String> = dtypes.iter().map(ToString::to_string).collect();
        return Err(format!(
            "tensor {name:?}: dtype {} where {} is expected",
            t.dtype,
            names.join(" or ")
        ));
    }
    if t.shape != shape {
        return Err(format!(
            "tensor {name:?}: shape {:?} where {shape:?} is expected",
            t.shape
        ));
    }
    Ok(Some(t))
}

/// The library the tensors of `metadata` hold.
fn from_tensors(metadata: &Metadata, data: &Data<'_>) -> Result<Library, String> {
    let text = metadata
        .metadata()
        .as_ref()
        .and_then(|m| m.get("fechner"))
        .ok_or("__metadata__ has no \"fechner\" document (a JSON string)")?;
    // Read without tracking paths (the document may list 10^6 states); read
    // again with them only to say where a refused document went wrong.
    let meta: Meta = serde_json::from_str(text).map_err(|_| {
        let mut de = serde_json::Deserializer::from_str(text);
        match serde_path_to_error::deserialize::<_, Meta>(&mut de) {
            Err(e) => format!("__metadata__.fechner: {}: {}", e.path(), e.inner()),
            Ok(_) => "__metadata__.fechner: not a library document".into(),
        }
    })?;
    if meta.format != FORMAT {
        return Err(format!("format: must be {FORMAT:?}, got {:?}", meta.format));
    }
    let (p, n, a) = (meta.policies.len(), meta.states.len(), meta.actions.len());
    let tensors = metadata.tensors();
    let m = tensors
        .get("gammas")
        .and_then(|t| t.shape.first().copied())
        .unwrap_or(0);
    let gammas_t = need(expect(&tensors, "gammas", &[Dtype::F64], &[m])?, "gammas")?;
    let floats = [Dtype::F32, Dtype::F64];
    let values_t = need(expect(&tensors, "values", &floats, &[p, n, m])?, "values")?;
    let actions_t = need(
        expect(&tensors, "actions", &[Dtype::I32], &[p, n])?,
        "actions",
    )?;
    let h = tensors
        .get("timelines")
        .and_then(|t| t.shape.get(2).copied())
        .unwrap_or(0);
    let timelines_t = expect(&tensors, "timelines", &floats, &[p, n, h])?;
    let probs_t = expect(&tensors, "action_probs", &[Dtype::F32], &[p, n, a])?;
    let known = ["gammas", "values", "actions", "timelines", "action_probs"];
    let mut names: Vec<&String> = tensors
        .keys()
        .filter(|k| !known.contains(&k.as_str()))
        .collect();
    names.sort();
    if let Some(name) = names.first() {
        return Err(format!("unknown tensor {name:?}"));
    }

    let gammas = data.numbers::<f64>("gammas", gammas_t)?;
    let defaults = meta
        .defaults
        .unwrap_or_default()
        .read()
        .map_err(|e| e.to_string())?;
    let horizon =
        horizon_of(timelines_t.map(|_| h), defaults.horizon).map_err(|e| e.to_string())?;
    let precision = match (defaults.precision, values_t.dtype) {
        (None, Dtype::F32) => Some(F32_PRECISION),
        (p, _) => p,
    };
    // A Laplace-only library's inversion needs only the grid, H and the
    // precision: it is worked out on a thread of its own while the arrays
    // are read.
    let (laplace, read) = std::thread::scope(|scope| {
        let laplace = timelines_t
            .is_none()
            .then(|| scope.spawn(|| laplace_grid(&gammas, horizon, precision)));
        let read = read_arrays(data, values_t, actions_t, probs_t, timelines_t);
        let laplace = laplace.map(|h| {
            h.join()
                .unwrap_or_else(|_| Err(InputError::new("gammas", "the inversion failed")))
        });
        (laplace, read)
    });
    let (values, actions, probs, timelines) = read?;
    // One policy per thread: at 10^6 states a policy's actions are a large
    // allocation, made at its final size (not grown by doubling).
    let indexed: Vec<(usize, MetaPolicy)> = meta.policies.into_iter().enumerate().collect();
    let policies = crate::maths::parallel::parallel_map(&indexed, |(i, mp)| {
        let i = *i;
        let mut row_actions = Vec::with_capacity(n);
        for s in 0..n {
            let row = probs
                .as_ref()
                .and_then(|pr| pr.get((i * n + s) * a..(i * n + s + 1) * a));
            row_actions.push(
                policy_action(actions[i * n + s], row, a)
                    .map_err(|e| e.under(&format!("policies[{i}].actions[{s}]")))?,
            );
        }
        Ok(Policy {
            name: mp.name().to_string(),
            actions: row_actions,
        })
    })
    .into_iter()
    .collect::<Result<Vec<_>, InputError>>()
    .map_err(|e| e.to_string())?;
    Library::from_checked_parts_with(
        Parts {
            name: meta.name.unwrap_or_default(),
            description: meta.description.unwrap_or_default(),
            states: meta.states,
            actions: meta.actions,
            policies,
            gammas,
            values,
            timelines,
            model: meta.model,
            default_k: defaults.k,
            horizon,
            precision,
        },
        laplace,
    )
    .map_err(|e| e.to_string())
}

/// The arrays of a library file: values, actions, action probabilities and
/// timelines (each read in parallel pieces when large).
type Arrays = (Numbers, Vec<i32>, Option<Vec<f32>>, Option<Numbers>);

fn read_arrays(
    data: &Data<'_>,
    values_t: &TensorInfo,
    actions_t: &TensorInfo,
    probs_t: Option<&TensorInfo>,
    timelines_t: Option<&TensorInfo>,
) -> Result<Arrays, String> {
    let values = data.floats("values", values_t)?;
    let actions = data.numbers::<i32>("actions", actions_t)?;
    let probs = match probs_t {
        Some(t) => Some(data.numbers::<f32>("action_probs", t)?),
        None => None,
    };
    let timelines = match timelines_t {
        Some(t) => Some(data.floats("timelines", t)?),
        None => None,
    };
    Ok((values, actions, probs, timelines))
}

/// A policy's action at one state from its `actions` entry and, if the file
/// has `action_probs`, its row there. Errors have paths relative to the
/// entry (`["2"]`, or empty for the entry itself): the caller adds the
/// entry's own, so that none is made for the millions of entries that are fine.
fn policy_action(
    index: i32,
    probs: Option<&[f32]>,
    n_actions: usize,
) -> Result<Action, InputError> {
    if let Some(row) = probs {
        if row.iter().filter(|&&x| x != 0.0).count() > 1 {
            let mut dist = Vec::with_capacity(4);
            for (j, &x) in row.iter().enumerate() {
                let x = f64::from(x);
                if !(x.is_finite()
                    && (0.0..=1.0 + crate::maths::mdp::PROBABILITY_SUM_TOLERANCE).contains(&x))
                {
                    return Err(InputError::new(
                        format!("[\"{j}\"]"),
                        "probability must be a number in [0, 1]",
                    ));
                }
                if x > 0.0 {
                    dist.push((j, x));
                }
            }
            return distribution(dist, "");
        }
    }
    match usize::try_from(index) {
        Err(_) => Ok(Action::None),
        Ok(i) if i < n_actions => Ok(Action::Det(i)),
        Ok(i) => Err(InputError::new(
            "",
            format!("action index {i} is out of range 0..{n_actions}"),
        )),
    }
}

/// One tensor to write: its dtype, shape and little-endian bytes.
struct Tensor<'a> {
    dtype: Dtype,
    shape: Vec<usize>,
    bytes: Cow<'a, [u8]>,
}

impl View for &Tensor<'_> {
    fn dtype(&self) -> Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

/// Little-endian bytes of `xs`: borrowed on a little-endian machine.
fn le_bytes<T: bytemuck::Pod>(xs: &[T]) -> Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        Cow::Borrowed(bytemuck::cast_slice(xs))
    } else {
        let size = std::mem::size_of::<T>();
        let mut out = bytemuck::cast_slice::<T, u8>(xs).to_vec();
        for x in out.chunks_exact_mut(size) {
            x.reverse();
        }
        Cow::Owned(out)
    }
}

fn numbers_tensor(numbers: &Numbers, shape: Vec<usize>) -> Tensor<'_> {
    match numbers {
        Numbers::F64(v) => Tensor {
            dtype: Dtype::F64,
            shape,
            bytes: le_bytes(v),
        },
        Numbers::F32(v) => Tensor {
            dtype: Dtype::F32,
            shape,
            bytes: le_bytes(v),
        },
        Numbers::MappedF64(m) => Tensor {
            dtype: Dtype::F64,
            shape,
            bytes: le_bytes(m.as_slice()),
        },
        Numbers::MappedF32(m) => Tensor {
            dtype: Dtype::F32,
            shape,
            bytes: le_bytes(m.as_slice()),
        },
    }
}

/// Named tensors, in the order they are listed.
type Named<'a> = Vec<(&'static str, Tensor<'a>)>;

/// The tensors and metadata of `lib`.
fn tensors(lib: &Library) -> std::io::Result<(Named<'_>, HashMap<String, String>)> {
    let (p, n, m, a) = (
        lib.policies.len(),
        lib.n_states(),
        lib.gammas.len(),
        lib.actions.len(),
    );
    let doc = serde_json::to_string(&super::MetadataView(lib)).map_err(std::io::Error::other)?;
    let mut out = vec![
        (
            "gammas",
            Tensor {
                dtype: Dtype::F64,
                shape: vec![m],
                bytes: le_bytes(&lib.gammas),
            },
        ),
        ("values", numbers_tensor(&lib.values, vec![p, n, m])),
    ];
    if let Some(t) = &lib.timelines {
        out.push(("timelines", numbers_tensor(t, vec![p, n, lib.horizon])));
    }
    let actions: Vec<i32> = lib
        .policies
        .iter()
        .flat_map(|pol| pol.actions.iter())
        .map(|x| {
            x.most_probable()
                .and_then(|i| i32::try_from(i).ok())
                .unwrap_or(-1)
        })
        .collect();
    out.push((
        "actions",
        Tensor {
            dtype: Dtype::I32,
            shape: vec![p, n],
            bytes: Cow::Owned(le_bytes(&actions).into_owned()),
        },
    ));
    let stochastic = lib.policies.iter().any(|pol| {
        pol.actions
            .iter()
            .any(|x| matches!(x, Action::Stochastic(_)))
    });
    if stochastic {
        let mut probs = vec![0f32; p * n * a];
        for (i, pol) in lib.policies.iter().enumerate() {
            for (s, x) in pol.actions.iter().enumerate() {
                let row = &mut probs[(i * n + s) * a..(i * n + s + 1) * a];
                match x {
                    Action::None => {}
                    Action::Det(j) => row[*j] = 1.0,
                    Action::Stochastic(d) => {
                        for &(j, pr) in d.iter() {
                            row[j] = pr as f32;
                        }
                    }
                }
            }
        }
        out.push((
            "action_probs",
            Tensor {
                dtype: Dtype::F32,
                shape: vec![p, n, a],
                bytes: Cow::Owned(le_bytes(&probs).into_owned()),
            },
        ));
    }
    Ok((out, HashMap::from([("fechner".to_string(), doc)])))
}

/// Writes `lib` to `path` as safetensors (through a temporary file beside
/// it, renamed into place).
pub(super) fn write_file(lib: &Library, path: &Path) -> std::io::Result<()> {
    let (tensors, metadata) = tensors(lib)?;
    ::safetensors::serialize_to_file(
        tensors.iter().map(|(name, t)| (*name, t)),
        Some(metadata),
        path,
    )
    .map_err(std::io::Error::other)
}

/// `lib` as safetensors bytes.
pub(super) fn write_bytes(lib: &Library) -> std::io::Result<Vec<u8>> {
    let (tensors, metadata) = tensors(lib)?;
    ::safetensors::serialize(tensors.iter().map(|(name, t)| (*name, t)), Some(metadata))
        .map_err(std::io::Error::other)
}
