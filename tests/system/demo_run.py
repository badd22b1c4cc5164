"""``navstudy demo`` started as a user starts it, for the system tests that drive it."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from testkit.processes import free_port, wait_for


class Demo:
    """``navstudy demo`` with ``args`` (``--ros ros1``, say), its output in a file, up once
    its banner is; :meth:`close` kills it if a test failed before it was stopped."""

    def __init__(self, folder: Path, *args: str) -> None:
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.data = folder / "data"
        self.log = folder / "demo.log"
        command = ["service.cli", "demo", "--port", str(self.port), "--data-dir", str(self.data)]
        with self.log.open("wb") as out:
            self.process = subprocess.Popen(
                [sys.executable, "-m", *command, *args],
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.PIPE,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )
        wait_for(lambda: "navstudy demo is up" in self.text(), 180, "the demo banner")

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def pids(self) -> list[int]:
        """The pid of every child it started (a restarted runtime's too)."""
        return [int(pid) for pid in re.findall(r"demo: \w+ started \(pid (\d+)\)", self.text())]

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


def gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (a zombie has: only its parent's wait is left)."""
    status = Path(f"/proc/{pid}/status")
    return not status.exists() or "zombie" in status.read_text().lower()
