"""Retries of refused requests: a 503 that carries ``Retry-After``, and nothing else.

The service answers 503 with ``Retry-After`` when more requests are in flight than it is
configured for (``Retry-After: 1``) or when its episode table is full. Such a request was
not carried out, so sending it again is safe. Every other error, and a 503 without
``Retry-After``, is raised at once.
"""

from __future__ import annotations

import email.utils
import math
import time
from dataclasses import dataclass

__all__ = ["RetryPolicy", "NO_RETRY", "parse_retry_after"]


def parse_retry_after(value: str | None, now: float | None = None) -> float | None:
    """Seconds to wait from a ``Retry-After`` header (delay-seconds or an HTTP date);
    None when absent or unreadable."""
    if value is None:
        return None
    value = value.strip()
    try:
        seconds = float(value)
    except ValueError:
        try:
            when = email.utils.parsedate_to_datetime(value)
        except (TypeError, ValueError):
            return None
        seconds = when.timestamp() - (time.time() if now is None else now)
    if not math.isfinite(seconds):
        return None
    return max(seconds, 0.0)


@dataclass(frozen=True)
class RetryPolicy:
    """How a refused request (503 with ``Retry-After``) is sent again.

    Retry n (0-based) waits ``min(max_delay, max(Retry-After, backoff · 2ⁿ))`` seconds;
    after ``max_retries`` retries the :class:`~fechner.Unavailable` error is raised. A
    ``Retry-After`` longer than ``max_delay`` is not waited for: the error is raised at
    once (with its ``retry_after``), so a loop never sleeps longer than it allowed.
    The total wait is at most ``max_retries · max_delay``.
    """

    max_retries: int = 3
    """Retries after the first attempt (0: never retry)."""
    backoff: float = 0.5
    """The first retry's least wait, doubled at each further retry."""
    max_delay: float = 10.0
    """The longest single wait, in seconds."""

    def delay(self, attempt: int, status: int, retry_after: str | None) -> float | None:
        """The wait before retry number ``attempt`` (0-based) of an answer with this
        status and ``Retry-After`` header, or None when it is not to be retried."""
        if status != 503 or attempt >= self.max_retries:
            return None
        seconds = parse_retry_after(retry_after)
        if seconds is None or seconds > self.max_delay:
            return None
        return min(self.max_delay, max(seconds, self.backoff * 2.0**attempt))


NO_RETRY = RetryPolicy(max_retries=0)
"""A policy that never retries."""
