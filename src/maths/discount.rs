//! Discount specs (reference §3): parsed from JSON into a validated type.
//!
//! A [`Discount`] that exists is valid; [`Discount::shifted`] moves it along
//! an episode (Algorithm 1) and never fails. [`Order`] is the Post order `k`.

use super::{index_path, json_kind, InputError};
use serde_json::Value;

/// Largest Post order `k` accepted.
pub const MAX_K: u32 = 1000;
/// Most terms in one mixture.
pub const MAX_MIXTURE_TERMS: usize = 16;
/// Deepest nesting of mixtures inside mixtures.
pub const MAX_MIXTURE_DEPTH: usize = 4;
/// Most points in one piecewise-linear spec.
pub const MAX_PIECEWISE_POINTS: usize = 256;
/// Largest value a spec may take anywhere: a piecewise `f`, and a mixture's
/// `Σ weight × (largest value of its term)`. Post-k weights are averages of
/// `f`, so they stay below it, finite, shifted or not.
pub const MAX_PEAK: f64 = 1e300;

/// The Post order of the inversion: an integer `k` in `1..=MAX_K`, or the
/// undistorted limit `"exact"` (U ≡ 1). Valid by construction: a
/// [`PostK`] is always in range.
///
/// # Examples
///
/// ```
/// use fechner::maths::discount::Order;
///
/// let k = Order::post(30).expect("30 is in 1..=1000");
/// assert_eq!(k.to_string(), "30");
/// assert_eq!(Order::parse("exact").map(Order::post_k), Ok(None));
/// assert!(Order::post(0).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Order {
    /// Post-k with this k.
    Post(PostK),
    /// `k = "exact"`: values on the undistorted timeline.
    Exact,
}

/// A Post order `k` in `1..=MAX_K`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PostK(u32);

impl PostK {
    /// `k` if it is in `1..=MAX_K`.
    ///
    /// # Errors
    /// `k = 0` or `k > MAX_K`, at path `k`.
    pub fn new(k: u32) -> Result<PostK, InputError> {
        if (1..=MAX_K).contains(&k) {
            Ok(PostK(k))
        } else {
            Err(InputError::new(
                "k",
                format!("must be an integer from 1 to {MAX_K} or \"exact\", got {k}"),
            ))
        }
    }

    /// `min(k, MAX_K)`, and 1 for 0: for orders computed rather than read
    /// (a library's largest answered k, a default lowered to it, a constant).
    pub const fn saturating(k: u32) -> PostK {
        if k == 0 {
            PostK(1)
        } else if k > MAX_K {
            PostK(MAX_K)
        } else {
            PostK(k)
        }
    }

    /// The order as a number.
    pub fn get(self) -> u32 {
        self.0
    }
}

impl std::fmt::Display for PostK {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// A discount function `f(τ*) ≥ 0` of reference §3, valid by construction.
///
/// Time-anchored parts (`steps`, window bounds, piecewise points, deadlines)
/// are stored as `f64` because shifting may take them below zero; the parser
/// only accepts in-range values.
#[derive(Debug, Clone, PartialEq)]
pub enum Discount {
    /// `f = γ^τ*`.
    Exponential {
        /// 0 < γ < 1.
        gamma: f64,
        /// Optional deadline D: f is zero after D.
        deadline: Option<f64>,
    },
    /// `f = (1 + rate·τ*)^(−power)`.
    Hyperbolic {
        /// rate > 0.
        rate: f64,
        /// power > 0.
        power: f64,
        /// Optional deadline D.
        deadline: Option<f64>,
    },
    /// `f = 1` on `[0, steps]`.
    Horizon {
        /// T ≥ 0 (an integer as parsed; max(T − t, 0) after shifting).
        steps: f64,
        /// Optional deadline D.
        deadline: Option<f64>,
    },
    /// `f = 1` on `(from, to]`; `to = None` is ∞. After shifting `to` may be ≤ 0
    /// (zero weight everywhere).
    Window {
        /// Lower bound a ≥ 0 (exclusive).
        from: f64,
        /// Upper bound b (inclusive); `None` = ∞.
        to: Option<f64>,
        /// Optional deadline D.
        deadline: Option<f64>,
    },
    /// Linear between `points` (τ* strictly increasing, f ≥ 0); the first
    /// value is held before the first point and the last after the last.
    Piecewise {
        /// `(τ*, f)` pairs.
        points: Vec<(f64, f64)>,
        /// Optional deadline D.
        deadline: Option<f64>,
    },
    /// `Σ weight · f_term`.
    Mixture {
        /// `(weight ≥ 0, discount)` pairs, 1 to `MAX_MIXTURE_TERMS`.
        terms: Vec<(f64, Discount)>,
    },
}

/// `base.name` (or `name` at the root).
fn field_path(base: &str, name: &str) -> String {
    if base.is_empty() {
        name.to_string()
    } else {
        format!("{base}.{name}")
    }
}

/// A finite number at `path`, with `-0` read as `0`.
fn number(v: &Value, path: &str) -> Result<f64, InputError> {
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x + 0.0),
        Some(_) => Err(InputError::new(path, "must be a finite number")),
        None => Err(InputError::new(
            path,
            format!("must be a number, got {}", json_kind(v)),
        )),
    }
}

