"""Robot topics in: one decoding thread per subscription, the newest frame of each kept.

Subscriptions are declared through the robot wire's node (:class:`~policy_runtime.wires.WireNode`),
which names their keys, and samples are read with the wire's codec: nothing here depends on the
wire. Each subscription has a zenoh ``RingChannel(1)`` handler, so zenoh itself drops frames the
runtime is too slow for (a queue would only add latency), and a supervised worker thread of ours
blocks on it: nothing runs inside zenoh's callbacks. A sample larger than its type's bound
(:data:`policy_runtime.rosmsg.MAX_BYTES`, checked before its bytes are copied), or one that does
not decode for any reason, is counted per topic and dropped. Camera frames must also be JPEG or
PNG of a sane size (read from the image header, not decoded), so that an undecodable frame is
dropped here rather than faulting the learned planner whose encoder would choke on it. Arrival
times are monotonic, so sensor ages never depend on the robot's clock.

LiDAR frames are reduced here, once per frame, to the 2D obstacle points (base frame, within the
obstacle height band and range, one point per 5 cm cell) that the safety layer and the classical
planner read every tick (:mod:`.obstacles`), and to their clearance field (:mod:`.clearance`).
"""

from __future__ import annotations

import functools
import io
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, Literal, TypeVar, get_args

import numpy as np
import zenoh
from PIL import Image as PILImage

from policy_runtime import rosmsg
from policy_runtime.node.clearance import ClearanceField, clearance_field
from policy_runtime.node.config import RuntimeConfig
from policy_runtime.node.obstacles import obstacle_points
from policy_runtime.perception.pointcloud import points_from_pointcloud2
from policy_runtime.protocol.supervised import Supervisor
from policy_runtime.wires import WireNode

log = logging.getLogger(__name__)

T = TypeVar("T")

SensorRole = Literal["lidar", "image", "odom", "external_cmd"]
"""What a subscription carries (the :data:`~policy_runtime.protocol.zenoh_access.DATA_TOPICS`
the runtime subscribes to): the keys of the malformed counts and of the sensor ages."""
LIDAR, IMAGE, ODOM, EXTERNAL = get_args(SensorRole)
MAX_IMAGE_SIDE = 8192
"""Widest or tallest camera frame accepted, in pixels."""
_IMAGE_FORMATS = {b"\xff\xd8\xff": "JPEG", b"\x89PNG\r\n\x1a\n": "PNG"}


def decode_camera_frame(raw: bytes, codec: rosmsg.Codec = rosmsg.CDR) -> rosmsg.Image:
    """A CompressedImage whose data is a JPEG or PNG of at most :data:`MAX_IMAGE_SIDE` pixels a
    side; only the image header is parsed, the pixels are left to the encoder."""
    image = codec.decode_compressed_image(raw)
    if not any(image.data.startswith(magic) for magic in _IMAGE_FORMATS):
        raise rosmsg.MessageDecodeError("CompressedImage.data: not a JPEG or PNG image")
    try:
        with PILImage.open(io.BytesIO(image.data)) as header:
            width, height = header.size
    except Exception as exc:  # Pillow raises OSError, SyntaxError, ValueError... on bad headers
        raise rosmsg.MessageDecodeError(f"CompressedImage.data: bad image header: {exc}") from exc
    if not (0 < width <= MAX_IMAGE_SIDE and 0 < height <= MAX_IMAGE_SIDE):
        raise rosmsg.MessageDecodeError(
            f"CompressedImage.data: {width}x{height} pixels, at most {MAX_IMAGE_SIDE} a side"
        )
    return image


@dataclass(frozen=True)
class LidarFrame:
    """One cloud: raw points in the LiDAR frame (for the encoders), 2D obstacles (base frame) and
    their clearance field (for the classical planner)."""

    points: np.ndarray
    obstacles: np.ndarray
    clearance: ClearanceField


class Latest(Generic[T]):
    """The newest value of one stream, its monotonic arrival time and a sequence number;
    :meth:`wait_newer` lets an encoder thread sleep until a new frame arrives."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._value: T | None = None
        self._at: float | None = None
        self._seq = 0
        self._closed = False

    def put(self, value: T, at: float) -> None:
        with self._cond:
            self._value, self._at = value, at
            self._seq += 1
            self._cond.notify_all()

    def get(self) -> tuple[T | None, float | None, int]:
        with self._cond:
            return self._value, self._at, self._seq

    def age(self, now: float) -> float | None:
        at = self._at
        return None if at is None else max(0.0, now - at)

    def wait_newer(self, seq: int, timeout: float) -> bool:
        """Wait for a value newer than ``seq``; False on timeout or once the stream is closed."""
        with self._cond:
            self._cond.wait_for(lambda: self._seq > seq or self._closed, timeout)
            return self._seq > seq and not self._closed

    def close(self) -> None:
        """Release every waiter for good (shutdown)."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()


