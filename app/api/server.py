"""Run the service with uvicorn: blocking (``lgrasp6d serve``) or on a background thread (beside the viewer)."""

from __future__ import annotations

import ipaddress
import threading
import time
from pathlib import Path

import uvicorn

from app.api.service import ServiceState, create_app
from model.errors import InputError


def is_loopback(host: str) -> bool:
    """Whether ``host`` is only reachable from this machine (``localhost`` or a loopback address): then no token is needed."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def read_token(path: str | None, host: str) -> str | None:
    """The bearer token from ``path``; required when ``host`` is not a loopback address."""
    if path is None:
        if not is_loopback(host):
            raise InputError(f"binding to {host} exposes the API beyond this machine: pass --token-file FILE (a secret, one line)")
        return None
    try:
        token = Path(path).read_text().strip()
    except OSError as exc:
        raise InputError(f"--token-file {path}: {exc.strerror}") from None
    if len(token) < 16:
        raise InputError(f"--token-file {path}: the token must be at least 16 characters")
    return token


class BackgroundServer:
    """uvicorn on a daemon thread; ``port`` is the bound one (0 picks a free port)."""

    def __init__(self, state: ServiceState, host: str = "127.0.0.1", port: int = 8000) -> None:
        config = uvicorn.Config(create_app(state), host=host, port=port, log_level="warning", access_log=False)
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True, name="lgrasp6d-api")

    def start(self, timeout: float = 10.0) -> "BackgroundServer":
        """Start serving and wait until the socket is bound; an InputError when it is not within ``timeout`` seconds."""
        self.thread.start()
        deadline = time.monotonic() + timeout
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise InputError("the API server did not start (is the port in use?)")
            time.sleep(0.02)
        return self

    @property
    def port(self) -> int:
        """The port actually bound (useful after asking for port 0)."""
        return self.server.servers[0].sockets[0].getsockname()[1]

    def stop(self) -> None:
        """Ask uvicorn to finish and wait up to 5 s for its thread."""
        self.server.should_exit = True
        self.thread.join(5)
