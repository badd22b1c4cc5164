"""A free TCP port for a process of ours to listen on (the demo's runtime, the tests' services)."""

from __future__ import annotations

import random
import socket

LISTEN_PORTS = range(20000, 32768)
"""Below Linux's ephemeral range (32768-60999), which outgoing connections take ports from."""


def free_port() -> int:
    """A port nothing listens on, for a child process to listen on.

    Not one the kernel hands out (port 0): until the child binds it, any outgoing connection, a
    zenoh client's say, can take that port as its own source port. Outgoing connections take
    ports from the ephemeral range only, so a port below it stays free for the child.
    """
    for port in random.sample(LISTEN_PORTS, 50):
        with socket.socket() as probe:
            try:
                probe.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise OSError("no free port found below the ephemeral range")
