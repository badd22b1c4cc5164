"""Nothing opens zenoh's defaults: without a config, a runtime, a simulator or a service refuses
to start unless its session is local-only, and then it stays on loopback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from policy_runtime.protocol.local_only import (
    ZenohConfigError,
    check_local,
    is_local_endpoint,
    zenoh_source,
)
from policy_runtime.protocol.zenoh_config import load_config
from service.app import create_app
from service.settings import Settings


@pytest.mark.parametrize(
    ("endpoint", "local"),
    [
        ("tcp/127.0.0.1:7447", True),
        ("tcp/127.3.4.5:7447", True),
        ("tcp/localhost:7447", True),
        ("tcp/[::1]:7447", True),
        ("unixsock-stream//tmp/z.sock", True),
        ("tcp/0.0.0.0:7447", False),
        ("tcp/[::]:7447", False),
        ("tcp/192.0.2.10:7447", False),
        ("udp/224.0.0.224:7446", False),
        ("tcp/127.0.0.1.example.org:7447", False),  # a name that could resolve anywhere
        ("serial//dev/ttyUSB0", False),
    ],
)
def test_local_endpoints(endpoint: str, local: bool) -> None:
    assert is_local_endpoint(endpoint) is local


def test_a_session_without_a_config_must_name_local_endpoints() -> None:
    with pytest.raises(ZenohConfigError, match="no config file and no endpoint"):
        load_config()
    with pytest.raises(ZenohConfigError, match=r"'tcp/0\.0\.0\.0:7447' is not local"):
        load_config(listen=["tcp/0.0.0.0:7447"])
    check_local(["tcp/127.0.0.1:1"])  # no error


def test_the_flags_require_a_config_or_local() -> None:
    with pytest.raises(ZenohConfigError, match="--zenoh-config: required"):
        zenoh_source(None, False, [], [])
    with pytest.raises(ZenohConfigError, match="drop --zenoh-config"):
        zenoh_source("z.json5", True, [], [])
    assert zenoh_source(None, True, [], [], default_listen=["tcp/127.0.0.1:7447"]) == (
        None,
        ["tcp/127.0.0.1:7447"],
        [],
    )


@pytest.mark.parametrize("command", ["runtime", "sim"])
def test_commands_refuse_to_start_without_a_zenoh_config(command: str) -> None:
    base = [sys.executable, "-m", "policy_runtime", command, "--robot", "jackal1"]
    for extra, message in (
        ([], "--zenoh-config: required"),
        (["--local", "--listen", "tcp/0.0.0.0:7447"], "is not local"),
    ):
        run = subprocess.run([*base, *extra], capture_output=True, text=True, timeout=120)
        assert run.returncode == 2, run.stderr
        assert message in run.stderr


def test_the_service_refuses_remote_endpoints_without_a_config(tmp_path) -> None:
    settings = Settings(data_dir=tmp_path, zenoh_connect=["tcp/192.0.2.10:7447"])
    with pytest.raises(ZenohConfigError, match="is not local"):
        create_app(settings)
