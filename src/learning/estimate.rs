//! What a library learns, and how: a [`Base`] (the shipped library and how
//! each of its policies is made) and an [`Estimate`] (the state the
//! transitions change), and [`Base::publish`], the library an estimate
//! gives. Pure: the same base and the same transitions in the same order
//! give the same library, bit for bit, on any machine.
//!
//! - A library with a `model` learns the model: [`CountModel`], with the
//!   shipped model as a prior of [`Settings::prior_weight`] pseudo-counts
//!   per state and action. Publishing re-derives the policies that the
//!   shipped ones are (`goals`, `optimal@γ`: value iteration on the
//!   estimate), keeps the others (explicit), and evaluates them all on the
//!   estimate with the exact machinery of `fechner build` (timelines too,
//!   where the library has them).
//! - A Laplace-only library without a model learns its values: [`TdEstimate`]
//!   (TD(0) over the whole γ grid, off-policy), starting from the shipped
//!   values weighted as [`Settings::prior_weight`] updates of every state,
//!   with a stated precision that tightens with the counts.
//! - A library with exact timelines and no model cannot learn (there is
//!   nothing to re-evaluate its timelines on).

use super::bytes::{Fnv, Reader};
use super::counts::CountModel;
use super::td::TdEstimate;
use super::transition::Transition;
use crate::library::{Library, Numbers, Parts};
use crate::maths::discount::{Order, PostK};
use crate::maths::evaluate::{evaluate_all, stack};
use crate::maths::mdp::Mdp;
use crate::maths::planning::make_policies;
use crate::maths::policy::{Policy, PolicySpec};
use crate::maths::rows::Row;
use crate::maths::InputError;
use std::sync::Arc;

/// How estimates are made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Weight of what the library shipped with: pseudo-counts per state and
    /// action of its model, or updates per state of its values (> 0 for a
    /// model; ≥ 0 for values).
    pub prior_weight: f64,
    /// κ: for a gridworld model, the concentration of a cell's own dynamics
    /// around the estimate pooled over all cells, in the model averaging of
    /// [`CountModel`] (0: no pooling, each cell on its own).
    pub pool_weight: f64,
}

/// Default pooling weight (`--pool-weight`), chosen on the learning curves of
/// the README.
pub const DEFAULT_POOL_WEIGHT: f64 = 0.25;

/// Default prior weight (`--prior-weight`), chosen on the learning curves
/// of the README: one pseudo-count per state and action.
pub const DEFAULT_PRIOR_WEIGHT: f64 = 1.0;

impl Default for Settings {
    fn default() -> Self {
        Settings {
            prior_weight: DEFAULT_PRIOR_WEIGHT,
            pool_weight: DEFAULT_POOL_WEIGHT,
        }
    }
}

/// How a policy of a model library is made again on each estimate.
#[derive(Debug, Clone, PartialEq)]
pub enum Derivation {
    /// The goal policy of this reward key (`goals`).
    Goal(char),
    /// The optimal policy for this γ (`optimal@γ`).
    Optimal(f64),
    /// Kept as shipped (explicit policies).
    Kept,
}

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Model(Vec<Derivation>),
    Values,
}

/// The library a learner started from, and how it learns.
#[derive(Debug, Clone)]
pub struct Base {
    lib: Arc<Library>,
    kind: Kind,
    settings: Settings,
    fingerprint: u64,
}

/// The state transitions change.
#[derive(Debug, Clone, PartialEq)]
pub enum Estimate {
    /// Counts of a model library.
    Counts(CountModel),
    /// TD values of a Laplace-only library.
    Values(TdEstimate),
}

impl Base {
    /// How `lib` learns.
    ///
    /// # Errors
    /// A library with exact timelines and no model, or a prior weight out of
    /// range.
    pub fn new(lib: Arc<Library>, settings: Settings) -> Result<Base, InputError> {
        if !(settings.pool_weight.is_finite() && settings.pool_weight >= 0.0) {
            return Err(InputError::new(
                "--pool-weight",
                format!("must be a finite number >= 0, got {}", settings.pool_weight),
            ));
        }
        if !(settings.prior_weight.is_finite() && settings.prior_weight >= 0.0) {
            return Err(InputError::new(
                "--prior-weight",
                format!(
                    "must be a finite number >= 0, got {}",
                    settings.prior_weight
                ),
            ));
        }
        let kind = match lib.model() {
            Some(model) => {
                if settings.prior_weight <= 0.0 {
                    return Err(InputError::new(
                        "--prior-weight",
                        "must be > 0 for a library with a model (it is the model's weight)",
                    ));
                }
                Kind::Model(derivations(&lib, model.mdp()))
            }
            None if lib.is_exact() => {
                return Err(InputError::new(
                    "",
                    "a library with exact timelines and no model cannot learn: there is no model to re-evaluate its timelines on (build it with its model, or as Laplace-only)",
                ))
            }
            None => Kind::Values,
        };
        let fingerprint = fingerprint(&lib, &settings);
        Ok(Base {
            lib,
            kind,
            settings,
            fingerprint,
        })
    }

