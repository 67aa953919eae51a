"""Typed results of the service's endpoints (plain dataclasses).

Every result keeps the decoded JSON it was read from in ``raw`` (not compared, not shown),
so fields a newer server adds are reachable before this package names them.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, Literal, SupportsFloat, TypeVar, Union

import numpy as np
import numpy.typing as npt

from .errors import FechnerError, error_from_problem

__all__ = [
    "K",
    "State",
    "LibrarySummary",
    "PolicyValue",
    "Decision",
    "BatchError",
    "Batch",
    "Timeline",
    "RolloutStep",
    "Rollout",
    "Weights",
    "ValueDecision",
    "Transition",
    "TransitionsAccepted",
]

K = Union[int, Literal["exact"]]
"""The Post order of the inversion: an integer from 1 to the library's ``max_k``, or "exact"."""

State = Union[str, int]
"""A state label, or a state index."""

FloatArray = npt.NDArray[np.float64]
T = TypeVar("T")


def _k(value: Any) -> K:
    return "exact" if value == "exact" else int(value)


def _opt_float(value: Any) -> float | None:
    return None if value is None else float(value)


def _opt_int(value: Any) -> int | None:
    return None if value is None else int(value)


def _opt_str(value: Any) -> str | None:
    return None if value is None else str(value)


@dataclass(frozen=True)
class LibrarySummary:
    """One library being served (``GET /v1/libraries/{id}``)."""

    id: str
    """The library's id (its file stem)."""
    name: str
    states: int
    """Number of states (0 when the library decides over observations)."""
    policies: list[str]
    """Policy names, in library order."""
    actions: list[str]
    """Action names; for libraries built from gymnasium, in the environment's action order."""
    gammas: int
    """Number of discount factors the values were sampled at."""
    horizon: int
    """H, the timeline range."""
    timeline_source: str
    """``exact`` (stored timelines) or ``laplace`` (inverted from the values)."""
    has_model: bool
    """Whether the library has a model (rollouts need one)."""
    default_k: K
    max_k: int
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> LibrarySummary:
        """Reads the service's JSON form."""
        return cls(
            id=str(d["id"]),
            name=str(d.get("name", d["id"])),
            states=int(d.get("states", 0)),
            policies=[str(p) for p in d.get("policies", [])],
            actions=[str(a) for a in d.get("actions", [])],
            gammas=int(d.get("gammas", 0)),
            horizon=int(d.get("horizon", 0)),
            timeline_source=str(d.get("timeline_source", "")),
            has_model=bool(d.get("has_model", False)),
            default_k=_k(d.get("default_k", 1)),
            max_k=int(d.get("max_k", 1)),
            raw=dict(d),
        )


@dataclass(frozen=True)
class PolicyValue:
    """One policy's value at the state under the spec."""

    policy: str
    value: float
    action: str | None
    """The policy's action there (its most probable one if stochastic); None where it takes none."""
    action_probs: dict[str, float] | None = None
    """A stochastic policy's action distribution, when the library has one."""

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> PolicyValue:
        """Reads the service's JSON form."""
        probs = d.get("action_probs")
        return cls(
            policy=str(d["policy"]),
            value=float(d["value"]),
            action=_opt_str(d.get("action")),
            action_probs=None if probs is None else {str(a): float(p) for a, p in probs.items()},
        )


