"""Endpoints the server is gaining: inline weights and decisions over value heads, model
libraries (observations), and online learning from transitions.

Each test runs against the real server once its ``GET /openapi.json`` lists the route, and
is skipped (saying which route is missing) until then.
"""

from __future__ import annotations

import asyncio
import math
import os
from pathlib import Path

import numpy as np
import pytest

import fechner
from conftest import Server, binary_help, wait_for

H = 256
# The default grid of a library: 64 factors, σ = −ln γ log-spaced over [1/(4H), 4], increasing.
GAMMAS = np.exp(-np.exp(np.linspace(np.log(4.0), np.log(1.0 / (4 * H)), 64)))


def post_horizon(k: int, tau: float, steps: float) -> float:
    """The Post-k value of a unit reward at τ under a horizon of ``steps``: P(U ≥ τ/T),
    U ~ Gamma(k, rate k), i.e. e^{−x} Σ_{i<k} x^i / i! at x = kτ/T."""
    x = k * tau / steps
    return math.exp(-x) * sum(x**i / math.factorial(i) for i in range(k))


def heads(reward: float, distance: int) -> np.ndarray:
    """Value heads V_j = Σ_t γ_j^t r_t of a reward ``distance`` steps away (t = distance − 1)."""
    return reward * GAMMAS ** (distance - 1)


def test_weights_give_the_post_k_value_from_heads(server: Server, client: fechner.Client) -> None:
    server.require("POST", "/v1/weights")
    w = client.weights(GAMMAS, fechner.horizon(20), 10)
    assert isinstance(w, fechner.Weights)
    assert w.coefficients.shape == (64,) and w.coefficients.dtype == np.float64
    assert w.k == 10 and w.max_k is not None and w.max_k >= 10
    assert w.error_bound is not None and 0 <= w.error_bound < 5e-3
    distances = np.arange(1, 61)
    batch = np.stack([heads(1.0, int(d)) for d in distances])  # (60, 64): one row per reward
    got = batch @ w.coefficients
    np.testing.assert_allclose(w.apply(batch), got)
    want = np.array([post_horizon(10, float(d), 20) for d in distances])
    assert np.max(np.abs(got - want)) <= w.error_bound + 1e-9


def test_weights_async(server: Server, client: fechner.Client) -> None:
    server.require("POST", "/v1/weights")

    async def main() -> fechner.Weights:
        async with fechner.AsyncClient(server.url) as c:
            return await c.weights(GAMMAS, fechner.hyperbolic(0.1), 5, precision=1e-8)

    w = asyncio.run(main())
    np.testing.assert_array_equal(w.coefficients, client.weights(GAMMAS, fechner.hyperbolic(0.1), 5, precision=1e-8).coefficients)


def test_weights_refusals(server: Server, client: fechner.Client) -> None:
    server.require("POST", "/v1/weights")
    with pytest.raises(fechner.InvalidRequest):
        client.weights(GAMMAS[::-1], fechner.horizon(20), 10)  # not increasing
    with pytest.raises(fechner.InvalidRequest):
        client.weights(GAMMAS, fechner.exponential(1.5), 10)


def corridor() -> np.ndarray:
    """Two rows: "near" (reward 1, 3 steps away) and "far" (reward 3, 12 steps away)."""
    return np.stack([heads(1.0, 3), heads(3.0, 12)])


def test_decide_values_inline(server: Server, client: fechner.Client) -> None:
    server.require("POST", "/v1/decide")
    values = corridor()
    short = client.decide_values(GAMMAS, values, fechner.horizon(8), 10, names=["near", "far"])
    assert isinstance(short, fechner.ValueDecision)
    assert (short.index, short.name, short.k) == (0, "near", 10)
    want = np.array([post_horizon(10, 3, 8), 3 * post_horizon(10, 12, 8)])
    assert short.values.shape == (2,)
    assert short.error_bound is not None
    np.testing.assert_allclose(short.values, want, atol=3 * (short.error_bound + 1e-9))
    long = client.decide_values(GAMMAS, values, fechner.horizon(40), 10)
    assert long.index == 1 and long.value == pytest.approx(long.values[1])
    with pytest.raises(fechner.InvalidRequest):
        client.decide_values(GAMMAS, values, fechner.horizon(8), 10, names=["only-one"])


