//! Stand-ins for discount-spec functions the service calls that the maths
//! module does not provide yet. Deleted once `maths::discount` has them.

use crate::maths::discount::{Discount, Order, MAX_K, MAX_MIXTURE_TERMS};
use crate::maths::InputError;
use serde_json::{json, Map, Value};

fn field<'a>(obj: &'a Map<String, Value>, name: &str) -> Option<&'a Value> {
    obj.get(name).filter(|v| !v.is_null())
}

fn number(obj: &Map<String, Value>, name: &str, path: &str) -> Result<Option<f64>, InputError> {
    match field(obj, name) {
        None => Ok(None),
        Some(v) => v
            .as_f64()
            .filter(|x| x.is_finite())
            .map(Some)
            .ok_or_else(|| InputError::new(format!("{path}.{name}"), "must be a finite number")),
    }
}

fn required(obj: &Map<String, Value>, name: &str, path: &str) -> Result<f64, InputError> {
    number(obj, name, path)?.ok_or_else(|| InputError::new(format!("{path}.{name}"), "is required"))
}

fn check_fields(obj: &Map<String, Value>, allowed: &[&str], path: &str) -> Result<(), InputError> {
    for key in obj.keys() {
        if key != "kind" && !allowed.contains(&key.as_str()) {
            return Err(InputError::new(format!("{path}.{key}"), "unknown field"));
        }
    }
    Ok(())
}

fn deadline(obj: &Map<String, Value>, path: &str) -> Result<Option<f64>, InputError> {
    let d = number(obj, "deadline", path)?;
    if d.is_some_and(|d| d < 0.0) {
        return Err(InputError::new(format!("{path}.deadline"), "must be ≥ 0"));
    }
    Ok(d)
}

fn shift_deadline(d: Option<f64>, t: f64) -> Option<f64> {
    d.map(|d| (d - t).max(0.0))
}

fn min_end(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, None) => a,
        (None, b) => b,
    }
}

impl Discount {
    /// Parses a spec of contract §3; `path` prefixes error paths.
    ///
    /// # Errors
    /// The first problem, with its JSON path.
    pub fn from_json(v: &Value, path: &str) -> Result<Discount, InputError> {
        parse(v, path, 0)
    }

    /// The spec in force at step `t` of an episode (contract §3).
    pub fn shifted(&self, t: u64) -> Discount {
        let t = t as f64;
        match self {
            Discount::Exponential { gamma, deadline } => Discount::Exponential {
                gamma: *gamma,
                deadline: shift_deadline(*deadline, t),
            },
            Discount::Hyperbolic {
                rate,
                power,
                deadline,
            } => Discount::Hyperbolic {
                rate: *rate,
                power: *power,
                deadline: shift_deadline(*deadline, t),
            },
            Discount::Horizon { steps, deadline } => Discount::Horizon {
                steps: (steps - t).max(0.0),
                deadline: shift_deadline(*deadline, t),
            },
            Discount::Window { from, to, deadline } => Discount::Window {
                from: (from - t).max(0.0),
                to: to.map(|b| b - t),
                deadline: shift_deadline(*deadline, t),
            },
            Discount::Piecewise { points, deadline } => Discount::Piecewise {
                points: points.iter().map(|&(x, y)| (x - t, y)).collect(),
                deadline: shift_deadline(*deadline, t),
            },
            Discount::Mixture { terms } => Discount::Mixture {
                terms: terms
                    .iter()
                    .map(|(w, d)| (*w, d.shifted(t as u64)))
                    .collect(),
            },
        }
    }

    /// The time after which `f` is zero, if it has one.
    pub fn natural_end(&self) -> Option<f64> {
        match self {
            Discount::Exponential { deadline, .. } | Discount::Hyperbolic { deadline, .. } => {
                *deadline
            }
            Discount::Horizon { steps, deadline } => min_end(Some(*steps), *deadline),
            Discount::Window { to, deadline, .. } => min_end(*to, *deadline),
            Discount::Piecewise { points, deadline } => {
                let ends_at_zero = points.last().is_some_and(|&(_, y)| y == 0.0);
                let end = if ends_at_zero {
                    points.last().map(|&(x, _)| x)
                } else {
                    None
                };
                min_end(end, *deadline)
            }
            Discount::Mixture { terms } => {
                let mut end: Option<f64> = Some(0.0);
                for (_, d) in terms {
                    end = match (end, d.natural_end()) {
                        (Some(a), Some(b)) => Some(a.max(b)),
                        _ => None,
                    };
                }
                end
            }
        }
    }