@dataclass(frozen=True)
class Decision:
    """The policy of largest value at a state under a spec, and its action."""

    state: str | None
    """The state's label (None for a decision over an observation)."""
    policy: str | None
    """The chosen policy; None in a terminal state or where no policy acts."""
    action: str | None
    """The chosen policy's action; None when ``policy`` is."""
    value: float | None
    """The chosen policy's value; None when ``policy`` is."""
    k: K
    values: list[PolicyValue]
    """Every policy's value, in library order (only the subset asked for, if one was)."""
    id: Any = None
    """The request's ``id``, when it had one."""
    version: int | None = None
    """The library's version, for libraries that learn online."""
    index: int | None = None
    """The chosen row's index, for a decision over an observation (model libraries)."""
    error_bound: float | None = None
    """How far each value may be off, as a fraction of the timeline's total ``Σ|g|``, for
    values from samples alone (Laplace-only and model libraries); None for exact ones."""
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Decision:
        """Reads the service's JSON form."""
        return cls(
            index=_opt_int(d.get("index")),
            error_bound=_opt_float(d.get("error_bound")),
            state=_opt_str(d.get("state")),
            policy=_opt_str(d.get("policy")),
            action=_opt_str(d.get("action")),
            value=_opt_float(d.get("value")),
            k=_k(d["k"]),
            values=[PolicyValue.from_json(v) for v in d.get("values", [])],
            id=d.get("id"),
            version=_opt_int(d.get("version")),
            raw=dict(d),
        )

    @property
    def policy_values(self) -> FloatArray:
        """Every policy's value as an array, in the order of ``values``."""
        return np.array([v.value for v in self.values], dtype=np.float64)

    def value_of(self, policy: str) -> float:
        """The value of the named policy (KeyError if it was not evaluated)."""
        for v in self.values:
            if v.policy == policy:
                return v.value
        raise KeyError(policy)


@dataclass(frozen=True)
class BatchError:
    """A batch item that failed on its own (the rest of the batch is answered)."""

    index: int
    """The item's position in the batch."""
    error: FechnerError
    """The item's problem, as the error a lone request would have raised."""
    id: Any = None
    """The item's ``id``, when it had one."""

    @classmethod
    def from_json(cls, index: int, d: Mapping[str, Any]) -> BatchError:
        """Reads the service's JSON form ``{"error": problem, "id"?}``."""
        problem = d.get("error") or {}
        status = int(problem.get("status", 422))
        return cls(index=index, error=error_from_problem(status, problem), id=d.get("id"))


@dataclass(frozen=True)
class Batch(Generic[T]):
    """The results of a batch, in request order: a result, or a :class:`BatchError`."""

    results: list[T | BatchError]

    def __len__(self) -> int:
        return len(self.results)

    def __iter__(self) -> Iterator[T | BatchError]:
        return iter(self.results)

    def __getitem__(self, i: int) -> T | BatchError:
        return self.results[i]

    @property
    def errors(self) -> list[BatchError]:
        """The items that failed."""
        return [r for r in self.results if isinstance(r, BatchError)]

    @property
    def ok(self) -> bool:
        """Whether every item succeeded."""
        return not self.errors

    def decisions(self) -> list[T]:
        """Every result, in order; raises the first failed item's error if any failed."""
        out: list[T] = []
        for r in self.results:
            if isinstance(r, BatchError):
                raise r.error
            out.append(r)
        return out


@dataclass(frozen=True)
class Timeline:
    """A policy's timeline at a state: g̃_k(τ*) at increasing τ*, or the exact g(τ)."""

    state: str | None
    policy: str
    k: K
    tau: FloatArray
    g: FloatArray
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Timeline:
        """Reads the service's JSON form."""
        return cls(
            state=_opt_str(d.get("state")),
            policy=str(d["policy"]),
            k=_k(d["k"]),
            tau=np.asarray(d["tau"], dtype=np.float64),
            g=np.asarray(d["g"], dtype=np.float64),
            raw=dict(d),
        )


@dataclass(frozen=True)
class RolloutStep:
    """One step of a rollout: the state at step t, the policy selected, its action, the reward."""

    t: int
    state: str
    policy: str
    action: str
    reward: float

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> RolloutStep:
        """Reads the service's JSON form."""
        return cls(
            t=int(d["t"]),
            state=str(d["state"]),
            policy=str(d["policy"]),
            action=str(d["action"]),
            reward=float(d["reward"]),
        )


@dataclass(frozen=True)
class Rollout:
    """An episode run inside the server on a library's model (Algorithm 1)."""

    steps: list[RolloutStep]
    total_reward: float
    terminated: bool
    """Whether the run reached a terminal state."""
    final_state: str
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Rollout:
        """Reads the service's JSON form."""
        return cls(
            steps=[RolloutStep.from_json(s) for s in d.get("steps", [])],
            total_reward=float(d["total_reward"]),
            terminated=bool(d["terminated"]),
            final_state=str(d["final_state"]),
            raw=dict(d),
        )

    @property
    def rewards(self) -> FloatArray:
        """The reward of every step, as an array."""
        return np.array([s.reward for s in self.steps], dtype=np.float64)


