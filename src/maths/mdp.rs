//! MDPs (reference §4): the gridworld form and the general, gymnasium-shaped
//! form, parsed from JSON into one validated model.

use super::policy::{Action, Policy};
use super::rng::SplitMix64;
use super::{index_path, json_kind, InputError};
use serde_json::{Map, Value};
use std::collections::HashMap;

/// Tolerance on the probabilities of one (state, action), and of a stochastic
/// policy's distribution: they must sum to 1 within this.
pub const PROBABILITY_SUM_TOLERANCE: f64 = 1e-6;

/// One possible result of taking an action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Probability of this outcome (> 0 after parsing is not required; ≥ 0).
    pub prob: f64,
    /// Index of the next state.
    pub next: usize,
    /// Reward of the transition.
    pub reward: f64,
    /// Whether the episode ends after this transition.
    pub done: bool,
}

/// The layout of a gridworld, kept for goal policies and pictures.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// The map rows as given.
    pub map: Vec<String>,
    /// Rows and columns.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Reward keys in sorted order, with their rewards.
    pub rewards: Vec<(char, f64)>,
    /// Slip probability in [0, 1).
    pub slip: f64,
    /// Reward of every transition not into a reward cell.
    pub step_reward: f64,
    /// For each state (in state order), its (row, col).
    pub cells: Vec<(usize, usize)>,
    /// For each state, the reward key of its cell, if it is a reward cell.
    pub cell_key: Vec<Option<char>>,
}

/// A validated MDP: states, actions, and for each (state, action) the list of
/// outcomes, or nothing where the action is not available.
#[derive(Debug, Clone, PartialEq)]
pub struct Mdp {
    /// The file's `name` (may be empty).
    pub name: String,
    /// State labels, in the order of §4.
    pub states: Vec<String>,
    /// Action names, in order.
    pub actions: Vec<String>,
    /// Start state, if the file names one (`S` in a gridworld, `start` in a general MDP).
    pub start: Option<usize>,
    /// `transitions[s][a]`: the outcomes, `None` where `a` is not available at `s`.
    /// Terminal states have no available action.
    pub transitions: Vec<Vec<Option<Vec<Outcome>>>>,
    /// Whether each state is terminal.
    pub terminal: Vec<bool>,
    /// The gridworld layout, for the gridworld form.
    pub grid: Option<Grid>,
    /// The file's explicit `policies`, validated, in file order (empty if none).
    pub policies: Vec<Policy>,
}

impl Mdp {
    /// Parses and validates an MDP document (either form of §4).
    ///
    /// A document with a `gridworld` field is a gridworld; otherwise it is a
    /// general MDP. Top-level fields other than those of the form (and `name`,
    /// `description`, `policies`) are refused.
    ///
    /// In the general form the states are the keys of `transitions`, in file
    /// order, and every next state must be one of them (a next state that is
    /// not is refused, with the path of its outcome).
    ///
    /// Explicit `policies` map a state label to an action name, to a
    /// distribution `{action: probability}`, or to `null` where the policy
    /// takes no action ([`Action::None`]). Every non-terminal state needs an
    /// entry: a state a policy omits is refused, naming the policy and the
    /// state. An entry for a terminal state is accepted but ignored: the
    /// policy takes no action there ([`Action::None`]). Zero-probability
    /// entries of a distribution are dropped, and a distribution left with a
    /// single action becomes [`Action::Det`]. Probabilities (of transitions and
    /// of policies) are kept as written, not renormalised.
    ///
    /// # Errors
    /// The first problem found, with the JSON path of the field at fault.
    pub fn from_json(doc: &Value) -> Result<Mdp, InputError> {
        let top = as_object(doc, "")?;
        if top.contains_key("gridworld") {
            check_fields(top, "", &["gridworld", "name", "description", "policies"])?;
        } else {
            check_fields(
                top,
                "",
                &[
                    "name",
                    "description",
                    "actions",
                    "start",
                    "transitions",
                    "policies",
                ],
            )?;
        }
        let name = match top.get("name") {
            None => String::new(),
            Some(v) => as_str(v, "name")?.to_string(),
        };
        if let Some(v) = top.get("description") {
            as_str(v, "description")?;
        }
        let mut mdp = match top.get("gridworld") {
            Some(g) => parse_gridworld(g, name)?,
            None => parse_general(top, name)?,
        };
        if let Some(p) = top.get("policies") {
            mdp.policies = parse_policies(p, &mdp)?;
        }
        Ok(mdp)
    }

