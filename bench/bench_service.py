"""Service-side latencies of the study control plane on loopback.

As deployed, each part is its own process: the runtime (``python -m policy_runtime runtime``,
default planners) listens on a unix socket, the service (``python -m service.cli serve``, SQLite)
connects to it, and this process is the robot (a scripted peer streaming odometry and LiDAR) and
the experimenter's browser (an HTTP client). Figures, median and p99:

1. planner switch through the HTTP API: ``POST /api/trials/{id}/arm`` (switch query and
   simulator probe in flight together, database writes, audit) - target p99 under 20 ms; the
   trial is disarmed between arms;
2. the same switch as a raw zenoh query from this process, for the service's overhead;
3. a runtime killed mid-trial (a subprocess, SIGKILL) until the trial reads ``aborted`` in the
   API - target under 1 s.

Every process logs in as ``navstudy demo``'s do (the runtime is the hub and enforces the access
list; this process's robot peer is the robot's bridge, its raw queries the service's login);
figures 1 and 2 are measured again local-only without authentication, in the same run, for the
overhead of the logins and the ACL.

Usage: ``python bench/bench_service.py [--arms 200] [--kills 3]``.
"""

from __future__ import annotations

import argparse
import signal
import statistics
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import numpy as np

from testkit.api_client import create_accounts, token_of
from testkit.processes import Network, Processes, spawn_runtime, wait_for
from testkit.robot_peer import RobotPeer, wall_points
from testkit.study_http import BENCH_PROTOCOL

PROTOCOL = BENCH_PROTOCOL


def ms(values: list[float]) -> str:
    data = np.array(values) * 1000
    return (
        f"median {np.median(data):7.2f} ms   p99 {np.percentile(data, 99):7.2f} ms  (n={len(data)})"
    )


def open_trial(http: httpx.Client) -> int:
    protocol = {**PROTOCOL, "slug": f"b{time.time_ns()}"}
    study = http.post("/api/studies", json={"protocol": protocol})
    participant = http.post(
        f"/api/studies/{study.json()['id']}/participants",
        json={"consent_given": True, "consent_form_version": "1"},
    ).json()
    http.post(f"/api/participants/{participant['id']}/sessions")
    return http.get(f"/api/participants/{participant['id']}/schedule").json()[0]["id"]


def sensing(http: httpx.Client) -> bool:
    view = http.get("/api/robots/jackal1/status").json()
    ages = (view["status"] or {}).get("sensor_age_s", {})
    return view["alive"] and ages.get("odom") is not None and ages.get("lidar") is not None


def network_of(folder: Path, name: str, logins: bool) -> Network:
    endpoint = f"unixsock-stream/{folder / f'{name}.sock'}"
    return Network.with_logins(folder / f"zenoh-{name}", endpoint) if logins else Network(endpoint)


@contextmanager
def stack(folder: Path, network: Network, name: str) -> Iterator[tuple[RobotPeer, httpx.Client]]:
    """The service (own process and database) on ``network``, and a robot peer streaming to the
    runtime there."""
    url = f"sqlite:///{folder / f'{name}.db'}"
    create_accounts(url)
    processes = Processes(folder)
    headers = {"Authorization": f"Bearer {token_of('exp')}"}
    try:
        base = processes.start_service(
            f"service-{name}", database_url=url, data_dir=folder, network=network
        )
        with (
            RobotPeer(
                network.endpoint, zenoh_config=network.config("robot-jackal1"), service=False
            ) as robot,
            httpx.Client(base_url=base, headers=headers) as http,
        ):
            robot.stream_odom(rate_hz=50)
            robot.stream_lidar(rate_hz=10, world=wall_points())
            wait_for(lambda: sensing(http), 20, "the runtime to see the robot")
            yield robot, http
    finally:
        processes.close()


def bench_switch(folder: Path, arms: int, logins: bool) -> list[float]:
    name = "switch-logins" if logins else "switch-local"
    network = network_of(folder, name, logins)
    runtime = spawn_runtime(network, folder / f"runtime-{name}.log")
    try:
        with (
            stack(folder, network, name) as (_, http),
            RobotPeer(network.endpoint, zenoh_config=network.config("service")) as service,
        ):
            trial = open_trial(http)
            http_times, raw_times = [], []
            for _ in range(arms):
                started = time.perf_counter()
                reply = http.post(f"/api/trials/{trial}/arm", json={})
                http_times.append(time.perf_counter() - started)
                assert reply.status_code == 200, reply.text
                http.post(f"/api/trials/{trial}/disarm")
                started = time.perf_counter()
                assert service.switch("classical")["ok"]
                raw_times.append(time.perf_counter() - started)
        label = "logins + ACL" if logins else "local, no auth"
        print(f"planner switch, HTTP API (arm), {label:<15} {ms(http_times)}   target p99 < 20 ms")
        print(f"planner switch, raw zenoh query, {label:<14} {ms(raw_times)}")
        ratio = np.median(http_times) / np.median(raw_times)
        print(f"service overhead (median ratio), {label:<14} {ratio:.1f}x")
        return http_times
    finally:
        runtime.kill()
        runtime.wait()


def bench_runtime_lost(folder: Path, kills: int) -> None:
    times = []
    for attempt in range(kills):
        network = network_of(folder, f"kill{attempt}", logins=True)
        runtime = spawn_runtime(network, folder / f"runtime{attempt}.log")
        try:
            with stack(folder, network, f"kill{attempt}") as (_, http):
                trial = open_trial(http)
                http.post(f"/api/trials/{trial}/arm", json={})
                http.post(f"/api/trials/{trial}/start")
                killed = time.perf_counter()
                runtime.send_signal(signal.SIGKILL)
                path = f"/api/trials/{trial}"
                wait_for(
                    lambda http=http, path=path: http.get(path).json()["state"] == "aborted",
                    10,
                    "the abort",
                )
                times.append(time.perf_counter() - killed)
        finally:
            runtime.kill()
            runtime.wait()
    print(
        f"runtime killed -> trial aborted   median {statistics.median(times) * 1000:7.1f} ms   "
        f"max {max(times) * 1000:7.1f} ms  (n={len(times)})   target < 1000 ms"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", type=int, default=200)
    parser.add_argument("--kills", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="navstudy-bench-") as tmp:
        local = bench_switch(Path(tmp), args.arms, logins=False)
        logins = bench_switch(Path(tmp), args.arms, logins=True)
        print(
            "overhead of logins + ACL on the HTTP arm (logins / local): median "
            f"{np.median(logins) / np.median(local):.2f}x, "
            f"p99 {np.percentile(logins, 99) / np.percentile(local, 99):.2f}x"
        )
        if args.kills:
            bench_runtime_lost(Path(tmp), args.kills)


if __name__ == "__main__":
    main()