/// `v` as a JSON object at `path`.
fn object<'a>(v: &'a Value, path: &str) -> Result<&'a serde_json::Map<String, Value>, InputError> {
    v.as_object()
        .ok_or_else(|| InputError::new(path, format!("must be an object, got {}", json_kind(v))))
}

/// Refuses any key of `map` not in `allowed`.
fn only_fields(
    map: &serde_json::Map<String, Value>,
    path: &str,
    allowed: &[&str],
) -> Result<(), InputError> {
    for key in map.keys() {
        if !allowed.contains(&key.as_str()) {
            return Err(InputError::new(
                field_path(path, key),
                format!("unknown field; accepted: {}", allowed.join(", ")),
            ));
        }
    }
    Ok(())
}

/// A required field of `map`.
fn required<'a>(
    map: &'a serde_json::Map<String, Value>,
    path: &str,
    name: &str,
) -> Result<&'a Value, InputError> {
    map.get(name)
        .ok_or_else(|| InputError::new(field_path(path, name), "is required"))
}

/// An optional field of `map`; `null` counts as absent.
fn optional<'a>(map: &'a serde_json::Map<String, Value>, name: &str) -> Option<&'a Value> {
    map.get(name).filter(|v| !v.is_null())
}

/// A number `≥ 0` at `path`.
fn non_negative(v: &Value, path: &str) -> Result<f64, InputError> {
    let x = number(v, path)?;
    if x < 0.0 {
        return Err(InputError::new(path, format!("must be ≥ 0, got {v}")));
    }
    Ok(x)
}

/// A number in `[0, MAX_PEAK]` at `path`: a piecewise value.
fn peak_value(v: &Value, path: &str) -> Result<f64, InputError> {
    let x = non_negative(v, path)?;
    if x > MAX_PEAK {
        return Err(InputError::new(
            path,
            format!("must be at most {MAX_PEAK:e}, got {v}"),
        ));
    }
    Ok(x)
}

/// A number `> 0` at `path`.
fn positive(v: &Value, path: &str) -> Result<f64, InputError> {
    let x = number(v, path)?;
    if x <= 0.0 {
        return Err(InputError::new(path, format!("must be > 0, got {v}")));
    }
    Ok(x)
}

/// The optional `deadline` of `map` (a number ≥ 0).
fn deadline(map: &serde_json::Map<String, Value>, path: &str) -> Result<Option<f64>, InputError> {
    optional(map, "deadline")
        .map(|v| non_negative(v, &field_path(path, "deadline")))
        .transpose()
}

/// The kinds a spec may have.
const KINDS: &str = "exponential, hyperbolic, horizon, window, piecewise, mixture";

/// A JSON number for `x`: an integer when `x` is a whole number that JSON
/// integers hold exactly, otherwise a float.
fn whole_or_float(x: f64) -> Value {
    const EXACT: f64 = 9_007_199_254_740_992.0; // 2^53
    if x.fract() == 0.0 && (0.0..EXACT).contains(&x) {
        Value::from(x as u64)
    } else {
        Value::from(x)
    }
}

