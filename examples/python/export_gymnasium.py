"""Export gymnasium toy-text environments as fechner MDP files
(docs/reference.md section 4, the general form), from their exact model
`env.unwrapped.P`.

    python export_gymnasium.py OUTDIR [ENV ...]

ENV is one of the names below (default: all of them). Each file is
OUTDIR/NAME.mdp.json:

    frozenlake            FrozenLake-v1 4x4, is_slippery=True
    frozenlake-nonslip    FrozenLake-v1 4x4, is_slippery=False
    frozenlake8           FrozenLake-v1 8x8, is_slippery=True
    cliffwalking          CliffWalking-v1 (CliffWalking-v0 on gymnasium < 1.2)
    taxi                  Taxi-v3 (Taxi-v4 where v3 is retired)

States are labelled str(state index); actions are named as the environment
documents them; every outcome is [probability, next state, reward, done].
`start` is the state `env.reset(seed=0)` returns: CliffWalking always starts
in the same state, but FrozenLake and Taxi draw it from an initial-state
distribution (FrozenLake's is a single state, Taxi's is not), so for Taxi the
file's start is one draw of it. The files carry no policies: build them with

    fechner build OUTDIR/frozenlake.mdp.json -o policies/frozenlake.json \
        --policies optimal:0.9,0.99
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings

import gymnasium as gym

ACTIONS = {
    "FrozenLake": ["left", "down", "right", "up"],
    "CliffWalking": ["up", "right", "down", "left"],
    "Taxi": ["south", "north", "east", "west", "pickup", "dropoff"],
}


def make(ids, **kwargs):
    """The first of `ids` this gymnasium still provides (newer releases
    retire old versions: CliffWalking-v0, Taxi-v3)."""
    last = None
    for env_id in ids:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return env_id, gym.make(env_id, **kwargs)
        except gym.error.Error as e:  # deprecated or unknown version
            last = e
    raise SystemExit(f"none of {ids} is available in gymnasium {gym.__version__}: {last}")


ENVS = {
    "frozenlake": (["FrozenLake-v1"], {"map_name": "4x4", "is_slippery": True}),
    "frozenlake-nonslip": (["FrozenLake-v1"], {"map_name": "4x4", "is_slippery": False}),
    "frozenlake8": (["FrozenLake-v1"], {"map_name": "8x8", "is_slippery": True}),
    "cliffwalking": (["CliffWalking-v1", "CliffWalking-v0"], {}),
    "taxi": (["Taxi-v3", "Taxi-v4"], {}),
}


def export(name: str) -> dict:
    """The MDP document of one environment."""
    ids, kwargs = ENVS[name]
    env_id, env = make(ids, **kwargs)
    family = env_id.split("-")[0]
    actions = ACTIONS[family]
    P = env.unwrapped.P
    start, _ = env.reset(seed=0)
    transitions = {}
    for s in sorted(P):
        row = {}
        for a in sorted(P[s]):
            row[actions[a]] = [
                [float(p), str(int(s2)), float(r), bool(done)] for p, s2, r, done in P[s][a]
            ]
        transitions[str(int(s))] = row
    options = ", ".join(f"{k}={v}" for k, v in kwargs.items())
    return {
        "name": name,
        "description": (
            f"gymnasium {env_id}({options}) from env.unwrapped.P, gymnasium "
            f"{gym.__version__}; start = env.reset(seed=0)"
        ),
        "actions": actions,
        "start": str(int(start)),
        "transitions": transitions,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("outdir")
    ap.add_argument("envs", nargs="*", metavar="ENV", help=f"any of {', '.join(ENVS)}")
    a = ap.parse_args(argv)
    unknown = [e for e in a.envs if e not in ENVS]
    if unknown:
        ap.error(f"unknown environment(s) {unknown}: choose from {list(ENVS)}")
    os.makedirs(a.outdir, exist_ok=True)
    for name in a.envs or list(ENVS):
        doc = export(name)
        path = os.path.join(a.outdir, f"{name}.mdp.json")
        with open(path, "w") as f:
            json.dump(doc, f)
        print(f"{path}: {len(doc['transitions'])} states, start {doc['start']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
