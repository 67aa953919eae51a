"""The asyncio client gives what the blocking one gives, against the same real server."""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
import pytest

import fechner
from conftest import Server

H20 = fechner.horizon(20)


def run(coro: Any) -> Any:
    return asyncio.run(coro)


def test_async_endpoints_match_the_blocking_client(server: Server, client: fechner.Client) -> None:
    async def main() -> dict[str, Any]:
        async with fechner.AsyncClient(server.url) as c:
            assert await c.healthy() and await c.ready()
            await c.wait_ready(1.0)
            assert await c.supports("POST", "/v1/libraries/{id}/rollout")
            return {
                "libraries": await c.libraries(),
                "library": await c.library("fig5"),
                "model": await c.model("fig5"),
                "decide": await c.decide("fig5", "0,0", H20, "exact", policies=["A", "C"], id=3),
                "batch": await c.decide_batch("fig5", np.arange(10), H20, chunk_size=4),
                "timeline": await c.timeline("fig5", "0,0", "B", points=8),
                "rollout": await c.rollout("fig5", "0,0", H20, seed=3),
                "raw": await c.request("GET", "/readyz"),
            }

    got = run(main())
    assert got["libraries"] == client.libraries()
    assert got["library"] == client.library("fig5")
    assert got["model"] == client.model("fig5")
    assert got["decide"] == client.decide("fig5", "0,0", H20, "exact", policies=["A", "C"], id=3)
    assert got["batch"].decisions() == client.decide_batch("fig5", np.arange(10), H20).decisions()
    t = client.timeline("fig5", "0,0", "B", points=8)
    np.testing.assert_array_equal(got["timeline"].g, t.g)
    assert got["rollout"] == client.rollout("fig5", "0,0", H20, seed=3)
    assert got["raw"]["status"] == "ready"


def test_async_episode_awaited_or_as_a_context_manager(server: Server) -> None:
    live = server.metric("fechner_live_episodes")

    async def main() -> tuple[fechner.Decision, fechner.Decision]:
        async with fechner.AsyncClient(server.url) as c:
            async with c.episode("fig5", "0,0", H20) as ep:
                assert isinstance(ep, fechner.AsyncEpisode) and ep.t == 0
                assert server.metric("fechner_live_episodes") == live + 1
                first = await ep.step("0,1")
                assert ep.t == 1
            assert ep.closed
            with pytest.raises(fechner.NotFound):
                await ep.step("0,2")
            ep2 = await c.episode("fig5", "0,1", fechner.horizon(19))
            try:
                return first, ep2.decision
            finally:
                await ep2.close()

    stepped, fresh = run(main())
    assert stepped == fresh  # step 1 of a 20-step horizon is a fresh 19-step one
    assert server.metric("fechner_live_episodes") == live


def test_async_errors_are_the_same(server: Server) -> None:
    async def main() -> None:
        async with fechner.AsyncClient(server.url) as c:
            with pytest.raises(fechner.InvalidRequest, match="discount.gamma"):
                await c.decide("fig5", "0,0", fechner.exponential(1.5))
            with pytest.raises(fechner.NotFound):
                await c.library("nope")
            batch = await c.decide_batch("fig5", ["0,0", "nowhere"], H20)
            assert [e.index for e in batch.errors] == [1]

    run(main())


def test_async_requests_run_concurrently_on_one_client(server: Server, client: fechner.Client) -> None:
    states = [f"0,{col}" for col in range(5)]

    async def main() -> list[fechner.Decision]:
        async with fechner.AsyncClient(server.url) as c:
            return list(await asyncio.gather(*(c.decide("fig5", s, H20) for s in states)))

    assert run(main()) == [client.decide("fig5", s, H20) for s in states]
