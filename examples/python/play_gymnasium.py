"""Play a real gymnasium environment with a fechner service choosing every
action (dynamic policy selection with a shrinking horizon: `fechner.gym.Agent`
over the episode endpoints of docs/reference.md section 7), and compare the return with
the exact finite-horizon optimum of the same MDP.

    python play_gymnasium.py --mdp frozenlake.mdp.json --library frozenlake \
        --env frozenlake --horizon 20 --episodes 500 [--url URL] [--check]

The service holds a library built from the exported MDP (export_gymnasium.py,
then `fechner build … --policies optimal:0.9,0.99`). Each episode starts one
service episode with {"kind": "horizon", "steps": H}; at step t the service
shifts it to H − t and re-selects the policy. Three numbers are reported,
each averaged over the episodes' start states:

- the optimum: the best expected return within H steps over all policies,
  by backward induction over the exported MDP;
- the agent's expected return, computed exactly by the same recursion with
  the service's own decisions (asked once per remaining horizon and state
  with decide/batch);
- the agent's mean return in the real environment, with its standard error.

--check exits with status 1 unless the measured mean agrees with the
agent's expected return (within 4 standard errors) and that return does not
exceed the optimum: the service played what it decided, and its decisions
are consistent with the model.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings

import fechner
from fechner.gym import TOY_TEXT, Agent, make


def load_mdp(path: str):
    """States, actions, and outcomes[s][a] = [(p, s2, r, done)] (indices);
    a missing action is None. Terminal states as in docs/reference.md
    section 4."""
    with open(path) as f:
        doc = json.load(f)
    actions = doc["actions"]
    states = list(doc["transitions"])
    index = {s: i for i, s in enumerate(states)}

    def idx(label) -> int:
        label = str(label)
        if label not in index:
            index[label] = len(states)
            states.append(label)
        return index[label]

    rows = []
    for s in list(doc["transitions"]):
        row = []
        for a in actions:
            outs = doc["transitions"][s].get(a)
            row.append(None if outs is None else [(p, idx(s2), r, d) for p, s2, r, d in outs])
        rows.append(row)
    rows += [[None] * len(actions) for _ in range(len(states) - len(rows))]
    terminal = []
    for i, row in enumerate(rows):
        outs = [o for r in row if r is not None for o in r]
        terminal.append(not outs or all(s2 == i and r == 0 and d for _, s2, r, d in outs))
    return doc, states, actions, rows, terminal


def backup(rows, terminal, prev, choose):
    """One step of the finite-horizon recursion: the value with one more step
    to go, given `prev` (the values with one step fewer). `choose(s, q)`
    picks the action index from the action values `q` (None: no action)."""
    out = []
    for s, row in enumerate(rows):
        if terminal[s]:
            out.append(0.0)
            continue
        q = [
            None if outs is None else sum(p * (r + (0.0 if d else prev[s2])) for p, s2, r, d in outs)
            for outs in row
        ]
        a = choose(s, q)
        out.append(0.0 if a is None or q[a] is None else q[a])
    return out


def optimum(rows, terminal, horizon):
    """V_H(s): the best expected return within H steps."""
    v = [0.0] * len(rows)
    for _ in range(horizon):

        def best(_s, q):
            live = [(x, a) for a, x in enumerate(q) if x is not None]
            return max(live)[1] if live else None

        v = backup(rows, terminal, v, best)
    return v


def agent_value(client, lib, states, actions, rows, terminal, horizon, k):
    """The agent's exact expected return within H steps from every state:
    the recursion with the service's decision at each (remaining horizon,
    state), asked with decide/batch."""
    live = [s for s in range(len(rows)) if not terminal[s]]
    v = [0.0] * len(rows)
    for remaining in range(1, horizon + 1):
        batch = client.decide_batch(lib, [states[s] for s in live], fechner.horizon(remaining), k)
        chosen = {}
        for s, res in zip(live, batch):
            if isinstance(res, fechner.BatchError):
                raise SystemExit(f"decide/batch failed at state {states[s]}: {res.error}")
            chosen[s] = None if res.action is None else actions.index(res.action)
        v = backup(rows, terminal, v, lambda s, _q: chosen.get(s))
    return v


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", default="http://127.0.0.1:8080")
    ap.add_argument("--mdp", required=True, help="the exported MDP file")
    ap.add_argument("--library", required=True, help="the library id on the service")
    ap.add_argument("--env", required=True, choices=list(TOY_TEXT))
    ap.add_argument("--horizon", type=int, default=20)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0, help="episode i resets with seed + i")
    ap.add_argument("--k", default="exact", help='"exact" or a Post order')
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--json", action="store_true", help="print the report as one JSON line too")
    a = ap.parse_args(argv)
    k = a.k if a.k == "exact" else int(a.k)

    client = fechner.Client(a.url)
    try:
        client.library(a.library)
    except fechner.NotFound:
        known = ", ".join(lib.id for lib in client.libraries())
        print(f"play_gymnasium: no library {a.library!r} at {a.url} (it has: {known}); "
              "build one from the exported MDP and give its id with --library", file=sys.stderr)
        return 2
    _doc, states, actions, rows, terminal = load_mdp(a.mdp)
    index = {s: i for i, s in enumerate(states)}
    kwargs = TOY_TEXT[a.env][1]
    env_id, env = make(a.env)

    v_opt = optimum(rows, terminal, a.horizon)
    v_agent = agent_value(client, a.library, states, actions, rows, terminal, a.horizon, k)

    # The spec at step 0; the service shifts it to H − t at step t.
    agent = Agent(client, a.library, fechner.horizon(a.horizon), k, actions=actions)
    returns, opt, expected = [], [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(a.episodes):
            start = str(int(env.reset(seed=a.seed + i)[0]))
            played = agent.play(env, seed=a.seed + i, max_steps=a.horizon)
            returns.append(played.total_reward)
            opt.append(v_opt[index[start]])
            expected.append(v_agent[index[start]])
    n = len(returns)
    mean = sum(returns) / n
    var = sum((x - mean) ** 2 for x in returns) / max(n - 1, 1)
    se = math.sqrt(var / n)
    mean_opt = sum(opt) / n
    mean_exp = sum(expected) / n
    start_decision = client.decide(
        a.library, states[index[str(int(env.reset(seed=a.seed)[0]))]], fechner.horizon(a.horizon), k
    )
    report = {
        "env": env_id,
        "options": kwargs,
        "library": a.library,
        "horizon": a.horizon,
        "k": k,
        "episodes": n,
        "mean_return": mean,
        "standard_error": se,
        "agent_expected_return": mean_exp,
        "optimum_expected_return": mean_opt,
        "policies_at_first_start": {v.policy: v.value for v in start_decision.values},
    }
    print(f"{env_id} {kwargs}, horizon {a.horizon}, k = {k}, {n} episodes (seeds {a.seed}..{a.seed + n - 1})")
    print(f"  agent, played:        mean return {mean:.4f} ± {se:.4f} (standard error)")
    print(f"  agent, exact:         expected return {mean_exp:.4f}")
    print(f"  finite-horizon optimum: expected return {mean_opt:.4f}")
    if mean_opt != 0:
        print(f"  agent / optimum:      {mean_exp / mean_opt:.4f}")
    for name, value in report["policies_at_first_start"].items():
        print(f"  single policy {name}: {value:.4f} within {a.horizon} steps (first start)")
    if a.json:
        print(json.dumps(report))
    if a.check:
        tol = 4 * se + 1e-6
        problems = []
        if abs(mean - mean_exp) > tol:
            problems.append(f"mean return {mean:.4f} is not within {tol:.4f} of the expected {mean_exp:.4f}")
        if mean_exp > mean_opt + 1e-9:
            problems.append(f"expected return {mean_exp:.6f} exceeds the optimum {mean_opt:.6f}")
        if problems:
            for p in problems:
                print(f"check failed: {p}", file=sys.stderr)
            return 1
        print("check passed")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except fechner.FechnerError as e:
        # The service refused a request or could not be reached: say what it said.
        print(f"play_gymnasium: {e}", file=sys.stderr)
        sys.exit(2)
