"""gymnasium: an agent that plays an environment with a fechner library choosing every
action, and the toy-text environments' exact models exported as fechner MDP files.

Needs the ``gymnasium`` extra (``pip install "fechner[gymnasium]"``)::

    import gymnasium as gym
    import fechner
    from fechner.gym import Agent

    client = fechner.Client("http://127.0.0.1:8080")
    env = gym.make("FrozenLake-v1", is_slippery=True)
    with Agent(client, "frozenlake", fechner.horizon(20), k="exact") as agent:
        played = agent.play(env, seed=0, max_steps=20)
    print(played.total_reward, played.policies)

The agent plays through a server-side episode, so the spec shifts by one at every step
(a 20-step horizon becomes 19, 18, … steps): the policy is re-selected each step for
the time that remains.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

try:
    import gymnasium as gym
except ImportError as e:  # pragma: no cover - depends on the installed extras
    raise ImportError(
        'fechner.gym needs gymnasium: pip install "fechner[gymnasium]" '
        '(or "./python[gymnasium]" from a checkout)'
    ) from e

from .client import Client, Episode
from .discount import Spec
from .models import Decision, K

__all__ = [
    "ACTIONS",
    "TOY_TEXT",
    "make",
    "export_toy_text",
    "write_toy_text",
    "default_encode",
    "Agent",
    "Played",
]

ACTIONS: dict[str, list[str]] = {
    "FrozenLake": ["left", "down", "right", "up"],
    "CliffWalking": ["up", "right", "down", "left"],
    "Taxi": ["south", "north", "east", "west", "pickup", "dropoff"],
}
"""Action names of the toy-text families, in the environments' action order, as gymnasium
documents them."""

TOY_TEXT: dict[str, tuple[list[str], dict[str, Any]]] = {
    "frozenlake": (["FrozenLake-v1"], {"map_name": "4x4", "is_slippery": True}),
    "frozenlake-nonslip": (["FrozenLake-v1"], {"map_name": "4x4", "is_slippery": False}),
    "frozenlake8": (["FrozenLake-v1"], {"map_name": "8x8", "is_slippery": True}),
    "cliffwalking": (["CliffWalking-v1", "CliffWalking-v0"], {}),
    "taxi": (["Taxi-v3", "Taxi-v4"], {}),
}
"""The exportable environments: name → (gymnasium ids to try in order,
keyword arguments). The first id the installed gymnasium provides is used (newer releases
retire old versions: CliffWalking-v0, Taxi-v3)."""


def make(name: str) -> tuple[str, gym.Env[Any, Any]]:
    """The environment ``name`` of :data:`TOY_TEXT` (e.g. ``"frozenlake"``), made with the
    first of its ids that this gymnasium provides: ``(id, env)``."""
    if name not in TOY_TEXT:
        raise KeyError(f"unknown environment {name!r}: choose from {sorted(TOY_TEXT)}")
    ids, kwargs = TOY_TEXT[name]
    last: Exception | None = None
    for env_id in ids:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return env_id, gym.make(env_id, **kwargs)
        except gym.error.Error as e:  # a retired or unknown version
            last = e
    raise LookupError(f"none of {ids} is available in gymnasium {gym.__version__}: {last}")


def export_toy_text(name: str) -> dict[str, Any]:
    """The general-form fechner MDP document of a toy-text environment, from its exact model
    ``env.unwrapped.P``.

    States are labelled ``str(state index)``; actions are named as the environment documents
    them (:data:`ACTIONS`); every outcome is ``[probability, next state, reward, done]``.
    ``start`` is the state ``env.reset(seed=0)`` returns (for Taxi, whose initial state is
    drawn, one draw). The document has no policies: build it with, e.g.,
    ``fechner build FILE -o policies/NAME.json --policies optimal:0.9,0.99``.
    """
    env_id, env = make(name)
    kwargs = TOY_TEXT[name][1]
    actions = ACTIONS[env_id.split("-")[0]]
    P = env.unwrapped.P  # type: ignore[attr-defined]
    start, _ = env.reset(seed=0)
    transitions: dict[str, dict[str, list[list[Any]]]] = {}
    for s in sorted(P):
        transitions[str(int(s))] = {
            actions[a]: [
                [float(p), str(int(s2)), float(r), bool(done)] for p, s2, r, done in P[s][a]
            ]
            for a in sorted(P[s])
        }
    env.close()
    options = ", ".join(f"{k}={v}" for k, v in kwargs.items())
    return {
        "name": name,
        "description": (
            f"gymnasium {env_id}({options}) from env.unwrapped.P, gymnasium "
            f"{gym.__version__}; start = env.reset(seed=0)"
        ),
        "actions": list(actions),
        "start": str(int(start)),
        "transitions": transitions,
    }


def write_toy_text(outdir: str | os.PathLike[str], names: Iterable[str] | None = None) -> list[Path]:
    """Writes ``OUTDIR/NAME.mdp.json`` for each environment named (default: all of
    :data:`TOY_TEXT`) and returns the paths."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in list(names) if names is not None else list(TOY_TEXT):
        path = out / f"{name}.mdp.json"
        path.write_text(json.dumps(export_toy_text(name)))
        paths.append(path)
    return paths


