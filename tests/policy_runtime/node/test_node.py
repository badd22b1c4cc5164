"""The runtime node on real zenoh sessions (unix socket loopback) against a scripted robot peer.

The runtime runs in-process on its own threads and listens; the robot peer connects, publishes
real sensor streams and records every Twist on cmd_vel. The tests marked :data:`EVERY_WIRE` run
on each robot wire (zenoh-bridge-ros2dds, rmw_zenoh, zenoh-bridge-ros1: sensors in, cmd_vel out
at the control rate, the e-stop, a trial to the goal, malformed samples, namespaces); the others
on the default wire, since nothing they check depends on it. Nothing here sleeps to wait: every
wait is for a condition, with a deadline.
"""

from __future__ import annotations

import os
import re
import signal
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import zenoh

from policy_runtime.node.config import parse_config
from policy_runtime.node.node import RuntimeNode
from policy_runtime.node.planners.base import Observation, Plan
from policy_runtime.protocol import SERVICE_TOKEN
from policy_runtime.protocol.zenoh_config import loopback_config
from policy_runtime.wires import DEFAULT_WIRE, WIRE_NAMES, WireName
from testkit.robot_peer import RobotPeer, person_points, wall_points

FAST = {"control_rate_hz": 20, "safety": {"event_interval_s": 0.0}}
RELAYED = 0.42  # the external planner's distinctive speed
EVERY_WIRE = pytest.mark.parametrize("ros", WIRE_NAMES, indirect=True)
"""Run a test once per robot wire (the runtime's config and the peer both speak it)."""


@pytest.fixture
def ros(request: pytest.FixtureRequest) -> WireName:
    """The robot wire of the test: :data:`EVERY_WIRE`'s parameter, else the default."""
    return getattr(request, "param", DEFAULT_WIRE)


@pytest.fixture
def start_runtime(zenoh_endpoint: str, ros: WireName) -> Iterator[Callable[..., RuntimeNode]]:
    nodes: list[RuntimeNode] = []

    def start(config: dict | None = None, **kwargs: object) -> RuntimeNode:
        zenoh_config = zenoh.Config.from_json5(loopback_config(listen=[zenoh_endpoint]))
        runtime_config = parse_config({"ros": ros, **(config or FAST)})
        node = RuntimeNode("jackal1", runtime_config, zenoh_config, **kwargs)
        nodes.append(node)
        return node

    yield start
    for node in nodes:
        node.close()


@pytest.fixture
def robot(
    start_runtime: Callable[..., RuntimeNode], zenoh_endpoint: str, ros: WireName
) -> Iterator[RobotPeer]:
    """A peer connected to a runtime started with the FAST config (tests needing another config
    start their own runtime and peer)."""
    start_runtime()
    with RobotPeer(zenoh_endpoint, ros=ros) as peer:
        peer.wait_until(peer.runtime_alive, 5.0, "runtime liveliness")
        yield peer


def sensors_up(robot: RobotPeer, **lidar: object) -> None:
    robot.stream_odom(rate_hz=50)
    robot.stream_lidar(rate_hz=20, **lidar)
    robot.wait_status(lambda s: s["sensor_age_s"]["lidar"] is not None, timeout=5.0)


def relaying(robot: RobotPeer, v: float = RELAYED, omega: float = 0.0) -> None:
    """Make the external planner active and wait until its relayed command comes through."""
    robot.stream_move_base(v, omega, rate_hz=50)
    assert robot.switch("external")["ok"]
    robot.wait_command(lambda c: c.v == pytest.approx(v), timeout=5.0)


@EVERY_WIRE
def test_idle_runtime_streams_zero_twists_at_the_control_rate(robot: RobotPeer) -> None:
    first = robot.wait_command(lambda c: True)
    robot.wait_commands(21, since=first.at)
    commands = robot.commands_since(first.at)[:21]
    rate = 20 / (commands[-1].at - commands[0].at)
    assert 16.0 < rate < 24.0
    assert {(c.v, c.omega) for c in commands} == {(0.0, 0.0)}


