"""The simulator node end to end on a real zenoh loopback: sensors, cmd_vel, scenarios, metrics.

The tests marked :data:`EVERY_WIRE` run on each robot wire: the test's client reads and writes
the keys and bytes of that wire (:mod:`policy_runtime.wires`) as the runtime would."""

from __future__ import annotations

import io
import math
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import pytest
import zenoh
from PIL import Image

from policy_runtime import rosmsg
from policy_runtime.protocol import (
    ErrorReply,
    Keys,
    Point2,
    ScenarioLoad,
    ScenarioReply,
    ScenarioReset,
    Telemetry,
    TrialEnded,
    TrialMetrics,
    TrialStarted,
    decode,
)
from policy_runtime.protocol.zenoh_config import loopback_config
from policy_runtime.sim.node import SimNode, SimTopics
from policy_runtime.wires import DEFAULT_WIRE, WIRE_NAMES, Wire, WireName, wire

ROBOT = "simtest"
NAMESPACE = "bot1"
KEYS = Keys(ROBOT)
TOPICS = SimTopics()
EVERY_WIRE = pytest.mark.parametrize("ros", WIRE_NAMES, indirect=True)


def wait_for(condition: Callable[[], bool], timeout: float = 5.0, what: str = "condition") -> None:
    """Poll ``condition`` until it holds, failing after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    pause = threading.Event()
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        pause.wait(0.01)


@dataclass
class Robot:
    """The test's view of the simulator: a client session with the data-plane subscribers."""

    node: SimNode
    client: zenoh.Session
    wire: Wire
    odom: list[rosmsg.Odom] = field(default_factory=list)
    clouds: list[object] = field(default_factory=list)
    images: list[rosmsg.Image] = field(default_factory=list)
    metrics: queue.Queue[TrialMetrics] = field(default_factory=queue.Queue)

    def query(self, payload: bytes | None) -> ScenarioReply | ErrorReply:
        kwargs = {} if payload is None else {"payload": payload}
        replies = list(self.client.get(KEYS.sim_scenario, timeout=5.0, **kwargs))
        assert len(replies) == 1 and replies[0].ok is not None
        return decode(replies[0].ok.payload.to_bytes(), ScenarioReply | ErrorReply)

    def put_cmd_vel(self, payload: bytes) -> None:
        self.client.put(self.wire.key(TOPICS.cmd_vel, rosmsg.TWIST), payload)

    def next_odom(self) -> rosmsg.Odom:
        count = len(self.odom)
        wait_for(lambda: len(self.odom) > count, what="odometry")
        return self.odom[-1]

    def drive_until(self, v: float, condition: Callable[[rosmsg.Odom], bool]) -> None:
        """Send one cmd_vel per odometry message (no sleeps) until ``condition`` holds."""
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            self.put_cmd_vel(self.wire.codec.encode_twist(v, 0.0))
            if condition(self.next_odom()):
                return
        pytest.fail("the robot never met the condition")


@pytest.fixture
def ros(request: pytest.FixtureRequest) -> WireName:
    """The robot wire of the test: :data:`EVERY_WIRE`'s parameter, else the default."""
    return getattr(request, "param", DEFAULT_WIRE)


@pytest.fixture
def robot(zenoh_endpoint: str, ros: WireName) -> Iterator[Robot]:
    node_config = zenoh.Config.from_json5(loopback_config(listen=[zenoh_endpoint]))
    client_config = zenoh.Config.from_json5(loopback_config(connect=[zenoh_endpoint]))
    on = wire(ros, namespace=NAMESPACE)
    codec = on.codec
    with zenoh.open(node_config) as node_session, zenoh.open(client_config) as client:
        node = SimNode(node_session, ROBOT, ros=on)
        robot = Robot(node, client, on)
        client.declare_subscriber(
            on.key(TOPICS.odom, rosmsg.ODOMETRY),
            lambda s: robot.odom.append(codec.decode_odometry(s.payload.to_bytes())),
        )
        client.declare_subscriber(
            on.key(TOPICS.lidar, rosmsg.POINTCLOUD2),
            lambda s: robot.clouds.append(codec.decode_pointcloud2(s.payload.to_bytes())),
        )
        client.declare_subscriber(
            on.key(TOPICS.camera, rosmsg.COMPRESSED_IMAGE),
            lambda s: robot.images.append(codec.decode_compressed_image(s.payload.to_bytes())),
        )
        client.declare_subscriber(
            KEYS.sim_metrics,
            lambda s: robot.metrics.put(decode(s.payload.to_bytes(), TrialMetrics)),
        )
        node.start()
        try:
            wait_for(lambda: len(robot.odom) > 0, what="the first odometry")
            yield robot
        finally:
            node.close()
    assert node.failure is None and node.restarts() == {"sim-step": 0}


