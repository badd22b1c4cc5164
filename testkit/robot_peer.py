"""A scripted robot on zenoh, for tests: real sensor streams in, every cmd_vel recorded.

It stands where a Jackal (or the simulator) stands, on any robot wire (``ros``: behind
zenoh-bridge-ros2dds by default, behind zenoh-bridge-ros1, or a ROS 2 node on rmw_zenoh, with
that wire's keys, bytes and tokens, :mod:`policy_runtime.wires`): it publishes PointCloud2,
CompressedImage, Odometry and move_base Twists on the robot keys, records every
Twist the runtime sends on ``cmd_vel`` with its monotonic arrival time, and records the runtime's
plans, status and events. It can also play a minimal robot: odometry that integrates the received
commands, and a LiDAR that sees a fixed world from the current pose. Control-plane helpers send
JSON requests the way the service does, and like the service the peer declares the liveliness
token ``navstudy/service`` (``service=False`` leaves it out; :meth:`RobotPeer.drop_service` and
:meth:`RobotPeer.declare_service` take it away and bring it back), because a runtime refuses to
start a trial without one.

Usage::

    with RobotPeer(endpoint) as robot:           # connects to a runtime listening on endpoint
        robot.stream_odom(rate_hz=50, follow_commands=True)
        robot.stream_lidar(rate_hz=10, world=walkway_with_person())
        robot.switch("classical")
        robot.start_trial("t1", goal_distance_m=4.0)
        robot.wait_event(lambda e: e["event"] == "trial_ended", timeout=20)
        robot.commands_since(t)                  # [Command(at, v, omega), ...]

Every wait takes a deadline and raises ``TimeoutError`` with what it was waiting for.
"""

from __future__ import annotations

import io
import json
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import zenoh
from PIL import Image

from policy_runtime import rosmsg
from policy_runtime.protocol import SERVICE_TOKEN, Event, Keys, RuntimeStatus, decode, key
from policy_runtime.protocol.zenoh_access import DATA_TOPICS
from policy_runtime.protocol.zenoh_config import loopback_config
from policy_runtime.wires import DEFAULT_WIRE, Publisher, WireName, wire

T = TypeVar("T")

LIDAR_HEIGHT_M = 0.35  # the runtime's default mount: velodyne at (0, 0, 0.35) on base_link
DEFAULT_TOPICS = DATA_TOPICS
TYPES = {
    "lidar": rosmsg.POINTCLOUD2,
    "image": rosmsg.COMPRESSED_IMAGE,
    "odom": rosmsg.ODOMETRY,
    "external_cmd": rosmsg.TWIST,
    "cmd_vel": rosmsg.TWIST,
    "plan": rosmsg.PATH,
}
"""The ROS type of each robot topic."""
NODE_NAME = "robot_peer"


@dataclass(frozen=True)
class Command:
    """One Twist received on ``cmd_vel``: monotonic arrival time, linear.x, angular.z."""

    at: float
    v: float
    omega: float


@dataclass
class Pose:
    """The peer's planar pose in its odometry frame, and its current velocities."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    v: float = 0.0
    omega: float = 0.0


def person_points(x: float, y: float, radius: float = 0.25, height: float = 1.7) -> np.ndarray:
    """Points on a standing person's cylinder (base/odom frame, z up from the floor)."""
    angles = np.linspace(0.0, 2.0 * math.pi, 48, endpoint=False)
    heights = np.linspace(0.1, height, 12)
    a, h = np.meshgrid(angles, heights)
    return np.stack(
        (x + radius * np.cos(a).ravel(), y + radius * np.sin(a).ravel(), h.ravel()), axis=1
    )


def wall_points(half_width: float = 3.0, x_min: float = -5.0, x_max: float = 25.0) -> np.ndarray:
    """Two walls along x at ``y = +-half_width``, 5 cm apart, 0.1 .. 1.5 m high."""
    xs = np.arange(x_min, x_max, 0.05)
    zs = np.linspace(0.1, 1.5, 4)
    gx, gz = np.meshgrid(xs, zs)
    left = np.stack((gx.ravel(), np.full(gx.size, half_width), gz.ravel()), axis=1)
    right = left * np.array([1.0, -1.0, 1.0])
    return np.concatenate((left, right))