def test_switch_acks_and_refusals_keep_the_previous_planner(robot: RobotPeer) -> None:
    ack = robot.switch("classical")
    assert ack["ok"] and ack["active"] == "classical" and ack["untrained"] is False
    assert ack["checkpoint_sha256"] is None and ack["switched_at"] > 0
    switched = robot.wait_event(lambda e: e["event"] == "planner_switched")
    assert (switched["previous"], switched["active"]) == ("idle", "classical")
    refusals = {
        "unknown": robot.switch("teleport"),
        "no checkpoint": robot.switch("multimodal"),
        "not json": robot.request("planner", b"{planner: classical"),
        "version": robot.request("planner", {"v": 2, "planner": "idle"}),
        "missing field": robot.request("planner", {}),
        "extra field": robot.request("planner", {"planner": "idle", "force": True}),
        "empty": robot.request("planner", b""),
    }
    assert all(reply["ok"] is False for reply in refusals.values())
    assert "unknown planner 'teleport'" in refusals["unknown"]["error"]
    assert (
        "'multimodal' unavailable: no checkpoint configured" in refusals["no checkpoint"]["error"]
    )
    assert "not JSON" in refusals["not json"]["error"]
    assert refusals["version"]["error"] == "v: must be 1 (an integer), got 2"
    assert refusals["missing field"]["error"].startswith("planner:")
    assert refusals["extra field"]["error"].startswith("force:")
    assert "payload: missing" in refusals["empty"]["error"]
    status = robot.wait_status(lambda s: True, since=time.monotonic())
    assert status["active"] == "classical"


def test_no_command_from_the_old_planner_after_the_ack(robot: RobotPeer) -> None:
    sensors_up(robot)
    for _ in range(3):
        relaying(robot)
        assert robot.switch("idle")["ok"]
        acked_at = time.monotonic()
        later = robot.wait_commands(5, since=acked_at)
        assert all(c.v == 0.0 for c in later), later


def test_switching_is_refused_while_a_trial_runs(robot: RobotPeer) -> None:
    sensors_up(robot)
    assert robot.switch("classical")["ok"]
    assert robot.start_trial("t-busy", goal_distance_m=5.0)["ok"]
    reply = robot.switch("idle")
    assert reply["ok"] is False and "trial running (t-busy)" in reply["error"]
    assert robot.start_trial("t-two")["error"] == "trial: trial t-busy is already running"
    assert robot.stop_trial("t-other")["ok"] is False
    stopped = robot.stop_trial("t-busy")
    assert stopped == {"v": 1, "ok": True, "trial_id": "t-busy", "state": "stopped", "goal": None}
    ended = robot.wait_event(lambda e: e["event"] == "trial_ended")
    assert ended["reason"] == "stopped" and ended["telemetry"]["planner"] == "classical"
    assert robot.switch("idle")["ok"]


@EVERY_WIRE
def test_estop_acts_at_once_and_latches_until_released(robot: RobotPeer) -> None:
    sensors_up(robot)
    relaying(robot)
    reply = robot.estop(True)
    assert reply["ok"] and reply["engaged"] is True
    engaged_at = robot.commands()[-1].at
    zero = robot.wait_command(lambda c: c.v == 0.0, since=engaged_at - 0.05)
    event = robot.wait_event(lambda e: e["event"] == "safety_stop" and e["rule"] == "estop")
    assert event["detail"] == "e-stop engaged by request"
    robot.wait_commands(10, since=zero.at)
    assert all(c.v == 0.0 for c in robot.commands_since(zero.at))  # move_base still talks
    status = robot.wait_status(lambda s: s["estop"], since=zero.at)
    assert status["state"] == "estopped"
    assert "e-stop engaged" in robot.start_trial("t-blocked")["error"]
    assert robot.estop(True)["engaged"] is True  # engaging again is harmless
    released = robot.estop(False)
    assert released["ok"] and released["engaged"] is False
    robot.wait_command(lambda c: c.v == pytest.approx(RELAYED), since=zero.at)


