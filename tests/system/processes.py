"""Starting navstudy's processes for system tests, and stopping every one of them."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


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
