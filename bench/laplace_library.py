#!/usr/bin/env python3
"""Writes a large Laplace-only library as safetensors, as a trainer of multi-γ value heads
would: N states × P policies × M discount factors of V_γ in float32, actions in int32, and
the metadata document of docs/reference.md §5 (no timelines, no model). The values are a
seeded random mixture of exponentials, so that every policy's V_γ rises with γ as a real
library's does. numpy only (no safetensors package: the header is written by hand).

    python3 bench/laplace_library.py OUT.safetensors [--states N] [--policies P] [--gammas M]
"""
import argparse
import json
import math
import struct

import numpy as np

ap = argparse.ArgumentParser()
ap.add_argument("out")
ap.add_argument("--states", type=int, default=1_000_000)
ap.add_argument("--policies", type=int, default=8)
ap.add_argument("--gammas", type=int, default=64)
ap.add_argument("--horizon", type=int, default=1024)
ap.add_argument("--seed", type=int, default=0)
args = ap.parse_args()
n, p, m, h = args.states, args.policies, args.gammas, args.horizon

# The build's default grid: σ = −ln γ log-spaced over [1/(4H), 4], γ increasing.
lo, hi = math.log(1.0 / (4 * h)), math.log(4.0)
sigmas = [math.exp(hi - (hi - lo) * j / (m - 1)) for j in range(m)]
gammas = np.array([math.exp(-s) for s in sigmas], dtype="<f8")

rng = np.random.default_rng(args.seed)
# V_γ(s) = Σ_i a_i γ^(d_i − 1): three rewards per (policy, state) at random delays.
values = np.empty((p, n, m), dtype="<f4")
chunk = 100_000
for pi in range(p):
    for start in range(0, n, chunk):
        k = min(chunk, n - start)
        a = rng.uniform(0.0, 1.0, size=(k, 3))
        d = rng.integers(1, 2 * h, size=(k, 3))
        v = np.zeros((k, m))
        for i in range(3):
            v += a[:, i : i + 1] * np.power(gammas[None, :], d[:, i : i + 1] - 1)
        values[pi, start : start + k, :] = v.astype("<f4")
actions = rng.integers(0, 4, size=(p, n), dtype=np.int64).astype("<i4")

meta = {
    "format": "fechner.library/v1",
    "name": f"laplace{n}",
    "description": f"{n} states × {p} policies × {m} γ, float32, Laplace-only",
    "states": [f"s{i}" for i in range(n)],
    "actions": ["up", "down", "left", "right"],
    "policies": [{"name": f"P{i}"} for i in range(p)],
    "defaults": {"k": 10, "horizon": h},
}
tensors = [("gammas", "F64", [m], gammas), ("values", "F32", [p, n, m], values), ("actions", "I32", [p, n], actions)]
header = {"__metadata__": {"fechner": json.dumps(meta)}}
offset = 0
for name, dtype, shape, arr in tensors:
    size = arr.nbytes
    header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [offset, offset + size]}
    offset += size
text = json.dumps(header).encode()
text += b" " * (-len(text) % 8)
with open(args.out, "wb") as f:
    f.write(struct.pack("<Q", len(text)))
    f.write(text)
    for _, _, _, arr in tensors:
        arr.tofile(f)
print(f"wrote {args.out}: {offset} bytes of tensors")