    /// Index of the state with this label.
    pub fn state_index(&self, label: &str) -> Option<usize> {
        self.states.iter().position(|s| s == label)
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.states.len()
    }

    /// One step from `s` under a policy's `action` there: the action drawn
    /// (for a stochastic policy), then the outcome drawn, both from `rng`.
    /// `None` where the policy takes no action, the action is not available
    /// at `s`, or nothing has positive probability.
    ///
    /// The one sampler of learning episodes and rollouts, so that a seed
    /// means the same run in both.
    pub fn sample_step(
        &self,
        s: usize,
        action: &Action,
        rng: &mut SplitMix64,
    ) -> Option<(usize, Outcome)> {
        let a = match action {
            Action::None => return None,
            Action::Det(a) => *a,
            Action::Stochastic(dist) => dist.get(rng.pick(dist.iter().map(|&(_, p)| p))?)?.0,
        };
        let outcomes = self.transitions.get(s)?.get(a)?.as_ref()?;
        let o = outcomes.get(rng.pick(outcomes.iter().map(|o| o.prob))?)?;
        Some((a, *o))
    }
}

/// The four gridworld actions, in order, with their (row, column) moves.
pub const GRID_ACTIONS: [(&str, isize, isize); 4] = [
    ("up", -1, 0),
    ("down", 1, 0),
    ("left", 0, -1),
    ("right", 0, 1),
];

/// The path of field `key` of the object at `base`: `base.key` for an
/// identifier, `base["key"]` otherwise.
fn key_path(base: &str, key: &str) -> String {
    let ident = key
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if ident {
        if base.is_empty() {
            key.to_string()
        } else {
            format!("{base}.{key}")
        }
    } else {
        format!("{base}[{}]", Value::String(key.to_string()))
    }
}

fn as_object<'a>(v: &'a Value, path: &str) -> Result<&'a Map<String, Value>, InputError> {
    v.as_object()
        .ok_or_else(|| InputError::new(path, format!("expected an object, found {}", json_kind(v))))
}

fn as_array<'a>(v: &'a Value, path: &str) -> Result<&'a Vec<Value>, InputError> {
    v.as_array()
        .ok_or_else(|| InputError::new(path, format!("expected an array, found {}", json_kind(v))))
}

fn as_str<'a>(v: &'a Value, path: &str) -> Result<&'a str, InputError> {
    v.as_str()
        .ok_or_else(|| InputError::new(path, format!("expected a string, found {}", json_kind(v))))
}

fn as_bool(v: &Value, path: &str) -> Result<bool, InputError> {
    v.as_bool().ok_or_else(|| {
        InputError::new(
            path,
            format!("expected true or false, found {}", json_kind(v)),
        )
    })
}

/// A finite number.
fn as_number(v: &Value, path: &str) -> Result<f64, InputError> {
    let x = v.as_f64().ok_or_else(|| {
        InputError::new(path, format!("expected a number, found {}", json_kind(v)))
    })?;
    if !x.is_finite() {
        return Err(InputError::new(path, "the number must be finite"));
    }
    Ok(x)
}

/// A state label: a string, or an integer meaning its decimal label.
fn as_label(v: &Value, path: &str) -> Result<String, InputError> {
    match v {
        Value::String(s) => Ok(s.clone()),
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                Ok(i.to_string())
            } else if let Some(u) = n.as_u64() {
                Ok(u.to_string())
            } else {
                Err(InputError::new(
                    path,
                    format!(
                        "state {n} is not an integer: a state is a label (string) or an integer"
                    ),
                ))
            }
        }
        _ => Err(InputError::new(
            path,
            format!(
                "expected a state label (string or integer), found {}",
                json_kind(v)
            ),
        )),
    }
}

