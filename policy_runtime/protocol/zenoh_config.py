"""Building zenoh configurations the same way in the service, the runtime, the simulator and tests.

A lab passes a zenoh JSON5 file (client of a router, or peer); tests and the demo need an isolated
peer on loopback with scouting off, so that two test runs on one machine never hear each other.
This module imports zenoh but not torch, so the service may use it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import zenoh


def loopback_config(
    *, listen: Sequence[str] = (), connect: Sequence[str] = (), mode: str = "peer"
) -> str:
    """JSON5 text of an isolated config: only the given endpoints, no multicast or gossip."""
    config: dict[str, object] = {
        "mode": mode,
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    if listen:
        config["listen"] = {"endpoints": list(listen)}
    if connect:
        config["connect"] = {"endpoints": list(connect)}
    return json.dumps(config)


def load_config(
    path: str | Path | None = None,
    *,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
) -> zenoh.Config:
    """A zenoh config from a file (or zenoh's defaults), with extra endpoints added on top.

    Endpoints given here replace the file's ``listen``/``connect`` lists, so a command line flag
    such as ``--connect tcp/127.0.0.1:7447`` wins over the file.
    """
    if path is not None:
        config = zenoh.Config.from_file(str(path))
    elif listen or connect:
        config = zenoh.Config.from_json5(loopback_config())
    else:
        config = zenoh.Config()
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return config