def test_watchdog_stops_on_stale_lidar_and_on_stale_odometry(robot: RobotPeer) -> None:
    robot.stream_move_base(RELAYED, 0.0, rate_hz=50)
    odom = robot.stream_odom(rate_hz=50)
    lidar = robot.stream_lidar(rate_hz=20)
    assert robot.switch("external")["ok"]
    robot.wait_command(lambda c: c.v == pytest.approx(RELAYED))
    for stream, name in ((lidar, "lidar"), (odom, "odometry")):
        stream.stop()
        last_moving = robot.commands()[-1].at
        zero = robot.wait_command(lambda c: c.v == 0.0, since=last_moving)
        event = robot.wait_event(lambda e: e.get("rule") == "watchdog", since=last_moving - 0.1)
        age = re.search(rf"{name} age ([0-9.]+) s", event["detail"])
        assert age is not None and float(age.group(1)) >= 0.3, event["detail"]  # 2 decimals
        robot.wait_commands(5, since=zero.at)
        assert all(c.v == 0.0 for c in robot.commands_since(zero.at))
        if name == "lidar":
            lidar = robot.stream_lidar(rate_hz=20)
            robot.wait_command(lambda c: c.v == pytest.approx(RELAYED), since=zero.at)


def test_obstacle_in_the_path_stops_forward_motion_but_rotation_continues(
    robot: RobotPeer,
) -> None:
    ys = np.arange(-1.0, 1.0, 0.05)
    wall = np.stack((np.full_like(ys, 0.6), ys, np.full_like(ys, 0.5)), axis=1)
    sensors_up(robot, points=wall)
    robot.stream_move_base(0.5, 0.8, rate_hz=50)
    assert robot.switch("external")["ok"]
    turning = robot.wait_command(lambda c: c.omega == pytest.approx(0.8))
    robot.wait_commands(5, since=turning.at)
    assert all(
        c.v == 0.0 and c.omega == pytest.approx(0.8) for c in robot.commands_since(turning.at)
    )
    event = robot.wait_event(lambda e: e.get("rule") == "obstacle")
    assert "in the path" in event["detail"]
    status = robot.wait_status(lambda s: s["safety_stops"] >= 1)
    assert status["nearest_obstacle_m"] == pytest.approx(0.6, abs=0.06)


def test_speed_and_acceleration_limits(robot: RobotPeer) -> None:
    sensors_up(robot)
    robot.stream_move_base(3.0, -4.0, rate_hz=50)
    assert robot.switch("external")["ok"]
    top = robot.wait_command(lambda c: c.v == pytest.approx(1.0) and c.omega == pytest.approx(-1.5))
    ramp = [c for c in robot.commands() if c.at <= top.at and (c.v or c.omega)]
    steps_v = np.diff([0.0] + [c.v for c in ramp])
    steps_w = np.diff([0.0] + [c.omega for c in ramp])
    assert steps_v.max() <= 1.0 / 20 + 1e-9 and np.abs(steps_w).max() <= 3.0 / 20 + 1e-9
    assert len(ramp) >= 20  # 1 m/s at 1 m/s^2 takes a second at 20 Hz
    later = robot.wait_commands(6, since=top.at)
    assert max(c.v for c in later) <= 1.0 and min(c.omega for c in later) >= -1.5


@EVERY_WIRE
def test_goal_reached_ends_the_trial_with_telemetry(
    start_runtime: Callable[..., RuntimeNode], zenoh_endpoint: str, ros: WireName
) -> None:
    start_runtime(
        {**FAST, "planners": {"move_base": {"kind": "classical"}, "idle": {"kind": "idle"}}}
    )
    with RobotPeer(zenoh_endpoint, ros=ros) as robot:
        robot.set_pose(yaw=0.3)
        robot.stream_odom(rate_hz=50, follow_commands=True)
        sensors_up(robot, world=np.concatenate((wall_points(), person_points(4.0, 2.5))))
        assert robot.switch("move_base")["ok"]
        reply = robot.start_trial("t-goal", goal_distance_m=1.5, timeout_s=20.0)
        goal = reply["goal"]
        assert goal["x"] == pytest.approx(1.5 * np.cos(0.3), abs=0.02)
        assert goal["y"] == pytest.approx(1.5 * np.sin(0.3), abs=0.02)
        started = robot.wait_event(lambda e: e["event"] == "trial_started")
        assert started["goal"] == goal and started["planner"] == "move_base"
        ended = robot.wait_event(lambda e: e["event"] == "trial_ended", timeout=20.0)
        assert ended["reason"] == "goal_reached"
        telemetry = ended["telemetry"]
        assert 1.1 < telemetry["path_length_m"] < 2.5
        assert 0.0 < telemetry["duration_s"] < 20.0 and telemetry["planner"] == "move_base"
        assert telemetry["safety_stops"] == 0 and telemetry["nearest_obstacle_m"] > 1.0
        assert np.hypot(robot.pose.x - goal["x"], robot.pose.y - goal["y"]) < 0.45
        plans = robot.plans()
        assert plans and all(path.shape == (5, 2) for _, path in plans)
        robot.wait_commands(5, since=ended["_at"])
        assert all(c.v == 0.0 and c.omega == 0.0 for c in robot.commands_since(ended["_at"])[1:])


