"""Discount specs: plain dicts, as the service reads them.

Any mapping in the service's JSON form is accepted wherever a spec is; these functions only
spare typing it (and check nothing: the service answers 422 with the field at fault)::

    fechner.horizon(20)                     # {"kind": "horizon", "steps": 20}
    fechner.hyperbolic(0.2, deadline=30)    # {"kind": "hyperbolic", "rate": 0.2, "deadline": 30}
    fechner.mixture((0.7, fechner.exponential(0.95)), (0.3, fechner.window(10, 50)))
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

__all__ = [
    "Spec",
    "exponential",
    "hyperbolic",
    "horizon",
    "window",
    "piecewise",
    "mixture",
]

Spec = Mapping[str, Any]
"""A discount spec in the service's JSON form, e.g. ``{"kind": "horizon", "steps": 20}``."""


def _with_deadline(spec: dict[str, Any], deadline: float | None) -> dict[str, Any]:
    if deadline is not None:
        spec["deadline"] = deadline
    return spec


def exponential(gamma: float, *, deadline: float | None = None) -> dict[str, Any]:
    """``f(τ) = γ^τ``, γ in (0, 1); nothing after ``deadline`` if given."""
    return _with_deadline({"kind": "exponential", "gamma": gamma}, deadline)


def hyperbolic(
    rate: float, power: float = 1.0, *, deadline: float | None = None
) -> dict[str, Any]:
    """``f(τ) = (1 + rate·τ)^(−power)``; nothing after ``deadline`` if given."""
    spec: dict[str, Any] = {"kind": "hyperbolic", "rate": rate}
    if power != 1.0:
        spec["power"] = power
    return _with_deadline(spec, deadline)


def horizon(steps: int, *, deadline: float | None = None) -> dict[str, Any]:
    """``f = 1`` on ``[0, steps]`` and 0 after: the rewards of the next ``steps`` steps."""
    return _with_deadline({"kind": "horizon", "steps": int(steps)}, deadline)


def window(
    start: float, end: float | None = None, *, deadline: float | None = None
) -> dict[str, Any]:
    """``f = 1`` on ``(start, end]`` and 0 elsewhere; ``end=None`` is ∞."""
    spec: dict[str, Any] = {"kind": "window", "from": start}
    if end is not None:
        spec["to"] = end
    return _with_deadline(spec, deadline)


def piecewise(
    points: Iterable[tuple[float, float]], *, deadline: float | None = None
) -> dict[str, Any]:
    """Linear between ``(τ, f)`` points, τ strictly increasing; held flat outside them."""
    pts = [[float(t), float(f)] for t, f in points]
    return _with_deadline({"kind": "piecewise", "points": pts}, deadline)


def mixture(*terms: tuple[float, Spec]) -> dict[str, Any]:
    """``Σ weight·f`` over ``(weight, spec)`` terms (1 to 16, nested at most 4 deep)."""
    return {
        "kind": "mixture",
        "terms": [{"weight": w, "discount": dict(d)} for w, d in terms],
    }
