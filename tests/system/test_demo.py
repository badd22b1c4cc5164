"""``navstudy demo`` comes up, answers, and stops all three processes on SIGINT."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from testkit.processes import free_port, wait_for

pytestmark = pytest.mark.slow


def test_demo_starts_answers_and_stops_cleanly(tmp_path: Path) -> None:
    port = free_port()
    log = tmp_path / "demo.log"
    with log.open("wb") as out:
        demo = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "service.cli",
                "demo",
                "--port",
                str(port),
                "--data-dir",
                str(tmp_path / "data"),
            ],
            stdout=out,
            stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    try:
        wait_for(lambda: "navstudy demo is up" in log.read_text(), 120, "the demo banner")
        text = log.read_text()
        assert f"http://127.0.0.1:{port}/" in text and "demo / navstudy-demo" in text
        assert httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=5).status_code == 200
        token = httpx.post(
            f"http://127.0.0.1:{port}/api/auth/token", auth=("demo", "navstudy-demo"), timeout=10
        ).json()["token"]
        studies = httpx.get(
            f"http://127.0.0.1:{port}/api/studies",
            headers={"Authorization": f"Bearer {token}"},
            timeout=10,
        ).json()
        assert [s["slug"] for s in studies] == ["frontal-approach"]
        pids = {
            name: int(pid) for name, pid in re.findall(r"demo: (\w+) started \(pid (\d+)\)", text)
        }
        assert set(pids) == {"runtime", "simulator", "service"}
        demo.send_signal(signal.SIGINT)
        assert demo.wait(timeout=60) == 0
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait()
    final = log.read_text()
    for name, pid in pids.items():
        assert f"demo: {name} stopped (exit 0)" in final, final
        assert (
            not Path(f"/proc/{pid}").exists()
            or "zombie" in Path(f"/proc/{pid}/status").read_text().lower()
        )
