"""The blocking client against the real server (the built-in library fig5: start "0,0",
rewards 1 to 5 at 4, 10, 16, 27 and 37 steps, one policy per reward, A to E)."""

from __future__ import annotations

import socket

import numpy as np
import pytest

import fechner
from conftest import Server

H20 = fechner.horizon(20)


def test_libraries_are_typed_summaries(client: fechner.Client) -> None:
    libs = client.libraries()
    assert [lib.id for lib in libs] == ["fig5"]
    fig5 = libs[0]
    assert isinstance(fig5, fechner.LibrarySummary)
    assert fig5.policies == ["A", "B", "C", "D", "E"]
    assert fig5.actions == ["up", "down", "left", "right"]
    assert (fig5.states, fig5.gammas, fig5.horizon) == (150, 64, 256)
    assert fig5.timeline_source == "exact" and fig5.has_model
    assert (fig5.default_k, fig5.max_k) == (30, 1000)
    assert client.library("fig5") == fig5
    assert "gridworld" in client.model("fig5")


def test_unknown_library_is_not_found(client: fechner.Client) -> None:
    with pytest.raises(fechner.NotFound) as e:
        client.library("no-such-library")
    assert e.value.status == 404
    assert e.value.title and "no-such-library" in e.value.detail


def test_decide_default_k(client: fechner.Client) -> None:
    d = client.decide("fig5", "0,0", H20)
    assert isinstance(d, fechner.Decision)
    assert (d.state, d.policy, d.action, d.k) == ("0,0", "C", "right", 30)
    assert [v.policy for v in d.values] == ["A", "B", "C", "D", "E"]
    assert d.value == pytest.approx(2.6036292459840924, rel=1e-12)
    assert d.value == max(d.policy_values)
    assert d.value_of("A") == d.values[0].value
    assert d.id is None and d.version == 0  # every decision carries its version; 0 as loaded


@pytest.mark.parametrize(
    ("steps", "policy", "value"), [(5, "A", 1.0), (12, "B", 2.0), (20, "C", 3.0), (30, "D", 4.0), (40, "E", 5.0)]
)
def test_decide_exact_reaches_the_largest_reward_within_the_horizon(
    client: fechner.Client, steps: int, policy: str, value: float
) -> None:
    d = client.decide("fig5", "0,0", fechner.horizon(steps), "exact")
    assert (d.policy, d.k) == (policy, "exact")
    assert d.value == pytest.approx(value, abs=1e-9)


def test_decide_by_index_subset_and_id(client: fechner.Client) -> None:
    assert client.decide("fig5", 0, H20) == client.decide("fig5", "0,0", H20)
    assert client.decide("fig5", np.int64(0), H20).state == "0,0"
    d = client.decide("fig5", "0,0", H20, 10, policies=["A", "B"], id={"run": 7, "step": [1, 2]})
    assert [v.policy for v in d.values] == ["A", "B"]
    assert d.policy == "B" and d.k == 10
    assert d.id == {"run": 7, "step": [1, 2]}


def test_decide_every_spec_kind(client: fechner.Client) -> None:
    specs = [
        fechner.exponential(0.95),
        fechner.hyperbolic(0.2, deadline=30),
        fechner.hyperbolic(0.2, power=2.0),
        fechner.window(10, 50),
        fechner.window(10),
        fechner.piecewise([(0, 1), (10, 1), (20, 0)]),
        fechner.mixture((0.7, fechner.exponential(0.95)), (0.3, fechner.horizon(10))),
    ]
    for spec in specs:
        d = client.decide("fig5", "0,0", spec)
        assert d.policy in {"A", "B", "C", "D", "E"}, spec


def test_decide_refusals_are_typed(client: fechner.Client) -> None:
    with pytest.raises(fechner.InvalidRequest) as e:
        client.decide("fig5", "0,0", fechner.exponential(1.5))
    err = e.value
    assert (err.status, err.title) == (422, "invalid input")
    assert "discount.gamma" in err.detail
    assert err.type.startswith("http") and err.problem["status"] == 422
    assert err.request_id
    with pytest.raises(fechner.InvalidRequest, match="no-such-state"):
        client.decide("fig5", "no-such-state", H20)
    with pytest.raises(fechner.InvalidRequest):
        client.decide("fig5", "0,0", H20, 5000)
    with pytest.raises(fechner.NotFound):
        client.decide("nope", "0,0", H20)


