"""Retries of a 503 with Retry-After, against the real server's two sources of it: a request
past ``--max-concurrent-requests`` (``Retry-After: 1``) and a full episode table."""

from __future__ import annotations

import asyncio
import time
from email.utils import formatdate

import pytest

import fechner
from conftest import HeldSlot, Server
from fechner.retry import parse_retry_after

H20 = fechner.horizon(20)
FAST = fechner.RetryPolicy(max_retries=3, backoff=0.05, max_delay=2.0)


def test_policy_delays() -> None:
    p = fechner.RetryPolicy(max_retries=3, backoff=0.5, max_delay=10.0)
    assert p.delay(0, 503, "1") == 1.0
    assert p.delay(1, 503, "1") == 1.0
    assert p.delay(2, 503, "1") == 2.0  # backoff 0.5·2² outgrows Retry-After
    assert p.delay(3, 503, "1") is None  # bounded: three retries
    assert p.delay(0, 503, None) is None  # a 503 without Retry-After is not retried
    assert p.delay(0, 503, "11") is None  # longer than max_delay: raised at once
    for status in (400, 404, 422, 429, 500, 502):
        assert p.delay(0, status, "1") is None
    assert fechner.NO_RETRY.delay(0, 503, "1") is None
    assert fechner.RetryPolicy(backoff=4.0, max_delay=5.0).delay(1, 503, "0") == 5.0


def test_retry_after_forms() -> None:
    assert parse_retry_after("3") == 3.0
    assert parse_retry_after(" 0 ") == 0.0
    assert parse_retry_after("soon") is None
    assert parse_retry_after(None) is None
    now = time.time()
    assert parse_retry_after(formatdate(now + 30, usegmt=True), now=now) == pytest.approx(30, abs=1)
    assert parse_retry_after(formatdate(now - 30, usegmt=True), now=now) == 0.0


@pytest.fixture
def one_slot(start_server) -> Server:  # type: ignore[no-untyped-def]
    """A fig5 server that answers one /v1 request at a time."""
    s: Server = start_server("--max-concurrent-requests", "1")
    return s


def test_overload_is_retried_until_the_slot_is_free(one_slot: Server) -> None:
    held = HeldSlot(one_slot.addr)
    timer = held.release_after(0.6)
    try:
        with one_slot.client(retry=FAST) as c:
            start = time.monotonic()
            libs = c.libraries()
            elapsed = time.monotonic() - start
    finally:
        timer.cancel()
        held.release()
    assert [lib.id for lib in libs] == ["fig5"]
    assert elapsed >= 1.0  # it waited the Retry-After of 1 s, not its 0.05 s backoff
    assert one_slot.requests("/v1/libraries", 503) == 1
    assert one_slot.requests("/v1/libraries", 200) == 1


def test_overload_retries_are_bounded(one_slot: Server) -> None:
    held = HeldSlot(one_slot.addr)
    try:
        with one_slot.client(retry=fechner.RetryPolicy(max_retries=2, backoff=0.05, max_delay=2.0)) as c:
            start = time.monotonic()
            with pytest.raises(fechner.Unavailable) as e:
                c.decide("fig5", "0,0", H20)
            elapsed = time.monotonic() - start
    finally:
        held.release()
    err = e.value
    assert (err.status, err.retry_after, err.attempts) == (503, 1.0, 3)
    assert err.title and "--max-concurrent-requests" in err.detail
    assert 2.0 <= elapsed < 5.0
    assert one_slot.requests("/v1/libraries/{id}/decide", 503) == 3


def test_no_retry_raises_at_once(one_slot: Server) -> None:
    held = HeldSlot(one_slot.addr)
    try:
        with one_slot.client(retry=fechner.NO_RETRY) as c:
            start = time.monotonic()
            with pytest.raises(fechner.Unavailable) as e:
                c.libraries()
            assert time.monotonic() - start < 0.9
    finally:
        held.release()
    assert e.value.attempts == 1 and e.value.retry_after == 1.0


def test_other_errors_are_not_retried(one_slot: Server) -> None:
    with one_slot.client(retry=FAST) as c:
        with pytest.raises(fechner.InvalidRequest):
            c.decide("fig5", "0,0", fechner.exponential(2.0))
        with pytest.raises(fechner.NotFound):
            c.library("nope")
    assert one_slot.requests("/v1/libraries/{id}/decide", 422) == 1
    assert one_slot.requests("/v1/libraries/{id}", 404) == 1


def test_full_episode_table(start_server) -> None:  # type: ignore[no-untyped-def]
    s: Server = start_server("--max-episodes", "1")
    with s.client(retry=FAST) as c:
        with c.episode("fig5", "0,0", H20):
            start = time.monotonic()
            with pytest.raises(fechner.Unavailable) as e:
                c.episode("fig5", "0,0", H20)
            # Its Retry-After (30 s) is longer than max_delay: raised without waiting.
            assert time.monotonic() - start < 0.9
        assert e.value.retry_after is not None and e.value.retry_after > FAST.max_delay
        assert e.value.attempts == 1 and "episode" in e.value.detail
        with c.episode("fig5", "0,0", H20) as again:  # the table has room again
            assert again.t == 0
    assert s.requests("/v1/libraries/{id}/episodes", 503) == 1


def test_async_overload_is_retried(one_slot: Server) -> None:
    async def main() -> fechner.Decision:
        async with fechner.AsyncClient(one_slot.url, retry=FAST) as c:
            return await c.decide("fig5", "0,0", H20)

    held = HeldSlot(one_slot.addr)
    timer = held.release_after(0.6)
    try:
        d = asyncio.run(main())
    finally:
        timer.cancel()
        held.release()
    assert d.policy == "C"
    assert one_slot.requests("/v1/libraries/{id}/decide", 503) == 1
    assert one_slot.requests("/v1/libraries/{id}/decide", 200) == 1