impl Order {
    /// Reads `k` from JSON: an integer `1..=MAX_K` (a whole number such as
    /// `30.0` is accepted) or the string `"exact"`.
    ///
    /// # Errors
    /// Anything else, at `path`.
    pub fn from_json(v: &Value, path: &str) -> Result<Order, InputError> {
        let wrong = || {
            InputError::new(
                path,
                format!("must be an integer from 1 to {MAX_K} or \"exact\", got {v}"),
            )
        };
        match v {
            Value::String(s) if s == "exact" => Ok(Order::Exact),
            Value::Number(n) => {
                let x = n.as_f64().ok_or_else(wrong)?;
                if x.fract() == 0.0 && (1.0..=f64::from(MAX_K)).contains(&x) {
                    Ok(Order::Post(PostK(x as u32)))
                } else {
                    Err(wrong())
                }
            }
            _ => Err(wrong()),
        }
    }

    /// Reads `k` from text (a command-line flag or a query string): `"30"` or
    /// `"exact"`; surrounding whitespace is ignored.
    ///
    /// # Errors
    /// Anything else, at path `k`.
    pub fn parse(text: &str) -> Result<Order, InputError> {
        let t = text.trim();
        if t == "exact" {
            return Ok(Order::Exact);
        }
        match t.parse::<u64>() {
            Ok(k) if (1..=u64::from(MAX_K)).contains(&k) => Ok(Order::Post(PostK(k as u32))),
            _ => Err(InputError::new(
                "k",
                format!("must be an integer from 1 to {MAX_K} or \"exact\", got {t:?}"),
            )),
        }
    }

    /// Post-k with this `k`.
    ///
    /// # Errors
    /// `k` outside `1..=MAX_K`, at path `k`.
    pub fn post(k: u32) -> Result<Order, InputError> {
        PostK::new(k).map(Order::Post)
    }

    /// `k` for Post-k, `None` for `"exact"`.
    pub fn post_k(self) -> Option<u32> {
        match self {
            Order::Post(k) => Some(k.get()),
            Order::Exact => None,
        }
    }

    /// `k` as JSON: a number, or `"exact"`.
    pub fn to_json(&self) -> Value {
        match self {
            Order::Post(k) => Value::from(k.get()),
            Order::Exact => Value::from("exact"),
        }
    }
}

impl std::fmt::Display for Order {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Order::Post(k) => write!(f, "{k}"),
            Order::Exact => write!(f, "exact"),
        }
    }
}

impl Discount {
    /// An upper bound of `f` over all τ*: 1 for the step and decay kinds,
    /// the largest point of a piecewise spec, `Σ weight × peak` for a mixture.
    pub fn peak(&self) -> f64 {
        match self {
            Discount::Piecewise { points, .. } => {
                points.iter().map(|&(_, f)| f).fold(0.0, f64::max)
            }
            Discount::Mixture { terms } => terms.iter().map(|(w, t)| w * t.peak()).sum(),
            _ => 1.0,
        }
    }

    /// Parses and validates a spec of reference §3. `path` names `v` in error
    /// paths (e.g. `"discount"` gives `discount.terms[1].discount.rate`).
    ///
    /// Strict: unknown kinds and fields, missing required fields, wrong JSON
    /// types and out-of-range numbers are errors whose message says what is
    /// accepted. Optional fields (`power`, `to`, `deadline`) given as `null`
    /// count as omitted.
    ///
    /// # Errors
    /// The first problem found, with its JSON path.
    ///
    /// # Examples
    ///
    /// ```
    /// use fechner::maths::discount::Discount;
    /// use serde_json::json;
    ///
    /// let spec = json!({"kind": "hyperbolic", "rate": 0.2, "deadline": 30});
    /// let d = Discount::from_json(&spec, "discount")?;
    /// assert_eq!(d, Discount::Hyperbolic { rate: 0.2, power: 1.0, deadline: Some(30.0) });
    ///
    /// let bad = Discount::from_json(&json!({"kind": "exponential", "gamma": 1.5}), "discount");
    /// assert_eq!(bad.unwrap_err().to_string(), "discount.gamma: must be in (0, 1), got 1.5");
    /// # Ok::<(), fechner::maths::InputError>(())
    /// ```
    pub fn from_json(v: &Value, path: &str) -> Result<Discount, InputError> {
        Self::parse_at(v, path, 0)
    }