/// Refuses fields of `obj` not in `allowed`.
fn check_fields(obj: &Map<String, Value>, path: &str, allowed: &[&str]) -> Result<(), InputError> {
    for key in obj.keys() {
        if !allowed.contains(&key.as_str()) {
            return Err(InputError::new(
                key_path(path, key),
                format!(
                    "unknown field {key:?}: expected one of {}",
                    allowed.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

fn probability_sum_error(path: &str, sum: f64) -> InputError {
    InputError::new(
        path,
        format!("probabilities sum to {sum}, not 1 (tolerance {PROBABILITY_SUM_TOLERANCE})"),
    )
}

/// The gridworld form.
fn parse_gridworld(g: &Value, name: String) -> Result<Mdp, InputError> {
    let base = "gridworld";
    let obj = as_object(g, base)?;
    check_fields(obj, base, &["map", "rewards", "slip", "step_reward"])?;

    // Map rows.
    let map_path = key_path(base, "map");
    let map_value = obj
        .get("map")
        .ok_or_else(|| InputError::new(&map_path, "missing: a list of rows (strings)"))?;
    let rows_json = as_array(map_value, &map_path)?;
    if rows_json.is_empty() {
        return Err(InputError::new(
            &map_path,
            "the map is empty: give at least one row",
        ));
    }
    let mut map = Vec::with_capacity(rows_json.len());
    let mut grid_chars: Vec<Vec<char>> = Vec::with_capacity(rows_json.len());
    for (r, row) in rows_json.iter().enumerate() {
        let p = index_path(&map_path, r);
        let text = as_str(row, &p)?;
        let chars: Vec<char> = text.chars().collect();
        if chars.is_empty() {
            return Err(InputError::new(p, "the row is empty"));
        }
        if let Some(first) = grid_chars.first() {
            if chars.len() != first.len() {
                return Err(InputError::new(
                    p,
                    format!(
                        "ragged map: this row has {} characters, row 0 has {}",
                        chars.len(),
                        first.len()
                    ),
                ));
            }
        }
        map.push(text.to_string());
        grid_chars.push(chars);
    }
    let rows = grid_chars.len();
    let cols = grid_chars[0].len();

    // Rewards.
    let rewards_path = key_path(base, "rewards");
    let rewards_value = obj.get("rewards").ok_or_else(|| {
        InputError::new(
            &rewards_path,
            "missing: an object mapping reward characters to rewards",
        )
    })?;
    let rewards_obj = as_object(rewards_value, &rewards_path)?;
    let mut rewards: Vec<(char, f64)> = Vec::with_capacity(rewards_obj.len());
    for (key, v) in rewards_obj {
        let p = key_path(&rewards_path, key);
        let mut it = key.chars();
        let c = match (it.next(), it.next()) {
            (Some(c), None) => c,
            _ => {
                return Err(InputError::new(
                    p,
                    format!("reward key {key:?} must be a single character"),
                ))
            }
        };
        if matches!(c, '.' | '#' | 'S') {
            return Err(InputError::new(
                p,
                format!("reward key {key:?} is reserved ('.' free, '#' wall, 'S' start)"),
            ));
        }
        let value = as_number(v, &p)?;
        rewards.push((c, value));
    }
    rewards.sort_by_key(|&(c, _)| c);

    let slip = match obj.get("slip") {
        None => 0.0,
        Some(v) => {
            let p = key_path(base, "slip");
            let s = as_number(v, &p)?;
            if !(0.0..1.0).contains(&s) {
                return Err(InputError::new(p, format!("slip = {s} is outside [0, 1)")));
            }
            s
        }
    };
    let step_reward = match obj.get("step_reward") {
        None => 0.0,
        Some(v) => as_number(v, &key_path(base, "step_reward"))?,
    };

    // Cells.
    let reward_of = |c: char| rewards.iter().find(|&&(k, _)| k == c).map(|&(_, r)| r);
    let mut index: Vec<Option<usize>> = vec![None; rows * cols];
    let mut cells = Vec::new();
    let mut cell_key = Vec::new();
    let mut start: Option<(usize, usize, usize)> = None;
    let mut key_seen = vec![false; rewards.len()];
    for (r, chars) in grid_chars.iter().enumerate() {
        for (c, &ch) in chars.iter().enumerate() {
            match ch {
                '#' => continue,
                '.' => cell_key.push(None),
                'S' => {
                    if let Some((_, r0, c0)) = start {
                        return Err(InputError::new(
                            index_path(&map_path, r),
                            format!(
                                "more than one start 'S': column {c}, and row {r0} column {c0}"
                            ),
                        ));
                    }
                    start = Some((cells.len(), r, c));
                    cell_key.push(None);
                }
                _ => match rewards.iter().position(|&(k, _)| k == ch) {
                    Some(i) => {
                        key_seen[i] = true;
                        cell_key.push(Some(ch));
                    }
                    None => {
                        return Err(InputError::new(
                            index_path(&map_path, r),
                            format!(
                                "unknown character {ch:?} at column {c}: expected '.', '#', 'S' or a key of rewards"
                            ),
                        ))
                    }
                },
            }
            index[r * cols + c] = Some(cells.len());
            cells.push((r, c));
        }
    }
    for (i, seen) in key_seen.iter().enumerate() {
        if !seen {
            let key = rewards[i].0.to_string();
            return Err(InputError::new(
                key_path(&rewards_path, &key),
                format!("reward key {key:?} appears nowhere in the map"),
            ));
        }
    }
    if cells.is_empty() {
        return Err(InputError::new(&map_path, "the map has no free cell"));
    }

    // Dynamics.
    let n = cells.len();
    let mut transitions = Vec::with_capacity(n);
    let mut terminal = Vec::with_capacity(n);
    for s in 0..n {
        if cell_key[s].is_some() {
            transitions.push(vec![None; GRID_ACTIONS.len()]);
            terminal.push(true);
            continue;
        }
        let (r, c) = cells[s];
        let mut per_action = Vec::with_capacity(GRID_ACTIONS.len());
        for a in 0..GRID_ACTIONS.len() {
            let mut outcomes = Vec::with_capacity(GRID_ACTIONS.len());
            for (m, &(_, dr, dc)) in GRID_ACTIONS.iter().enumerate() {
                let prob = if m == a { 1.0 - slip } else { slip / 3.0 };
                if prob == 0.0 {
                    continue;
                }
                let target = r
                    .checked_add_signed(dr)
                    .zip(c.checked_add_signed(dc))
                    .filter(|&(tr, tc)| tr < rows && tc < cols)
                    .and_then(|(tr, tc)| index[tr * cols + tc]);
                let next = target.unwrap_or(s);
                let (reward, done) = match cell_key[next].and_then(reward_of) {
                    Some(rw) => (rw, true),
                    None => (step_reward, false),
                };
                outcomes.push(Outcome {
                    prob,
                    next,
                    reward,
                    done,
                });
            }
            per_action.push(Some(outcomes));
        }
        transitions.push(per_action);
        terminal.push(false);
    }

    Ok(Mdp {
        name,
        states: cells.iter().map(|&(r, c)| format!("{r},{c}")).collect(),
        actions: GRID_ACTIONS
            .iter()
            .map(|&(a, _, _)| a.to_string())
            .collect(),
        start: start.map(|(s, _, _)| s),
        transitions,
        terminal,
        grid: Some(Grid {
            map,
            rows,
            cols,
            rewards,
            slip,
            step_reward,
            cells,
            cell_key,
        }),
        policies: Vec::new(),
    })
}

/// The general form.
fn parse_general(top: &Map<String, Value>, name: String) -> Result<Mdp, InputError> {
    // Actions.
    let actions_value = top
        .get("actions")
        .ok_or_else(|| InputError::new("actions", "missing: a list of action names"))?;
    let actions_json = as_array(actions_value, "actions")?;
    if actions_json.is_empty() {
        return Err(InputError::new("actions", "the list of actions is empty"));
    }
    let mut actions: Vec<String> = Vec::with_capacity(actions_json.len());
    for (i, a) in actions_json.iter().enumerate() {
        let p = index_path("actions", i);
        let a = as_str(a, &p)?;
        if a.is_empty() {
            return Err(InputError::new(p, "an action name is empty"));
        }
        if actions.iter().any(|b| b == a) {
            return Err(InputError::new(p, format!("duplicate action name {a:?}")));
        }
        actions.push(a.to_string());
    }

    // States: the keys of transitions, in file order.
    let trans_value = top.get("transitions").ok_or_else(|| {
        InputError::new(
            "transitions",
            "missing: an object mapping states to their actions",
        )
    })?;
    let trans_obj = as_object(trans_value, "transitions")?;
    if trans_obj.is_empty() {
        return Err(InputError::new(
            "transitions",
            "no states: transitions is empty",
        ));
    }
    let states: Vec<String> = trans_obj.keys().cloned().collect();
    let label_index: HashMap<String, usize> = states
        .iter()
        .enumerate()
        .map(|(i, s)| (s.clone(), i))
        .collect();

    let mut transitions: Vec<Vec<Option<Vec<Outcome>>>> = Vec::with_capacity(states.len());
    for (s, (label, state_value)) in trans_obj.iter().enumerate() {
        let sp = key_path("transitions", label);
        let state_obj = as_object(state_value, &sp)?;
        for key in state_obj.keys() {
            if !actions.iter().any(|a| a == key) {
                return Err(InputError::new(
                    key_path(&sp, key),
                    format!("unknown action {key:?}: not in actions"),
                ));
            }
        }
        let mut per_action = Vec::with_capacity(actions.len());
        for a in &actions {
            let Some(list_value) = state_obj.get(a) else {
                per_action.push(None);
                continue;
            };
            let ap = key_path(&sp, a);
            let list = as_array(list_value, &ap)?;
            let mut outcomes = Vec::with_capacity(list.len());
            let mut sum = 0.0;
            for (i, o) in list.iter().enumerate() {
                let op = index_path(&ap, i);
                let parts = as_array(o, &op)?;
                if parts.len() != 4 {
                    return Err(InputError::new(
                        op,
                        format!(
                            "an outcome is [probability, next_state, reward, done]: found {} elements",
                            parts.len()
                        ),
                    ));
                }
                let prob = as_number(&parts[0], &index_path(&op, 0))?;
                if prob < 0.0 {
                    return Err(InputError::new(
                        index_path(&op, 0),
                        format!("probability {prob} is negative"),
                    ));
                }
                let next_label = as_label(&parts[1], &index_path(&op, 1))?;
                let reward = as_number(&parts[2], &index_path(&op, 2))?;
                let done = as_bool(&parts[3], &index_path(&op, 3))?;
                let Some(&next) = label_index.get(&next_label) else {
                    return Err(InputError::new(
                        op,
                        format!(
                            "next state {next_label:?} is not a state: every next state must be a key of transitions (list a terminal state as {}: {{}})",
                            Value::String(next_label.clone())
                        ),
                    ));
                };
                sum += prob;
                outcomes.push(Outcome {
                    prob,
                    next,
                    reward,
                    done,
                });
            }
            if (sum - 1.0).abs() > PROBABILITY_SUM_TOLERANCE {
                return Err(probability_sum_error(&ap, sum));
            }
            per_action.push(Some(outcomes));
        }
        // Terminal: no actions, or every outcome is [p, itself, 0, true].
        let absorbing = per_action
            .iter()
            .flatten()
            .flatten()
            .all(|o| o.next == s && o.reward == 0.0 && o.done);
        if absorbing {
            per_action.iter_mut().for_each(|a| *a = None);
        }
        transitions.push(per_action);
    }
    let terminal: Vec<bool> = transitions
        .iter()
        .map(|t| t.iter().all(Option::is_none))
        .collect();

    let start = match top.get("start") {
        None | Some(Value::Null) => None,
        Some(v) => {
            let label = as_label(v, "start")?;
            Some(*label_index.get(&label).ok_or_else(|| {
                InputError::new("start", format!("unknown start state {label:?}"))
            })?)
        }
    };

    Ok(Mdp {
        name,
        states,
        actions,
        start,
        transitions,
        terminal,
        grid: None,
        policies: Vec::new(),
    })
}

/// The `policies` object of either form, validated against the parsed MDP.
fn parse_policies(v: &Value, mdp: &Mdp) -> Result<Vec<Policy>, InputError> {
    let base = "policies";
    let obj = as_object(v, base)?;
    let label_index: HashMap<&str, usize> = mdp
        .states
        .iter()
        .enumerate()
        .map(|(i, s)| (s.as_str(), i))
        .collect();
    let action_index = |name: &str, path: &str| -> Result<usize, InputError> {
        mdp.actions.iter().position(|a| a == name).ok_or_else(|| {
            InputError::new(
                path,
                format!(
                    "unknown action {name:?}: expected one of {}",
                    mdp.actions.join(", ")
                ),
            )
        })
    };
    let available = |s: usize, a: usize| {
        mdp.transitions
            .get(s)
            .and_then(|t| t.get(a))
            .is_some_and(Option::is_some)
    };
    let mut out = Vec::with_capacity(obj.len());
    for (name, pv) in obj {
        let pp = key_path(base, name);
        let pobj = as_object(pv, &pp)?;
        let mut actions = vec![Action::None; mdp.n_states()];
        let mut given = vec![false; mdp.n_states()];
        for (label, entry) in pobj {
            let ep = key_path(&pp, label);
            let &s = label_index
                .get(label.as_str())
                .ok_or_else(|| InputError::new(&ep, format!("unknown state {label:?}")))?;
            let terminal = mdp.terminal.get(s).copied().unwrap_or(true);
            if let Some(g) = given.get_mut(s) {
                *g = true;
            }
            let not_available = |a: usize, path: &str| {
                InputError::new(
                    path,
                    format!(
                        "action {:?} is not available at state {label:?}",
                        mdp.actions[a]
                    ),
                )
            };
            let action = match entry {
                Value::Null => Action::None,
                Value::String(a) => {
                    let a = action_index(a, &ep)?;
                    if !terminal && !available(s, a) {
                        return Err(not_available(a, &ep));
                    }
                    Action::Det(a)
                }
                Value::Object(dist) => {
                    let mut list: Vec<(usize, f64)> = Vec::with_capacity(dist.len());
                    let mut sum = 0.0;
                    for (a_name, pv) in dist {
                        let ap = key_path(&ep, a_name);
                        let a = action_index(a_name, &ap)?;
                        let p = as_number(pv, &ap)?;
                        if p < 0.0 {
                            return Err(InputError::new(
                                ap,
                                format!("probability {p} is negative"),
                            ));
                        }
                        sum += p;
                        if p > 0.0 {
                            if !terminal && !available(s, a) {
                                return Err(not_available(a, &ap));
                            }
                            list.push((a, p));
                        }
                    }
                    if (sum - 1.0).abs() > PROBABILITY_SUM_TOLERANCE {
                        return Err(probability_sum_error(&ep, sum));
                    }
                    list.sort_by_key(|&(a, _)| a);
                    if list.len() == 1 {
                        Action::Det(list[0].0)
                    } else {
                        Action::stochastic(list)
                    }
                }
                other => {
                    return Err(InputError::new(
                        ep,
                        format!(
                        "expected an action name, an object {{action: probability}} or null (no action), found {}",
                        json_kind(other)
                    ),
                    ))
                }
            };
            if !terminal {
                actions[s] = action;
            }
        }
        let mut omitted = mdp
            .states
            .iter()
            .zip(&mdp.terminal)
            .zip(&given)
            .filter(|&((_, &terminal), &given)| !terminal && !given)
            .map(|((label, _), _)| label);
        if let Some(first) = omitted.next() {
            let more = match omitted.count() {
                0 => String::new(),
                1 => " (and 1 more state)".to_string(),
                n => format!(" (and {n} more states)"),
            };
            return Err(InputError::new(
                pp,
                format!(
                    "policy {name:?} has no entry for state {first:?}{more}: every non-terminal state needs one, an action, a distribution, or null where the policy takes no action"
                ),
            ));
        }
        out.push(Policy {
            name: name.clone(),
            actions,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn paths() {
        assert_eq!(key_path("", "gridworld"), "gridworld");
        assert_eq!(key_path("gridworld", "map"), "gridworld.map");
        assert_eq!(key_path("transitions", "3"), "transitions[\"3\"]");
        assert_eq!(key_path("policies.p", "0,1"), "policies.p[\"0,1\"]");
        assert_eq!(key_path("x", "a\"b"), "x[\"a\\\"b\"]");
        assert_eq!(key_path("x", ""), "x[\"\"]");
        assert_eq!(index_path("gridworld.map", 2), "gridworld.map[2]");
    }

    #[test]
    fn labels() {
        assert_eq!(as_label(&json!("a"), ""), Ok("a".to_string()));
        assert_eq!(as_label(&json!(12), ""), Ok("12".to_string()));
        assert_eq!(as_label(&json!(-3), ""), Ok("-3".to_string()));
        assert!(as_label(&json!(1.5), "p").is_err());
        assert!(as_label(&json!(true), "p").is_err());
    }

    #[test]
    fn numbers() {
        assert_eq!(as_number(&json!(2), ""), Ok(2.0));
        assert!(as_number(&json!("2"), "x").is_err());
        assert!(as_number(&Value::Null, "x").is_err());
    }

    #[test]
    fn start_cell_and_grid_layout() {
        let mdp = Mdp::from_json(&json!({"gridworld": {
            "map": ["#A.", ".S#"], "rewards": {"A": 1}, "slip": 0.0
        }, "name": "n"}))
        .expect("valid");
        assert_eq!(mdp.name, "n");
        assert_eq!(mdp.states, ["0,1", "0,2", "1,0", "1,1"]);
        assert_eq!(mdp.start, Some(3));
        let grid = mdp.grid.as_ref().expect("grid");
        assert_eq!((grid.rows, grid.cols), (2, 3));
        assert_eq!(grid.cell_key, [Some('A'), None, None, None]);
        assert_eq!(mdp.state_index("1,1"), Some(3));
    }
}