def test_trial_timeout_ends_the_trial(robot: RobotPeer) -> None:
    sensors_up(robot)
    assert robot.switch("classical")["ok"]
    assert robot.start_trial("t-slow", goal_distance_m=10.0, timeout_s=0.3)["ok"]
    ended = robot.wait_event(lambda e: e["event"] == "trial_ended")
    assert ended["reason"] == "timeout" and ended["trial_id"] == "t-slow"


class RaisingPlanner:
    """A planner with a bug: it raises once it is asked to drive."""

    kind = "classical"
    needs_goal = True
    checkpoint_sha256 = None
    untrained = False

    def activate(self) -> None:
        """Nothing to reset."""

    def plan(self, observation: Observation) -> Plan:
        raise ZeroDivisionError("planner bug")


def test_a_planner_that_raises_is_faulted_and_the_robot_gets_zero(
    start_runtime: Callable[..., RuntimeNode], zenoh_endpoint: str
) -> None:
    start_runtime(extra_planners={"buggy": RaisingPlanner()})
    with RobotPeer(zenoh_endpoint) as robot:
        sensors_up(robot)
        assert robot.switch("buggy")["ok"]
        assert robot.start_trial("t-bug")["ok"]
        ended = robot.wait_event(lambda e: e["event"] == "trial_ended")
        assert ended["reason"] == "fault" and "planner bug" in ended["detail"]
        fault = robot.wait_event(lambda e: e.get("rule") == "fault")
        assert "buggy faulted: ZeroDivisionError" in fault["detail"]
        status = robot.wait_status(lambda s: s["state"] == "faulted")
        info = next(p for p in status["planners"] if p["name"] == "buggy")
        assert info["available"] is False and info["reason"].startswith("faulted:")
        assert all(c.v == 0.0 for c in robot.commands_since(ended["_at"]))
        assert "faulted" in robot.start_trial("t-again")["error"]
        assert "faulted" in robot.switch("buggy")["error"]
        assert robot.switch("idle")["ok"]


@EVERY_WIRE
def test_malformed_payloads_on_every_topic_are_dropped_and_counted(robot: RobotPeer) -> None:
    codec = robot.codec
    # the field name "z" after its length: renamed "q", on every wire's string encoding
    no_z = codec.encode_pointcloud2(np.zeros((4, 3)), 0.0).replace(b"\x00z", b"\x00q", 1)
    bad = {
        "lidar": [b"", b"\x00\x01\x00\x00garbage", no_z],
        "image": [b"\xff" * 7, codec.encode_twist(1.0, 0.0)],
        "odom": [b"{}", codec.encode_odometry(0.0, float("nan"), 0.0, 0.0, 0.0, 0.0)],
        "external_cmd": [b"\x00\x01\x00\x00", codec.encode_twist(float("inf"), 0.0)],
    }
    for role, payloads in bad.items():
        for count, payload in enumerate(payloads, start=1):
            robot.publish_raw(role, payload)  # one at a time: a sensor keeps only its newest
            robot.wait_status(lambda s, r=role, n=count: s["malformed"][r] >= n)
    expected = {role: len(payloads) for role, payloads in bad.items()}
    expected |= {"planner": 0, "trial": 0, "estop": 0}  # the control plane's own refusals
    status = robot.wait_status(lambda s: s["malformed"] == expected, timeout=5.0)
    assert status["state"] == "idle" and status["sensor_age_s"]["lidar"] is None
    sensors_up(robot)  # and good samples still get through
    relaying(robot)