    /// [`Discount::from_json`] inside `depth` enclosing mixtures.
    fn parse_at(v: &Value, path: &str, depth: usize) -> Result<Discount, InputError> {
        let map = object(v, path)?;
        let kind_path = field_path(path, "kind");
        let kind = match required(map, path, "kind")? {
            Value::String(s) => s.as_str(),
            other => {
                return Err(InputError::new(
                    kind_path,
                    format!(
                        "must be a string (one of {KINDS}), got {}",
                        json_kind(other)
                    ),
                ))
            }
        };
        match kind {
            "exponential" => {
                only_fields(map, path, &["kind", "gamma", "deadline"])?;
                let p = field_path(path, "gamma");
                let g = required(map, path, "gamma")?;
                let gamma = number(g, &p)?;
                if !(gamma > 0.0 && gamma < 1.0) {
                    return Err(InputError::new(p, format!("must be in (0, 1), got {g}")));
                }
                Ok(Discount::Exponential {
                    gamma,
                    deadline: deadline(map, path)?,
                })
            }
            "hyperbolic" => {
                only_fields(map, path, &["kind", "rate", "power", "deadline"])?;
                let rate = positive(required(map, path, "rate")?, &field_path(path, "rate"))?;
                let power = optional(map, "power")
                    .map(|p| positive(p, &field_path(path, "power")))
                    .transpose()?
                    .unwrap_or(1.0);
                Ok(Discount::Hyperbolic {
                    rate,
                    power,
                    deadline: deadline(map, path)?,
                })
            }
            "horizon" => {
                only_fields(map, path, &["kind", "steps", "deadline"])?;
                let p = field_path(path, "steps");
                let s = required(map, path, "steps")?;
                let steps = number(s, &p)?;
                if steps < 0.0 || steps.fract() != 0.0 {
                    return Err(InputError::new(
                        p,
                        format!("must be an integer ≥ 0, got {s}"),
                    ));
                }
                Ok(Discount::Horizon {
                    steps,
                    deadline: deadline(map, path)?,
                })
            }
            "window" => {
                only_fields(map, path, &["kind", "from", "to", "deadline"])?;
                let from = non_negative(required(map, path, "from")?, &field_path(path, "from"))?;
                let to = match optional(map, "to") {
                    None => None,
                    Some(t) => {
                        let p = field_path(path, "to");
                        let b = number(t, &p)?;
                        if b <= from {
                            return Err(InputError::new(
                                p,
                                format!(
                                    "must be greater than from ({}), or null for ∞, got {t}",
                                    whole_or_float(from)
                                ),
                            ));
                        }
                        Some(b)
                    }
                };
                Ok(Discount::Window {
                    from,
                    to,
                    deadline: deadline(map, path)?,
                })
            }
            "piecewise" => {
                only_fields(map, path, &["kind", "points", "deadline"])?;
                let p = field_path(path, "points");
                let pts = required(map, path, "points")?;
                let list = pts.as_array().ok_or_else(|| {
                    InputError::new(
                        p.as_str(),
                        format!("must be an array of [τ*, f] pairs, got {}", json_kind(pts)),
                    )
                })?;
                if list.is_empty() || list.len() > MAX_PIECEWISE_POINTS {
                    return Err(InputError::new(
                        p,
                        format!(
                            "must have 1 to {MAX_PIECEWISE_POINTS} points, got {}",
                            list.len()
                        ),
                    ));
                }
                let mut points: Vec<(f64, f64)> = Vec::with_capacity(list.len());
                for (i, item) in list.iter().enumerate() {
                    let ip = index_path(&p, i);
                    let pair = match item.as_array() {
                        Some(a) if a.len() == 2 => a,
                        _ => {
                            return Err(InputError::new(
                                ip,
                                format!("must be a [τ*, f] pair of numbers, got {item}"),
                            ))
                        }
                    };
                    let xp = index_path(&ip, 0);
                    let x = non_negative(&pair[0], &xp)?;
                    if let Some(&(prev, _)) = points.last() {
                        if x <= prev {
                            return Err(InputError::new(
                                xp,
                                format!(
                                    "τ* must increase strictly: must be greater than {}, got {}",
                                    whole_or_float(prev),
                                    pair[0]
                                ),
                            ));
                        }
                    }
                    let f = peak_value(&pair[1], &index_path(&ip, 1))?;
                    points.push((x, f));
                }
                Ok(Discount::Piecewise {
                    points,
                    deadline: deadline(map, path)?,
                })
            }
            "mixture" => {
                if map.contains_key("deadline") {
                    return Err(InputError::new(
                        field_path(path, "deadline"),
                        "a mixture takes no deadline; give it to each term",
                    ));
                }
                only_fields(map, path, &["kind", "terms"])?;
                if depth >= MAX_MIXTURE_DEPTH {
                    return Err(InputError::new(
                        path,
                        format!("mixtures may nest at most {MAX_MIXTURE_DEPTH} deep"),
                    ));
                }
                let p = field_path(path, "terms");
                let ts = required(map, path, "terms")?;
                let list = ts.as_array().ok_or_else(|| {
                    InputError::new(
                        p.as_str(),
                        format!(
                            "must be an array of {{\"weight\", \"discount\"}} objects, got {}",
                            json_kind(ts)
                        ),
                    )
                })?;
                if list.is_empty() || list.len() > MAX_MIXTURE_TERMS {
                    return Err(InputError::new(
                        p,
                        format!(
                            "must have 1 to {MAX_MIXTURE_TERMS} terms, got {}",
                            list.len()
                        ),
                    ));
                }
                let mut terms = Vec::with_capacity(list.len());
                for (i, item) in list.iter().enumerate() {
                    let ip = index_path(&p, i);
                    let term = object(item, &ip)?;
                    only_fields(term, &ip, &["weight", "discount"])?;
                    let weight =
                        non_negative(required(term, &ip, "weight")?, &field_path(&ip, "weight"))?;
                    let inner = Discount::parse_at(
                        required(term, &ip, "discount")?,
                        &field_path(&ip, "discount"),
                        depth + 1,
                    )?;
                    terms.push((weight, inner));
                }
                let mixture = Discount::Mixture { terms };
                let peak = mixture.peak();
                if !peak.is_finite() || peak > MAX_PEAK {
                    return Err(InputError::new(
                        p,
                        format!("Σ weight × (the term's largest value) must be at most {MAX_PEAK:e}, got {peak:e}"),
                    ));
                }
                Ok(mixture)
            }
            other => Err(InputError::new(
                kind_path,
                format!("unknown kind {other:?}; accepted: {KINDS}"),
            )),
        }
    }

