//! The JSON encoding of `fechner.library/v1`: raw serde types, checked into
//! a [`Library`] by [`RawLibrary::into_library`].

use super::flat::Flat3;
use super::{
    check_policy, parse_action, Library, Numbers, Parts, DEFAULT_K, DEFAULT_LAPLACE_HORIZON, FORMAT,
};
use crate::maths::discount::Order;
use crate::maths::policy::Policy;
use crate::maths::InputError;
use serde::Deserialize;
use serde_json::Value;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLibrary {
    pub format: String,
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
    pub states: Vec<String>,
    pub actions: Vec<String>,
    pub policies: Vec<RawPolicy>,
    pub gammas: Vec<f64>,
    pub values: Flat3,
    #[serde(default)]
    pub timelines: Option<RawTimelines>,
    #[serde(default)]
    pub model: Option<Value>,
    #[serde(default)]
    pub defaults: Option<RawDefaults>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPolicy {
    pub name: String,
    pub actions: Vec<Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTimelines {
    pub horizon: usize,
    pub g: Flat3,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDefaults {
    #[serde(default)]
    pub k: Option<Value>,
    #[serde(default)]
    pub horizon: Option<usize>,
    #[serde(default)]
    pub precision: Option<f64>,
}

/// `defaults` read: the order, the Laplace-only horizon, the precision.
pub(super) struct Defaults {
    pub k: Order,
    pub horizon: Option<usize>,
    pub precision: Option<f64>,
}

impl RawDefaults {
    pub fn read(self) -> Result<Defaults, InputError> {
        let k = match &self.k {
            None => DEFAULT_K,
            Some(v) => Order::from_json(v, "defaults.k")?,
        };
        Ok(Defaults {
            k,
            horizon: self.horizon,
            precision: self.precision,
        })
    }
}

/// The library's H: the timelines' own, which `defaults.horizon` may repeat
/// but not contradict; else `defaults.horizon`; else the Laplace default.
pub(super) fn horizon_of(
    timelines: Option<usize>,
    defaults: Option<usize>,
) -> Result<usize, InputError> {
    match (timelines, defaults) {
        (Some(t), Some(h)) if h != t => Err(InputError::new(
            "defaults.horizon",
            format!("is {h} but the timelines hold {t} steps"),
        )),
        (Some(t), _) => Ok(t),
        (None, h) => Ok(h.unwrap_or(DEFAULT_LAPLACE_HORIZON)),
    }
}

/// Checks that `dims` are `[p, n, m]` as the rest of the file says.
fn check_dims(
    field: &str,
    dims: [usize; 3],
    expected: [usize; 3],
    layout: &str,
) -> Result<(), InputError> {
    if dims != expected {
        return Err(InputError::new(
            field,
            format!("has shape {dims:?}, expected {expected:?} ({layout})"),
        ));
    }
    Ok(())
}

impl RawLibrary {
    /// The library this document describes, validated.
    pub fn into_library(self) -> Result<Library, InputError> {
        if self.format != FORMAT {
            return Err(InputError::new(
                "format",
                format!("must be {FORMAT:?}, got {:?}", self.format),
            ));
        }
        let (n, n_actions) = (self.states.len(), self.actions.len());
        // Without states, actions or policies the library's own checks name
        // the problem; the per-policy ones below would only echo it.
        let structural = n > 0 && n_actions > 0 && !self.policies.is_empty();
        let mut policies = Vec::with_capacity(self.policies.len());
        for (i, rp) in self.policies.into_iter().enumerate() {
            if !structural {
                policies.push(Policy {
                    name: rp.name,
                    actions: Vec::new(),
                });
                continue;
            }
            check_policy(i, &rp.name, rp.actions.len(), n, &policies)?;
            let actions = rp
                .actions
                .iter()
                .enumerate()
                .map(|(s, v)| parse_action(v, n_actions, &format!("policies[{i}].actions[{s}]")))
                .collect::<Result<Vec<_>, _>>()?;
            policies.push(Policy {
                name: rp.name,
                actions,
            });
        }
        let (p, m) = (policies.len(), self.gammas.len());
        if structural && m > 0 {
            check_dims(
                "values",
                self.values.dims,
                [p, n, m],
                "[policy][state][gamma]",
            )?;
        }
        let defaults = self.defaults.unwrap_or_default().read()?;
        let timelines_h = self.timelines.as_ref().map(|t| t.horizon);
        if let Some(t) = &self.timelines {
            if t.horizon == 0 || t.horizon > super::MAX_HORIZON {
                return Err(InputError::new(
                    "timelines.horizon",
                    format!("must be in 1..={}, got {}", super::MAX_HORIZON, t.horizon),
                ));
            }
            if structural {
                check_dims(
                    "timelines.g",
                    t.g.dims,
                    [p, n, t.horizon],
                    "[policy][state][tau]",
                )?;
            }
        }
        let horizon = horizon_of(timelines_h, defaults.horizon)?;
        Library::from_checked_parts(Parts {
            name: self.name.unwrap_or_default(),
            description: self.description.unwrap_or_default(),
            states: self.states,
            actions: self.actions,
            policies,
            gammas: self.gammas,
            values: Numbers::F64(self.values.data),
            timelines: self.timelines.map(|t| Numbers::F64(t.g.data)),
            model: self.model,
            default_k: defaults.k,
            horizon,
            precision: defaults.precision,
        })
    }
}
