"""A deep agent end to end: multi-γ value heads learnt in Python for two fixed policies on an
environment with continuous observations, exported to ONNX, served by fechner as a model
library, and played in the real environment with the horizon as the discount spec.

    python examples/agent/corridor.py train OUTDIR        (numpy, onnx, gymnasium)
    python examples/agent/corridor.py play URL --episodes 200 [--check]

The environment, ``Corridor``, is written to the gymnasium API here. It was chosen because it
is the smallest setting in which the horizon changes the best choice: the agent stands near
x = 0 on a line; a small reward (1) lies 3 units to the left, a larger one (3) 22 units to the
right; every step moves it by 1 ± 0.5 (uniform) in the chosen direction. Within a short
horizon only the near reward can be reached; with a long one the far reward is worth more.
Gymnasium's own environments either have one goal (CartPole, MountainCar) or a horizon that
does not change the answer, so they do not show this. The observation is the position, a
continuous number (``Box(-5, 30, (1,))``).

``train`` fits, for each of the policies "near" (always left) and "far" (always right), the
heads V_γ(x) = E[Σ_t γ^t r_t] for 32 discount factors at once: least squares on radial basis
features of x over the discounted returns of simulated episodes (numpy), then writes the
network (the features and the linear heads as ONNX operators, with the ``onnx`` package), its
manifest (the stated precision is the heads' error measured against held-out Monte Carlo
estimates) and a README of the fit into OUTDIR, a library directory for ``fechner serve``.

``play`` runs seeded episodes of the real environment for several horizons T: the
horizon-aware agent starts a fechner episode with ``{"kind": "horizon", "steps": T}`` and at
every step sends the observation and takes the chosen policy's action (the spec shifts by one
each step, server-side); it prints the first choice and the mean return against each single
policy over the same seeds. With ``--check`` it fails unless the choice follows the horizon
(near for T ≤ 10, far for T ≥ 40) and, over all the horizons, the aware agent's mean return is
above each single policy's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

NEAR_AT, NEAR_REWARD = -3.0, 1.0
FAR_AT, FAR_REWARD = 22.0, 3.0
STEP_NOISE = 0.5
MAX_STEPS = 200
GRID_H = 64  # timeline range of the heads: every reward arrives well within 64 steps
M = 32
CENTRES = np.linspace(-4.0, 23.0, 55)
WIDTH = 0.6
POLICIES = {"near": 0, "far": 1}  # the action each policy always takes
ACTIONS = ["left", "right"]


def gammas() -> np.ndarray:
    """The default grid of a library (reference §6.1): σ log-spaced over [1/(4H), 4]."""
    sigma = np.exp(np.linspace(np.log(4.0), np.log(1.0 / (4 * GRID_H)), M))
    return np.sort(np.exp(-sigma))


def make_env() -> Any:
    import gymnasium as gym
    from gymnasium import spaces

    class Corridor(gym.Env):  # type: ignore[misc]
        """Two rewards on a line: 1 at x ≤ −3, 3 at x ≥ 22; steps of 1 ± 0.5."""

        metadata: dict[str, Any] = {"render_modes": []}

        def __init__(self) -> None:
            self.observation_space = spaces.Box(-5.0, 30.0, shape=(1,), dtype=np.float32)
            self.action_space = spaces.Discrete(2)
            self.x = 0.0

        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
            super().reset(seed=seed)
            self.x = float(self.np_random.uniform(-0.5, 0.5))
            return np.array([self.x], dtype=np.float32), {}

        def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
            move = 1.0 + float(self.np_random.uniform(-STEP_NOISE, STEP_NOISE))
            self.x += move if action == 1 else -move
            reward, done = 0.0, False
            if self.x <= NEAR_AT:
                reward, done = NEAR_REWARD, True
            elif self.x >= FAR_AT:
                reward, done = FAR_REWARD, True
            return np.array([self.x], dtype=np.float32), reward, done, False, {}

    return Corridor()


def arrival_steps(x: np.ndarray, direction: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """For starts x and a fixed direction: the step count to the goal reached and its reward
    (the environment's dynamics, vectorised)."""
    goal = NEAR_AT if direction == 0 else FAR_AT
    dist = np.abs(goal - x)
    moves = 1.0 + rng.uniform(-STEP_NOISE, STEP_NOISE, size=(x.size, 40))
    reached = np.cumsum(moves, axis=1) >= dist[:, None]
    steps = np.argmax(reached, axis=1) + 1
    steps = np.where(dist <= 0, 0, steps)
    reward = NEAR_REWARD if direction == 0 else FAR_REWARD
    return steps, np.full(x.size, reward)


def features(x: np.ndarray) -> np.ndarray:
    return np.exp(-(((x[:, None] - CENTRES[None, :]) / WIDTH) ** 2))


def returns(x: np.ndarray, direction: int, g: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Discounted returns Σ_t γ^t r_t of one episode from each x, for every γ: the reward of
    the transition at step t = steps − 1."""
    steps, reward = arrival_steps(x, direction, rng)
    return reward[:, None] * g[None, :] ** (steps[:, None] - 1)


def train(out: Path, samples: int, seed: int) -> None:
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(seed)
    g = gammas()
    weights = []
    worst = 0.0
    for name, direction in POLICIES.items():
        x = rng.uniform(-2.9, 21.9, samples)
        y = returns(x, direction, g, rng)
        phi = np.hstack([features(x), np.ones((samples, 1))])
        w, *_ = np.linalg.lstsq(phi, y, rcond=None)
        weights.append(w)
        # The heads' error against Monte Carlo means on held-out starts, relative to the
        # reward mass (the reward collected): the precision the manifest states.
        xt = np.linspace(-2.5, 21.5, 40)
        mc = np.stack([returns(np.full(4000, xi), direction, g, rng).mean(axis=0) for xi in xt])
        fit = np.hstack([features(xt), np.ones((xt.size, 1))]) @ w
        reward = NEAR_REWARD if direction == 0 else FAR_REWARD
        worst = max(worst, float(np.max(np.abs(fit - mc)) / reward))
        print(f"{name}: heads fitted on {samples} episodes, largest error {np.max(np.abs(fit - mc)) / reward:.2e} of the reward")
    precision = float(f"{2 * worst:.1e}")
    # values[N, p·m]: row "near" then row "far".
    w_all = np.hstack([w[:-1] for w in weights]).astype(np.float32)  # [centres, 2·M]
    b_all = np.hstack([w[-1] for w in weights]).astype(np.float32)
    inits = [
        numpy_helper.from_array(CENTRES.reshape(1, -1).astype(np.float32), "centres"),
        numpy_helper.from_array(np.array([1.0 / WIDTH], dtype=np.float32), "inv_width"),
        numpy_helper.from_array(w_all, "w"),
        numpy_helper.from_array(b_all, "b"),
        numpy_helper.from_array(np.array([[0.0, 1.0]], dtype=np.float32), "policy_actions"),
        numpy_helper.from_array(np.array([0.0], dtype=np.float32), "zero"),
    ]
    nodes = [
        helper.make_node("Sub", ["obs", "centres"], ["d"]),  # [N, C]
        helper.make_node("Mul", ["d", "inv_width"], ["u"]),
        helper.make_node("Mul", ["u", "u"], ["u2"]),
        helper.make_node("Neg", ["u2"], ["nu2"]),
        helper.make_node("Exp", ["nu2"], ["phi"]),
        helper.make_node("MatMul", ["phi", "w"], ["wx"]),
        helper.make_node("Add", ["wx", "b"], ["values"]),  # [N, 2·M]
        helper.make_node("Mul", ["obs", "zero"], ["z"]),  # [N, 1] zeros
        helper.make_node("Add", ["z", "policy_actions"], ["af"]),  # [N, 2]
        helper.make_node("Cast", ["af"], ["actions"], to=TensorProto.INT64),
    ]
    graph = helper.make_graph(
        nodes,
        "corridor",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", 1])],
        [
            helper.make_tensor_value_info("values", TensorProto.FLOAT, ["N", 2 * M]),
            helper.make_tensor_value_info("actions", TensorProto.INT64, ["N", 2]),
        ],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="examples/agent/corridor.py")
    model.ir_version = 8
    onnx.checker.check_model(model)
    out.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(out / "corridor.onnx"))
    manifest = {
        "format": "fechner.model/v1",
        "name": "corridor",
        "description": "multi-γ heads of the policies near and far on the Corridor environment (examples/agent/corridor.py)",
        "onnx": "corridor.onnx",
        "input": "obs",
        "observation_size": 1,
        "values": "values",
        "heads": "policies",
        "actions": "actions",
        "policies": list(POLICIES),
        "action_names": ACTIONS,
        "gammas": g.tolist(),
        "precision": precision,
        "horizon": GRID_H,
    }
    (out / "corridor.json").write_text(json.dumps(manifest, indent=1) + "\n")
    print(f"wrote {out / 'corridor.onnx'} and {out / 'corridor.json'} (precision {precision})")


def play(url: str, episodes: int, horizons: list[int], check: bool, seed: int) -> None:
    import fechner

    env = make_env()
    rows = []
    failures = []
    with fechner.Client(url) as client:
        summary = client.library("corridor")
        print(f"corridor: max_k {summary.max_k}, default k {summary.default_k}, precision {summary.raw['precision']}")
        for T in horizons:
            totals = {"aware": 0.0, "near": 0.0, "far": 0.0}
            first = {"near": 0, "far": 0}
            for e in range(episodes):
                for who in totals:
                    obs, _ = env.reset(seed=seed + e)
                    total = 0.0
                    ep = client.episode("corridor", obs, fechner.horizon(T)) if who == "aware" else None
                    try:
                        for t in range(min(T, MAX_STEPS)):
                            if ep is not None:
                                d = ep.decision if t == 0 else ep.step(obs)
                                if t == 0:
                                    first[str(d.policy)] += 1
                                action = ACTIONS.index(str(d.action))
                            else:
                                action = POLICIES[who]
                            obs, r, done, _, _ = env.step(action)
                            total += r
                            if done:
                                break
                    finally:
                        if ep is not None:
                            ep.close()
                    totals[who] += total
            mean = {k: v / episodes for k, v in totals.items()}
            choice = max(first, key=first.get)
            rows.append((T, choice, first[choice], mean))
            if check:
                if T <= 10 and choice != "near":
                    failures.append(f"T = {T}: chose {choice}, the far reward is out of reach")
                if T >= 40 and choice != "far":
                    failures.append(f"T = {T}: chose {choice}, the far reward is worth more")
    print()
    print(f"{episodes} seeded episodes per horizon (seeds {seed}..{seed + episodes - 1}), mean return:")
    print()
    print("| horizon T | first choice | horizon-aware | always near | always far |")
    print("|---:|---|---:|---:|---:|")
    for T, choice, n, mean in rows:
        print(f"| {T} | {choice} ({n}/{episodes}) | {mean['aware']:.3f} | {mean['near']:.3f} | {mean['far']:.3f} |")
    overall = {k: np.mean([r[3][k] for r in rows]) for k in ("aware", "near", "far")}
    print(f"| all | | {overall['aware']:.3f} | {overall['near']:.3f} | {overall['far']:.3f} |")
    if check and overall["aware"] <= max(overall["near"], overall["far"]):
        failures.append(f"over all horizons the aware agent's {overall['aware']:.3f} is not above each single policy's")
    if failures:
        print("\n".join(["", "check failed:"] + failures), file=sys.stderr)
        sys.exit(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train")
    t.add_argument("out", type=Path)
    t.add_argument("--samples", type=int, default=200_000)
    t.add_argument("--seed", type=int, default=0)
    p = sub.add_parser("play")
    p.add_argument("url")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--horizons", default="5,10,15,20,25,30,40,60")
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--check", action="store_true")
    a = ap.parse_args()
    if a.cmd == "train":
        train(a.out, a.samples, a.seed)
    else:
        play(a.url, a.episodes, [int(h) for h in a.horizons.split(",")], a.check, a.seed)


if __name__ == "__main__":
    main()
