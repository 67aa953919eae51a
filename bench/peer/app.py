"""The same decision as fechner's POST /v1/libraries/{id}/decide, in FastAPI and
numpy: for comparison under the same wrk load (bench/peer.sh).

It loads one fechner.library/v1 JSON file with exact timelines (PEER_LIBRARY,
served as PEER_LIBRARY_ID), and answers {"state", "discount": horizon spec,
"k"?} with the policy of largest V = sum_tau g(tau) F_k(tau), F_k(tau) =
P[Poisson(k tau / T) <= k - 1] = Q(k, k tau / T) (scipy.special.gammaincc),
among those that act in the state. Only horizon specs are implemented: that is
what the load test sends. Weights are cached per (T, k) like fechner's cache,
in up to PEER_WEIGHT_CACHE entries (default 4096; 0 turns the cache off, as
bench/peer.sh does for its new-horizon run).
"""

import json
import os
from functools import lru_cache

import numpy as np
from fastapi import FastAPI, HTTPException
from fastapi.responses import Response
from scipy.special import gammaincc

LIBRARY_ID = os.environ.get("PEER_LIBRARY_ID", "fig5")
with open(os.environ["PEER_LIBRARY"], encoding="utf-8") as fh:
    DOC = json.load(fh)

STATES = DOC["states"]
STATE_INDEX = {label: i for i, label in enumerate(STATES)}
ACTIONS = DOC["actions"]
POLICIES = [p["name"] for p in DOC["policies"]]
H = DOC["timelines"]["horizon"]
# g[p, s, tau - 1]
G = np.ascontiguousarray(np.array(DOC["timelines"]["g"], dtype=np.float64))
DEFAULT_K = DOC.get("defaults", {}).get("k", 30)
TAU = np.arange(1, H + 1, dtype=np.float64)


def most_probable(a):
    if a is None:
        return None
    if isinstance(a, int):
        return a
    best = max(a.items(), key=lambda kv: (kv[1], -int(kv[0])))
    return int(best[0])


ACTION_AT = [[most_probable(a) for a in p["actions"]] for p in DOC["policies"]]


@lru_cache(maxsize=int(os.environ.get("PEER_WEIGHT_CACHE", "4096")))
def horizon_weights(steps: float, k: int) -> np.ndarray:
    if steps <= 0:
        return np.zeros(H)
    return gammaincc(k, k * TAU / steps)


app = FastAPI()


@app.get("/healthz")
def healthz():
    return {"status": "ok"}


@app.post("/v1/libraries/{lib}/decide")
def decide(lib: str, req: dict):
    if lib != LIBRARY_ID:
        raise HTTPException(404, "unknown library")
    state = req.get("state")
    s = STATE_INDEX.get(state) if isinstance(state, str) else state
    if not isinstance(s, int) or not 0 <= s < len(STATES):
        raise HTTPException(422, "unknown state")
    spec = req.get("discount") or {}
    if spec.get("kind") != "horizon":
        raise HTTPException(422, "only horizon specs are implemented here")
    k = int(req.get("k", DEFAULT_K))
    w = horizon_weights(float(spec["steps"]), k)
    values = G[:, s, :] @ w
    acting = [p for p in range(len(POLICIES)) if ACTION_AT[p][s] is not None]
    chosen = None
    if acting:
        top = max(values[p] for p in acting)
        tol = 1e-9 * (1.0 + abs(top))
        chosen = next(p for p in acting if values[p] >= top - tol)

    def name(a):
        return None if a is None else ACTIONS[a]

    body = {
        "state": STATES[s],
        "policy": None if chosen is None else POLICIES[chosen],
        "action": None if chosen is None else name(ACTION_AT[chosen][s]),
        "value": None if chosen is None else float(values[chosen]),
        "k": k,
        "values": [
            {"policy": POLICIES[p], "value": float(values[p]), "action": name(ACTION_AT[p][s])}
            for p in range(len(POLICIES))
        ],
    }
    return Response(json.dumps(body), media_type="application/json")
