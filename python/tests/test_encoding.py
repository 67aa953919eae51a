"""What the client puts on the wire and how it reads answers, without a server: numpy
inputs, observations, and the bodies of the routes the server is gaining."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

import fechner
from fechner import _calls
from fechner.models import ValueDecision

H20 = fechner.horizon(20)


def body(call: _calls.Call[Any]) -> Any:
    content = call.content()
    assert content is not None
    return json.loads(content)


def test_states_and_observations() -> None:
    assert _calls.where("0,0") == ("state", "0,0")
    assert _calls.where(3) == ("state", 3)
    assert _calls.where(np.int32(3)) == ("state", 3)
    assert _calls.where(np.array(3)) == ("state", 3)
    assert _calls.where(np.array([1, 2], dtype=np.float32)) == ("observation", [1.0, 2.0])
    assert _calls.where([0.5, 1]) == ("observation", [0.5, 1.0])
    for bad in (True, 0.5, np.zeros((2, 2)), None):
        with pytest.raises(TypeError):
            _calls.where(bad)


def test_decide_with_an_observation() -> None:
    call = _calls.decide("cartpole", np.array([0.0, 0.1, -0.2, 0.3]), H20, 5)
    assert (call.method, call.path) == ("POST", "/v1/libraries/cartpole/decide")
    assert body(call) == {"observation": [0.0, 0.1, -0.2, 0.3], "discount": dict(H20), "k": 5}


def test_batch_of_observations_is_one_field_per_item() -> None:
    obs = np.arange(6, dtype=np.float32).reshape(3, 2)
    (call,) = _calls.decide_batch("cartpole", obs, H20)
    assert body(call) == {
        "requests": [{"observation": [0.0, 1.0], "discount": dict(H20)},
                     {"observation": [2.0, 3.0], "discount": dict(H20)},
                     {"observation": [4.0, 5.0], "discount": dict(H20)}]
    }
    calls = _calls.decide_batch("cartpole", np.zeros((25_000, 2)), H20)
    assert [len(body(c)["requests"]) for c in calls] == [10_000, 10_000, 5_000]


def test_timeline_of_an_observation_is_a_post() -> None:
    call = _calls.timeline("cartpole", [0.0, 1.0], "balance", 10, 32)
    assert (call.method, call.path, call.params) == ("POST", "/v1/libraries/cartpole/timeline", None)
    assert body(call) == {"observation": [0.0, 1.0], "policy": "balance", "k": 10, "points": 32}
    get = _calls.timeline("fig5", "0,0", "A", "exact")
    assert (get.method, get.params, get.body) == ("GET", {"state": "0,0", "policy": "A", "k": "exact"}, None)


def test_episode_steps_with_observations() -> None:
    assert body(_calls.step_episode("abc", np.array([1.0, 2.0]))) == {"observation": [1.0, 2.0]}
    assert body(_calls.start_episode("cartpole", [1.0], H20)) == {"observation": [1.0], "discount": dict(H20)}


def test_library_ids_are_escaped() -> None:
    assert _calls.decide("a/b c", "0", H20).path == "/v1/libraries/a%2Fb%20c/decide"


def test_weights_and_inline_bodies() -> None:
    gammas = np.array([0.5, 0.9, 0.99])
    call = _calls.weights(gammas, H20, 10, horizon=64)
    assert (call.method, call.path) == ("POST", "/v1/weights")
    assert body(call) == {"gammas": [0.5, 0.9, 0.99], "discount": dict(H20), "precision": 1e-10, "k": 10, "horizon": 64}
    values = np.ones((2, 3))
    one = body(_calls.decide_values(gammas, values, H20, names=["a", "b"]))
    assert one == {"gammas": [0.5, 0.9, 0.99], "discount": dict(H20), "precision": 1e-10,
                   "values": [[1.0] * 3] * 2, "names": ["a", "b"]}
    many = _calls.decide_values_batch(gammas, np.ones((4, 2, 3)), H20, "exact")
    assert many.path == "/v1/decide/batch"
    assert np.asarray(body(many)[_calls.VALUES_BATCH_FIELD]).shape == (4, 2, 3)
    with pytest.raises(ValueError, match="shape"):
        _calls.decide_values(gammas, np.ones((2, 4)), H20)
    with pytest.raises(ValueError, match="precision"):
        _calls.weights(gammas, H20, precision=0.0)


def test_weights_are_an_array_for_heads() -> None:
    w = fechner.Weights.from_json({"coefficients": [0.5, -0.25], "k": 3, "max_k": 38, "error_bound": 1e-6})
    heads = np.array([[2.0, 4.0], [1.0, 0.0], [0.0, 1.0]])
    np.testing.assert_array_equal(heads @ w.coefficients, [0.0, 0.5, -0.25])
    np.testing.assert_array_equal(w.apply(heads), heads @ w.coefficients)
    assert (w.k, w.max_k, w.error_bound) == (3, 38, 1e-6)


@pytest.mark.parametrize(
    "answer",
    [
        {"index": 1, "name": "far", "value": 3.0, "values": [1.0, 3.0], "k": 10, "error_bound": 1e-4},
        {"row": 1, "policy": "far", "value": 3.0, "values": [{"policy": "near", "value": 1.0},
                                                              {"policy": "far", "value": 3.0}],
         "k": 10, "error_bound": 1e-4},
        {"policy": "far", "value": 3.0, "values": [{"name": "near", "value": 1.0}, {"name": "far", "value": 3.0}],
         "k": 10, "error_bound": 1e-4},
    ],
)
def test_value_decisions_read_either_form(answer: dict[str, object]) -> None:
    d = ValueDecision.from_json(answer)
    assert (d.index, d.name, d.value, d.k, d.error_bound) == (1, "far", 3.0, 10, 1e-4)
    np.testing.assert_array_equal(d.values, [1.0, 3.0])


def test_transitions_body_and_token() -> None:
    t = fechner.Transition(np.array([0.0, 1.0]), np.int64(2), np.float32(0.5), [1.0, 1.0], np.bool_(True), prob=0.25)
    call = _calls.transitions("lib", [t, {"s": "0", "a": "up", "r": 1, "s2": "1", "done": False}], "tok")
    assert call.headers == {"authorization": "Bearer tok"}
    assert body(call) == {"transitions": [
        {"s": [0.0, 1.0], "a": 2, "r": 0.5, "s2": [1.0, 1.0], "done": True, "prob": 0.25},
        {"s": "0", "a": "up", "r": 1.0, "s2": "1", "done": False},
    ]}


def test_errors_by_status() -> None:
    from fechner.errors import error_from_problem

    cases = {400: fechner.BadRequest, 401: fechner.Unauthorized, 404: fechner.NotFound, 405: fechner.MethodNotAllowed,
             413: fechner.PayloadTooLarge, 415: fechner.UnsupportedMediaType, 422: fechner.InvalidRequest,
             503: fechner.Unavailable, 502: fechner.ServerError, 418: fechner.FechnerError}
    for status, cls in cases.items():
        e = error_from_problem(status, {"title": "t", "detail": "d", "status": status})
        assert type(e) is cls and (e.status, e.title, e.detail) == (status, "t", "d")
    plain = error_from_problem(502, None, reason="Bad Gateway", text="upstream down")
    assert (plain.title, plain.detail, plain.type) == ("Bad Gateway", "upstream down", "about:blank")