    /// The spec as JSON (contract §3).
    pub fn to_json(&self) -> Value {
        let mut v = match self {
            Discount::Exponential { gamma, .. } => json!({"kind": "exponential", "gamma": gamma}),
            Discount::Hyperbolic { rate, power, .. } => {
                json!({"kind": "hyperbolic", "rate": rate, "power": power})
            }
            Discount::Horizon { steps, .. } => json!({"kind": "horizon", "steps": steps}),
            Discount::Window { from, to, .. } => json!({"kind": "window", "from": from, "to": to}),
            Discount::Piecewise { points, .. } => {
                let pts: Vec<Value> = points.iter().map(|&(x, y)| json!([x, y])).collect();
                json!({"kind": "piecewise", "points": pts})
            }
            Discount::Mixture { terms } => {
                let ts: Vec<Value> = terms
                    .iter()
                    .map(|(w, d)| json!({"weight": w, "discount": d.to_json()}))
                    .collect();
                json!({"kind": "mixture", "terms": ts})
            }
        };
        let d = match self {
            Discount::Exponential { deadline, .. }
            | Discount::Hyperbolic { deadline, .. }
            | Discount::Horizon { deadline, .. }
            | Discount::Window { deadline, .. }
            | Discount::Piecewise { deadline, .. } => *deadline,
            Discount::Mixture { .. } => None,
        };
        if let (Some(d), Some(obj)) = (d, v.as_object_mut()) {
            obj.insert("deadline".into(), json!(d));
        }
        v
    }
}