def test_status_reports_state_sensors_and_rates(robot: RobotPeer) -> None:
    sensors_up(robot, points=person_points(2.0, 0.0))
    robot.stream_image(rate_hz=10)
    status = robot.wait_status(
        lambda s: s["sensor_age_s"]["image"] is not None and s["cmd_rate_hz"] >= 18.0, timeout=5.0
    )
    assert status["robot_id"] == "jackal1" and status["state"] == "idle"
    assert status["active"] == "idle" and status["estop"] is False
    assert status["trial_id"] is None and status["safety_stops"] == 0
    assert set(status["sensor_age_s"]) == {"lidar", "image", "odom", "external_cmd"}
    assert status["sensor_age_s"]["lidar"] < 0.3 and status["sensor_age_s"]["external_cmd"] is None
    assert status["nearest_obstacle_m"] == pytest.approx(1.75, abs=0.05)
    names = {p["name"]: p for p in status["planners"]}
    assert set(names) == {"multimodal", "lidar", "rgb", "classical", "external", "idle"}
    assert names["rgb"] == {
        "name": "rgb",
        "kind": "learned",
        "available": False,
        "reason": "no checkpoint configured",
        "checkpoint_sha256": None,
    }
    robot.wait_until(lambda: len(robot.statuses()) >= 6, 5.0, "6 statuses")
    rates = [s["time"] for s in robot.statuses()[-6:]]
    assert 3.0 < 5 / (rates[-1] - rates[0]) < 7.5  # about 5 Hz


@EVERY_WIRE
def test_bridge_namespace_prefixes_every_robot_key(
    start_runtime: Callable[..., RuntimeNode], zenoh_endpoint: str, ros: WireName
) -> None:
    start_runtime({**FAST, "bridge_namespace": "bot1"})
    with RobotPeer(zenoh_endpoint, namespace="bot1", ros=ros) as robot:
        assert "bot1" in robot.robot_key("cmd_vel").split("/")
        sensors_up(robot)
        relaying(robot)
        assert robot.commands()[-1].v == pytest.approx(RELAYED)


def test_estop_during_a_trial_ends_it(robot: RobotPeer) -> None:
    sensors_up(robot)
    assert robot.switch("classical")["ok"]
    assert robot.start_trial("t-stop", goal_distance_m=5.0)["ok"]
    robot.wait_command(lambda c: c.v > 0.0)
    assert robot.estop(True)["engaged"]
    ended = robot.wait_event(lambda e: e["event"] == "trial_ended")
    assert (ended["trial_id"], ended["reason"]) == ("t-stop", "estop")
    assert ended["telemetry"]["safety_stops"] == 1
    stop = robot.wait_event(lambda e: e.get("rule") == "estop")
    assert stop["trial_id"] == "t-stop"


class RaisingExtractor:
    """A LiDAR encoder with a bug; its message names the process it runs in."""

    def lidar(self, points: np.ndarray) -> np.ndarray:
        raise RuntimeError(f"encoder bug on {len(points)} points in process {os.getpid()}")

    def image(self, jpeg: bytes) -> np.ndarray:
        raise AssertionError("never called: the planner uses no camera")


class CountingExtractor:
    """A LiDAR encoder whose feature is the process id it ran in."""

    def lidar(self, points: np.ndarray) -> np.ndarray:
        return np.array([os.getpid()], dtype=np.float64)

    def image(self, jpeg: bytes) -> np.ndarray:
        raise AssertionError("never called: the planner uses no camera")


class RaisingEncoder(RaisingPlanner):
    """A learned-like planner whose LiDAR encoder raises on the first frame."""

    uses_lidar = True
    uses_image = False
    extractor = RaisingExtractor()

    def store(self, modality: str, feature: np.ndarray) -> None:
        raise AssertionError("never called: the encoder raises")


