"""``navstudy demo`` comes up on each robot wire (``--ros``; issue #18), answers, its runtime
hears the simulated robot, and one SIGINT stops all three processes.

The check per wire is the cheapest one that catches the demo handing a wire to one process but
not the others (or not to the access list): the runtime then hears no sensors. A study's trials
on each wire are ``test_end_to_end``'s job, so a demo's start (about 13 s on two cores) is all
each wire costs here."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from policy_runtime.protocol.ros_keys import WIRE_NAMES, WireName
from testkit.processes import wait_for
from testkit.study_http import ok
from tests.system.demo_run import Demo, gone

pytestmark = pytest.mark.slow


@pytest.fixture(params=WIRE_NAMES)
def ros(request: pytest.FixtureRequest) -> WireName:
    """The demo robot's wire: each in turn."""
    wire: WireName = request.param
    return wire


@pytest.fixture
def demo(tmp_path: Path, ros: WireName) -> Iterator[Demo]:
    running = Demo(tmp_path, "--ros", ros)
    try:
        yield running
    finally:
        running.close()


def test_demo_starts_hears_its_robot_and_stops_cleanly(demo: Demo, ros: WireName) -> None:
    text = demo.text()
    assert f"{demo.base}/" in text and "demo / navstudy-demo" in text
    assert f"robot 'jackal1' simulated on {ros}" in text
    assert httpx.get(f"{demo.base}/api/health", timeout=5).status_code == 200
    token = ok(
        httpx.post(f"{demo.base}/api/auth/token", auth=("demo", "navstudy-demo"), timeout=30), 201
    )["token"]
    headers = {"Authorization": f"Bearer {token}"}
    with httpx.Client(base_url=demo.base, headers=headers, timeout=30) as http:
        assert [s["slug"] for s in ok(http.get("/api/studies"))] == ["frontal-approach"]

        def sensing() -> bool:
            view = ok(http.get("/api/robots/jackal1/status"))
            ages = (view["status"] or {}).get("sensor_age_s", {})
            return view["alive"] and all(ages.get(s) is not None for s in ("odom", "lidar"))

        wait_for(sensing, 60, f"the runtime to hear the simulated robot on {ros}")
    assert len(demo.pids()) == 3

    demo.process.send_signal(signal.SIGINT)
    assert demo.process.wait(timeout=60) == 0
    final = demo.text()
    for name in ("runtime", "simulator", "service"):
        assert f"demo: {name} stopped (exit 0)" in final, final
    assert all(gone(pid) for pid in demo.pids())
