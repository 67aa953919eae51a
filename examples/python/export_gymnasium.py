"""Export gymnasium toy-text environments as fechner MDP files
(docs/reference.md section 4, the general form), from their exact model
`env.unwrapped.P`, with `fechner.gym`.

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
`start` is the state `env.reset(seed=0)` returns (for Taxi, whose initial state
is drawn, one draw). The files carry no policies: build them with

    fechner build OUTDIR/frozenlake.mdp.json -o policies/frozenlake.json \
        --policies optimal:0.9,0.99

The same from Python: `fechner.gym.export_toy_text(name)` returns the document,
`fechner.gym.write_toy_text(outdir, names)` writes the files.
"""

from __future__ import annotations

import argparse
import json
import sys

from fechner.gym import TOY_TEXT, write_toy_text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("outdir")
    ap.add_argument("envs", nargs="*", metavar="ENV", help=f"any of {', '.join(TOY_TEXT)}")
    a = ap.parse_args(argv)
    unknown = [e for e in a.envs if e not in TOY_TEXT]
    if unknown:
        ap.error(f"unknown environment(s) {unknown}: choose from {list(TOY_TEXT)}")
    for path in write_toy_text(a.outdir, a.envs or None):
        doc = json.loads(path.read_text())
        print(f"{path}: {len(doc['transitions'])} states, start {doc['start']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
