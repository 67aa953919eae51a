"""A small client for the fechner decision service (HTTP/JSON,
docs/reference.md section 7).

    from fechner_client import Fechner
    svc = Fechner("http://127.0.0.1:8080")
    d = svc.decide("fig5", "0,0", {"kind": "horizon", "steps": 20})
    print(d["policy"], d["action"])

Every method returns the decoded JSON of the response; an error response
(application/problem+json) raises FechnerError with its status and detail.
"""

from __future__ import annotations

from typing import Any, Iterable, Optional

import requests

__all__ = ["Fechner", "FechnerError"]


class FechnerError(RuntimeError):
    """An error answer of the service: HTTP status, title and detail."""

    def __init__(self, status: int, title: str, detail: str):
        super().__init__(f"{status} {title}: {detail}")
        self.status = status
        self.title = title
        self.detail = detail


def _body(state=None, discount=None, k=None, **extra) -> dict:
    body: dict[str, Any] = {}
    if state is not None:
        body["state"] = state
    if discount is not None:
        body["discount"] = discount
    if k is not None:
        body["k"] = k
    for key, value in extra.items():
        if value is not None:
            body[key] = value
    return body


class Fechner:
    """The service at `base_url` (e.g. http://127.0.0.1:8080)."""

    def __init__(self, base_url: str = "http://127.0.0.1:8080", timeout: float = 30.0):
        self.base_url = base_url.rstrip("/")
        self.timeout = timeout
        self.http = requests.Session()

    # -- plumbing ---------------------------------------------------------

    def _call(self, method: str, path: str, body: Optional[dict] = None, params=None):
        r = self.http.request(
            method,
            self.base_url + path,
            json=body,
            params=params,
            timeout=self.timeout,
        )
        if r.status_code >= 400:
            try:
                p = r.json()
                raise FechnerError(r.status_code, p.get("title", ""), p.get("detail", ""))
            except ValueError:
                raise FechnerError(r.status_code, r.reason, r.text) from None
        if r.status_code == 204 or not r.content:
            return None
        return r.json()

    # -- service ------------------------------------------------------------

    def healthy(self) -> bool:
        """Whether GET /healthz answers 200."""
        try:
            return self.http.get(self.base_url + "/healthz", timeout=self.timeout).ok
        except requests.RequestException:
            return False

    def ready(self) -> bool:
        """Whether GET /readyz answers 200 (libraries loaded)."""
        try:
            return self.http.get(self.base_url + "/readyz", timeout=self.timeout).ok
        except requests.RequestException:
            return False

    def libraries(self) -> list:
        """Summaries of every library served."""
        return self._call("GET", "/v1/libraries")["libraries"]

    def library(self, lib: str) -> dict:
        """The summary of one library."""
        return self._call("GET", f"/v1/libraries/{lib}")

    # -- decisions ----------------------------------------------------------

    def decide(self, lib: str, state, discount: dict, k=None, policies=None, id=None) -> dict:
        """The decision at `state` (a label or an index) under `discount`."""
        return self._call(
            "POST",
            f"/v1/libraries/{lib}/decide",
            _body(state, discount, k, policies=policies, id=id),
        )

    def decide_batch(self, lib: str, requests_: Iterable[dict]) -> list:
        """Many decide requests at once (up to 10 000); one result each, in
        order: a decision, or {"error": problem} for an item that failed."""
        return self._call(
            "POST",
            f"/v1/libraries/{lib}/decide/batch",
            {"requests": list(requests_)},
        )["results"]

    def timeline(self, lib: str, state, policy: str, k=None, points: Optional[int] = None) -> dict:
        """The Post-k timeline of `policy` at `state` ({"tau": [...], "g": [...]})."""
        params = {"state": state, "policy": policy}
        if k is not None:
            params["k"] = k
        if points is not None:
            params["points"] = points
        return self._call("GET", f"/v1/libraries/{lib}/timeline", params=params)

    # -- episodes (Algorithm 1, one step per call) --------------------------

    def start_episode(self, lib: str, state, discount: dict, k=None) -> dict:
        """Starts an episode: {"episode": id, "t": 0, "decision": ...}."""
        return self._call("POST", f"/v1/libraries/{lib}/episodes", _body(state, discount, k))

    def step_episode(self, episode: str, state) -> dict:
        """The next step's decision, with the spec shifted to step t."""
        return self._call("POST", f"/v1/episodes/{episode}/step", {"state": state})

    def delete_episode(self, episode: str) -> None:
        """Ends an episode."""
        self._call("DELETE", f"/v1/episodes/{episode}")

    # -- rollouts -----------------------------------------------------------

    def rollout(self, lib: str, state, discount: dict, k=None, max_steps=None, seed=None) -> dict:
        """Algorithm 1 run inside the server on the library's model."""
        return self._call(
            "POST",
            f"/v1/libraries/{lib}/rollout",
            _body(state, discount, k, max_steps=max_steps, seed=seed),
        )


if __name__ == "__main__":
    import argparse
    import json

    ap = argparse.ArgumentParser(description="Ask a fechner service for one decision.")
    ap.add_argument("--url", default="http://127.0.0.1:8080")
    ap.add_argument("--library", default="fig5")
    ap.add_argument("--state", default="0,0")
    ap.add_argument("--discount", default='{"kind": "horizon", "steps": 20}')
    ap.add_argument("--k", default=None)
    a = ap.parse_args()
    k = a.k if a.k in (None, "exact") else int(a.k)
    print(json.dumps(Fechner(a.url).decide(a.library, a.state, json.loads(a.discount), k), indent=2))