@dataclass(frozen=True)
class Weights:
    """Coefficients ``c`` such that ``Σ_j c_j V_j`` is the Post-k value of a spec.

    For value heads ``V_j = Σ_t γ_j^t r_t`` on the grid the weights were asked for,
    ``heads @ w.coefficients`` is the value under the spec, on whatever device the heads are.
    """

    coefficients: FloatArray
    """``c``, one per discount factor of the grid (shape ``(m,)``)."""
    k: K
    max_k: int | None
    """The largest k the grid answers within the service's error target."""
    error_bound: float | None
    """Bound on the value's error, relative to ``Σ|g|`` (the timeline's total)."""
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Weights:
        """Reads the service's JSON form."""
        return cls(
            coefficients=np.asarray(d["coefficients"], dtype=np.float64),
            k=_k(d["k"]),
            max_k=_opt_int(d.get("max_k")),
            error_bound=_opt_float(d.get("error_bound")),
            raw=dict(d),
        )

    def apply(self, heads: npt.ArrayLike) -> FloatArray:
        """``heads @ coefficients``: the value under the spec of each row of ``heads``
        (shape ``(..., m)``)."""
        return np.asarray(np.asarray(heads, dtype=np.float64) @ self.coefficients)


def _row_values(values: Sequence[Any]) -> FloatArray:
    return np.array(
        [v["value"] if isinstance(v, Mapping) else v for v in values], dtype=np.float64
    )


@dataclass(frozen=True)
class ValueDecision:
    """A decision among rows of value heads sent inline (``POST /v1/decide``)."""

    index: int | None
    """The chosen row (policy or action); None when no row was chosen."""
    name: str | None
    """The chosen row's name, when names were sent."""
    value: float | None
    """The chosen row's value under the spec."""
    values: FloatArray
    """Every row's value under the spec (shape ``(p,)``)."""
    k: K
    error_bound: float | None
    """Bound on each value's error, relative to the timeline's total ``Σ|g|``."""
    version: int | None = None
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> ValueDecision:
        """Reads the service's JSON form (the chosen row as ``index``, ``row`` or ``choice``;
        its name as ``name`` or ``policy``; ``values`` as numbers or ``{"value"}`` objects)."""
        values = _row_values(d.get("values", []))
        index = _opt_int(next((d[key] for key in ("index", "row", "choice") if key in d), None))
        name = _opt_str(d.get("name", d.get("policy")))
        if index is None and name is not None:
            names = [v.get("name", v.get("policy")) for v in d.get("values", []) if isinstance(v, Mapping)]
            if name in names:
                index = names.index(name)
        return cls(
            index=index,
            name=name,
            value=_opt_float(d.get("value")),
            values=values,
            k=_k(d.get("k", 1)),
            error_bound=_opt_float(d.get("error_bound")),
            version=_opt_int(d.get("version")),
            raw=dict(d),
        )


@dataclass(frozen=True)
class Transition:
    """One logged transition for a library that learns online."""

    s: Any
    """The state (label or index) or observation before."""
    a: Any
    """The action taken (name or index)."""
    r: SupportsFloat
    """The reward (a Python or numpy number)."""
    s2: Any
    """The state or observation after."""
    done: bool | np.bool_
    """Whether ``s2`` ends the episode."""
    prob: SupportsFloat | None = None
    """The probability with which the behaviour policy took ``a`` (for off-policy corrections)."""

    def to_json(self) -> dict[str, Any]:
        """The service's JSON form."""
        d: dict[str, Any] = {
            "s": _plain(self.s),
            "a": _plain(self.a),
            "r": float(self.r),
            "s2": _plain(self.s2),
            "done": bool(self.done),
        }
        if self.prob is not None:
            d["prob"] = float(self.prob)
        return d


def _plain(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


@dataclass(frozen=True)
class TransitionsAccepted:
    """The answer to posted transitions."""

    accepted: int
    """How many transitions were taken."""
    sequence: int
    """The sequence number of the last one."""
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> TransitionsAccepted:
        """Reads the service's JSON form."""
        return cls(accepted=int(d["accepted"]), sequence=int(d["sequence"]), raw=dict(d))
