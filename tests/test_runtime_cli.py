"""``python -m policy_runtime runtime`` as its own process: start, drive zero, stop cleanly."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from tests.robot_peer import RobotPeer

ROOT = Path(__file__).resolve().parents[1]


def start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "policy_runtime", "runtime", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_ready(process: subprocess.Popen[str], timeout: float = 30.0) -> str:
    """The runtime's "ready" line, read on a thread so that the wait has a deadline."""
    line: list[str] = []
    reader = threading.Thread(target=lambda: line.append(process.stdout.readline()), daemon=True)
    reader.start()
    reader.join(timeout)
    if not line or "ready" not in line[0]:
        process.kill()
        raise AssertionError(f"runtime not ready: {line!r} {process.stderr.read()}")
    return line[0]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_the_runtime_cleanly(
    zenoh_endpoint: str, tmp_path: Path, signum: signal.Signals
) -> None:
    config = tmp_path / "runtime.yaml"
    config.write_text(
        "control_rate_hz: 20\nplanners: {move_base: {kind: classical}, idle: {kind: idle}}\n"
    )
    process = start("--robot", "jackal1", "--listen", zenoh_endpoint, "--config", str(config))
    try:
        assert "move_base, idle" in wait_ready(process)
        with RobotPeer(zenoh_endpoint) as robot:
            robot.wait_until(robot.runtime_alive, 5.0, "runtime liveliness")
            first = robot.wait_command(lambda c: True, timeout=5.0)
            assert all(c.v == 0.0 for c in robot.wait_commands(5, since=first.at))
            assert robot.switch("move_base")["ok"]
            process.send_signal(signum)
            assert process.wait(timeout=15.0) == 0
            assert not robot.runtime_alive(timeout=0.5)
    finally:
        if process.poll() is None:
            process.kill()
        process.communicate()


def test_bad_config_exits_2_naming_the_field(tmp_path: Path) -> None:
    config = tmp_path / "runtime.yaml"
    config.write_text("safety: {max_speed_mps: -1}\n")
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "policy_runtime",
            "runtime",
            "--robot",
            "r1",
            "--config",
            str(config),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "safety.max_speed_mps: Input should be greater than 0" in result.stderr
