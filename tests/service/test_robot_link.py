"""The service's trial flow against a real runtime over zenoh on loopback.

A runtime (in-process, or a subprocess where it must be killed) hosts the planners; the scripted
robot peer of ``testkit/robot_peer.py`` publishes real CDR odometry and LiDAR and drives an ideal
base from the runtime's ``cmd_vel``; the service talks to the runtime through its robot link.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import zenoh
from fastapi.testclient import TestClient

from policy_runtime.node.config import load_config as load_runtime_config
from policy_runtime.node.node import RuntimeNode
from policy_runtime.protocol.zenoh_config import load_config
from service.app import create_app
from service.settings import Settings
from testkit.api_client import Api, create_accounts
from testkit.processes import Network, spawn_runtime, wait_for
from testkit.robot_peer import RobotPeer, wall_points

PROTOCOL = {
    "slug": "robot-flow",
    "title": "Against a runtime",
    "robot_id": "jackal1",
    "seed": 3,
    "goal_distance_m": 1.5,
    "instrument": "pirk2022-social-navigation",
    "counterbalancing": "none",
    "planners": [
        {"name": "classical", "kind": "classical"},
        {"name": "lidar", "kind": "learned", "modality": "lidar"},
    ],
    "scenarios": [{"name": "one_person", "approaches": ["frontal"]}],
}


@pytest.fixture
def service(zenoh_endpoint: str, tmp_path: Path) -> Iterator[Api]:
    url = f"sqlite:///{tmp_path / 'navstudy.db'}"
    create_accounts(url)
    settings = Settings(
        data_dir=tmp_path, database_url=url, zenoh_connect=[zenoh_endpoint], robot_timeout_s=2.0
    )
    with TestClient(create_app(settings)) as http:
        yield Api.as_user(http, "exp")


def first_trials(api: Api, **changes: object) -> list[dict]:
    protocol = {**PROTOCOL, **changes}
    study = api.check("POST", "/api/studies", 201, json={"protocol": protocol})
    participant = api.check(
        "POST",
        f"/api/studies/{study['id']}/participants",
        201,
        json={"consent_given": True, "consent_form_version": "1"},
    )
    api.check("POST", f"/api/participants/{participant['id']}/sessions", 201)
    return api.check("GET", f"/api/participants/{participant['id']}/schedule")


def alive(api: Api) -> bool:
    return api.check("GET", "/api/robots/jackal1/status")["alive"]


def sensing(api: Api) -> bool:
    """Alive, and its status shows fresh odometry and LiDAR (a trial can place its goal)."""
    view = api.check("GET", "/api/robots/jackal1/status")
    ages = (view["status"] or {}).get("sensor_age_s", {})
    return view["alive"] and all(ages.get(s) is not None for s in ("odom", "lidar"))


def test_arm_start_and_goal_reached_complete_the_trial(zenoh_endpoint: str, service: Api) -> None:
    config = load_runtime_config(None)
    with (
        RuntimeNode("jackal1", config, load_config(listen=[zenoh_endpoint])),
        RobotPeer(zenoh_endpoint) as robot,
    ):
        robot.stream_odom(rate_hz=50, follow_commands=True)
        robot.stream_lidar(rate_hz=10, world=wall_points())
        wait_for(lambda: sensing(service), 10, "the runtime to see the robot")
        classical, learned = first_trials(service)
        refused = service.check("POST", f"/api/trials/{learned['id']}/arm", 409)
        assert "no checkpoint" in refused["detail"]
        assert service.check("GET", f"/api/trials/{learned['id']}")["state"] == "scheduled"
        armed = service.check("POST", f"/api/trials/{classical['id']}/arm")
        assert armed["ack"]["ok"] is True and armed["ack"]["active"] == "classical"
        service.check("POST", f"/api/trials/{classical['id']}/start")
        done = wait_for(
            lambda: (
                (t := service.check("GET", f"/api/trials/{classical['id']}"))["state"]
                == "awaiting_response"
                and t
            ),
            30,
            "the runtime to reach the goal",
        )
        assert done["end_reason"] == "goal_reached"
        assert done["telemetry"]["planner"] == "classical"
        assert done["telemetry"]["path_length_m"] > 1.0
        status = service.check("GET", "/api/robots/jackal1/status")
        assert status["status"]["active"] == "classical"
        estop = service.check("POST", "/api/robots/jackal1/estop", json={"engage": True})
        assert estop["confirmed"] is True
        robot.wait_command(lambda c: c.v == 0.0, timeout=2)
        assert service.check("POST", "/api/robots/jackal1/estop", json={"engage": False})[
            "confirmed"
        ]


@contextmanager
def driving(zenoh_endpoint: str, service: Api) -> Iterator[tuple[RobotPeer, str]]:
    """A trial of the classical planner, 20 m to go, started and under way: the robot peer
    and the trial's API path."""
    with (
        RuntimeNode("jackal1", load_runtime_config(None), load_config(listen=[zenoh_endpoint])),
        RobotPeer(zenoh_endpoint) as robot,
    ):
        robot.stream_odom(rate_hz=50, follow_commands=True)
        robot.stream_lidar(rate_hz=10, world=wall_points())
        wait_for(lambda: sensing(service), 10, "the runtime to see the robot")
        trial = first_trials(service, goal_distance_m=20.0)[0]
        path = f"/api/trials/{trial['id']}"
        service.check("POST", f"{path}/arm")
        service.check("POST", f"{path}/start")
        robot.wait_until(lambda: robot.pose.x > 0.3, 10, "the robot to drive")
        yield robot, path


