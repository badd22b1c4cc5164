"""The one way to run without a zenoh config: a session that only this machine can reach.

``navstudy runtime`` and ``navstudy sim`` need a zenoh config with their login, or the explicit
``--local`` flag; nothing falls back to zenoh's defaults (peer mode, multicast scouting, listening
on every interface, no authentication), which would let anyone on the network drive the robot.
This module imports nothing heavy, so that ``--help`` stays fast.
"""

from __future__ import annotations

import ipaddress
from collections.abc import Sequence

LOCAL_LISTEN = "tcp/127.0.0.1:7447"
LOCAL_FLAG_HELP = (
    "no zenoh config: a session on this machine only (loopback endpoints, no scouting, no "
    "authentication), for tests and a single-machine trial run"
)


class ZenohConfigError(ValueError):
    """A zenoh configuration navstudy will not open; the message says which rule it breaks."""


def is_local_endpoint(endpoint: str) -> bool:
    """Whether ``endpoint`` can only be reached from this machine (loopback or a unix socket).

    The host must be a loopback address or ``localhost`` itself: any other name could resolve
    to an address that the network reaches.
    """
    protocol, _, address = endpoint.partition("/")
    address = address.split("?", 1)[0].split("#", 1)[0]
    if protocol.startswith("unixsock"):
        return True
    host = address.rpartition(":")[0].removeprefix("[").removesuffix("]")
    if protocol not in ("tcp", "udp", "quic", "tls"):
        return False
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_local(endpoints: Sequence[str]) -> None:
    """Refuse a session without a config that has no endpoint or one that is not local."""
    if not endpoints:
        raise ZenohConfigError(
            "zenoh: no config file and no endpoint; name a config (see 'navstudy zenoh "
            "credentials') or loopback endpoints for a local-only session"
        )
    remote = [ep for ep in endpoints if not is_local_endpoint(ep)]
    if remote:
        raise ZenohConfigError(
            f"zenoh: endpoint {remote[0]!r} is not local; without a config file (and so without "
            "authentication) only loopback and unix-socket endpoints are allowed"
        )


def zenoh_source(
    path: str | None,
    local: bool,
    listen: Sequence[str],
    connect: Sequence[str],
    *,
    default_listen: Sequence[str] = (),
    default_connect: Sequence[str] = (),
) -> tuple[str | None, list[str], list[str]]:
    """The config file and endpoints a command opens, from its ``--zenoh-config``, ``--local``,
    ``--listen`` and ``--connect`` flags; a local session gets the defaults when it names none."""
    if path is not None and local:
        raise ZenohConfigError("--local: a local-only session has no config; drop --zenoh-config")
    if path is not None:
        return path, list(listen), list(connect)
    if not local:
        raise ZenohConfigError(
            "--zenoh-config: required; give the config with this process's login (made by "
            "'navstudy zenoh credentials'), or --local for a session that only this machine "
            "can reach (loopback, no scouting, no authentication)"
        )
    if not (listen or connect):
        listen, connect = default_listen, default_connect
    check_local([*listen, *connect])
    return None, list(listen), list(connect)
