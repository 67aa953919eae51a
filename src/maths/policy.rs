//! Policies: what one does in each state ([`Action`], [`Policy`]), and
//! which ones a library is built with ([`PolicySpec`], reference §4:
//! `goals`, `optimal:γ,…`, `explicit`); [`super::planning`] makes them.

use super::InputError;

/// What a policy does in one state.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// The policy takes no action here: the episode ends for it.
    None,
    /// Always this action (an index into the MDP's actions).
    Det(usize),
    /// A distribution over action indices: `(action, probability)`, each
    /// probability > 0, summing to 1 within 1e-6, actions distinct and sorted.
    /// Boxed, so that an `Action` is two words: a library of 10^6 states
    /// holds one per state and policy, nearly all of them `Det`.
    #[allow(clippy::box_collection)]
    Stochastic(Box<Vec<(usize, f64)>>),
}

impl Action {
    /// The action of the distribution `dist` (see [`Action::Stochastic`]).
    pub fn stochastic(dist: Vec<(usize, f64)>) -> Action {
        Action::Stochastic(Box::new(dist))
    }
}

impl Action {
    /// Whether the policy acts here.
    pub fn acts(&self) -> bool {
        !matches!(self, Action::None)
    }

    /// π(a): the probability of taking action `a` here (0 where the policy
    /// takes no action, or another one).
    pub fn probability(&self, a: usize) -> f64 {
        match self {
            Action::None => 0.0,
            Action::Det(b) => f64::from(u8::from(*b == a)),
            Action::Stochastic(dist) => {
                dist.iter().find(|&&(b, _)| b == a).map_or(0.0, |&(_, p)| p)
            }
        }
    }

    /// The most probable action (lowest index on a tie), `None` where the
    /// policy takes no action.
    pub fn most_probable(&self) -> Option<usize> {
        match self {
            Action::None => None,
            Action::Det(a) => Some(*a),
            Action::Stochastic(dist) => {
                let mut best: Option<(usize, f64)> = None;
                for &(a, p) in dist.iter() {
                    match best {
                        Some((ba, bp)) if p < bp || (p == bp && a > ba) => {}
                        _ => best = Some((a, p)),
                    }
                }
                best.map(|(a, _)| a)
            }
        }
    }
}

/// A named policy: one [`Action`] per state, in the MDP's state order.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    /// Unique name within a library.
    pub name: String,
    /// One entry per state.
    pub actions: Vec<Action>,
}

/// Which policies `fechner build` makes (`--policies`).
#[derive(Debug, Clone, PartialEq)]
pub enum PolicySpec {
    /// One goal-reaching policy per reward key of a gridworld.
    Goals,
    /// The optimal policy of the MDP's own rewards for each γ, with γ as written.
    Optimal(Vec<(String, f64)>),
    /// The MDP file's own `policies`.
    Explicit,
}

impl PolicySpec {
    /// Parses `goals`, `explicit` or `optimal:0.5,0.9,0.99`.
    ///
    /// # Errors
    /// An unknown word, an empty list, or a γ outside (0, 1).
    pub fn parse(text: &str) -> Result<PolicySpec, InputError> {
        let text = text.trim();
        match text {
            "goals" => return Ok(PolicySpec::Goals),
            "explicit" => return Ok(PolicySpec::Explicit),
            _ => {}
        }
        let Some(list) = text.strip_prefix("optimal:") else {
            return Err(InputError::new(
                "--policies",
                format!("unknown policy set {text:?}: use goals, explicit or optimal:0.5,0.9,0.99"),
            ));
        };
        let mut out = Vec::new();
        for item in list.split(',') {
            let item = item.trim();
            let gamma: f64 = item.parse().map_err(|_| {
                InputError::new(
                    "--policies",
                    format!(
                        "{item:?} is not a number: optimal:γ,… takes discount factors in (0, 1)"
                    ),
                )
            })?;
            if !(gamma > 0.0 && gamma < 1.0) {
                return Err(InputError::new(
                    "--policies",
                    format!("γ = {item} is outside (0, 1)"),
                ));
            }
            let name = format!("optimal@{item}");
            if out.iter().any(|(n, _)| *n == name) {
                return Err(InputError::new(
                    "--policies",
                    format!("γ = {item} is listed twice"),
                ));
            }
            out.push((name, gamma));
        }
        Ok(PolicySpec::Optimal(out))
    }
}

#[cfg(test)]
mod tests {
    use super::Action;

    /// Two words per state and policy: what a library of millions of states
    /// holds for each of its policies.
    #[test]
    fn an_action_is_two_words() {
        assert_eq!(std::mem::size_of::<Action>(), 16);
    }
}