def tiny_jpeg(width: int = 64, height: int = 48, shade: int = 128) -> bytes:
    buffer = io.BytesIO()
    Image.new("RGB", (width, height), (shade, shade // 2, 255 - shade)).save(buffer, "JPEG")
    return buffer.getvalue()


class Stream:
    """A publishing thread at a fixed rate (monotonic deadlines); ``stop()`` ends it."""

    def __init__(self, name: str, rate_hz: float, publish: Callable[[], None]) -> None:
        self.period = 1.0 / rate_hz
        self.publish = publish
        self.sent = 0
        self.last_at: float | None = None  # monotonic time of the newest publication
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"peer-{name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        start = time.monotonic()
        k = 0
        while not self._stop.is_set():
            self.publish()
            self.last_at = time.monotonic()
            self.sent += 1
            k += 1
            self._stop.wait(max(0.0, start + k * self.period - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


class RobotPeer:
    """A robot peer connected to ``endpoint``; see the module docstring. Close it (or use
    ``with``): an open zenoh session keeps the test process alive."""

    def __init__(
        self,
        endpoint: str | Sequence[str],
        *,
        robot_id: str = "jackal1",
        namespace: str = "",
        topics: dict[str, str] | None = None,
        service: bool = True,
        zenoh_config: zenoh.Config | None = None,
        ros: WireName = DEFAULT_WIRE,
        ros_domain: int = 0,
    ) -> None:
        """``zenoh_config`` replaces the isolated loopback client config of ``endpoint``."""
        endpoints = [endpoint] if isinstance(endpoint, str) else list(endpoint)
        self.keys = Keys(robot_id)
        self.topics = {**DEFAULT_TOPICS, **(topics or {})}
        self.namespace = namespace.strip("/")
        self.wire = wire(ros, namespace=self.namespace, domain=ros_domain)
        self.codec = self.wire.codec
        self._publishers: dict[str, Publisher] = {}
        self.pose = Pose()
        self._lock = threading.RLock()
        self._commands: list[Command] = []
        self._plans: list[tuple[float, np.ndarray]] = []
        self._events: list[dict[str, Any]] = []
        self._statuses: list[dict[str, Any]] = []
        self._changed = threading.Condition(self._lock)
        self._streams: list[Stream] = []
        self._threads: list[threading.Thread] = []
        self.undecodable = 0
        self._subscribers: list[zenoh.Subscriber] = []
        self._service_token: zenoh.LivelinessToken | None = None
        if zenoh_config is None:
            zenoh_config = zenoh.Config.from_json5(loopback_config(connect=endpoints))
        self.session = zenoh.open(zenoh_config)
        self.ros = self.wire.open(self.session, NODE_NAME)
        try:
            for role, on_sample in (("cmd_vel", self._on_cmd), ("plan", self._on_plan)):
                subscriber = self.ros.subscriber(
                    self.topics[role], TYPES[role], zenoh.handlers.FifoChannel(4096)
                )
                self._read(subscriber, on_sample)
            for key_expr, on_sample in (
                (self.keys.events, self._on_event),
                (self.keys.status, self._on_status),
            ):
                subscriber = self.session.declare_subscriber(
                    key_expr, zenoh.handlers.FifoChannel(4096)
                )
                self._subscribers.append(subscriber)
                self._read(subscriber, on_sample)
            if service:  # after the subscribers, as the service does: resent events are heard
                self.declare_service()
        except BaseException:
            self.close()
            raise

    def declare_service(self) -> None:
        """Declare the study service's liveliness token (idempotent)."""
        if self._service_token is None:
            self._service_token = self.session.liveliness().declare_token(SERVICE_TOKEN)

    def drop_service(self) -> None:
        """Undeclare the service token, as a service that went away would (idempotent)."""
        if self._service_token is not None:
            self._service_token.undeclare()
            self._service_token = None

    def set_pose(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> None:
        """Place the robot in its odometry frame (at rest)."""
        with self._lock:
            self.pose = Pose(x=x, y=y, yaw=yaw)

    # --- keys and raw publishing ------------------------------------------------------------

    def robot_key(self, role: str) -> str:
        """The zenoh key of topic ``role`` on the peer's wire."""
        return self.wire.key(self.topics[role], TYPES[role])

    def publish_raw(self, role: str, payload: bytes) -> None:
        """Put any bytes (malformed ones too) on topic ``role``, as the wire publishes."""
        with self._lock:
            publisher = self._publishers.get(role)
            if publisher is None:
                publisher = self.ros.publisher(self.topics[role], TYPES[role])
                self._publishers[role] = publisher
        publisher.put(payload)

    # --- sensors ----------------------------------------------------------------------------

    def cloud_payload(
        self, points: np.ndarray | None = None, world: np.ndarray | None = None
    ) -> bytes:
        """A PointCloud2 in the ``velodyne`` frame: ``points`` given in the base frame, or a
        ``world`` (odom frame) seen from the current pose; an empty far ring when neither."""
        if world is not None:
            points = self._world_to_base(world)
        if points is None:
            angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
            points = np.stack((20 * np.cos(angles), 20 * np.sin(angles), np.full(360, 1.0)), 1)
        sensor = np.asarray(points, dtype=np.float64) - (0.0, 0.0, LIDAR_HEIGHT_M)
        return self.codec.encode_pointcloud2(sensor, time.time(), "velodyne")

    def _world_to_base(self, world: np.ndarray) -> np.ndarray:
        with self._lock:
            x, y, yaw = self.pose.x, self.pose.y, self.pose.yaw
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = world[:, 0] - x, world[:, 1] - y
        return np.stack((c * dx + s * dy, -s * dx + c * dy, world[:, 2]), axis=1)

    def odom_payload(self) -> bytes:
        with self._lock:
            p = Pose(**vars(self.pose))
        return self.codec.encode_odometry(time.time(), p.x, p.y, p.yaw, p.v, p.omega)

    def publish_cloud(
        self, points: np.ndarray | None = None, world: np.ndarray | None = None
    ) -> None:
        self.publish_raw("lidar", self.cloud_payload(points, world))

    def publish_odom(self) -> None:
        self.publish_raw("odom", self.odom_payload())

    def publish_image(self, jpeg: bytes | None = None) -> None:
        data = jpeg if jpeg is not None else tiny_jpeg()
        self.publish_raw("image", self.codec.encode_compressed_image(data, time.time()))

    def stream_lidar(
        self,
        rate_hz: float = 10.0,
        points: np.ndarray | None = None,
        world: np.ndarray | None = None,
    ) -> Stream:
        """LiDAR frames at ``rate_hz``: fixed base-frame ``points``, or a ``world`` seen from the
        pose at each frame (so a moving peer sees obstacles move)."""
        if world is None:
            payload = self.cloud_payload(points)
            return self._stream("lidar", rate_hz, lambda: self.publish_raw("lidar", payload))
        return self._stream("lidar", rate_hz, lambda: self.publish_cloud(world=world))

    def stream_odom(self, rate_hz: float = 50.0, *, follow_commands: bool = False) -> Stream:
        """Odometry at ``rate_hz``; with ``follow_commands`` the pose integrates the newest
        received Twist (an ideal base), so a runtime can drive this peer to a goal."""
        period = 1.0 / rate_hz

        def publish() -> None:
            if follow_commands:
                self._integrate(period)
            self.publish_odom()

        return self._stream("odom", rate_hz, publish)

    def stream_image(self, rate_hz: float = 10.0, jpeg: bytes | None = None) -> Stream:
        payload = self.codec.encode_compressed_image(jpeg or tiny_jpeg(), time.time())
        return self._stream("image", rate_hz, lambda: self.publish_raw("image", payload))

    def stream_move_base(self, v: float, omega: float, rate_hz: float = 10.0) -> Stream:
        payload = self.codec.encode_twist(v, omega)
        return self._stream("move_base", rate_hz, lambda: self.publish_raw("external_cmd", payload))

    def _stream(self, name: str, rate_hz: float, publish: Callable[[], None]) -> Stream:
        stream = Stream(name, rate_hz, publish)
        self._streams.append(stream)
        return stream

    def _integrate(self, dt: float) -> None:
        with self._lock:
            last = self._commands[-1] if self._commands else Command(0.0, 0.0, 0.0)
            p = self.pose
            p.v, p.omega = last.v, last.omega
            p.yaw += p.omega * dt
            p.x += p.v * dt * math.cos(p.yaw)
            p.y += p.v * dt * math.sin(p.yaw)

    # --- recorded outputs -------------------------------------------------------------------

    def _read(
        self, subscriber: zenoh.Subscriber, on_sample: Callable[[bytes, float], None]
    ) -> None:
        """Feed every sample of ``subscriber`` to ``on_sample`` from a thread of the peer's."""
        handler = subscriber.handler

        def read() -> None:
            while True:
                try:
                    sample = handler.recv()
                except zenoh.ZError:
                    return
                try:
                    on_sample(sample.payload.to_bytes(), time.monotonic())
                except Exception:  # garbage on a key (a test may send any): skip it
                    self.undecodable += 1

        name = f"peer-read-{subscriber.key_expr}"
        thread = threading.Thread(target=read, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    def _append(self, items: list[T], item: T) -> None:
        with self._changed:
            items.append(item)
            self._changed.notify_all()

    def _on_cmd(self, payload: bytes, at: float) -> None:
        v, omega = self.codec.decode_twist(payload)
        self._append(self._commands, Command(at, v, omega))

    def _on_plan(self, payload: bytes, at: float) -> None:
        self._append(self._plans, (at, self.codec.decode_path(payload)))

    def _on_event(self, payload: bytes, at: float) -> None:
        decode(payload, Event)  # only real events are recorded, so predicates may index them
        self._append(self._events, {**json.loads(payload), "_at": at})

    def _on_status(self, payload: bytes, at: float) -> None:
        decode(payload, RuntimeStatus)
        self._append(self._statuses, {**json.loads(payload), "_at": at})

    def commands(self) -> list[Command]:
        with self._lock:
            return list(self._commands)

    def commands_since(self, at: float) -> list[Command]:
        return [c for c in self.commands() if c.at >= at]

    def plans(self) -> list[tuple[float, np.ndarray]]:
        with self._lock:
            return list(self._plans)

    def events(self) -> list[dict[str, Any]]:
        with self._lock:
            return list(self._events)

    def statuses(self) -> list[dict[str, Any]]:
        with self._lock:
            return list(self._statuses)

    def wait_until(self, condition: Callable[[], T | None], timeout: float, what: str) -> T:
        """Wait until ``condition()`` is truthy; it is re-checked on every received sample."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while not (value := condition()):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(f"robot peer: no {what} within {timeout} s")
                self._changed.wait(remaining)
            return value

    def wait_command(
        self, predicate: Callable[[Command], bool], *, since: float = 0.0, timeout: float = 5.0
    ) -> Command:
        """The first command received at or after ``since`` that satisfies ``predicate``."""

        def found() -> Command | None:
            return next((c for c in self.commands_since(since) if predicate(c)), None)

        return self.wait_until(found, timeout, "matching cmd_vel")

    def wait_commands(self, count: int, *, since: float, timeout: float = 5.0) -> list[Command]:
        """At least ``count`` commands received at or after ``since`` (all of them)."""

        def enough() -> list[Command] | None:
            received = self.commands_since(since)
            return received if len(received) >= count else None

        return self.wait_until(enough, timeout, f"{count} cmd_vel samples")

    def wait_event(
        self,
        predicate: Callable[[dict[str, Any]], bool],
        *,
        since: float = 0.0,
        timeout: float = 5.0,
    ) -> dict[str, Any]:
        return self._wait_record(self.events, predicate, since, timeout, "matching event")

    def wait_status(
        self,
        predicate: Callable[[dict[str, Any]], bool],
        *,
        since: float = 0.0,
        timeout: float = 5.0,
    ) -> dict[str, Any]:
        return self._wait_record(self.statuses, predicate, since, timeout, "matching status")

    def _wait_record(
        self,
        records: Callable[[], list[dict[str, Any]]],
        predicate: Callable[[dict[str, Any]], bool],
        since: float,
        timeout: float,
        what: str,
    ) -> dict[str, Any]:
        """The first recorded JSON message at or after ``since`` that satisfies ``predicate``."""

        def found() -> dict[str, Any] | None:
            return next((r for r in records() if r["_at"] >= since and predicate(r)), None)

        return self.wait_until(found, timeout, what)

    # --- control plane ----------------------------------------------------------------------

    def request(
        self, leaf: str, body: dict[str, Any] | bytes, timeout: float = 3.0
    ) -> dict[str, Any]:
        """Query ``navstudy/<robot>/<leaf>`` with a JSON body (``v`` added when missing) or raw
        bytes, and return the parsed reply."""
        if isinstance(body, dict):
            body = json.dumps({"v": 1, **body}).encode()
        replies = self.session.get(key(self.keys.robot_id, leaf), payload=body, timeout=timeout)
        for reply in replies:
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
        raise TimeoutError(f"robot peer: no reply on {leaf} within {timeout} s")

    def switch(self, planner: str) -> dict[str, Any]:
        return self.request("planner", {"planner": planner})

    def start_trial(
        self, trial_id: str, goal_distance_m: float = 5.0, timeout_s: float = 60.0
    ) -> dict[str, Any]:
        return self.request(
            "trial",
            {
                "action": "start",
                "trial_id": trial_id,
                "goal_distance_m": goal_distance_m,
                "timeout_s": timeout_s,
            },
        )

    def stop_trial(self, trial_id: str, reason: str = "stopped") -> dict[str, Any]:
        return self.request("trial", {"action": "stop", "trial_id": trial_id, "reason": reason})

    def estop(self, engage: bool) -> dict[str, Any]:
        return self.request("estop", {"engage": engage})

    def runtime_alive(self, timeout: float = 1.0) -> bool:
        """Whether the runtime's liveliness token is up."""
        replies = self.session.liveliness().get(self.keys.runtime, timeout=timeout)
        return any(reply.ok is not None for reply in replies)

    def close(self) -> None:
        for stream in self._streams:
            stream.stop()
        self.drop_service()
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self.ros.close()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self.session.close()

    def __enter__(self) -> RobotPeer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
