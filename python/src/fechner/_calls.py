"""What each endpoint sends and how its answer is read, shared by the sync and async clients.

A :class:`Call` is one HTTP request (method, path, query, JSON body) with the function that
reads its answer; the clients only send it, retry it and raise on errors.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar
from urllib.parse import quote

import httpx
import numpy as np
import numpy.typing as npt

from .discount import Spec
from .errors import FechnerError, error_from_problem
from .models import (
    BatchError,
    Decision,
    K,
    LibrarySummary,
    Rollout,
    Timeline,
    Transition,
    TransitionsAccepted,
    ValueDecision,
    Weights,
)
from .retry import parse_retry_after

T = TypeVar("T")

MAX_BATCH = 10_000
"""The most items the service takes in one batch."""

VALUES_BATCH_FIELD = "values"
"""The field of ``POST /v1/decide/batch`` that holds the value matrices."""


@dataclass(frozen=True)
class Call(Generic[T]):
    """One request and the reader of its answer."""

    method: str
    path: str
    parse: Callable[[Any], T]
    body: Any = None
    params: Mapping[str, str] | None = None
    headers: Mapping[str, str] | None = None

    def content(self) -> bytes | None:
        """The JSON body, encoded (numpy arrays and scalars as lists and numbers)."""
        return None if self.body is None else encode(self.body)

    def request_headers(self) -> dict[str, str]:
        """The request's own headers (the client adds its defaults)."""
        h = dict(self.headers or {})
        if self.body is not None:
            h["content-type"] = "application/json"
        return h


def _default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, (tuple, set, frozenset)):
        return list(x)
    raise TypeError(f"{type(x).__name__} is not JSON serializable")


def encode(body: Any) -> bytes:
    """``body`` as compact JSON; NaN and infinities are refused here, with the reason."""
    try:
        return json.dumps(body, default=_default, allow_nan=False, separators=(",", ":")).encode()
    except ValueError as e:
        raise ValueError(f"a request cannot carry NaN or infinity: {e}") from None


def problem_error(response: httpx.Response, attempts: int = 1) -> FechnerError:
    """The error for an error answer."""
    problem: Mapping[str, Any] | None = None
    text = ""
    try:
        decoded = response.json()
        if isinstance(decoded, Mapping):
            problem = decoded
    except ValueError:
        text = response.text[:1000]
    return error_from_problem(
        response.status_code,
        problem,
        reason=response.reason_phrase,
        text=text,
        request_id=response.headers.get("x-request-id"),
        retry_after=parse_retry_after(response.headers.get("retry-after")),
        attempts=attempts,
    )


def finish(call: Call[T], response: httpx.Response, attempts: int) -> T:
    """The answer read by the call's reader, or the error it stands for."""
    if response.status_code >= 400:
        raise problem_error(response, attempts)
    if response.status_code == 204 or not response.content:
        return call.parse(None)
    if "json" not in response.headers.get("content-type", "application/json"):
        return call.parse(response.text)
    return call.parse(response.json())


# -- arguments ------------------------------------------------------------------------


def lib_path(library: str, *rest: str) -> str:
    """``/v1/libraries/{id}/…`` with the id escaped."""
    return "/".join(["/v1/libraries", quote(str(library), safe=""), *rest])