def test_decide_values_batch(server: Server, client: fechner.Client) -> None:
    server.require("POST", "/v1/decide/batch")
    rows = corridor()
    stacked = np.stack([rows, rows[::-1], rows])  # (3, 2, 64)
    batch = client.decide_values_batch(GAMMAS, stacked, fechner.horizon(8), 10, names=["a", "b"])
    assert batch.ok and len(batch) == 3
    assert [d.index for d in batch.decisions()] == [0, 1, 0]


def test_observations_reach_the_server(server: Server, client: fechner.Client) -> None:
    """On a table library an observation is refused with a problem that names it (the
    server read the field the client sent)."""
    server.require("POST", "/v1/libraries/{id}/timeline")
    obs = np.array([0.1, 0.2, 0.3])
    for call in (
        lambda: client.decide("fig5", obs, fechner.horizon(20)),
        lambda: client.timeline("fig5", obs, "A"),
    ):
        with pytest.raises(fechner.FechnerError) as e:
            call()
        assert e.value.status in (400, 422) and "observation" in e.value.detail


REPO = Path(__file__).resolve().parents[2]
MODEL_LIBRARIES = REPO / "tests" / "data" / "models"


def test_model_library_decisions(start_server) -> None:  # type: ignore[no-untyped-def]
    """Against a model library: ``FECHNER_TEST_MODEL_LIBRARY=DIR:ID`` (a library directory
    holding a model library, and its id), by default the repository's test model library
    ``tests/data/models`` (id ``mlp``)."""
    where = os.environ.get("FECHNER_TEST_MODEL_LIBRARY") or f"{MODEL_LIBRARIES}:mlp"
    directory, lib = where.rsplit(":", 1)
    s: Server = start_server(policies=Path(directory))
    s.require("POST", "/v1/libraries/{id}/timeline")
    with s.client() as c:
        summary = c.library(lib)
        d_obs = int(summary.raw["observation_size"])
        obs = np.linspace(0.0, 1.0, 4 * d_obs).reshape(4, d_obs)
        batch = c.decide_batch(lib, obs, fechner.horizon(20))
        assert batch.decisions() == [c.decide(lib, row, fechner.horizon(20)) for row in obs]
        t = c.timeline(lib, obs[0], summary.policies[0])
        assert t.tau.shape == t.g.shape
        with c.episode(lib, obs[0], fechner.horizon(20)) as ep:
            assert ep.step(obs[1]) == c.decide(lib, obs[1], fechner.horizon(19))
        d = c.decide(lib, obs[0], fechner.horizon(20))
        assert d.index is not None and d.policy == summary.policies[d.index]
        assert d.error_bound is not None and d.error_bound >= 0


def test_transitions_feed_a_learning_library(start_server, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    if "--learn" not in binary_help("serve"):
        pytest.skip("fechner serve has no --learn flag yet")
    s: Server = start_server(
        "--learn", "--learn-token", "s3cret", "--data-dir", str(tmp_path / "data"), "--publish-every", "3"
    )
    s.require("POST", "/v1/libraries/{id}/transitions")
    moves = [
        fechner.Transition("0,0", "right", 0.0, "0,1", False),
        fechner.Transition("0,1", "right", 0.0, "0,2", False, prob=0.5),
    ]
    with s.client(learn_token="s3cret") as c:
        with pytest.raises(fechner.Unauthorized):
            c.transitions("fig5", moves, token="wrong")
        first = c.transitions("fig5", moves)
        assert first.accepted == 2
        second = c.transitions("fig5", [{"s": "0,2", "a": "right", "r": 0.0, "s2": "0,3", "done": False}])
        assert second.accepted == 1 and second.sequence > first.sequence
        assert c.decide("fig5", "0,0", fechner.horizon(20)).version is not None
        # Three transitions make version 1 (--publish-every 3), soon.
        wait_for(lambda: c.decide("fig5", "0,0", fechner.horizon(20)).version == 1, timeout=30)
