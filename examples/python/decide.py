"""Ask a fechner service for one decision, with the `fechner` package.

    pip install ./python          # from the repository's root
    python examples/python/decide.py --library fig5 --state 0,0 \
        --discount '{"kind": "horizon", "steps": 20}' [--k 30|exact] [--url URL]

Prints the decision: the chosen policy, its action and value, and every policy's value.
"""

from __future__ import annotations

import argparse
import json
import sys

import fechner


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", default=fechner.DEFAULT_URL)
    ap.add_argument("--library", default="fig5")
    ap.add_argument("--state", default="0,0")
    ap.add_argument("--discount", default='{"kind": "horizon", "steps": 20}')
    ap.add_argument("--k", default=None, help='a Post order or "exact" (default: the library\'s)')
    a = ap.parse_args(argv)
    k = a.k if a.k in (None, "exact") else int(a.k)
    with fechner.Client(a.url) as client:
        try:
            d = client.decide(a.library, a.state, json.loads(a.discount), k)
        except fechner.FechnerError as e:
            print(f"{e.status} {e.title}: {e.detail}", file=sys.stderr)
            return 1
    print(f"{d.state}: policy {d.policy}, action {d.action}, value {d.value} (k = {d.k})")
    for v in d.values:
        print(f"  {v.policy:>12}  {v.value:.6f}  {v.action}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