def default_encode(observation: Any) -> Any:
    """What the agent sends for an observation: a discrete one (an integer) as the state
    label ``str(obs)`` (the labels of :func:`export_toy_text`), anything else as a flat
    float array (an observation for a model library)."""
    if isinstance(observation, (int, np.integer)) and not isinstance(observation, bool):
        return str(int(observation))
    a = np.asarray(observation)
    if a.ndim == 0 and a.dtype.kind in "iu":
        return str(int(a))
    return a.astype(np.float64).ravel()


@dataclass(frozen=True)
class Played:
    """One episode played by an :class:`Agent`."""

    total_reward: float
    steps: int
    """Environment steps taken."""
    terminated: bool
    """Whether the environment reached a terminal state."""
    truncated: bool
    """Whether the environment cut the episode short (its time limit)."""
    policies: list[str | None] = field(default_factory=list)
    """The policy the service chose at each step taken."""


class Agent:
    """Plays gymnasium environments with a library choosing every action under a spec that
    shifts by one each step (a server-side episode per environment episode).

    Args:
        client: the service.
        library: the library id (built from the environment's model, or a model library).
        discount: the spec at step 0.
        k: the Post order, or ``"exact"`` (default: the library's).
        actions: action names in the environment's action order (default: the library's
            ``actions``, which for :func:`export_toy_text` libraries are in that order).
        encode: turns an observation into the state or observation sent
            (default :func:`default_encode`).

    Step by step, in a loop of one's own::

        action = agent.reset(obs)            # starts the episode: step 0
        while action is not None:            # None: no policy acts here
            obs, r, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
            action = agent.act(obs)          # step t + 1, the spec shifted
        agent.close()                        # deletes the server's episode
    """

    def __init__(
        self,
        client: Client,
        library: str,
        discount: Spec,
        k: K | None = None,
        *,
        actions: Sequence[str] | None = None,
        encode: Callable[[Any], Any] | None = None,
    ) -> None:
        self.client = client
        self.library = library
        self.discount: dict[str, Any] = dict(discount)
        self.k = k
        self.actions: list[str] = list(actions) if actions is not None else client.library(library).actions
        self._index: Mapping[str, int] = {a: i for i, a in enumerate(self.actions)}
        self.encode = encode or default_encode
        self.episode: Episode | None = None
        """The server-side episode being played, if any."""

    @property
    def decision(self) -> Decision | None:
        """The latest decision, or None before :meth:`reset`."""
        return None if self.episode is None else self.episode.decision

    def _action(self, decision: Decision) -> int | None:
        if decision.action is None:
            return None
        try:
            return self._index[decision.action]
        except KeyError:
            raise ValueError(
                f"the library chose action {decision.action!r}, not one of {self.actions}"
            ) from None

    def reset(self, observation: Any) -> int | None:
        """Starts a new episode at ``observation`` (ending the previous one) and returns the
        environment action for step 0, or None where no policy acts."""
        self.close()
        self.episode = self.client.episode(self.library, self.encode(observation), self.discount, self.k)
        return self._action(self.episode.decision)

    def act(self, observation: Any) -> int | None:
        """The environment action for the next step at ``observation`` (the spec shifted by
        one more step), or None where no policy acts."""
        if self.episode is None:
            raise RuntimeError("call reset() before act()")
        return self._action(self.episode.step(self.encode(observation)))

    def close(self) -> None:
        """Ends the current episode on the server, if one is open."""
        if self.episode is not None:
            self.episode.close()
            self.episode = None

    def play(
        self,
        env: gym.Env[Any, Any],
        *,
        seed: int | None = None,
        max_steps: int | None = None,
    ) -> Played:
        """Plays one episode of ``env`` from ``env.reset(seed=seed)`` until it terminates or
        is truncated, no policy acts, or ``max_steps`` steps were taken; the server's
        episode is deleted however it ends."""
        obs, _ = env.reset(seed=seed)
        total, steps, terminated, truncated = 0.0, 0, False, False
        policies: list[str | None] = []
        try:
            action = self.reset(obs)
            while action is not None and (max_steps is None or steps < max_steps):
                policies.append(self.decision.policy if self.decision else None)
                obs, reward, terminated, truncated, _ = env.step(action)
                total += float(reward)
                steps += 1
                if terminated or truncated or (max_steps is not None and steps >= max_steps):
                    break
                action = self.act(obs)
        finally:
            self.close()
        return Played(total, steps, terminated, truncated, policies)

    def __enter__(self) -> Agent:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