def test_completing_by_hand_stops_the_robot_and_keeps_its_telemetry(
    zenoh_endpoint: str, service: Api
) -> None:
    with driving(zenoh_endpoint, service) as (robot, path):
        done = service.check("POST", f"{path}/complete")
        assert done["state"] == "awaiting_response"
        assert done["end_reason"] == "completed_by_experimenter"
        completed_at = robot.commands()[-1].at
        robot.wait_command(lambda c: c.v == 0.0, since=completed_at, timeout=2)
        kept = wait_for(
            lambda: service.check("GET", path)["telemetry"],
            5,
            "the runtime's telemetry of the trial",
        )
        assert kept["planner"] == "classical" and kept["path_length_m"] > 0.0


def test_stopping_the_robot_keeps_the_trial_running_until_the_experimenter_ends_it(
    zenoh_endpoint: str, service: Api
) -> None:
    with driving(zenoh_endpoint, service) as (robot, path):
        assert service.check("POST", f"{path}/stop")["state"] == "running"
        ended = robot.wait_event(lambda e: e["event"] == "trial_ended")
        assert ended["reason"] == "stopped"  # the runtime's word: stopped at our request
        kept = wait_for(lambda: service.check("GET", path)["telemetry"], 5, "the telemetry")
        assert kept["path_length_m"] > 0.0
        assert service.check("GET", path)["state"] == "running"  # the experimenter decides
        done = service.check("POST", f"{path}/complete")
        assert (done["state"], done["end_reason"]) == (
            "awaiting_response",
            "completed_by_experimenter",
        )
        assert done["telemetry"] == kept


def test_malformed_control_plane_messages_do_not_stop_the_link(
    zenoh_endpoint: str, service: Api
) -> None:
    with (
        RuntimeNode("jackal1", load_runtime_config(None), load_config(listen=[zenoh_endpoint])),
        RobotPeer(zenoh_endpoint) as robot,
        zenoh.open(load_config(connect=[zenoh_endpoint])) as vandal,
    ):
        robot.stream_odom(rate_hz=50, follow_commands=True)
        robot.stream_lidar(rate_hz=10, world=wall_points())
        wait_for(lambda: sensing(service), 10, "the runtime to see the robot")
        for leaf in ("status", "events", "sim/metrics"):
            for payload in (b"not json", b'{"v": 2}', b'{"v": 1, "event": "nonsense"}', b"\xff"):
                vandal.put(f"navstudy/jackal1/{leaf}", payload)
        trial = first_trials(service)[0]
        service.check("POST", f"/api/trials/{trial['id']}/arm")
        service.check("POST", f"/api/trials/{trial['id']}/start")
        done = wait_for(
            lambda: (t := service.check("GET", f"/api/trials/{trial['id']}"))["end_reason"] and t,
            30,
            "the trial to end after the malformed messages",
        )
        assert done["end_reason"] == "goal_reached" and done["state"] == "awaiting_response"
        status = service.check("GET", "/api/robots/jackal1/status")
        assert status["status"]["active"] == "classical" and status["status_age_s"] < 1.0


def test_absent_runtime_answers_503_naming_the_robot_and_estop_still_answers(
    service: Api,
) -> None:
    trial = first_trials(service)[0]
    absent = service.check("POST", f"/api/trials/{trial['id']}/arm", 503)
    assert absent["robot_id"] == "jackal1" and "jackal1" in absent["detail"]
    assert service.check("GET", f"/api/trials/{trial['id']}")["state"] == "scheduled"
    estop = service.check("POST", "/api/robots/jackal1/estop", json={"engage": True})
    assert estop["confirmed"] is False and "jackal1" in estop["error"]


def test_runtime_killed_mid_trial_aborts_it(
    zenoh_endpoint: str, service: Api, tmp_path: Path
) -> None:
    runtime = spawn_runtime(Network(zenoh_endpoint), tmp_path / "runtime.log")
    try:
        with RobotPeer(zenoh_endpoint) as robot:
            robot.stream_odom(rate_hz=50, follow_commands=False)
            robot.stream_lidar(rate_hz=10, world=wall_points())
            wait_for(lambda: sensing(service), 20, "the runtime subprocess to see the robot")
            trial = first_trials(service)[0]
            service.check("POST", f"/api/trials/{trial['id']}/arm")
            service.check("POST", f"/api/trials/{trial['id']}/start")
            runtime.send_signal(signal.SIGKILL)
            aborted = wait_for(
                lambda: (
                    (t := service.check("GET", f"/api/trials/{trial['id']}"))["state"] == "aborted"
                    and t
                ),
                5,
                "the trial to be aborted",
            )
            assert aborted["end_reason"] == "runtime_lost"
            assert "disappeared mid-trial" in aborted["abort_reason"]
            assert not alive(service)
    finally:
        runtime.kill()
        runtime.wait(timeout=10)