class SensorHub:
    """Subscriptions to the robot's sensor topics (and the external planners' command topics)."""

    def __init__(self, ros: WireNode, config: RuntimeConfig, supervisor: Supervisor) -> None:
        self.config = config
        self._ros = ros
        codec = self.codec = ros.wire.codec
        self._supervisor = supervisor
        self.lidar_to_base = config.lidar.matrix()
        self.lidar: Latest[LidarFrame] = Latest()
        self.image: Latest[rosmsg.Image] = Latest()
        self.odom: Latest[rosmsg.Odom] = Latest()
        self.external: dict[str, Latest[tuple[float, float]]] = {}
        self._malformed_lock = threading.Lock()
        self.malformed: dict[SensorRole, int] = dict.fromkeys(get_args(SensorRole), 0)
        self._subscribers: list[zenoh.Subscriber] = []
        self._threads: list[threading.Thread] = []
        topics = config.topics
        camera = functools.partial(decode_camera_frame, codec=codec)
        self._subscribe(topics.lidar, LIDAR, rosmsg.POINTCLOUD2, self._decode_lidar, self.lidar)
        self._subscribe(topics.image, IMAGE, rosmsg.COMPRESSED_IMAGE, camera, self.image)
        self._subscribe(topics.odom, ODOM, rosmsg.ODOMETRY, codec.decode_odometry, self.odom)
        for topic in external_topics(config):
            slot: Latest[tuple[float, float]] = Latest()
            self.external[topic] = slot
            self._subscribe(topic, EXTERNAL, rosmsg.TWIST, codec.decode_twist, slot)

    def _decode_lidar(self, raw: bytes) -> LidarFrame:
        points = points_from_pointcloud2(self.codec.decode_pointcloud2(raw))
        obstacles = obstacle_points(points, self.lidar_to_base, self.config.safety)
        return LidarFrame(points, obstacles, clearance_field(obstacles))

    def _subscribe(
        self,
        topic: str,
        role: SensorRole,
        typename: str,
        decode: Callable[[bytes], T],
        slot: Latest[T],
    ) -> None:
        subscriber = self._ros.subscriber(topic, typename, zenoh.handlers.RingChannel(1))
        self._subscribers.append(subscriber)
        read = functools.partial(self._read, subscriber.handler, role, typename, decode, slot)
        name = f"sensor-{role}" if role != EXTERNAL else f"sensor-{role}:{topic}"
        self._threads.append(self._supervisor.start(name, read))

    def _read(
        self,
        handler: zenoh.Handler,
        role: SensorRole,
        typename: str,
        decode: Callable[[bytes], T],
        slot: Latest[T],
    ) -> None:
        while True:
            try:
                sample = handler.recv()
            except zenoh.ZError:  # the subscriber was undeclared: shutting down
                return
            try:
                rosmsg.check_size(len(sample.payload), typename)
                value = decode(sample.payload.to_bytes())
            except Exception as exc:  # any undecodable sample is dropped; the node keeps running
                self.count_malformed(role, exc)
                continue
            slot.put(value, time.monotonic())

    def count_malformed(self, role: SensorRole, why: Exception) -> None:
        """Count a dropped sample of ``role`` (found bad here or, for frames, by an encoder)."""
        with self._malformed_lock:
            self.malformed[role] += 1
        log.debug("dropped a malformed %s sample: %s", role, why)

    def malformed_counts(self) -> dict[str, int]:
        with self._malformed_lock:
            return {role: count for role, count in self.malformed.items()}

    def ages(self, now: float) -> dict[str, float | None]:
        """Seconds since the newest sample of each sensor (None: never received)."""
        ages = {LIDAR: self.lidar.age(now), IMAGE: self.image.age(now), ODOM: self.odom.age(now)}
        default = self.external.get(self.config.topics.external_cmd)
        if default is not None:
            ages[EXTERNAL] = default.age(now)
        return ages

    def close(self) -> None:
        for subscriber in self._subscribers:
            self._ros.undeclare(subscriber)
        for thread in self._threads:
            thread.join(timeout=2.0)
        slots: list[Latest[Any]] = [self.lidar, self.image, self.odom, *self.external.values()]
        for slot in slots:
            slot.close()


def external_topics(config: RuntimeConfig) -> list[str]:
    """The distinct command topics the external planners relay."""
    topics = {
        planner.topic or config.topics.external_cmd
        for planner in config.planners.values()
        if planner.kind == "external"
    }
    return sorted(topics)