def test_values_cannot_be_nan_or_wrong_types(client: fechner.Client) -> None:
    with pytest.raises(ValueError, match="NaN"):
        client.decide("fig5", "0,0", fechner.exponential(float("nan")))
    with pytest.raises(TypeError):
        client.decide("fig5", "0,0", H20, 2.5)  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        client.decide("fig5", 1.5, H20)
    with pytest.raises(TypeError):
        client.decide("fig5", "0,0", "horizon")  # type: ignore[arg-type]


def test_decide_batch_by_states_matches_lone_decisions(client: fechner.Client) -> None:
    states = ["0,0", "0,1", "1,4", "3,12"]
    batch = client.decide_batch("fig5", states, H20)
    assert batch.ok and len(batch) == 4
    assert batch.decisions() == [client.decide("fig5", s, H20) for s in states]


def test_decide_batch_per_item_specs_k_and_errors(client: fechner.Client) -> None:
    specs = [fechner.horizon(5), fechner.horizon(40), H20]
    batch = client.decide_batch("fig5", ["0,0", "0,0", "nowhere"], specs, ["exact", "exact", None])
    first, second, third = batch
    assert isinstance(first, fechner.Decision) and first.policy == "A"
    assert isinstance(second, fechner.Decision) and second.policy == "E"
    assert isinstance(third, fechner.BatchError)
    assert third.index == 2 and isinstance(third.error, fechner.InvalidRequest)
    assert "nowhere" in third.error.detail
    assert not batch.ok and batch.errors == [third]
    with pytest.raises(fechner.InvalidRequest):
        batch.decisions()
    with pytest.raises(ValueError, match="2 given for 3"):
        client.decide_batch("fig5", ["0,0"] * 3, [H20, H20])


def test_decide_batch_numpy_states_and_chunks(client: fechner.Client) -> None:
    summary = client.library("fig5")
    indices = np.arange(summary.states)
    whole = client.decide_batch("fig5", indices, H20)
    assert len(whole) == summary.states and whole.ok
    labels = np.array([d.state for d in whole.decisions()])
    assert client.decide_batch("fig5", labels, H20).decisions() == whole.decisions()
    chunked = client.decide_batch("fig5", indices, H20, chunk_size=40)
    assert chunked.decisions() == whole.decisions()
    bad = client.decide_batch("fig5", ["0,0", "x", "0,0", "y"], H20, chunk_size=2)
    assert [e.index for e in bad.errors] == [1, 3]
    assert len(client.decide_batch("fig5", [], H20)) == 0
    with pytest.raises(TypeError, match="ambiguous|shape"):
        client.decide_batch("fig5", np.zeros(3), H20)


def test_timeline_post_k_and_exact(client: fechner.Client) -> None:
    t = client.timeline("fig5", "0,0", "A", points=16)
    assert isinstance(t, fechner.Timeline)
    assert (t.state, t.policy, t.k) == ("0,0", "A", 30)
    assert t.tau.shape == t.g.shape == (16,)
    assert t.tau[0] == pytest.approx(1.0) and t.tau[-1] == pytest.approx(256.0)
    assert np.all(np.diff(t.tau) > 0)
    exact = client.timeline("fig5", "0,0", "A", "exact")
    assert exact.k == "exact"
    np.testing.assert_array_equal(exact.tau, np.arange(1, 257))
    assert int(np.argmax(exact.g)) + 1 == 4  # A's reward, 1, is 4 steps away
    assert exact.g.sum() == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(fechner.InvalidRequest, match="points"):
        client.timeline("fig5", "0,0", "A", points=1)
    with pytest.raises(fechner.InvalidRequest):
        client.timeline("fig5", "0,0", "Z")


def test_episode_shifts_the_spec_and_is_deleted_on_exit(server: Server, client: fechner.Client) -> None:
    live = server.metric("fechner_live_episodes")
    with client.episode("fig5", "0,0", H20) as ep:
        assert isinstance(ep, fechner.Episode) and len(ep.id) == 32
        assert ep.t == 0
        assert ep.decision == client.decide("fig5", "0,0", H20)
        assert server.metric("fechner_live_episodes") == live + 1
        d1 = ep.step("0,1")
        assert ep.t == 1 and ep.decision == d1
        assert d1 == client.decide("fig5", "0,1", fechner.horizon(19))
        d2 = ep.step("0,2")
        assert ep.t == 2 and d2 == client.decide("fig5", "0,2", fechner.horizon(18))
    assert ep.closed
    assert server.metric("fechner_live_episodes") == live
    with pytest.raises(fechner.NotFound):
        ep.step("0,3")
    ep.close()  # a second close does nothing


