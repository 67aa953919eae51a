"""fechner: the Python client of the fechner decision service.

Send a state (or an observation) and a discount spec; get back the best policy of a library
and its action. The spec may change on every call::

    import fechner

    with fechner.Client("http://127.0.0.1:8080") as client:
        d = client.decide("fig5", "0,0", fechner.horizon(20))
        print(d.policy, d.action, d.value)

:class:`Client` blocks, :class:`AsyncClient` is its asyncio twin; errors are
:class:`FechnerError` subclasses; :mod:`fechner.gym` (the ``gymnasium`` extra) plays
gymnasium environments and exports their models.
"""

from ._version import __version__
from .client import DEFAULT_URL, AsyncClient, AsyncEpisode, Client, Episode
from .discount import Spec, exponential, horizon, hyperbolic, mixture, piecewise, window
from .errors import (
    BadRequest,
    FechnerError,
    InvalidRequest,
    MethodNotAllowed,
    NotFound,
    PayloadTooLarge,
    ServerError,
    TransportError,
    Unauthorized,
    Unavailable,
    UnsupportedMediaType,
)
from .models import (
    K,
    Batch,
    BatchError,
    Decision,
    LibrarySummary,
    PolicyValue,
    Rollout,
    RolloutStep,
    State,
    Timeline,
    Transition,
    TransitionsAccepted,
    ValueDecision,
    Weights,
)
from .retry import NO_RETRY, RetryPolicy

__all__ = [
    "__version__",
    "DEFAULT_URL",
    "Client",
    "AsyncClient",
    "Episode",
    "AsyncEpisode",
    "RetryPolicy",
    "NO_RETRY",
    "Spec",
    "exponential",
    "hyperbolic",
    "horizon",
    "window",
    "piecewise",
    "mixture",
    "K",
    "State",
    "LibrarySummary",
    "PolicyValue",
    "Decision",
    "Batch",
    "BatchError",
    "Timeline",
    "RolloutStep",
    "Rollout",
    "Weights",
    "ValueDecision",
    "Transition",
    "TransitionsAccepted",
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
]
