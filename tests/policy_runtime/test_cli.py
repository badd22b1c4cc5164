"""``python -m policy_runtime runtime`` as its own process: start, drive zero, stop cleanly."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from testkit.processes import wait_for
from testkit.robot_peer import RobotPeer

ROOT = Path(__file__).resolve().parents[2]


def start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "policy_runtime", "runtime", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def start_configured(
    endpoint: str, tmp_path: Path, config: str, *extra: str
) -> subprocess.Popen[str]:
    """The runtime for robot ``jackal1`` listening on ``endpoint`` with ``config`` as YAML."""
    path = tmp_path / "runtime.yaml"
    path.write_text(config)
    return start(
        "--robot", "jackal1", "--local", "--listen", endpoint, "--config", str(path), *extra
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
    process = start_configured(
        zenoh_endpoint,
        tmp_path,
        "control_rate_hz: 20\nplanners: {move_base: {kind: classical}, idle: {kind: idle}}\n",
    )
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


def children_of(pid: int) -> list[int]:
    """The processes ``pid`` started (the encoder process and multiprocessing's tracker)."""
    text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    return [int(child) for child in text.split()]


def gone(pid: int) -> bool:
    """True once ``pid`` has exited (reaped, or a zombie nobody waits for)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_the_encoder_process_ends_with_the_runtime_even_mid_encode(
    zenoh_endpoint: str, tmp_path: Path, signum: signal.Signals
) -> None:
    process = start_configured(
        zenoh_endpoint,
        tmp_path,
        "control_rate_hz: 20\nplanners: {lidar: {kind: learned}, idle: {kind: idle}}\n",
        "--allow-untrained",
        "--device",
        "cpu",
    )
    try:
        wait_ready(process, timeout=60.0)
        children = children_of(process.pid)
        assert children, "the runtime runs its encoders in a child process"
        with RobotPeer(zenoh_endpoint) as robot:
            robot.wait_until(robot.runtime_alive, 5.0, "runtime liveliness")
            assert robot.switch("lidar")["untrained"] is True
            robot.stream_odom(rate_hz=50)
            robot.stream_lidar(rate_hz=20)
            robot.wait_status(lambda s: s["encoded_hz"]["lidar"] > 0.0, timeout=10.0)
            process.send_signal(signum)
            assert process.wait(timeout=15.0) == (0 if signum == signal.SIGTERM else -signum)
        wait_for(lambda: all(gone(child) for child in children), 15.0, "encoder process exit")
    finally:
        if process.poll() is None:
            process.kill()
        process.communicate()


def test_ros_options_pick_the_wire_over_the_config_file(
    zenoh_endpoint: str, tmp_path: Path
) -> None:
    """``--ros`` and ``--ros-domain`` win over the file's ``ros``: the file says ros1, the
    command line rmw_zenoh in domain 6, and a peer on that wire hears the zero Twists."""
    refused = subprocess.run(
        [sys.executable, "-m", "policy_runtime", "runtime", "--robot", "r1", "--ros-domain", "233"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert refused.returncode == 2 and "--ros-domain: 0 to 232, got '233'" in refused.stderr
    process = start_configured(
        zenoh_endpoint, tmp_path, "ros: ros1\n", "--ros", "rmw_zenoh", "--ros-domain", "6"
    )
    try:
        wait_ready(process)
        with RobotPeer(zenoh_endpoint, ros="rmw_zenoh", ros_domain=6) as robot:
            first = robot.wait_command(lambda c: True, timeout=10.0)
            assert (first.v, first.omega) == (0.0, 0.0)
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=15.0) == 0
    finally:
        if process.poll() is None:
            process.kill()
        process.communicate()
