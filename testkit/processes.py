"""Starting navstudy's processes for system tests, and stopping every one of them."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import zenoh

from policy_runtime.protocol.ros_keys import DEFAULT_WIRE, WireName
from policy_runtime.protocol.zenoh_access import (
    DICTIONARY_FILE,
    Robot,
    client_config,
    load_or_create_passwords,
    write_demo_configs,
)
from policy_runtime.protocol.zenoh_config import loopback_config
from service.ports import free_port


def wait_for(condition: Callable[[], Any], timeout: float, what: str) -> Any:
    """Poll ``condition`` until it returns something truthy; fail naming ``what``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise TimeoutError(f"waited {timeout} s for {what}")


@dataclass(frozen=True)
class Network:
    """How each process joins zenoh: with its own login, as the demo and a lab do, or (``folder``
    None) local-only without authentication, which benchmarks compare against; and the robot
    wire that the runtime and the simulator speak (the access list grants its keys)."""

    endpoint: str
    robot_id: str = "jackal1"
    folder: Path | None = None
    ros: WireName = DEFAULT_WIRE

    @classmethod
    def with_logins(
        cls, folder: Path, endpoint: str, robot_id: str = "jackal1", ros: WireName = DEFAULT_WIRE
    ) -> Network:
        write_demo_configs(folder, Robot(robot_id, ros=ros), endpoint)
        return cls(endpoint, robot_id, folder, ros)

    def runtime_args(self) -> list[str]:
        wire = ["--ros", self.ros]
        if self.folder is None:
            return ["--local", "--listen", self.endpoint, *wire]
        return ["--zenoh-config", str(self.folder / "runtime.json5"), *wire]

    def sim_args(self) -> list[str]:
        wire = ["--ros", self.ros]
        if self.folder is None:
            return ["--local", "--connect", self.endpoint, *wire]
        return ["--zenoh-config", str(self.folder / "sim.json5"), *wire]

    def service_env(self) -> dict[str, str]:
        if self.folder is None:
            return {"NAVSTUDY_ZENOH_CONNECT": self.endpoint}
        return {"NAVSTUDY_ZENOH_CONFIG": str(self.folder / "service.json5")}

    def password(self, identity: str) -> str:
        assert self.folder is not None and (self.folder / DICTIONARY_FILE).exists()
        return load_or_create_passwords(self.folder, [identity])[identity]

    def config(self, identity: str | None, password: str | None = None) -> zenoh.Config:
        """A client config for a test's own session: as ``identity`` (with its password unless
        one is given), or with no login at all (``identity`` None)."""
        return zenoh.Config.from_json5(self._client_json(identity, password))

    def client_file(self, identity: str | None) -> Path:
        """The same as :meth:`config`, as a file, for a child process (in a folder of its own
        when there are no logins)."""
        folder = self.folder or Path(tempfile.mkdtemp(prefix="nzc-", dir="/tmp"))
        path = folder / f"{identity or 'anonymous'}.client.json5"
        path.write_text(self._client_json(identity, None))
        path.chmod(0o600)
        return path

    def _client_json(self, identity: str | None, password: str | None) -> str:
        if identity is None or self.folder is None:
            return loopback_config(connect=[self.endpoint])
        secret = self.password(identity) if password is None else password
        return json.dumps(client_config(identity, secret, [self.endpoint], wait_for_hub=False))


def spawn_runtime(network: Network, log: Path, *extra: str) -> subprocess.Popen[bytes]:
    """``navstudy runtime`` for ``network``'s robot, the hub of ``network``, once it is ready."""
    command = [sys.executable, "-m", "policy_runtime", "runtime", "--robot", network.robot_id]
    with log.open("wb") as out:
        runtime = subprocess.Popen(
            [*command, *network.runtime_args(), "--log-level", "WARNING", *extra],
            stdout=out,
            stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    try:
        wait_for(lambda: "ready" in log.read_text(), 60, "the runtime subprocess to listen")
    except TimeoutError:
        runtime.kill()
        runtime.wait()
        raise
    return runtime


class Processes:
    """Child processes with their output in files; closing SIGINTs, then kills, every child."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.children: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, name: str, args: list[str], env: dict[str, str] | None = None) -> None:
        log = (self.folder / f"{name}.log").open("wb")
        self.children[name] = subprocess.Popen(
            [sys.executable, "-m", *args],
            stdout=log,
            stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
        )

    def start_service(
        self,
        name: str,
        *,
        database_url: str,
        data_dir: Path,
        network: Network,
        timeout: float = 60,
    ) -> str:
        """``navstudy serve`` on a free port, a client of ``network``; returns its base URL once
        ``/api/health`` answers."""
        port = free_port()
        self.start(
            name,
            ["service.cli", "serve", "--port", str(port)],
            env={
                "NAVSTUDY_DATABASE_URL": database_url,
                "NAVSTUDY_DATA_DIR": str(data_dir),
                **network.service_env(),
            },
        )
        base = f"http://127.0.0.1:{port}"
        wait_for_http(f"{base}/api/health", self, timeout=timeout)
        return base

    def log(self, name: str) -> str:
        return (self.folder / f"{name}.log").read_text(errors="replace")

    def check_running(self) -> None:
        for name, child in self.children.items():
            if child.poll() is not None:
                raise AssertionError(f"{name} exited ({child.returncode}):\n{self.log(name)}")

    def close(self) -> None:
        for child in self.children.values():
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
        for child in self.children.values():
            try:
                child.wait(timeout=20)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()


def wait_for_http(url: str, processes: Processes, timeout: float) -> None:
    def answers() -> bool:
        processes.check_running()
        try:
            return httpx.get(url, timeout=1).status_code == 200
        except httpx.HTTPError:
            return False

    wait_for(answers, timeout, url)