class StoringEncoder(RaisingPlanner):
    """A learned-like planner that keeps the features it is given."""

    uses_lidar = True
    uses_image = False
    extractor = CountingExtractor()

    def __init__(self) -> None:
        self.features: list[np.ndarray] = []

    def store(self, modality: str, feature: np.ndarray) -> None:
        self.features.append(feature)


def test_an_encoder_that_raises_faults_its_planner(
    start_runtime: Callable[..., RuntimeNode], zenoh_endpoint: str
) -> None:
    start_runtime(extra_planners={"encoder_bug": RaisingEncoder()})
    with RobotPeer(zenoh_endpoint) as robot:
        assert robot.switch("encoder_bug")["ok"]
        sensors_up(robot)
        fault = robot.wait_event(lambda e: e.get("rule") == "fault")
        assert "encoder RuntimeError: encoder bug on 360 points in process" in fault["detail"]
        pid = int(fault["detail"].rsplit(" ", 1)[1])
        assert pid != os.getpid()  # encoded in the encoder process, not beside the control loop
        status = robot.wait_status(lambda s: s["state"] == "faulted")
        assert status["active"] == "encoder_bug"
        assert robot.switch("classical")["ok"]


def test_features_come_from_the_encoder_process_and_its_death_faults_only_learned_planners(
    start_runtime: Callable[..., RuntimeNode], zenoh_endpoint: str
) -> None:
    encoder = StoringEncoder()
    node = start_runtime(extra_planners={"learned_like": encoder})
    assert node.encoders.process is not None and node.encoders.process.pid is not None
    child = node.encoders.process.pid
    with RobotPeer(zenoh_endpoint) as robot:
        assert robot.switch("learned_like")["ok"]
        sensors_up(robot)
        status = robot.wait_status(lambda s: s["encoded_hz"].get("lidar", 0.0) > 0.0)
        assert status["encoded_hz"]["image"] == 0.0  # the planner uses no camera
        assert status["tick_late_p99_ms"] is not None
        assert {int(f[0]) for f in encoder.features} == {child}
        os.kill(child, signal.SIGKILL)
        fault = robot.wait_event(lambda e: e.get("rule") == "fault")
        assert "encoder process exited with code -9" in fault["detail"]
        robot.wait_status(lambda s: s["state"] == "faulted")
        assert "'learned_like' faulted" in robot.switch("learned_like")["error"]
        assert robot.switch("classical")["ok"]
        assert robot.start_trial("t-after", goal_distance_m=5.0)["ok"]
        robot.wait_command(lambda c: c.v > 0.0)  # the runtime drives on with its other planners


class StatusBug(RaisingPlanner):
    """A planner that drives straight on, and whose checkpoint property raises once when armed:
    the control loop reads it for every status, so arming it crashes the loop's thread."""

    def __init__(self) -> None:
        self.armed = threading.Event()

    @property
    def checkpoint_sha256(self) -> str | None:  # type: ignore[override]
        if self.armed.is_set():
            self.armed.clear()
            raise RuntimeError("status bug")
        return None

    def plan(self, observation: Observation) -> Plan:
        return Plan(0.3, 0.0)


def test_a_crashed_control_loop_stops_the_robot_restarts_and_ends_the_trial(
    start_runtime: Callable[..., RuntimeNode], zenoh_endpoint: str
) -> None:
    bug = StatusBug()
    start_runtime(extra_planners={"status_bug": bug})
    with RobotPeer(zenoh_endpoint) as robot:
        sensors_up(robot)
        assert robot.switch("status_bug")["ok"]
        assert robot.start_trial("t-crash")["ok"]
        moving = robot.wait_command(lambda c: c.v > 0.0)
        bug.armed.set()
        zero = robot.wait_command(lambda c: c.v == 0.0, since=moving.at)
        ended = robot.wait_event(lambda e: e["event"] == "trial_ended")
        assert (ended["trial_id"], ended["reason"]) == ("t-crash", "fault")
        assert ended["detail"] == "control loop failed: RuntimeError: status bug"
        assert zero.at <= ended["_at"]  # the failure hook stopped the robot before the restart
        fault = robot.wait_event(lambda e: e.get("rule") == "fault")
        assert fault["detail"] == "control loop restarted after RuntimeError: status bug"
        status = robot.wait_status(lambda s: s["thread_restarts"].get("control-loop") == 1)
        assert sum(status["thread_restarts"].values()) == 1
        assert all(c.v == 0.0 for c in robot.wait_commands(5, since=ended["_at"]))
        assert robot.start_trial("t-after-crash")["ok"]  # the restarted loop drives again
        robot.wait_command(lambda c: c.v > 0.0, since=ended["_at"])


