"""Errors raised by the clients.

The service answers every error as an RFC 9457 problem (``application/problem+json``:
``type``, ``title``, ``status``, ``detail``). Each becomes a :class:`FechnerError` whose
subclass follows the status, so a training loop can catch what it can handle::

    try:
        d = client.decide("fig5", state, fechner.horizon(20))
    except fechner.InvalidRequest as e:      # 422: the detail names the field
        print(e.status, e.title, e.detail)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = [
    "FechnerError",
    "BadRequest",
    "Unauthorized",
    "NotFound",
    "MethodNotAllowed",
    "PayloadTooLarge",
    "UnsupportedMediaType",
    "InvalidRequest",
    "Unavailable",
    "ServerError",
    "TransportError",
    "error_from_problem",
]


class FechnerError(Exception):
    """An error answer of the service, or a request that got no answer.

    Attributes:
        status: the HTTP status (0 for :class:`TransportError`: no answer at all).
        title: the problem's short summary of the kind of error.
        detail: what is wrong with this request and how to fix it.
        type: the problem's type URI (``about:blank`` when the answer had none).
        request_id: the response's ``x-request-id`` (to find the request in the server's logs).
        problem: the whole problem document as decoded (other members included).
    """

    def __init__(
        self,
        status: int,
        title: str,
        detail: str,
        *,
        type: str = "about:blank",
        request_id: str | None = None,
        problem: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(f"{status} {title}: {detail}" if status else f"{title}: {detail}")
        self.status = status
        self.title = title
        self.detail = detail
        self.type = type
        self.request_id = request_id
        self.problem: dict[str, Any] = dict(problem or {})


class BadRequest(FechnerError):
    """400: malformed JSON or an unparseable query string."""


class Unauthorized(FechnerError):
    """401: a missing or wrong bearer token."""


class NotFound(FechnerError):
    """404: an unknown library, episode or path (an episode may have expired)."""


class MethodNotAllowed(FechnerError):
    """405: the path exists but does not take this method."""


class PayloadTooLarge(FechnerError):
    """413: the body is larger than the server's limit (1 MiB, 16 MiB for a batch)."""


class UnsupportedMediaType(FechnerError):
    """415: the body was not sent as ``application/json``."""


class InvalidRequest(FechnerError):
    """422: a well-formed but invalid request (the detail names the field)."""


class Unavailable(FechnerError):
    """503: the service is overloaded, not ready, timed out, or its episode table is full.

    Attributes:
        retry_after: the answer's ``Retry-After`` in seconds, or None without one.
        attempts: how many times the request was sent before giving up.
    """

    def __init__(
        self,
        status: int,
        title: str,
        detail: str,
        *,
        type: str = "about:blank",
        request_id: str | None = None,
        problem: Mapping[str, Any] | None = None,
        retry_after: float | None = None,
        attempts: int = 1,
    ) -> None:
        super().__init__(
            status, title, detail, type=type, request_id=request_id, problem=problem
        )
        self.retry_after = retry_after
        self.attempts = attempts


class ServerError(FechnerError):
    """Any other 5xx (the service itself never answers one; a proxy in front of it may)."""


class TransportError(FechnerError):
    """No HTTP answer: the connection failed or the request timed out on the client's side.

    ``status`` is 0; the underlying httpx exception is ``__cause__``.
    """


_BY_STATUS: dict[int, type[FechnerError]] = {
    400: BadRequest,
    401: Unauthorized,
    404: NotFound,
    405: MethodNotAllowed,
    413: PayloadTooLarge,
    415: UnsupportedMediaType,
    422: InvalidRequest,
    503: Unavailable,
}


def error_class(status: int) -> type[FechnerError]:
    """The :class:`FechnerError` subclass raised for an HTTP status."""
    cls = _BY_STATUS.get(status)
    if cls is not None:
        return cls
    return ServerError if status >= 500 else FechnerError


def error_from_problem(
    status: int,
    problem: Mapping[str, Any] | None,
    *,
    reason: str = "",
    text: str = "",
    request_id: str | None = None,
    retry_after: float | None = None,
    attempts: int = 1,
) -> FechnerError:
    """The error for an answer with this status and problem document.

    Without a problem document (an answer that is not problem+json, e.g. from a proxy)
    the title is the HTTP reason phrase and the detail the body's text.
    """
    p: Mapping[str, Any] = problem or {}
    title = str(p.get("title") or reason or f"HTTP {status}")
    detail = str(p.get("detail") or text or title)
    kind = str(p.get("type") or "about:blank")
    cls = error_class(status)
    if cls is Unavailable:
        return Unavailable(
            status,
            title,
            detail,
            type=kind,
            request_id=request_id,
            problem=p,
            retry_after=retry_after,
            attempts=attempts,
        )
    return cls(status, title, detail, type=kind, request_id=request_id, problem=p)
