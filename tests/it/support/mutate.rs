//! Seeded mutations of valid inputs, shared by the fuzz tests and the hostile
//! HTTP test: structural edits of JSON values (wrong types, unknown or
//! missing fields, edge numbers, deep nesting) and byte edits (flips,
//! truncations, bad UTF-8).

use serde_json::{json, Map, Value};

/// SplitMix64: small, seeded, the same stream on every platform.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A stream from `seed`.
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 <= p
    }

    /// One element of a non-empty slice.
    pub fn pick<'a, T>(&mut self, xs: &'a [T]) -> &'a T {
        &xs[self.below(xs.len())]
    }
}

/// Numbers at or near the edges of what the parsers accept.
pub const EDGE_NUMBERS: &[f64] = &[
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    2.0,
    2.5,
    -3.0,
    0.999_999_999_999,
    1.000_000_000_001,
    5e-324,
    1e-300,
    1e-9,
    4.0,
    16.0,
    17.0,
    30.0,
    63.0,
    64.0,
    65.0,
    256.0,
    257.0,
    1000.0,
    1001.0,
    4096.0,
    4097.0,
    10_000.0,
    10_001.0,
    100_000.0,
    100_001.0,
    4_294_967_296.0,
    9_007_199_254_740_993.0,
    1e12,
    1_000_000_000_001.0,
    1e15,
    1e300,
    1.000_000_000_1e300,
    1e308,
    f64::MAX,
    -f64::MAX,
    f64::MIN_POSITIVE,
];

/// Strings the parsers look for, and some they should not choke on.
pub const EDGE_STRINGS: &[&str] = &[
    "",
    "exact",
    "Exact",
    "exponential",
    "hyperbolic",
    "horizon",
    "window",
    "piecewise",
    "mixture",
    "kind",
    "gamma",
    "rate",
    "power",
    "steps",
    "from",
    "to",
    "points",
    "deadline",
    "terms",
    "weight",
    "discount",
    "0,0",
    "0,1",
    "3,4",
    "a",
    "b",
    "A",
    "B",
    "mixed",
    "right",
    "17",
    "-1",
    "1e999",
    "NaN",
    "Infinity",
    "null",
    "\u{0}",
    "\u{feff}",
    "é",
    "🦀",
    "\\",
    "\"",
];

/// A JSON value chosen to be wrong in an interesting way.
pub fn edge_value(rng: &mut Rng) -> Value {
    match rng.below(12) {
        0 => Value::Null,
        1 => Value::Bool(rng.chance(0.5)),
        2..=4 => json!(*rng.pick(EDGE_NUMBERS)),
        5 => match rng.below(4) {
            0 => json!(u64::MAX),
            1 => json!(i64::MIN),
            2 => json!(rng.next_u64()),
            _ => json!(-(rng.below(1000) as i64)),
        },
        6 | 7 => json!(*rng.pick(EDGE_STRINGS)),
        8 => json!("x".repeat(rng.below(5000))),
        9 => json!([]),
        10 => json!({}),
        _ => nested(rng.below(40) + 1),
    }
}

/// `depth` arrays and objects inside each other.
pub fn nested(depth: usize) -> Value {
    let mut v = json!(1);
    for i in 0..depth {
        v = if i % 2 == 0 {
            json!([v])
        } else {
            json!({ "kind": v })
        };
    }
    v
}

fn child_count(v: &Value) -> usize {
    match v {
        Value::Array(a) => a.len(),
        Value::Object(m) => m.len(),
        _ => 0,
    }
}

/// A random node of `v`: the root, or deeper with probability 0.7 a level.
fn random_node<'a>(v: &'a mut Value, rng: &mut Rng) -> &'a mut Value {
    let n = child_count(v);
    if n == 0 || rng.chance(0.3) {
        return v;
    }
    let i = rng.below(n);
    match v {
        Value::Array(a) => random_node(&mut a[i], rng),
        Value::Object(m) => {
            let c = m.values_mut().nth(i).expect("i < len");
            random_node(c, rng)
        }
        other => other,
    }
}