    /// The shipped library.
    pub fn library(&self) -> &Arc<Library> {
        &self.lib
    }

    /// A stable hash of the shipped library and the settings: a log and its
    /// snapshots belong to one fingerprint.
    pub fn fingerprint(&self) -> u64 {
        self.fingerprint
    }

    /// How each policy is made on an estimate (`None` for a Laplace-only
    /// library, whose policies are kept).
    pub fn derivations(&self) -> Option<&[Derivation]> {
        match &self.kind {
            Kind::Model(d) => Some(d),
            Kind::Values => None,
        }
    }

    /// The estimate before any transition: the shipped model or values.
    pub fn fresh(&self) -> Estimate {
        match (&self.kind, self.lib.model()) {
            (Kind::Model(_), Some(model)) => Estimate::Counts(CountModel::new(
                model.mdp(),
                self.settings.prior_weight,
                self.settings.pool_weight,
            )),
            _ => Estimate::Values(TdEstimate::new(
                self.lib.gammas().to_vec(),
                &self.lib.values().to_f64(),
                self.lib.policies().len(),
                self.lib.n_states(),
                self.settings.prior_weight,
            )),
        }
    }

    /// Applies one transition (checked against this library when taken).
    pub fn apply(&self, estimate: &mut Estimate, t: &Transition) {
        match estimate {
            Estimate::Counts(c) => c.apply(t),
            Estimate::Values(v) => v.apply(self.lib.policies(), t),
        }
    }

    /// The library of `estimate`: the same states, actions, grid, horizon
    /// and default k as the shipped one, with policies made again where
    /// they are derived, and values (and timelines) from the estimate.
    ///
    /// # Errors
    /// None expected: the parts are built valid. A failure says which.
    pub fn publish(&self, estimate: &Estimate) -> Result<Library, InputError> {
        let lib = &self.lib;
        match (estimate, &self.kind, lib.model()) {
            (Estimate::Counts(counts), Kind::Model(derivs), Some(model)) => {
                let mdp = counts.to_mdp(model.mdp());
                let policies = derive_policies(lib, &mdp, derivs)?;
                let evaluations =
                    evaluate_all(&mdp, &policies, lib.gammas(), lib.horizon(), lib.is_exact());
                let h = lib.horizon();
                let (values, timelines) = stack(evaluations, lib.is_exact());
                Library::from_parts(Parts {
                    name: lib.name().to_string(),
                    description: lib.description().to_string(),
                    states: lib.states().to_vec(),
                    actions: lib.actions().to_vec(),
                    policies,
                    gammas: lib.gammas().to_vec(),
                    values: Numbers::F64(values),
                    timelines: timelines.map(Numbers::F64),
                    model: Some(model.document().clone()),
                    default_k: lib.default_k(),
                    horizon: h,
                    precision: lib.precision(),
                })
            }
            (Estimate::Values(td), Kind::Values, _) => {
                let precision = td.precision(lib.policies());
                let out = Library::from_parts(Parts {
                    name: lib.name().to_string(),
                    description: lib.description().to_string(),
                    states: lib.states().to_vec(),
                    actions: lib.actions().to_vec(),
                    policies: lib.policies().to_vec(),
                    gammas: lib.gammas().to_vec(),
                    values: Numbers::F64(td.values()),
                    timelines: None,
                    model: None,
                    default_k: Order::Post(PostK::saturating(1)),
                    horizon: lib.horizon(),
                    precision: Some(precision),
                })?;
                // The shipped default k, lowered to what the estimate answers.
                let shipped = lib.default_k().post_k().unwrap_or(1);
                let k = PostK::saturating(shipped.min(out.max_k()).max(1));
                out.with_default_k(Order::Post(k))
            }
            _ => Err(InputError::new(
                "",
                "the estimate does not fit this library",
            )),
        }
    }

    /// The estimate as bytes (a snapshot).
    pub fn encode(&self, estimate: &Estimate, out: &mut Vec<u8>) {
        match estimate {
            Estimate::Counts(c) => {
                out.push(1);
                c.encode(out);
            }
            Estimate::Values(v) => {
                out.push(2);
                v.encode(out);
            }
        }
    }

