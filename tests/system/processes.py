"""Starting navstudy's processes for system tests, and stopping every one of them."""

from __future__ import annotations

import os
import random
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

_LISTEN_PORTS = range(20000, 32768)  # below Linux's ephemeral range (32768-60999)


def free_port() -> int:
    """A port nothing listens on, for a child process to listen on.

    Not one the kernel hands out (port 0): until the child binds it, any outgoing connection, a
    zenoh client's say, can take that port as its own source port. Outgoing connections take
    ports from the ephemeral range only, so a port below it stays free for the child.
    """
    for port in random.sample(_LISTEN_PORTS, 50):
        with socket.socket() as probe:
            try:
                probe.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise OSError("no free port found below the ephemeral range")


def wait_for(condition: Callable[[], Any], timeout: float, what: str) -> Any:
    """Poll ``condition`` until it returns something truthy; fail naming ``what``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise TimeoutError(f"waited {timeout} s for {what}")


def spawn_runtime(endpoint: str, log: Path, *extra: str) -> subprocess.Popen[bytes]:
    """``navstudy runtime`` for robot ``jackal1`` listening on ``endpoint``, once it is ready."""
    command = [sys.executable, "-m", "policy_runtime", "runtime", "--robot", "jackal1"]
    with log.open("wb") as out:
        runtime = subprocess.Popen(
            [*command, "--listen", endpoint, "--log-level", "WARNING", *extra],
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
        self, name: str, *, database_url: str, data_dir: Path, connect: str, timeout: float = 60
    ) -> str:
        """``navstudy serve`` on a free port, connected to the zenoh endpoint ``connect``;
        returns its base URL once ``/api/health`` answers."""
        port = free_port()
        self.start(
            name,
            ["service.cli", "serve", "--port", str(port)],
            env={
                "NAVSTUDY_DATABASE_URL": database_url,
                "NAVSTUDY_DATA_DIR": str(data_dir),
                "NAVSTUDY_ZENOH_CONNECT": connect,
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