fn mutate_object(m: &mut Map<String, Value>, rng: &mut Rng) {
    let keys: Vec<String> = m.keys().cloned().collect();
    match rng.below(5) {
        0 if !keys.is_empty() => {
            m.remove(rng.pick(&keys).as_str());
        }
        1 if !keys.is_empty() => {
            let k = rng.pick(&keys).clone();
            if let Some(v) = m.remove(&k) {
                let renamed = match rng.below(3) {
                    0 => k.to_uppercase(),
                    1 => format!("{k}_"),
                    _ => format!(" {k}"),
                };
                m.insert(renamed, v);
            }
        }
        2 => {
            let k = rng.pick(EDGE_STRINGS).to_string();
            m.insert(k, edge_value(rng));
        }
        3 => {
            m.insert("unknown_field".into(), edge_value(rng));
        }
        _ => m.clear(),
    }
}

fn mutate_array(a: &mut Vec<Value>, rng: &mut Rng) {
    match rng.below(6) {
        0 if !a.is_empty() => {
            let i = rng.below(a.len());
            a.remove(i);
        }
        1 if !a.is_empty() => {
            let i = rng.below(a.len());
            let v = a[i].clone();
            a.insert(i, v);
        }
        2 => a.push(edge_value(rng)),
        3 => a.reverse(),
        4 => a.truncate(rng.below(a.len() + 1)),
        _ => a.clear(),
    }
}

fn mutate_number(x: f64, rng: &mut Rng) -> Value {
    let y = match rng.below(6) {
        0 => -x,
        1 => x * 10f64.powi(rng.below(40) as i32 - 20),
        2 => x + 0.5,
        3 => x - 1.0,
        4 => x.round(),
        _ => *rng.pick(EDGE_NUMBERS),
    };
    serde_json::Number::from_f64(y).map_or(Value::Null, Value::Number)
}

/// Applies one structural edit at a random node of `v`.
pub fn mutate_once(v: &mut Value, rng: &mut Rng) {
    let node = random_node(v, rng);
    if rng.chance(0.35) {
        *node = edge_value(rng);
        return;
    }
    match node {
        Value::Object(m) => mutate_object(m, rng),
        Value::Array(a) => mutate_array(a, rng),
        Value::Number(n) => {
            let x = n.as_f64().unwrap_or(0.0);
            *node = mutate_number(x, rng);
        }
        Value::String(s) => {
            *s = match rng.below(3) {
                0 => rng.pick(EDGE_STRINGS).to_string(),
                1 => format!("{s}x"),
                _ => s.chars().rev().collect(),
            };
        }
        Value::Bool(b) => *b = !*b,
        Value::Null => *node = edge_value(rng),
    }
    if rng.chance(0.05) {
        let inner = std::mem::take(node);
        *node = if rng.chance(0.5) {
            json!([inner])
        } else {
            json!({ "value": inner })
        };
    }
}

/// `v` after 1 to `max_edits` structural edits.
pub fn mutate_value(v: &Value, rng: &mut Rng, max_edits: usize) -> Value {
    let mut out = v.clone();
    for _ in 0..=rng.below(max_edits.max(1)) {
        mutate_once(&mut out, rng);
    }
    out
}

/// Byte sequences that are not UTF-8 or that break JSON framing.
const BAD_BYTES: &[&[u8]] = &[
    b"\xff",
    b"\xfe\xff",
    b"\xc3",
    b"\xed\xa0\x80",
    b"\xf4\x90\x80\x80",
    b"\x00",
    b"\"",
    b"\\",
    b"{",
    b"}",
    b"[",
    b"]",
    b",",
    b":",
    b"1e99999",
    b"-",
    b"\\ud800",
];

/// `bytes` after one byte-level edit: a truncation, bit flips, an inserted,
/// deleted or duplicated span, or bad UTF-8.
pub fn mutate_bytes(bytes: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut out = bytes.to_vec();
    let n = out.len();
    match rng.below(6) {
        0 => out.truncate(rng.below(n + 1)),
        1 => {
            for _ in 0..=rng.below(8) {
                if n > 0 {
                    let i = rng.below(n);
                    out[i] ^= 1 << rng.below(8);
                }
            }
        }
        2 => {
            let i = rng.below(n + 1);
            let ins = *rng.pick(BAD_BYTES);
            out.splice(i..i, ins.iter().copied());
        }
        3 if n > 0 => {
            let i = rng.below(n);
            let j = (i + 1 + rng.below(64)).min(n);
            out.drain(i..j);
        }
        4 if n > 0 => {
            let i = rng.below(n);
            let j = (i + 1 + rng.below(64)).min(n);
            let span: Vec<u8> = out[i..j].to_vec();
            out.splice(j..j, span);
        }
        _ => {
            if n > 0 {
                let i = rng.below(n);
                out[i] = rng.next_u64() as u8;
            }
        }
    }
    out
}