def test_every_long_lived_thread_is_supervised_and_reported(robot: RobotPeer) -> None:
    status = robot.wait_status(lambda s: True)
    assert status["thread_restarts"] == {
        "control-loop": 0,
        "query-planner": 0,
        "query-trial": 0,
        "query-estop": 0,
        "sensor-lidar": 0,
        "sensor-image": 0,
        "sensor-odom": 0,
        "sensor-external_cmd:move_base/cmd_vel": 0,
        "service-watch": 0,
    }


# --- the study service's liveliness token ----------------------------------------------------

LOSS_S = 0.5


def declare_service(endpoint: str) -> tuple[zenoh.Session, zenoh.LivelinessToken]:
    """A session holding the study service's token, as a running service does."""
    session = zenoh.open(zenoh.Config.from_json5(loopback_config(connect=[endpoint])))
    return session, session.liveliness().declare_token(SERVICE_TOKEN)


def test_a_trial_does_not_start_without_the_study_service(
    start_runtime: Callable[..., RuntimeNode], zenoh_endpoint: str
) -> None:
    start_runtime()
    with RobotPeer(zenoh_endpoint, service=False) as robot:
        sensors_up(robot)
        assert robot.switch("classical")["ok"]
        refused = robot.start_trial("t-alone")
        assert refused == {
            "v": 1,
            "ok": False,
            "error": "trial: the study service is not present "
            "(no liveliness token on navstudy/service)",
        }
        robot.declare_service()
        assert robot.start_trial("t-served")["ok"]  # at once: the runtime asks when in doubt


def test_a_lost_service_ends_its_trial_and_hears_of_it_when_back(
    start_runtime: Callable[..., RuntimeNode], zenoh_endpoint: str
) -> None:
    start_runtime({**FAST, "safety": {**FAST["safety"], "service_loss_s": LOSS_S}})
    session, _token = declare_service(zenoh_endpoint)
    try:
        with RobotPeer(zenoh_endpoint, service=False) as robot:
            sensors_up(robot)
            assert robot.switch("classical")["ok"]
            assert robot.start_trial("t-lost", goal_distance_m=10.0)["ok"]
            robot.wait_command(lambda c: c.v > 0.0)
            gone_at = time.monotonic()
            session.close()  # the service crashed
            ended = robot.wait_event(lambda e: e["event"] == "trial_ended", timeout=5.0)
            assert (ended["trial_id"], ended["reason"]) == ("t-lost", "service_lost")
            assert "navstudy/service" in ended["detail"]
            assert LOSS_S <= ended["_at"] - gone_at < LOSS_S + 1 / 20 + 0.15  # and one tick
            commands = robot.wait_commands(5, since=ended["_at"])
            assert all(c.v == 0.0 and c.omega == 0.0 for c in commands)
            assert "not present" in robot.start_trial("t-meanwhile")["error"]

            back_at = time.monotonic()
            session, _token = declare_service(zenoh_endpoint)  # the service restarted
            resent = robot.wait_event(lambda e: e["event"] == "trial_ended", since=back_at)
            assert {k: v for k, v in resent.items() if k != "_at"} == {
                k: v for k, v in ended.items() if k != "_at"
            }
            assert robot.start_trial("t-again", goal_distance_m=10.0)["ok"]
            again = time.monotonic()
            robot.wait_command(lambda c: c.v > 0.0, since=again)
            assert robot.stop_trial("t-again")["ok"]
            robot.wait_event(
                lambda e: e["event"] == "trial_ended" and e["trial_id"] == "t-again", since=again
            )
            assert [e["trial_id"] for e in robot.events() if e["event"] == "trial_ended"] == [
                "t-lost",
                "t-lost",
                "t-again",
            ]  # an event sent while the service was there is not sent again
    finally:
        session.close()