    /// Reads what [`Base::encode`] wrote; `None` if it does not fit.
    pub fn decode(&self, bytes: &[u8]) -> Option<Estimate> {
        let mut r = Reader::new(bytes);
        let estimate = match (r.u8()?, &self.kind, self.lib.model()) {
            (1, Kind::Model(_), Some(model)) => Estimate::Counts(CountModel::decode(
                &mut r,
                model.mdp(),
                self.settings.prior_weight,
                self.settings.pool_weight,
            )?),
            (2, Kind::Values, _) => Estimate::Values(TdEstimate::decode(
                &mut r,
                self.lib.gammas().to_vec(),
                self.lib.policies().len(),
                self.lib.n_states(),
                self.settings.prior_weight,
            )?),
            _ => return None,
        };
        r.is_empty().then_some(estimate)
    }
}

/// Which shipped policies are `goals` or `optimal@γ` on the shipped model:
/// those whose actions are exactly what that set gives there. The others
/// are kept.
fn derivations(lib: &Library, mdp: &Mdp) -> Vec<Derivation> {
    let goals = mdp
        .grid
        .as_ref()
        .and_then(|_| make_policies(mdp, &PolicySpec::Goals).ok())
        .unwrap_or_default();
    lib.policies()
        .iter()
        .map(|p| {
            if let Some(g) = goals.iter().find(|g| g.name == p.name) {
                let mut chars = g.name.chars();
                if let (Some(key), None) = (chars.next(), chars.next()) {
                    if g.actions == p.actions {
                        return Derivation::Goal(key);
                    }
                }
            }
            if let Some(gamma) = p
                .name
                .strip_prefix("optimal@")
                .and_then(|t| t.parse::<f64>().ok())
                .filter(|g| *g > 0.0 && *g < 1.0)
            {
                let spec = PolicySpec::Optimal(vec![(p.name.clone(), gamma)]);
                if let Ok(made) = make_policies(mdp, &spec) {
                    if made.first().is_some_and(|q| q.actions == p.actions) {
                        return Derivation::Optimal(gamma);
                    }
                }
            }
            Derivation::Kept
        })
        .collect()
}

/// The policies of the library on `mdp`: goal and optimal ones made again,
/// the others kept.
fn derive_policies(
    lib: &Library,
    mdp: &Mdp,
    derivs: &[Derivation],
) -> Result<Vec<Policy>, InputError> {
    let goals = if derivs.iter().any(|d| matches!(d, Derivation::Goal(_))) {
        make_policies(mdp, &PolicySpec::Goals)?
    } else {
        Vec::new()
    };
    let optimal: Vec<(String, f64)> = lib
        .policies()
        .iter()
        .zip(derivs)
        .filter_map(|(p, d)| match d {
            Derivation::Optimal(g) => Some((p.name.clone(), *g)),
            _ => None,
        })
        .collect();
    let optimal = if optimal.is_empty() {
        Vec::new()
    } else {
        make_policies(mdp, &PolicySpec::Optimal(optimal))?
    };
    lib.policies()
        .iter()
        .zip(derivs)
        .map(|(p, d)| {
            let made = match d {
                Derivation::Goal(_) => goals.iter().find(|g| g.name == p.name),
                Derivation::Optimal(_) => optimal.iter().find(|g| g.name == p.name),
                Derivation::Kept => None,
            };
            Ok(made.cloned().unwrap_or_else(|| p.clone()))
        })
        .collect()
}

fn hash_row(h: &mut Fnv, row: Row<'_>) {
    match row {
        Row::F64(r) => r.iter().for_each(|x| h.u64(x.to_bits())),
        Row::F32(r) => r.iter().for_each(|x| h.u64(u64::from(x.to_bits()))),
    }
}

/// A stable hash of everything an estimate depends on: the library's
/// states, actions, policies, grid, horizon, default k, values, timelines
/// and model, and the prior weight.
fn fingerprint(lib: &Library, settings: &Settings) -> u64 {
    let mut h = Fnv::default();
    h.str("fechner.learning/v1");
    lib.states().iter().for_each(|s| h.str(s));
    h.u64(u64::MAX);
    lib.actions().iter().for_each(|s| h.str(s));
    h.u64(u64::MAX);
    for p in lib.policies() {
        h.str(&p.name);
        h.str(&format!("{:?}", p.actions));
    }
    lib.gammas().iter().for_each(|g| h.u64(g.to_bits()));
    h.u64(lib.horizon() as u64);
    h.str(&lib.default_k().to_json().to_string());
    h.u64(lib.precision().map_or(0, f64::to_bits));
    hash_row(&mut h, lib.values().as_row());
    if let Some(t) = lib.timelines() {
        hash_row(&mut h, t.as_row());
    }
    if let Some(m) = lib.model() {
        h.str(&m.document().to_string());
    }
    h.u64(settings.prior_weight.to_bits());
    h.u64(settings.pool_weight.to_bits());
    h.finish()
}
