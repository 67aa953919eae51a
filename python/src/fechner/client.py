"""The clients: :class:`Client` (blocking) and :class:`AsyncClient` (asyncio), one method per
endpoint, over one pooled httpx connection set each.

A *state* argument is a state label (``"0,0"``) or index (``3``) for table libraries, or an
observation (a 1-d numpy array or sequence of numbers) for model libraries; it is sent as
``"state"`` or ``"observation"`` accordingly.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Generator, Iterable, Mapping, Sequence
from types import TracebackType
from typing import Any, TypeVar

import httpx
import numpy.typing as npt

from . import _calls
from ._calls import MAX_BATCH, Call, finish
from ._version import __version__
from .discount import Spec
from .errors import NotFound, TransportError
from .models import (
    Batch,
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
from .retry import RetryPolicy

__all__ = ["Client", "AsyncClient", "Episode", "AsyncEpisode", "DEFAULT_URL"]

T = TypeVar("T")

DEFAULT_URL = "http://127.0.0.1:8080"
"""Where ``fechner serve`` listens by default."""


def _headers(extra: Mapping[str, str] | None) -> dict[str, str]:
    h = {"user-agent": f"fechner-python/{__version__}", "accept": "application/json"}
    h.update(extra or {})
    return h


def _transport_error(call: Call[Any], e: httpx.HTTPError) -> TransportError:
    err = TransportError(0, type(e).__name__, f"{call.method} {call.path}: {e}")
    err.__cause__ = e
    return err


def _paths(doc: Mapping[str, Any]) -> set[tuple[str, str]]:
    out: set[tuple[str, str]] = set()
    for path, item in (doc.get("paths") or {}).items():
        if isinstance(item, Mapping):
            for method in item:
                if method in ("get", "put", "post", "delete", "patch", "head", "options"):
                    out.add((method.upper(), str(path)))
    return out


class Episode:
    """A server-side episode: the spec is shifted by one at every step (Algorithm 1).

    Made by :meth:`Client.episode`, which starts it. Use it as a context manager so that the
    episode is deleted on the server when the block ends, however it ends::

        with client.episode("fig5", "0,0", fechner.horizon(20)) as ep:
            action = ep.decision.action
            ...
            action = ep.step(next_state).action
    """

    def __init__(self, client: Client, library: str, answer: Mapping[str, Any]) -> None:
        self._client = client
        self.library = library
        """The library the episode decides with."""
        self.id: str = str(answer["episode"])
        """The server's episode id."""
        self.t: int = int(answer["t"])
        """The step the current decision is for (0 at the start)."""
        self.decision: Decision = Decision.from_json(answer["decision"])
        """The decision for step ``t``."""
        self.closed = False
        """Whether the episode has been deleted."""

    def step(self, state: Any) -> Decision:
        """Advances to step t + 1 at ``state`` and returns the decision there."""
        answer = self._client._run(_calls.step_episode(self.id, state))
        self.t = int(answer["t"])
        self.decision = Decision.from_json(answer["decision"])
        return self.decision

    def close(self) -> None:
        """Deletes the episode on the server (once; an episode already gone is not an error)."""
        if self.closed:
            return
        self.closed = True
        try:
            self._client._run(_calls.delete_episode(self.id))
        except NotFound:
            pass

    def __enter__(self) -> Episode:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Episode(id={self.id!r}, library={self.library!r}, t={self.t})"