def test_keys_follow_the_bridge_namespace(robot: Robot):
    assert SimTopics() == SimTopics("velodyne_points", "image_raw/compressed", "odom", "cmd_vel")
    assert robot.node.keys_of_topics() == {
        "lidar": "bot1/velodyne_points",
        "camera": "bot1/image_raw/compressed",
        "odom": "bot1/odom",
        "cmd_vel": "bot1/cmd_vel",
    }


@EVERY_WIRE
def test_sensors_arrive_as_ros_messages_at_their_rates(robot: Robot):
    odom0, images0 = len(robot.odom), len(robot.images)
    clouds0, started = len(robot.clouds), time.monotonic()
    wait_for(lambda: len(robot.clouds) >= clouds0 + 10, what="10 LiDAR scans")
    elapsed = time.monotonic() - started
    assert 0.8 < elapsed < 4.0  # 10 Hz, never faster than real time
    assert 35 <= len(robot.odom) - odom0 <= 65  # 50 Hz: five odometry messages per scan
    assert 7 <= len(robot.images) - images0 <= 13  # 10 Hz
    cloud = robot.clouds[-1]
    assert cloud.header.frame_id == "velodyne" and 0.8 * 28_800 < cloud.width <= 28_800
    image = robot.images[-1]
    assert image.format == "jpeg" and image.frame_id == "camera"
    assert Image.open(io.BytesIO(image.data)).size == (320, 240)
    odom = robot.odom[-1]
    assert (odom.x, odom.y, odom.yaw, odom.v) == (0.0, 0.0, 0.0, 0.0)
    assert abs(odom.stamp - time.time()) < 2.0


@EVERY_WIRE
def test_cmd_vel_drives_the_robot_and_silence_stops_it(robot: Robot):
    robot.drive_until(1.0, lambda odom: odom.x > 0.5)
    assert robot.odom[-1].v > 0.3 and abs(robot.odom[-1].y) < 1e-6
    wait_for(lambda: robot.odom[-1].v == 0.0, timeout=3.0, what="the cmd_vel timeout to stop it")


@EVERY_WIRE
def test_malformed_cmd_vel_is_counted_and_survived(robot: Robot):
    robot.put_cmd_vel(b"\x00\x01\x00\x00garbage")
    robot.put_cmd_vel(b"")
    robot.put_cmd_vel(robot.wire.codec.encode_twist(math.nan, 0.0))
    wait_for(lambda: robot.node.malformed["cmd_vel"] == 3, what="three malformed commands")
    robot.drive_until(0.8, lambda odom: odom.x > 0.2)
    assert robot.node.failure is None


def test_scenario_queries_reset_the_world_or_are_refused_by_field(robot: Robot):
    robot.drive_until(1.0, lambda odom: odom.x > 0.3)
    reply = robot.query(ScenarioLoad(scenario="two_person", approach="direct", seed=3).to_bytes())
    assert reply == ScenarioReply(scenario="two_person", approach="direct", seed=3)
    wait_for(lambda: robot.odom[-1].x == 0.0, what="the robot back at the origin")
    assert len(robot.node.sim.people) == 2
    people = [p.position.copy() for p in robot.node.sim.people]
    assert robot.query(ScenarioReset().to_bytes()) == reply

    refusals = {  # request -> how the error starts: the field at fault, then the rule
        b'{"v": 1, "action": "load", "scenario": "one_person", "approach": "direct"}': "approach",
        b'{"v": 1, "action": "load", "scenario": "crowd", "approach": "direct"}': "load.scenario",
        b'{"v": 1, "action": "load", "scenario": "two_person", "approach": "frontal"}': "approach",
        b'{"action": "reset"}': "v: must be 1",
        b'{"v": 1, "action": "jump"}': "(body): Input tag 'jump' found using 'action'",
        b"not json": "payload is not JSON",
        None: "(body): a ScenarioLoad or ScenarioReset is required",
    }
    for payload, start in refusals.items():
        refusal = robot.query(payload)
        assert isinstance(refusal, ErrorReply), payload
        assert refusal.error.startswith(start), refusal.error
    assert robot.node.malformed["scenario"] == len(refusals)
    assert all(
        np.array_equal(p.position, q) for p, q in zip(robot.node.sim.people, people, strict=True)
    )  # refusals left the world alone (people wait for a trial to start walking)


def send_event(robot: Robot, event: TrialStarted | TrialEnded | bytes) -> None:
    payload = event if isinstance(event, bytes) else event.to_bytes()
    robot.client.put(KEYS.events, payload)


def ended(trial_id: str) -> TrialEnded:
    telemetry = Telemetry(duration_s=1.0, path_length_m=1.0, safety_stops=0, planner="test")
    return TrialEnded(trial_id=trial_id, reason="goal_reached", telemetry=telemetry, time=0.0)


