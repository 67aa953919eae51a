"""Fixtures: the real ``fechner serve`` binary on a free loopback port.

The binary is ``$FECHNER_BIN``, else ``target/debug/fechner`` of the repository these tests
sit in. Every server is started with ``--addr 127.0.0.1:0`` and its address is read from
its log line ``listening on ADDR``.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import fechner

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("FECHNER_BIN", REPO / "target" / "debug" / "fechner"))
LISTENING = re.compile(r"listening on (\d+\.\d+\.\d+\.\d+:\d+)")


class Server:
    """One running ``fechner serve``; ``url`` is where it listens."""

    def __init__(self, *args: str, policies: Path | None = None) -> None:
        if not BIN.is_file() or not os.access(BIN, os.X_OK):
            raise RuntimeError(f"no fechner binary at {BIN} (cargo build, or set FECHNER_BIN)")
        self._tmp = tempfile.TemporaryDirectory(prefix="fechner-test-")
        tmp = Path(self._tmp.name)
        # A directory that does not exist serves the built-in library fig5.
        lib_dir = policies if policies is not None else tmp / "no-such-dir"
        self.log_path = tmp / "serve.log"
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            [str(BIN), "serve", "--addr", "127.0.0.1:0", "--policies", str(lib_dir), *args],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
        self.addr = self._wait_listening()
        self.url = f"http://{self.addr}"
        self._routes: set[tuple[str, str]] | None = None

    def _wait_listening(self, timeout: float = 30.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = LISTENING.search(self.log())
            if m:
                return m.group(1)
            if self.proc.poll() is not None:
                raise RuntimeError(f"fechner serve exited with {self.proc.returncode}:\n{self.log()}")
            time.sleep(0.02)
        self.stop()
        raise RuntimeError(f"fechner serve did not report its address in {timeout} s:\n{self.log()}")

    def log(self) -> str:
        """Everything the server printed so far."""
        return self.log_path.read_text(errors="replace")

    def client(self, **kwargs: Any) -> fechner.Client:
        """A new client of this server."""
        return fechner.Client(self.url, **kwargs)

    def metric(self, name: str, **labels: str) -> float:
        """The value of one Prometheus sample of ``GET /metrics`` (0 when absent)."""
        with self.client() as c:
            text = c.request("GET", "/metrics")
        want = ",".join(f'{k}="{v}"' for k, v in labels.items())
        key = f"{name}{{{want}}}" if labels else name
        for line in text.splitlines():
            if line.startswith(key + " "):
                return float(line.split()[-1])
        return 0.0

    def requests(self, route: str, status: int) -> float:
        """How many requests of ``route`` the server has answered with ``status``."""
        return self.metric("fechner_requests_total", route=route, status=str(status))

    def require(self, method: str, path: str) -> None:
        """Skips the calling test unless the server's OpenAPI document lists the route."""
        if self._routes is None:
            with self.client() as c:
                self._routes = {(m, p) for m, p in _routes(c.openapi())}
        if (method.upper(), path) not in self._routes:
            pytest.skip(f"the server does not list {method.upper()} {path} in GET /openapi.json yet")

    def stop(self) -> None:
        """Stops the server (SIGTERM, then SIGKILL after 10 s)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        self._tmp.cleanup()


def _routes(doc: dict[str, Any]) -> Iterator[tuple[str, str]]:
    for path, item in doc.get("paths", {}).items():
        for method in item:
            if method in ("get", "post", "put", "delete", "patch"):
                yield method.upper(), path


def binary_help(subcommand: str) -> str:
    """``fechner SUBCOMMAND --help``, to find out which flags the binary takes."""
    out = subprocess.run([str(BIN), subcommand, "--help"], capture_output=True, text=True, check=False)
    return out.stdout + out.stderr


@pytest.fixture(scope="session")
def server() -> Iterator[Server]:
    """A server of the built-in library fig5 (150 states, policies A to E, start "0,0")."""
    s = Server()
    yield s
    s.stop()


@pytest.fixture
def client(server: Server) -> Iterator[fechner.Client]:
    """A client of the fig5 server."""
    with server.client() as c:
        yield c


@pytest.fixture
def start_server() -> Iterator[Any]:
    """Starts servers with extra flags (stopped after the test)."""
    started: list[Server] = []

    def start(*args: str, policies: Path | None = None) -> Server:
        s = Server(*args, policies=policies)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


@pytest.fixture(scope="session")
def gym_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A server of FrozenLake 4x4, slippery (``frozenlake``) and not (``frozenlake-nonslip``),
    exported with fechner.gym and built with ``--policies optimal:0.9,0.99``."""
    from fechner.gym import write_toy_text

    root = tmp_path_factory.mktemp("gym")
    policies = root / "policies"
    policies.mkdir()
    for mdp in write_toy_text(root / "mdp", ["frozenlake", "frozenlake-nonslip"]):
        name = mdp.name.removesuffix(".mdp.json")
        subprocess.run(
            [str(BIN), "build", str(mdp), "-o", str(policies / f"{name}.json"), "--policies", "optimal:0.9,0.99"],
            check=True,
            capture_output=True,
        )
    s = Server(policies=policies)
    yield s
    s.stop()


class HeldSlot:
    """A request held in flight: its headers and the first byte of its body are sent and the
    rest never is, so the server counts it against ``--max-concurrent-requests`` until
    :meth:`release` closes the connection."""

    def __init__(self, addr: str, path: str = "/v1/libraries/fig5/decide") -> None:
        host, port = addr.rsplit(":", 1)
        self.sock = socket.create_connection((host, int(port)), timeout=10)
        self.sock.sendall(
            f"POST {path} HTTP/1.1\r\nhost: {addr}\r\ncontent-type: application/json\r\n"
            "content-length: 1000\r\n\r\n{".encode()
        )
        self._released = False
        self._wait_held(addr)

    @staticmethod
    def _wait_held(addr: str, timeout: float = 10.0) -> None:
        """Waits until the server refuses another request for want of a slot (probing a
        route the tests do not count, ``GET /v1/libraries/{id}/model``)."""
        deadline = time.monotonic() + timeout
        with fechner.Client(f"http://{addr}", retry=fechner.NO_RETRY) as probe:
            while True:
                try:
                    probe.model("fig5")
                except fechner.Unavailable:
                    return
                if time.monotonic() > deadline:
                    raise AssertionError("the held request never took the server's slot")
                time.sleep(0.02)

    def release(self) -> None:
        """Drops the held request (the server answers it 400 and frees its slot)."""
        if not self._released:
            self._released = True
            self.sock.close()

    def release_after(self, seconds: float) -> threading.Timer:
        """Releases the slot from another thread after ``seconds``."""
        t = threading.Timer(seconds, self.release)
        t.start()
        return t


def wait_for(predicate: Any, timeout: float = 5.0) -> None:
    """Waits until ``predicate()`` is true; AssertionError after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.02)
