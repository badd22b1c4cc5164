"""Stopping and crashing (issue #14, 7 and 8): one SIGINT stops ``navstudy serve`` and
``navstudy demo`` within 3 s with a live event stream open, without a traceback; a second SIGINT
does not wait; the demo restarts a runtime that died while the service stays up; its banner
names the command that adds an account to the demo's database, and comes again on Enter."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from testkit.api_client import PASSWORD, create_accounts, token_of
from testkit.processes import Processes, free_port, wait_for, wait_for_http
from testkit.study_http import BENCH_PROTOCOL, ok
from tests.system.demo_run import Demo, gone

pytestmark = pytest.mark.slow

STOP_S = 3.0
ROOT = Path(__file__).resolve().parents[2]


class EventStream:
    """A live ``robot-events`` stream read on a thread; ``opened`` once the first event came,
    ``ended`` once the service ended it."""

    def __init__(self, base: str, study_id: int, token: str) -> None:
        self.url = f"{base}/web/studies/{study_id}/robot-events"
        self.headers = {"Authorization": f"Bearer {token}"}
        self.opened, self.ended = threading.Event(), threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()
        assert self.opened.wait(30), "the event stream sent nothing"

    def _read(self) -> None:
        try:
            with httpx.stream("GET", self.url, headers=self.headers, timeout=None) as reply:
                for line in reply.iter_lines():
                    if line.startswith("data:"):
                        self.opened.set()
        except httpx.HTTPError:
            pass  # a stream cut off rather than ended: `ended` is still set, the log tells
        finally:
            self.ended.set()


@pytest.fixture
def service(tmp_path: Path) -> Iterator[tuple[Processes, str, int]]:
    """``navstudy serve`` on SQLite without a robot link, with a study; (processes, URL, study)."""
    url = f"sqlite:///{tmp_path / 'navstudy.db'}"
    create_accounts(url)
    processes = Processes(tmp_path)
    port = free_port()
    processes.start(
        "service",
        ["service.cli", "serve", "--port", str(port)],
        env={"NAVSTUDY_DATABASE_URL": url, "NAVSTUDY_DATA_DIR": str(tmp_path / "data")},
    )
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for_http(f"{base}/api/health", processes, timeout=60)
        headers = {"Authorization": f"Bearer {token_of('exp')}"}
        study = ok(
            httpx.post(f"{base}/api/studies", json={"protocol": BENCH_PROTOCOL}, headers=headers),
            201,
        )
        yield processes, base, study["id"]
    finally:
        processes.close()


def test_one_sigint_stops_serve_at_once_with_an_open_stream(
    service: tuple[Processes, str, int],
) -> None:
    processes, base, study_id = service
    stream = EventStream(base, study_id, token_of("exp"))
    process = processes.children["service"]
    started = time.monotonic()
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=STOP_S) == 0
    assert time.monotonic() - started < STOP_S
    assert stream.ended.wait(1)
    log = processes.log("service")
    assert "Traceback" not in log and "CancelledError" not in log, log
    # polled routes' access-log lines are at debug level; the others stay
    assert '"POST /api/studies HTTP/1.1" 201' in log
    assert "/api/health" not in log and "robot-events" not in log, log


def test_a_second_sigint_does_not_wait_for_a_stalled_request(
    service: tuple[Processes, str, int],
) -> None:
    processes, base, _ = service
    port = int(base.rsplit(":", 1)[1])
    with socket.create_connection(("127.0.0.1", port)) as stalled:
        stalled.sendall(
            b"POST /api/studies HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b"Content-Length: 1000\r\n\r\n{"  # the rest of the body never comes
        )
        # a request on another connection answered after it: the service has read the stalled one
        assert httpx.get(f"{base}/api/health", timeout=10).status_code == 200
        process = processes.children["service"]
        process.send_signal(signal.SIGINT)
        wait_for(
            lambda: "Waiting for connections to close" in processes.log("service"),
            STOP_S,
            "the stop to wait for the stalled request",
        )
        assert process.poll() is None
        started = time.monotonic()
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=STOP_S) == 130
        assert time.monotonic() - started < 1.5
    log = processes.log("service")
    assert "navstudy serve: a second signal: stopped at once" in log
    assert "Traceback" not in log, log


def test_make_demo_takes_a_port() -> None:
    dry = subprocess.run(
        ["make", "-n", "demo", "PORT=8123"], cwd=ROOT, capture_output=True, text=True, timeout=30
    )
    assert dry.returncode == 0, dry.stderr
    assert re.search(r"navstudy demo --port 8123$", dry.stdout, re.MULTILINE), dry.stdout


@pytest.fixture
def demo(tmp_path: Path) -> Iterator[Demo]:
    running = Demo(tmp_path)
    try:
        yield running
    finally:
        running.close()


def test_demo_restarts_its_runtime_adds_accounts_and_stops_at_once(demo: Demo) -> None:
    base, text = demo.base, demo.text
    banner = text()[text().index("navstudy demo is up") :]
    assert f"{base}/" in banner and "demo / navstudy-demo" in banner
    add = f"navstudy user add NAME --role analyst --data-dir {demo.data}"
    assert add in banner, banner
    assert demo.process.stdin is not None
    demo.process.stdin.write(b"\n")
    demo.process.stdin.flush()
    wait_for(lambda: text().count(add) == 2, 10, "the banner again on Enter")

    # the command the banner names reaches the demo's database: the new login works
    as_ana = add.replace("NAME", "ana").split()[1:]
    added = subprocess.run(
        [sys.executable, "-m", "service.cli", *as_ana, "--password-env", "ANA_PASSWORD"],
        cwd=ROOT,
        env={**os.environ, "ANA_PASSWORD": PASSWORD},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert added.returncode == 0, added.stderr
    login = httpx.post(f"{base}/api/auth/token", auth=("ana", PASSWORD), timeout=30)
    assert login.status_code == 201, login.text

    token = ok(
        httpx.post(f"{base}/api/auth/token", auth=("demo", "navstudy-demo"), timeout=30), 201
    )["token"]
    headers = {"Authorization": f"Bearer {token}"}

    def alive() -> bool:
        reply = httpx.get(f"{base}/api/robots/jackal1/status", headers=headers, timeout=10)
        return bool(ok(reply).get("alive"))

    wait_for(alive, 120, "the service to see the runtime")
    pid = int(re.findall(r"demo: runtime started \(pid (\d+)\)", text())[-1])
    os.kill(pid, signal.SIGKILL)
    wait_for(lambda: "demo: the runtime exited (-9); restarting it" in text(), 10, "restart")
    assert httpx.get(f"{base}/api/health", timeout=10).status_code == 200  # the service is up
    wait_for(alive, 120, "the restarted runtime")
    assert len(re.findall(r"demo: runtime started", text())) == 2
    assert len(re.findall(r"demo: service started", text())) == 1
    assert demo.process.poll() is None

    study = ok(httpx.get(f"{base}/api/studies", headers=headers, timeout=10))[0]
    stream = EventStream(base, study["id"], token)
    started = time.monotonic()
    demo.process.send_signal(signal.SIGINT)
    assert demo.process.wait(timeout=STOP_S) == 0, text()
    assert time.monotonic() - started < STOP_S
    assert stream.ended.wait(1)
    final = text()
    for name in ("runtime", "simulator", "service"):
        assert f"demo: {name} stopped (exit 0)" in final, final
    assert "Traceback" not in final and "killing" not in final, final
    assert all(gone(pid) for pid in demo.pids())


def test_a_second_sigint_stops_the_demo_at_once(demo: Demo) -> None:
    with socket.create_connection(("127.0.0.1", demo.port)) as stalled:
        stalled.sendall(
            b"POST /api/studies HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b"Content-Length: 1000\r\n\r\n{"  # the rest of the body never comes
        )
        assert httpx.get(f"{demo.base}/api/health", timeout=10).status_code == 200
        demo.process.send_signal(signal.SIGINT)
        wait_for(
            lambda: "Waiting for connections to close" in demo.text(),
            STOP_S,
            "the service's stop to wait for the stalled request",
        )
        started = time.monotonic()
        demo.process.send_signal(signal.SIGINT)
        assert demo.process.wait(timeout=STOP_S) == 130
        assert time.monotonic() - started < 1.5
    assert "demo: a second signal: killing them now" in demo.text()
    assert all(gone(pid) for pid in demo.pids())