fn parse(v: &Value, path: &str, depth: usize) -> Result<Discount, InputError> {
    let obj = v
        .as_object()
        .ok_or_else(|| InputError::new(path, "must be an object with a \"kind\""))?;
    let kind = obj
        .get("kind")
        .and_then(Value::as_str)
        .ok_or_else(|| InputError::new(format!("{path}.kind"), "is required (a string)"))?;
    match kind {
        "exponential" => {
            check_fields(obj, &["gamma", "deadline"], path)?;
            let gamma = required(obj, "gamma", path)?;
            if !(gamma > 0.0 && gamma < 1.0) {
                return Err(InputError::new(format!("{path}.gamma"), "must be in (0, 1)"));
            }
            Ok(Discount::Exponential { gamma, deadline: deadline(obj, path)? })
        }
        "hyperbolic" => {
            check_fields(obj, &["rate", "power", "deadline"], path)?;
            let rate = required(obj, "rate", path)?;
            let power = number(obj, "power", path)?.unwrap_or(1.0);
            if rate <= 0.0 {
                return Err(InputError::new(format!("{path}.rate"), "must be > 0"));
            }
            if power <= 0.0 {
                return Err(InputError::new(format!("{path}.power"), "must be > 0"));
            }
            Ok(Discount::Hyperbolic { rate, power, deadline: deadline(obj, path)? })
        }
        "horizon" => {
            check_fields(obj, &["steps", "deadline"], path)?;
            let steps = obj
                .get("steps")
                .and_then(Value::as_u64)
                .ok_or_else(|| InputError::new(format!("{path}.steps"), "must be an integer ≥ 0"))?;
            Ok(Discount::Horizon { steps: steps as f64, deadline: deadline(obj, path)? })
        }
        "window" => {
            check_fields(obj, &["from", "to", "deadline"], path)?;
            let from = required(obj, "from", path)?;
            let to = number(obj, "to", path)?;
            if from < 0.0 {
                return Err(InputError::new(format!("{path}.from"), "must be ≥ 0"));
            }
            if to.is_some_and(|b| b <= from) {
                return Err(InputError::new(format!("{path}.to"), "must be > from"));
            }
            Ok(Discount::Window { from, to, deadline: deadline(obj, path)? })
        }
        "piecewise" => {
            check_fields(obj, &["points", "deadline"], path)?;
            let arr = obj
                .get("points")
                .and_then(Value::as_array)
                .filter(|a| !a.is_empty())
                .ok_or_else(|| InputError::new(format!("{path}.points"), "must be a non-empty array of [τ*, f]"))?;
            let mut points = Vec::with_capacity(arr.len());
            for (i, p) in arr.iter().enumerate() {
                let pair = p
                    .as_array()
                    .filter(|a| a.len() == 2)
                    .and_then(|a| Some((a[0].as_f64()?, a[1].as_f64()?)))
                    .filter(|&(x, y)| x.is_finite() && y.is_finite() && y >= 0.0)
                    .ok_or_else(|| InputError::new(format!("{path}.points[{i}]"), "must be [τ*, f] with f ≥ 0"))?;
                if points.last().is_some_and(|&(x, _): &(f64, f64)| pair.0 <= x) {
                    return Err(InputError::new(format!("{path}.points[{i}]"), "τ* must be strictly increasing"));
                }
                points.push(pair);
            }
            Ok(Discount::Piecewise { points, deadline: deadline(obj, path)? })
        }
        "mixture" => {
            check_fields(obj, &["terms"], path)?;
            if depth >= 4 {
                return Err(InputError::new(path, "mixtures nest too deeply"));
            }
            let arr = obj
                .get("terms")
                .and_then(Value::as_array)
                .filter(|a| !a.is_empty() && a.len() <= MAX_MIXTURE_TERMS)
                .ok_or_else(|| InputError::new(format!("{path}.terms"), "must hold 1 to 16 terms"))?;
            let mut terms = Vec::with_capacity(arr.len());
            for (i, t) in arr.iter().enumerate() {
                let tp = format!("{path}.terms[{i}]");
                let w = t
                    .get("weight")
                    .and_then(Value::as_f64)
                    .filter(|w| w.is_finite() && *w >= 0.0)
                    .ok_or_else(|| InputError::new(format!("{tp}.weight"), "must be a number ≥ 0"))?;
                let d = t
                    .get("discount")
                    .ok_or_else(|| InputError::new(format!("{tp}.discount"), "is required"))?;
                terms.push((w, parse(d, &format!("{tp}.discount"), depth + 1)?));
            }
            Ok(Discount::Mixture { terms })
        }
        other => Err(InputError::new(
            format!("{path}.kind"),
            format!("unknown kind {other:?}: use exponential, hyperbolic, horizon, window, piecewise or mixture"),
        )),
    }
}

impl Order {
    /// Parses `k`: an integer in `1..=MAX_K` or `"exact"`.
    ///
    /// # Errors
    /// Anything else.
    pub fn from_json(v: &Value, path: &str) -> Result<Order, InputError> {
        match v {
            Value::String(s) if s == "exact" => Ok(Order::Exact),
            Value::Number(n) => n
                .as_u64()
                .filter(|k| (1..=u64::from(MAX_K)).contains(k))
                .map(|k| Order::Post(k as u32))
                .ok_or_else(|| {
                    InputError::new(
                        path,
                        format!("k must be an integer from 1 to {MAX_K}, or \"exact\""),
                    )
                }),
            _ => Err(InputError::new(
                path,
                format!("k must be an integer from 1 to {MAX_K}, or \"exact\""),
            )),
        }
    }

    /// Parses `k` from text.
    ///
    /// # Errors
    /// Anything but an integer in `1..=MAX_K` or `exact`.
    pub fn parse(text: &str) -> Result<Order, InputError> {
        if text == "exact" {
            return Ok(Order::Exact);
        }
        text.parse::<u32>()
            .ok()
            .filter(|k| (1..=MAX_K).contains(k))
            .map(Order::Post)
            .ok_or_else(|| {
                InputError::new(
                    "k",
                    format!("k must be an integer from 1 to {MAX_K}, or \"exact\""),
                )
            })
    }

    /// `k` as JSON: a number, or `"exact"`.
    pub fn to_json(&self) -> Value {
        match self {
            Order::Post(k) => json!(k),
            Order::Exact => json!("exact"),
        }
    }
}