def observation(x: Any) -> list[float]:
    """An observation as a list of floats (a 1-d array or sequence of numbers)."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise TypeError(f"an observation is a 1-d array of numbers, got shape {a.shape}")
    out: list[float] = a.tolist()
    return out


def where(x: Any) -> tuple[str, Any]:
    """The request field for ``x`` and its JSON: ``("state", label or index)`` for a str or
    an integer, ``("observation", [floats])`` for a 1-d array or a sequence of numbers."""
    if isinstance(x, np.ndarray) and x.ndim == 0:
        x = x.item()
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, bool):
        raise TypeError("a state is a label (str) or an index (int), not a bool")
    if isinstance(x, str):
        return "state", x
    if isinstance(x, int):
        return "state", x
    if isinstance(x, float):
        raise TypeError(
            "a state is a label (str) or an index (int); an observation is a 1-d array "
            f"(wrap a one-number observation in a list), got the float {x!r}"
        )
    return "observation", observation(x)


def _put(body: dict[str, Any], **fields: Any) -> dict[str, Any]:
    for key, value in fields.items():
        if value is not None:
            body[key] = value
    return body


def _spec(discount: Spec) -> dict[str, Any]:
    if not isinstance(discount, Mapping):
        raise TypeError(f"a discount spec is a mapping, got {type(discount).__name__}")
    return dict(discount)


def _check_k(k: K | None) -> K | None:
    if k is None or k == "exact":
        return k
    if isinstance(k, (bool, float)) or not isinstance(k, (int, np.integer)):
        raise TypeError(f'k is an integer or "exact", got {k!r}')
    return int(k)


def batch_items(items: Any) -> list[tuple[str, Any]]:
    """The request field and JSON of every item of a batch: an ``(N, d)`` array of
    observations, an ``(N,)`` integer array of state indices, or a sequence of states
    (labels, indices) or observations."""
    if isinstance(items, np.ndarray):
        if items.ndim == 2:
            return [("observation", row) for row in items.astype(np.float64).tolist()]
        if items.ndim == 1 and items.dtype.kind in "iu":
            return [("state", int(i)) for i in items.tolist()]
        if items.ndim == 1 and items.dtype.kind in "UO":
            return [where(i) for i in items.tolist()]
        raise TypeError(
            "a batch array is (N, d) observations or (N,) integer state indices, "
            f"got shape {items.shape} of {items.dtype}"
        )
    return [where(i) for i in items]


def _broadcast(value: Any, n: int, name: str, single: Callable[[Any], bool]) -> list[Any]:
    if single(value):
        return [value] * n
    out = list(value)
    if len(out) != n:
        raise ValueError(f"{name}: {len(out)} given for {n} items")
    return out


# -- endpoints ------------------------------------------------------------------------


def _libraries(d: Any) -> list[LibrarySummary]:
    return [LibrarySummary.from_json(x) for x in d["libraries"]]


def libraries() -> Call[list[LibrarySummary]]:
    """``GET /v1/libraries``."""
    return Call("GET", "/v1/libraries", _libraries)


def library(lib: str) -> Call[LibrarySummary]:
    """``GET /v1/libraries/{id}``."""
    return Call("GET", lib_path(lib), LibrarySummary.from_json)


def model(lib: str) -> Call[dict[str, Any]]:
    """``GET /v1/libraries/{id}/model``."""
    return Call("GET", lib_path(lib, "model"), dict)


def openapi() -> Call[dict[str, Any]]:
    """``GET /openapi.json``."""
    return Call("GET", "/openapi.json", dict)


def decide_body(
    at: Any,
    discount: Spec,
    k: K | None = None,
    policies: Sequence[str] | None = None,
    id: Any = None,
) -> dict[str, Any]:
    """The body of one decide request (also a batch item)."""
    key, value = where(at)
    body: dict[str, Any] = {key: value, "discount": _spec(discount)}
    return _put(
        body,
        k=_check_k(k),
        policies=None if policies is None else list(policies),
        id=id,
    )


def decide(
    lib: str,
    at: Any,
    discount: Spec,
    k: K | None = None,
    policies: Sequence[str] | None = None,
    id: Any = None,
) -> Call[Decision]:
    """``POST /v1/libraries/{id}/decide``."""
    return Call(
        "POST", lib_path(lib, "decide"), Decision.from_json, decide_body(at, discount, k, policies, id)
    )


def _batch_reader(offset: int) -> Callable[[Any], list[Decision | BatchError]]:
    def read(d: Any) -> list[Decision | BatchError]:
        out: list[Decision | BatchError] = []
        for i, r in enumerate(d["results"]):
            out.append(BatchError.from_json(offset + i, r) if "error" in r else Decision.from_json(r))
        return out

    return read


def decide_batch(
    lib: str,
    items: Any,
    discount: Spec | Sequence[Spec],
    k: K | None | Sequence[K | None] = None,
    policies: Sequence[str] | None = None,
    chunk_size: int = MAX_BATCH,
) -> list[Call[list[Decision | BatchError]]]:
    """``POST /v1/libraries/{id}/decide/batch``, in requests of at most ``chunk_size`` items."""
    if not 1 <= chunk_size <= MAX_BATCH:
        raise ValueError(f"chunk_size must be 1 to {MAX_BATCH}, got {chunk_size}")
    at = batch_items(items)
    n = len(at)
    specs = _broadcast(discount, n, "discount", lambda v: isinstance(v, Mapping))
    ks = _broadcast(k, n, "k", lambda v: v is None or isinstance(v, (str, int, np.integer)))
    subset = None if policies is None else list(policies)
    bodies = []
    for (key, value), spec, kk in zip(at, specs, ks):
        bodies.append(_put({key: value, "discount": _spec(spec)}, k=_check_k(kk), policies=subset))
    path = lib_path(lib, "decide", "batch")
    return [
        Call("POST", path, _batch_reader(start), {"requests": bodies[start : start + chunk_size]})
        for start in range(0, n, chunk_size)
    ] or [Call("POST", path, _batch_reader(0), {"requests": []})]


def timeline(
    lib: str,
    at: Any,
    policy: str,
    k: K | None = None,
    points: int | None = None,
) -> Call[Timeline]:
    """``GET /v1/libraries/{id}/timeline`` for a state; ``POST`` with an observation."""
    key, value = where(at)
    path = lib_path(lib, "timeline")
    k = _check_k(k)
    if key == "observation":
        body = _put({"observation": value, "policy": policy}, k=k, points=points)
        return Call("POST", path, Timeline.from_json, body)
    params = {"state": str(value), "policy": policy}
    if k is not None:
        params["k"] = str(k)
    if points is not None:
        params["points"] = str(int(points))
    return Call("GET", path, Timeline.from_json, params=params)


def start_episode(lib: str, at: Any, discount: Spec, k: K | None = None) -> Call[dict[str, Any]]:
    """``POST /v1/libraries/{id}/episodes``."""
    key, value = where(at)
    body = _put({key: value, "discount": _spec(discount)}, k=_check_k(k))
    return Call("POST", lib_path(lib, "episodes"), dict, body)


def step_episode(episode: str, at: Any) -> Call[dict[str, Any]]:
    """``POST /v1/episodes/{id}/step``."""
    key, value = where(at)
    return Call("POST", f"/v1/episodes/{quote(episode, safe='')}/step", dict, {key: value})


def delete_episode(episode: str) -> Call[None]:
    """``DELETE /v1/episodes/{id}``."""
    return Call("DELETE", f"/v1/episodes/{quote(episode, safe='')}", lambda _: None)


def rollout(
    lib: str,
    at: Any,
    discount: Spec,
    k: K | None = None,
    max_steps: int | None = None,
    seed: int | None = None,
) -> Call[Rollout]:
    """``POST /v1/libraries/{id}/rollout``."""
    key, value = where(at)
    body = _put({key: value, "discount": _spec(discount)}, k=_check_k(k), max_steps=max_steps, seed=seed)
    return Call("POST", lib_path(lib, "rollout"), Rollout.from_json, body)


def _grid(gammas: npt.ArrayLike) -> list[float]:
    g = np.asarray(gammas, dtype=np.float64)
    if g.ndim != 1:
        raise ValueError(f"gammas is a 1-d grid, got shape {g.shape}")
    out: list[float] = g.tolist()
    return out


def _inline_body(
    gammas: npt.ArrayLike,
    discount: Spec,
    precision: float,
    k: K | None,
    horizon: int | None,
) -> dict[str, Any]:
    if not (math.isfinite(precision) and precision > 0):
        raise ValueError(f"precision must be a positive number, got {precision}")
    return _put(
        {"gammas": _grid(gammas), "discount": _spec(discount), "precision": float(precision)},
        k=_check_k(k),
        horizon=horizon,
    )


def weights(
    gammas: npt.ArrayLike,
    discount: Spec,
    k: K | None = None,
    precision: float = 1e-10,
    horizon: int | None = None,
) -> Call[Weights]:
    """``POST /v1/weights``."""
    return Call("POST", "/v1/weights", Weights.from_json, _inline_body(gammas, discount, precision, k, horizon))


def _matrix(values: npt.ArrayLike, m: int, ndim: int) -> list[Any]:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != ndim or v.shape[-1] != m:
        want = "(p, m)" if ndim == 2 else "(N, p, m)"
        raise ValueError(f"values must have shape {want} with m = {m} gammas, got {v.shape}")
    out: list[Any] = v.tolist()
    return out


def decide_values(
    gammas: npt.ArrayLike,
    values: npt.ArrayLike,
    discount: Spec,
    k: K | None = None,
    precision: float = 1e-10,
    names: Sequence[str] | None = None,
    horizon: int | None = None,
) -> Call[ValueDecision]:
    """``POST /v1/decide``: one decision among the rows of a ``(p, m)`` value matrix."""
    body = _inline_body(gammas, discount, precision, k, horizon)
    body["values"] = _matrix(values, len(body["gammas"]), 2)
    _put(body, names=None if names is None else list(names))
    return Call("POST", "/v1/decide", ValueDecision.from_json, body)


def decide_values_batch_body(
    gammas: npt.ArrayLike,
    values: npt.ArrayLike,
    discount: Spec,
    k: K | None = None,
    precision: float = 1e-10,
    names: Sequence[str] | None = None,
    horizon: int | None = None,
) -> dict[str, Any]:
    """The body of ``POST /v1/decide/batch``: one grid and spec, N value matrices."""
    body = _inline_body(gammas, discount, precision, k, horizon)
    body[VALUES_BATCH_FIELD] = _matrix(values, len(body["gammas"]), 3)
    return _put(body, names=None if names is None else list(names))


def _values_batch(d: Any) -> list[ValueDecision | BatchError]:
    items = d["results"] if isinstance(d, Mapping) else d
    return [
        BatchError.from_json(i, r) if "error" in r else ValueDecision.from_json(r)
        for i, r in enumerate(items)
    ]


def decide_values_batch(
    gammas: npt.ArrayLike,
    values: npt.ArrayLike,
    discount: Spec,
    k: K | None = None,
    precision: float = 1e-10,
    names: Sequence[str] | None = None,
    horizon: int | None = None,
) -> Call[list[ValueDecision | BatchError]]:
    """``POST /v1/decide/batch``."""
    body = decide_values_batch_body(gammas, values, discount, k, precision, names, horizon)
    return Call("POST", "/v1/decide/batch", _values_batch, body)


def transitions(
    lib: str,
    items: Iterable[Transition | Mapping[str, Any]],
    token: str | None,
) -> Call[TransitionsAccepted]:
    """``POST /v1/libraries/{id}/transitions``."""
    rows = [t.to_json() if isinstance(t, Transition) else Transition(**t).to_json() for t in items]
    headers = {} if token is None else {"authorization": f"Bearer {token}"}
    return Call(
        "POST",
        lib_path(lib, "transitions"),
        TransitionsAccepted.from_json,
        {"transitions": rows},
        headers=headers,
    )


def raw(
    method: str,
    path: str,
    json_body: Any = None,
    params: Mapping[str, str] | None = None,
    headers: Mapping[str, str] | None = None,
) -> Call[Any]:
    """Any request; the answer is the decoded JSON (None for an empty one)."""
    return Call(method.upper(), path, lambda d: d, json_body, params, headers)
