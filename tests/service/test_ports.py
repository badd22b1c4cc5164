"""free_port: a port a child can listen on, outside the range outgoing connections take."""

from __future__ import annotations

import socket

from service.ports import LISTEN_PORTS, free_port


def test_the_port_is_below_the_ephemeral_range_and_can_be_listened_on() -> None:
    port = free_port()
    assert port in LISTEN_PORTS
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", port))
        listener.listen()
        assert listener.getsockname()[1] == port
