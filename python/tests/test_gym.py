"""fechner.gym: the toy-text export and the agent, playing real gymnasium environments
against libraries built by the real binary from the exported models."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import fechner
from conftest import Server
from fechner.gym import ACTIONS, TOY_TEXT, Agent, Played, default_encode, export_toy_text, make, write_toy_text


def test_export_frozenlake_is_the_environment_model() -> None:
    doc = export_toy_text("frozenlake")
    assert doc["actions"] == ["left", "down", "right", "up"]
    assert doc["start"] == "0"
    assert sorted(doc["transitions"], key=int) == [str(s) for s in range(16)]
    env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
    P = env.unwrapped.P  # type: ignore[attr-defined]
    for s, row in doc["transitions"].items():
        for a, name in enumerate(doc["actions"]):
            want = [[float(p), str(int(s2)), float(r), bool(d)] for p, s2, r, d in P[int(s)][a]]
            assert row[name] == want
    # Slippery: every action from the start has three outcomes of probability 1/3.
    assert [o[0] for o in doc["transitions"]["0"]["down"]] == pytest.approx([1 / 3] * 3)
    nonslip = export_toy_text("frozenlake-nonslip")
    assert all(len(outs) == 1 for row in nonslip["transitions"].values() for outs in row.values())


def test_every_toy_text_environment_exports(tmp_path: Path) -> None:
    paths = write_toy_text(tmp_path)
    assert sorted(p.name for p in paths) == sorted(f"{n}.mdp.json" for n in TOY_TEXT)
    sizes = {p.name.removesuffix(".mdp.json"): len(json.loads(p.read_text())["transitions"]) for p in paths}
    assert sizes == {"frozenlake": 16, "frozenlake-nonslip": 16, "frozenlake8": 64, "cliffwalking": 48, "taxi": 500}
    env_id, env = make("taxi")
    assert env_id.startswith("Taxi-") and env.action_space.n == len(ACTIONS["Taxi"])  # type: ignore[attr-defined]
    with pytest.raises(KeyError):
        make("pong")


def test_default_encode() -> None:
    assert default_encode(3) == "3"
    assert default_encode(np.int64(3)) == "3"
    assert default_encode(np.array(5)) == "5"
    obs = default_encode(np.array([[0.5, 1.0], [2.0, 3.0]], dtype=np.float32))
    assert isinstance(obs, np.ndarray) and obs.dtype == np.float64
    np.testing.assert_array_equal(obs, [0.5, 1.0, 2.0, 3.0])


def test_agent_reaches_the_goal_on_nonslippery_frozenlake(gym_server: Server) -> None:
    env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=False)
    with gym_server.client() as c:
        agent = Agent(c, "frozenlake-nonslip", fechner.horizon(20), "exact")
        assert agent.actions == ["left", "down", "right", "up"]  # the library's, in env order
        played = agent.play(env, seed=0, max_steps=20)
    assert isinstance(played, Played)
    assert played.total_reward == 1.0 and played.terminated and not played.truncated
    assert played.steps == 6  # the shortest path on the 4x4 map
    assert len(played.policies) == played.steps
    assert set(played.policies) <= {"optimal@0.9", "optimal@0.99"}
    assert gym_server.metric("fechner_live_episodes") == 0  # the episode was deleted


def test_agent_plays_slippery_frozenlake_step_by_step(gym_server: Server) -> None:
    env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
    returns = []
    with gym_server.client() as c, Agent(c, "frozenlake", fechner.horizon(20), "exact") as agent:
        for seed in range(20):
            obs, _ = env.reset(seed=seed)
            action = agent.reset(obs)
            assert agent.episode is not None and agent.episode.t == 0
            total, t = 0.0, 0
            while action is not None and t < 20:
                obs, reward, terminated, truncated, _ = env.step(action)
                total += float(reward)
                t += 1
                if terminated or truncated:
                    break
                action = agent.act(obs)
                assert agent.episode.t == t
                # The server shifted the horizon: the decision is that of a fresh T − t one.
                if agent.decision is not None and t == 1:
                    assert agent.decision == c.decide("frozenlake", str(int(obs)), fechner.horizon(19), "exact")
            returns.append(total)
        assert gym_server.metric("fechner_live_episodes") == 1  # the last one, until close
    assert gym_server.metric("fechner_live_episodes") == 0
    assert set(returns) <= {0.0, 1.0}


def test_agent_refuses_act_before_reset_and_unknown_actions(gym_server: Server) -> None:
    with gym_server.client() as c:
        agent = Agent(c, "frozenlake", fechner.horizon(20), actions=["a", "b", "c", "d"])
        with pytest.raises(RuntimeError):
            agent.act(0)
        with pytest.raises(ValueError, match="not one of"):
            agent.reset(0)
        agent.close()
    assert gym_server.metric("fechner_live_episodes") == 0


def test_agent_uses_a_shifting_spec_of_any_kind(gym_server: Server) -> None:
    env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=False)
    with gym_server.client() as c:
        for spec in (fechner.hyperbolic(0.1, deadline=20), fechner.window(0, 20), fechner.exponential(0.9)):
            played = Agent(c, "frozenlake-nonslip", spec, 10).play(env, seed=0, max_steps=20)
            assert played.total_reward == 1.0, spec