    /// The canonical JSON form: keys in a fixed order, every optional field
    /// explicit except an absent `deadline` or an infinite window end
    /// (omitted), `power` always present. `from_json(to_json(d)) == d` for
    /// every parsed spec, so the text serves as a cache key. (A shifted spec
    /// may hold values the parser refuses, such as a negative window end.)
    pub fn to_json(&self) -> Value {
        let mut m = serde_json::Map::new();
        let with_deadline = |m: &mut serde_json::Map<String, Value>, d: &Option<f64>| {
            if let Some(d) = d {
                m.insert("deadline".into(), Value::from(*d));
            }
        };
        match self {
            Discount::Exponential { gamma, deadline } => {
                m.insert("kind".into(), "exponential".into());
                m.insert("gamma".into(), Value::from(*gamma));
                with_deadline(&mut m, deadline);
            }
            Discount::Hyperbolic {
                rate,
                power,
                deadline,
            } => {
                m.insert("kind".into(), "hyperbolic".into());
                m.insert("rate".into(), Value::from(*rate));
                m.insert("power".into(), Value::from(*power));
                with_deadline(&mut m, deadline);
            }
            Discount::Horizon { steps, deadline } => {
                m.insert("kind".into(), "horizon".into());
                m.insert("steps".into(), whole_or_float(*steps));
                with_deadline(&mut m, deadline);
            }
            Discount::Window { from, to, deadline } => {
                m.insert("kind".into(), "window".into());
                m.insert("from".into(), Value::from(*from));
                if let Some(to) = to {
                    m.insert("to".into(), Value::from(*to));
                }
                with_deadline(&mut m, deadline);
            }
            Discount::Piecewise { points, deadline } => {
                m.insert("kind".into(), "piecewise".into());
                let pts: Vec<Value> = points
                    .iter()
                    .map(|&(x, f)| Value::Array(vec![Value::from(x), Value::from(f)]))
                    .collect();
                m.insert("points".into(), Value::Array(pts));
                with_deadline(&mut m, deadline);
            }
            Discount::Mixture { terms } => {
                m.insert("kind".into(), "mixture".into());
                let ts: Vec<Value> = terms
                    .iter()
                    .map(|(w, d)| {
                        let mut t = serde_json::Map::new();
                        t.insert("weight".into(), Value::from(*w));
                        t.insert("discount".into(), d.to_json());
                        Value::Object(t)
                    })
                    .collect();
                m.insert("terms".into(), Value::Array(ts));
            }
        }
        Value::Object(m)
    }