def test_episode_is_deleted_when_the_block_raises(server: Server, client: fechner.Client) -> None:
    live = server.metric("fechner_live_episodes")
    with pytest.raises(KeyError):
        with client.episode("fig5", "0,0", H20, "exact"):
            assert server.metric("fechner_live_episodes") == live + 1
            raise KeyError("the agent failed")
    assert server.metric("fechner_live_episodes") == live


def test_episode_close_tolerates_an_episode_already_gone(client: fechner.Client) -> None:
    ep = client.episode("fig5", "0,0", H20)
    client.request("DELETE", f"/v1/episodes/{ep.id}")
    ep.close()
    assert ep.closed
    with pytest.raises(fechner.InvalidRequest):
        client.episode("fig5", "nowhere", H20)


def test_rollout(client: fechner.Client) -> None:
    r = client.rollout("fig5", "0,0", H20, "exact", seed=7)
    assert isinstance(r, fechner.Rollout)
    assert r.total_reward == 3.0 and r.terminated and r.final_state == "3,13"
    assert [s.t for s in r.steps] == list(range(len(r.steps)))
    assert r.steps[0].state == "0,0" and {s.policy for s in r.steps} == {"C"}
    assert r.rewards.sum() == r.total_reward
    assert client.rollout("fig5", "0,0", H20, "exact", seed=7) == r
    short = client.rollout("fig5", "0,0", H20, max_steps=3)
    assert len(short.steps) == 3 and not short.terminated
    assert client.rollout("fig5", "0,0", H20, max_steps=0).steps == []


def test_service_probes_and_openapi(client: fechner.Client) -> None:
    assert client.healthy() and client.ready()
    client.wait_ready(1.0)
    doc = client.openapi()
    assert doc["openapi"].startswith("3.")
    assert client.supports("POST", "/v1/libraries/{id}/decide")
    assert client.supports("delete", "/v1/episodes/{id}")
    assert not client.supports("GET", "/v1/no-such-route")


def test_raw_requests_get_the_same_errors(client: fechner.Client) -> None:
    assert client.request("GET", "/healthz") == {"status": "ok"}
    assert client.request("GET", "/metrics").startswith("# HELP")
    with pytest.raises(fechner.MethodNotAllowed) as e:
        client.request("PUT", "/v1/libraries")
    assert e.value.status == 405
    with pytest.raises(fechner.BadRequest, match="bogus"):
        client.request("GET", "/v1/libraries/fig5/timeline", params={"state": "0,0", "policy": "A", "bogus": "1"})
    with pytest.raises(fechner.NotFound):
        client.request("GET", "/v1/nothing-here")


def test_body_too_large_is_payload_too_large(client: fechner.Client) -> None:
    with pytest.raises(fechner.PayloadTooLarge) as e:
        client.decide("fig5", "0,0", H20, id="x" * (1 << 20))
    assert e.value.status == 413


def test_request_id_header_reaches_the_error(server: Server) -> None:
    with server.client(headers={"x-request-id": "trace-42"}) as c:
        with pytest.raises(fechner.InvalidRequest) as e:
            c.decide("fig5", "0,0", fechner.horizon(-1))
    assert e.value.request_id == "trace-42"


def test_no_server_is_a_transport_error() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with fechner.Client(f"http://127.0.0.1:{port}", timeout=2.0) as c:
        assert not c.healthy()
        with pytest.raises(fechner.TransportError) as e:
            c.libraries()
    assert e.value.status == 0 and isinstance(e.value, fechner.FechnerError)
    assert e.value.__cause__ is not None


def test_an_own_http_client(server: Server) -> None:
    import httpx

    with httpx.Client(base_url=server.url) as http:
        c = fechner.Client(server.url, http_client=http)
        assert c.decide("fig5", "0,0", H20).policy == "C"
        c.close()  # leaves the caller's httpx client open
        assert http.get("/healthz").status_code == 200