def test_metrics_are_published_for_the_trial_between_its_events(robot: Robot):
    reply = robot.query(ScenarioLoad(scenario="one_person", approach="frontal", seed=1).to_bytes())
    assert isinstance(reply, ScenarioReply)
    person_x = robot.node.sim.people[0].position[0]
    send_event(robot, b'{"v": 1, "event": "nonsense"}')
    send_event(
        robot, TrialStarted(trial_id="t1", planner="test", goal=Point2(x=2.0, y=0.0), time=0.0)
    )
    wait_for(lambda: robot.node.sim.people[0].position[0] < person_x, what="the person to walk")
    robot.drive_until(1.0, lambda odom: odom.x > 2.2)
    send_event(robot, ended("another-trial"))
    send_event(robot, ended("t1"))
    metrics = robot.metrics.get(timeout=5.0)
    assert metrics.trial_id == "t1"
    assert (metrics.scenario, metrics.approach) == ("one_person", "frontal")
    assert metrics.goal_reached and 1.0 < metrics.time_to_goal_s < 8.0
    assert metrics.path_length_m >= 1.9
    assert metrics.min_person_distance_m is not None and metrics.min_person_distance_m > 1.0
    assert metrics.collisions == 0
    assert robot.node.malformed["events"] == 1
    assert robot.metrics.empty()  # the unknown trial got no metrics


def run_command(
    endpoint: str, odom_key: str, extra: list[str], signum: int = signal.SIGTERM
) -> tuple[str, str]:
    """Run ``navstudy sim`` with ``extra`` arguments until its odometry arrives on
    ``odom_key``, stop it with ``signum``; its stdout and stderr (it must exit with 0)."""
    config = zenoh.Config.from_json5(loopback_config(listen=[endpoint]))
    with zenoh.open(config) as client:
        arrived = threading.Event()
        client.declare_subscriber(odom_key, lambda _sample: arrived.set())
        script = (
            "import argparse, sys\n"
            "from policy_runtime.sim import command\n"
            "parser = argparse.ArgumentParser()\n"
            "command.configure(parser)\n"
            "sys.exit(command.run(parser.parse_args(sys.argv[1:])))\n"
        )
        argv = [sys.executable, "-c", script, "--robot", ROBOT, "--local", "--connect", endpoint]
        process = subprocess.Popen(
            [*argv, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        try:
            assert arrived.wait(30.0), "the simulator never published odometry"
            process.send_signal(signum)
            stdout, stderr = process.communicate(timeout=15.0)
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
    assert process.returncode == 0, stderr
    return stdout, stderr


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_the_command_exits_cleanly_on_a_stop_signal(zenoh_endpoint: str, signum: int):
    stdout, stderr = run_command(zenoh_endpoint, "odom", [], signum)
    assert stdout.startswith(f"sim {ROBOT} ready: velodyne_points, image_raw/compressed, odom")
    assert f"signal {int(signum)}: shutting down" in stderr


@pytest.mark.parametrize(
    ("ros", "namespace", "domain"), [("ros1", "bot1", 0), ("rmw_zenoh", "", 3)]
)
def test_the_command_speaks_the_wire_it_is_given(
    zenoh_endpoint: str, ros: WireName, namespace: str, domain: int
):
    on = wire(ros, namespace=namespace, domain=domain)
    extra = ["--ros", ros, "--namespace", namespace, "--ros-domain", str(domain)]
    stdout, _ = run_command(zenoh_endpoint, on.key(TOPICS.odom, rosmsg.ODOMETRY), extra)
    assert on.key(TOPICS.cmd_vel, rosmsg.TWIST) in stdout


def test_a_load_during_a_trial_restarts_its_measurement(robot: Robot):
    send_event(
        robot, TrialStarted(trial_id="t2", planner="test", goal=Point2(x=5.0, y=0.0), time=0.0)
    )
    robot.drive_until(1.0, lambda odom: odom.x > 0.5)
    load = ScenarioLoad(scenario="two_person", approach="one_side", seed=2)
    assert isinstance(robot.query(load.to_bytes()), ScenarioReply)
    starts = [p.position[0] for p in robot.node.sim.people]
    wait_for(
        lambda: all(p.position[0] < x for p, x in zip(robot.node.sim.people, starts, strict=True)),
        what="people walking at once, since a trial is running",
    )
    send_event(robot, ended("t2"))
    metrics = robot.metrics.get(timeout=5.0)
    assert (metrics.trial_id, metrics.approach) == ("t2", "one_side")
    assert metrics.path_length_m < 0.1  # measured from the reset, not from the drive before it
    assert not metrics.goal_reached