class Client:
    """The fechner service at ``base_url``, over a pooled, reused HTTP connection set.

    Args:
        base_url: e.g. ``http://127.0.0.1:8080`` (a path prefix is kept).
        timeout: seconds for each request (connect, read, write), or an ``httpx.Timeout``.
        retry: how a 503 with ``Retry-After`` is retried (:class:`RetryPolicy`;
            ``fechner.NO_RETRY`` never retries). Nothing else is retried.
        headers: headers sent with every request.
        learn_token: bearer token for :meth:`transitions` (the server's ``--learn-token``).
        http_client: an ``httpx.Client`` to use instead of a new one (it is not closed).

    Use it as a context manager, or call :meth:`close`, to release its connections.
    """

    def __init__(
        self,
        base_url: str = DEFAULT_URL,
        *,
        timeout: float | httpx.Timeout = 30.0,
        retry: RetryPolicy = RetryPolicy(),
        headers: Mapping[str, str] | None = None,
        learn_token: str | None = None,
        http_client: httpx.Client | None = None,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.retry = retry
        self.learn_token = learn_token
        self._own = http_client is None
        self._http = http_client or httpx.Client(
            base_url=self.base_url, timeout=timeout, headers=_headers(headers)
        )
        self._routes: set[tuple[str, str]] | None = None

    # -- plumbing -----------------------------------------------------------------------

    def _send(self, call: Call[Any]) -> httpx.Response:
        try:
            return self._http.request(
                call.method,
                call.path,
                content=call.content(),
                params=call.params,
                headers=call.request_headers(),
            )
        except httpx.HTTPError as e:
            raise _transport_error(call, e) from e

    def _run(self, call: Call[T]) -> T:
        attempt = 0
        while True:
            response = self._send(call)
            delay = self.retry.delay(attempt, response.status_code, response.headers.get("retry-after"))
            if delay is None:
                return finish(call, response, attempt + 1)
            attempt += 1
            time.sleep(delay)

    def request(
        self,
        method: str,
        path: str,
        *,
        json: Any = None,
        params: Mapping[str, str] | None = None,
        headers: Mapping[str, str] | None = None,
    ) -> Any:
        """Any request to the service, with the same errors and retries as the methods:
        the decoded JSON answer (text for a non-JSON one, None for an empty one)."""
        return self._run(_calls.raw(method, path, json, params, headers))

    def close(self) -> None:
        """Closes the connections (unless the ``httpx.Client`` was passed in)."""
        if self._own:
            self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- service ------------------------------------------------------------------------

    def healthy(self) -> bool:
        """Whether ``GET /healthz`` answers 200 (False when nothing answers)."""
        try:
            return self._http.get("/healthz").status_code == 200
        except httpx.HTTPError:
            return False

    def ready(self) -> bool:
        """Whether ``GET /readyz`` answers 200: the libraries are loaded."""
        try:
            return self._http.get("/readyz").status_code == 200
        except httpx.HTTPError:
            return False

    def wait_ready(self, timeout: float = 10.0, interval: float = 0.05) -> None:
        """Waits until the service is ready; TimeoutError after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while not self.ready():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{self.base_url} is not ready after {timeout} s")
            time.sleep(interval)

    def openapi(self) -> dict[str, Any]:
        """The service's OpenAPI document (``GET /openapi.json``)."""
        return self._run(_calls.openapi())

    def supports(self, method: str, path: str) -> bool:
        """Whether the service's OpenAPI document lists ``method path``, e.g.
        ``supports("POST", "/v1/weights")`` (the document is read once)."""
        if self._routes is None:
            self._routes = _paths(self.openapi())
        return (method.upper(), path) in self._routes

    # -- libraries ----------------------------------------------------------------------

    def libraries(self) -> list[LibrarySummary]:
        """Every library being served, ordered by id."""
        return self._run(_calls.libraries())

    def library(self, library: str) -> LibrarySummary:
        """One library's summary (:class:`~fechner.NotFound` for an unknown id)."""
        return self._run(_calls.library(library))

    def model(self, library: str) -> dict[str, Any]:
        """The MDP document a library was built from (NotFound when it has none)."""
        return self._run(_calls.model(library))

    # -- decisions ----------------------------------------------------------------------

    def decide(
        self,
        library: str,
        state: Any,
        discount: Spec,
        k: K | None = None,
        *,
        policies: Sequence[str] | None = None,
        id: Any = None,
    ) -> Decision:
        """The policy of largest value at ``state`` (or observation) under ``discount``.

        Args:
            library: the library id.
            state: a state label or index, or an observation (1-d array) for model libraries.
            discount: a discount spec (see :mod:`fechner.discount`).
            k: the Post order (1 to the library's ``max_k``) or ``"exact"``; default the
                library's ``default_k``.
            policies: decide among these policies only.
            id: any JSON value, echoed in the decision.
        """
        return self._run(_calls.decide(library, state, discount, k, policies, id))

    def decide_batch(
        self,
        library: str,
        states: Any,
        discount: Spec | Sequence[Spec],
        k: K | None | Sequence[K | None] = None,
        *,
        policies: Sequence[str] | None = None,
        chunk_size: int = MAX_BATCH,
    ) -> Batch[Decision]:
        """Many decisions in one request per ``chunk_size`` items (the service takes up to
        10 000 a request).

        Args:
            states: an ``(N, d)`` array of observations (model libraries), an ``(N,)``
                integer array of state indices, or a sequence of state labels, indices or
                observations.
            discount: one spec for every item, or a sequence of N specs.
            k: one order for every item, or a sequence of N.

        Returns:
            a :class:`Batch`: per item, a :class:`Decision` or a :class:`BatchError` (an
            item that fails does not fail the others); ``.decisions()`` raises the first.
        """
        out: list[Decision | BatchError] = []
        for call in _calls.decide_batch(library, states, discount, k, policies, chunk_size):
            chunk: list[Decision | BatchError] = self._run(call)
            out.extend(chunk)
        return Batch(out)

    def timeline(
        self,
        library: str,
        state: Any,
        policy: str,
        k: K | None = None,
        *,
        points: int | None = None,
    ) -> Timeline:
        """The Post-k timeline g̃_k(τ*) of ``policy`` at ``state``, at ``points`` τ* from 1 to
        H (default 64), or with ``k="exact"`` the exact g(τ) at τ = 1..H."""
        return self._run(_calls.timeline(library, state, policy, k, points))

    def episode(self, library: str, state: Any, discount: Spec, k: K | None = None) -> Episode:
        """Starts a server-side episode at ``state`` with ``discount`` (shifted by one every
        step) and returns it, with the decision for step 0 in ``.decision``. Use it in a
        ``with`` block to delete it on exit."""
        answer = self._run(_calls.start_episode(library, state, discount, k))
        return Episode(self, library, answer)

    def rollout(
        self,
        library: str,
        state: Any,
        discount: Spec,
        k: K | None = None,
        *,
        max_steps: int | None = None,
        seed: int | None = None,
    ) -> Rollout:
        """Algorithm 1 run inside the server on the library's model from ``state``: the
        policy is re-selected at every step with the spec shifted (seeded, reproducible)."""
        return self._run(_calls.rollout(library, state, discount, k, max_steps, seed))

    # -- value heads sent inline --------------------------------------------------------

    def weights(
        self,
        gammas: npt.ArrayLike,
        discount: Spec,
        k: K | None = None,
        *,
        precision: float = 1e-10,
        horizon: int | None = None,
    ) -> Weights:
        """Coefficients ``c`` over a γ grid such that ``heads @ c`` is the Post-k value of
        ``discount`` for value heads ``V_j = Σ_t γ_j^t r_t``.

        Args:
            gammas: the grid, strictly increasing (shape ``(m,)``).
            precision: the heads' relative precision (bounds k and the error).
            horizon: the timeline range H the fit covers (the service's default if None).
        """
        return self._run(_calls.weights(gammas, discount, k, precision, horizon))

    def decide_values(
        self,
        gammas: npt.ArrayLike,
        values: npt.ArrayLike,
        discount: Spec,
        k: K | None = None,
        *,
        names: Sequence[str] | None = None,
        precision: float = 1e-10,
        horizon: int | None = None,
    ) -> ValueDecision:
        """The row of largest value under ``discount`` among the rows of a ``(p, m)`` matrix
        of value heads on the grid ``gammas`` (one row per policy or action)."""
        return self._run(_calls.decide_values(gammas, values, discount, k, precision, names, horizon))

    def decide_values_batch(
        self,
        gammas: npt.ArrayLike,
        values: npt.ArrayLike,
        discount: Spec,
        k: K | None = None,
        *,
        names: Sequence[str] | None = None,
        precision: float = 1e-10,
        horizon: int | None = None,
    ) -> Batch[ValueDecision]:
        """:meth:`decide_values` for an ``(N, p, m)`` array of value matrices at once."""
        return Batch(
            self._run(_calls.decide_values_batch(gammas, values, discount, k, precision, names, horizon))
        )

    # -- online learning ----------------------------------------------------------------

    def transitions(
        self,
        library: str,
        transitions: Iterable[Transition | Mapping[str, Any]],
        *,
        token: str | None = None,
    ) -> TransitionsAccepted:
        """Sends logged transitions to a library that learns online (a server started with
        ``--learn``); ``token`` (default the client's ``learn_token``) is its ``--learn-token``.
        Decisions then carry the library's ``version``."""
        return self._run(_calls.transitions(library, transitions, token or self.learn_token))


# -- asyncio --------------------------------------------------------------------------


class AsyncEpisode:
    """A server-side episode of an :class:`AsyncClient` (see :class:`Episode`)::

    async with client.episode("fig5", "0,0", fechner.horizon(20)) as ep:
        d = await ep.step(next_state)
    """

    def __init__(self, client: AsyncClient, library: str, answer: Mapping[str, Any]) -> None:
        self._client = client
        self.library = library
        """The library the episode decides with."""
        self.id: str = str(answer["episode"])
        """The server's episode id."""
        self.t: int = int(answer["t"])
        """The step the current decision is for (0 at the start)."""
        self.decision: Decision = Decision.from_json(answer["decision"])
        """The decision for step ``t``."""
        self.closed = False
        """Whether the episode has been deleted."""

    async def step(self, state: Any) -> Decision:
        """Advances to step t + 1 at ``state`` and returns the decision there."""
        answer = await self._client._run(_calls.step_episode(self.id, state))
        self.t = int(answer["t"])
        self.decision = Decision.from_json(answer["decision"])
        return self.decision

    async def close(self) -> None:
        """Deletes the episode on the server (once; an episode already gone is not an error)."""
        if self.closed:
            return
        self.closed = True
        try:
            await self._client._run(_calls.delete_episode(self.id))
        except NotFound:
            pass

    def __repr__(self) -> str:
        return f"AsyncEpisode(id={self.id!r}, library={self.library!r}, t={self.t})"


class _EpisodeStart:
    """What :meth:`AsyncClient.episode` returns: await it for the episode, or use it in
    ``async with`` to have the episode deleted on exit."""

    def __init__(self, client: AsyncClient, library: str, call: Call[dict[str, Any]]) -> None:
        self._client = client
        self._library = library
        self._call = call
        self._episode: AsyncEpisode | None = None

    async def _start(self) -> AsyncEpisode:
        answer = await self._client._run(self._call)
        return AsyncEpisode(self._client, self._library, answer)

    def __await__(self) -> Generator[Any, None, AsyncEpisode]:
        return self._start().__await__()

    async def __aenter__(self) -> AsyncEpisode:
        self._episode = await self._start()
        return self._episode

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._episode is not None:
            await self._episode.close()


class AsyncClient:
    """The asyncio twin of :class:`Client`: the same methods and arguments, awaited.

    Use it as an async context manager, or await :meth:`aclose`, to release its connections.
    """

    def __init__(
        self,
        base_url: str = DEFAULT_URL,
        *,
        timeout: float | httpx.Timeout = 30.0,
        retry: RetryPolicy = RetryPolicy(),
        headers: Mapping[str, str] | None = None,
        learn_token: str | None = None,
        http_client: httpx.AsyncClient | None = None,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.retry = retry
        self.learn_token = learn_token
        self._own = http_client is None
        self._http = http_client or httpx.AsyncClient(
            base_url=self.base_url, timeout=timeout, headers=_headers(headers)
        )
        self._routes: set[tuple[str, str]] | None = None

    async def _send(self, call: Call[Any]) -> httpx.Response:
        try:
            return await self._http.request(
                call.method,
                call.path,
                content=call.content(),
                params=call.params,
                headers=call.request_headers(),
            )
        except httpx.HTTPError as e:
            raise _transport_error(call, e) from e

    async def _run(self, call: Call[T]) -> T:
        attempt = 0
        while True:
            response = await self._send(call)
            delay = self.retry.delay(attempt, response.status_code, response.headers.get("retry-after"))
            if delay is None:
                return finish(call, response, attempt + 1)
            attempt += 1
            await asyncio.sleep(delay)

    async def request(
        self,
        method: str,
        path: str,
        *,
        json: Any = None,
        params: Mapping[str, str] | None = None,
        headers: Mapping[str, str] | None = None,
    ) -> Any:
        """Any request to the service (see :meth:`Client.request`)."""
        return await self._run(_calls.raw(method, path, json, params, headers))

    async def aclose(self) -> None:
        """Closes the connections (unless the ``httpx.AsyncClient`` was passed in)."""
        if self._own:
            await self._http.aclose()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.aclose()

    async def healthy(self) -> bool:
        """Whether ``GET /healthz`` answers 200 (False when nothing answers)."""
        try:
            return (await self._http.get("/healthz")).status_code == 200
        except httpx.HTTPError:
            return False

    async def ready(self) -> bool:
        """Whether ``GET /readyz`` answers 200: the libraries are loaded."""
        try:
            return (await self._http.get("/readyz")).status_code == 200
        except httpx.HTTPError:
            return False

    async def wait_ready(self, timeout: float = 10.0, interval: float = 0.05) -> None:
        """Waits until the service is ready; TimeoutError after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while not await self.ready():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{self.base_url} is not ready after {timeout} s")
            await asyncio.sleep(interval)

    async def openapi(self) -> dict[str, Any]:
        """The service's OpenAPI document (``GET /openapi.json``)."""
        return await self._run(_calls.openapi())

    async def supports(self, method: str, path: str) -> bool:
        """Whether the service's OpenAPI document lists ``method path``."""
        if self._routes is None:
            self._routes = _paths(await self.openapi())
        return (method.upper(), path) in self._routes

    async def libraries(self) -> list[LibrarySummary]:
        """Every library being served, ordered by id."""
        return await self._run(_calls.libraries())

    async def library(self, library: str) -> LibrarySummary:
        """One library's summary."""
        return await self._run(_calls.library(library))

    async def model(self, library: str) -> dict[str, Any]:
        """The MDP document a library was built from."""
        return await self._run(_calls.model(library))

    async def decide(
        self,
        library: str,
        state: Any,
        discount: Spec,
        k: K | None = None,
        *,
        policies: Sequence[str] | None = None,
        id: Any = None,
    ) -> Decision:
        """The policy of largest value at ``state`` under ``discount`` (see :meth:`Client.decide`)."""
        return await self._run(_calls.decide(library, state, discount, k, policies, id))

    async def decide_batch(
        self,
        library: str,
        states: Any,
        discount: Spec | Sequence[Spec],
        k: K | None | Sequence[K | None] = None,
        *,
        policies: Sequence[str] | None = None,
        chunk_size: int = MAX_BATCH,
    ) -> Batch[Decision]:
        """Many decisions (see :meth:`Client.decide_batch`)."""
        out: list[Decision | BatchError] = []
        for call in _calls.decide_batch(library, states, discount, k, policies, chunk_size):
            chunk: list[Decision | BatchError] = await self._run(call)
            out.extend(chunk)
        return Batch(out)

    async def timeline(
        self,
        library: str,
        state: Any,
        policy: str,
        k: K | None = None,
        *,
        points: int | None = None,
    ) -> Timeline:
        """A policy's timeline at a state (see :meth:`Client.timeline`)."""
        return await self._run(_calls.timeline(library, state, policy, k, points))

    def episode(self, library: str, state: Any, discount: Spec, k: K | None = None) -> _EpisodeStart:
        """A server-side episode: ``ep = await client.episode(...)``, or
        ``async with client.episode(...) as ep:`` to delete it on exit."""
        return _EpisodeStart(self, library, _calls.start_episode(library, state, discount, k))

    async def rollout(
        self,
        library: str,
        state: Any,
        discount: Spec,
        k: K | None = None,
        *,
        max_steps: int | None = None,
        seed: int | None = None,
    ) -> Rollout:
        """Algorithm 1 run inside the server (see :meth:`Client.rollout`)."""
        return await self._run(_calls.rollout(library, state, discount, k, max_steps, seed))

    async def weights(
        self,
        gammas: npt.ArrayLike,
        discount: Spec,
        k: K | None = None,
        *,
        precision: float = 1e-10,
        horizon: int | None = None,
    ) -> Weights:
        """Coefficients for value heads on a γ grid (see :meth:`Client.weights`)."""
        return await self._run(_calls.weights(gammas, discount, k, precision, horizon))

    async def decide_values(
        self,
        gammas: npt.ArrayLike,
        values: npt.ArrayLike,
        discount: Spec,
        k: K | None = None,
        *,
        names: Sequence[str] | None = None,
        precision: float = 1e-10,
        horizon: int | None = None,
    ) -> ValueDecision:
        """A decision among rows of value heads (see :meth:`Client.decide_values`)."""
        return await self._run(_calls.decide_values(gammas, values, discount, k, precision, names, horizon))

    async def decide_values_batch(
        self,
        gammas: npt.ArrayLike,
        values: npt.ArrayLike,
        discount: Spec,
        k: K | None = None,
        *,
        names: Sequence[str] | None = None,
        precision: float = 1e-10,
        horizon: int | None = None,
    ) -> Batch[ValueDecision]:
        """Many decisions among rows of value heads (see :meth:`Client.decide_values_batch`)."""
        return Batch(
            await self._run(
                _calls.decide_values_batch(gammas, values, discount, k, precision, names, horizon)
            )
        )

    async def transitions(
        self,
        library: str,
        transitions: Iterable[Transition | Mapping[str, Any]],
        *,
        token: str | None = None,
    ) -> TransitionsAccepted:
        """Sends logged transitions to a library that learns online (see :meth:`Client.transitions`)."""
        return await self._run(_calls.transitions(library, transitions, token or self.learn_token))
