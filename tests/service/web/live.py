"""A real service on a loopback port for browser tests: uvicorn in a thread, SQLite in tmp.

The browser must reach the service over HTTP like a lab laptop does, so TestClient is not
enough. The server binds its own socket on port 0 (no race for a "free" port) and is stopped
by ``should_exit``; waits poll a condition with a deadline instead of sleeping.
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import uvicorn

from service.app import create_app
from service.settings import Settings
from testkit.processes import wait_for


@contextmanager
def serve(settings: Settings) -> Iterator[str]:
    """Run the service on 127.0.0.1:<free port>; yields its base URL."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    config = uvicorn.Config(
        create_app(settings), log_level="warning", timeout_graceful_shutdown=2, lifespan="on"
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started or not thread.is_alive(), 20, "the service to start")
        if not server.started:
            raise RuntimeError("the service did not start (see the log above)")
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)
        sock.close()