    /// The spec in force `t` steps later, `f_t(τ*) = f(τ* + t)` for the
    /// time-anchored parts (reference §3): horizon steps `max(T − t, 0)`;
    /// window bounds `max(a − t, 0)` and `b − t` (zero weight once `b − t ≤
    /// 0`); piecewise points move left by t (τ* may become negative; f is
    /// still held before the first point); deadlines `max(D − t, 0)`;
    /// exponential and hyperbolic shapes unchanged; mixtures shift each term.
    ///
    /// # Examples
    ///
    /// ```
    /// use fechner::maths::discount::Discount;
    /// use serde_json::json;
    ///
    /// // "Rewards within 40 steps", 15 steps into an episode: 25 steps are left.
    /// let d = Discount::from_json(&json!({"kind": "horizon", "steps": 40}), "discount")?;
    /// assert_eq!(d.shifted(15), Discount::Horizon { steps: 25.0, deadline: None });
    /// // A window (10, 50] after 20 steps is (0, 30]; the shape of a hyperbola stays.
    /// let w = Discount::from_json(&json!({"kind": "window", "from": 10, "to": 50}), "discount")?;
    /// assert_eq!(w.shifted(20), Discount::Window { from: 0.0, to: Some(30.0), deadline: None });
    /// # Ok::<(), fechner::maths::InputError>(())
    /// ```
    pub fn shifted(&self, steps_taken: u64) -> Discount {
        let t = steps_taken as f64;
        let dl = |d: &Option<f64>| d.map(|d| (d - t).max(0.0));
        match self {
            Discount::Exponential { gamma, deadline } => Discount::Exponential {
                gamma: *gamma,
                deadline: dl(deadline),
            },
            Discount::Hyperbolic {
                rate,
                power,
                deadline,
            } => Discount::Hyperbolic {
                rate: *rate,
                power: *power,
                deadline: dl(deadline),
            },
            Discount::Horizon { steps, deadline } => Discount::Horizon {
                steps: (steps - t).max(0.0),
                deadline: dl(deadline),
            },
            Discount::Window { from, to, deadline } => Discount::Window {
                from: (from - t).max(0.0),
                to: to.map(|b| b - t),
                deadline: dl(deadline),
            },
            Discount::Piecewise { points, deadline } => Discount::Piecewise {
                points: points.iter().map(|&(x, f)| (x - t, f)).collect(),
                deadline: dl(deadline),
            },
            Discount::Mixture { terms } => Discount::Mixture {
                terms: terms
                    .iter()
                    .map(|(w, d)| (*w, d.shifted(steps_taken)))
                    .collect(),
            },
        }
    }

    /// Where the spec stops weighting the future, if it does: a horizon's
    /// steps, a window's end, a deadline (the smaller of the spec's own end
    /// and its deadline); `None` for exponential, hyperbolic and piecewise
    /// specs without a deadline and for an open window without one; a
    /// mixture's is the largest of its terms' when every term has one.
    /// Rollouts use it for their default number of steps.
    pub fn natural_end(&self) -> Option<f64> {
        let min_opt = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(x), Some(y)) => Some(x.min(y)),
            (x, None) => x,
            (None, y) => y,
        };
        match self {
            Discount::Exponential { deadline, .. }
            | Discount::Hyperbolic { deadline, .. }
            | Discount::Piecewise { deadline, .. } => *deadline,
            Discount::Horizon { steps, deadline } => min_opt(Some(*steps), *deadline),
            Discount::Window { to, deadline, .. } => min_opt(*to, *deadline),
            Discount::Mixture { terms } => {
                let mut end = f64::NEG_INFINITY;
                for (_, d) in terms {
                    end = end.max(d.natural_end()?);
                }
                if end.is_finite() {
                    Some(end)
                } else {
                    None
                }
            }
        }
    }
}
