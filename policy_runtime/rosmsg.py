"""ROS messages as bytes: CDR exactly as zenoh-bridge-ros2dds and rmw_zenoh carry it, and (through
a :class:`Codec` of the ROS 1 wire) ROS 1 serialisation.

The runtime, the simulator, the tests and the dataset tools all go through this module, so that
there is one definition of what a Twist or a PointCloud2 looks like on the wire. Serialization is
done by ``rosbags`` (no ROS install); CDR payloads include the 4-byte encapsulation header.
Decoding failures of any kind surface as :class:`MessageDecodeError`, so that a long-running node
can count and drop a malformed sample instead of dying on it. Every decode is bounded first:
:data:`MAX_BYTES` gives the largest sample accepted per type, far above what a real sensor sends
and far below what would let one sample cost a subscriber seconds or gigabytes.

The messages are built and read by a :class:`Codec`, which takes its types from a typestore and
its bytes from a serializer, so that one set of encoders serves every robot wire
(:mod:`policy_runtime.wires`): the module-level functions are the CDR codec's (:data:`CDR`), and
a ROS 1 codec builds the same messages from rosbags' ROS 1 types (whose ``Header`` has ``seq``).
Decoders read only fields that ROS 1 and ROS 2 share.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)

TWIST = "geometry_msgs/msg/Twist"
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
ODOMETRY = "nav_msgs/msg/Odometry"
PATH = "nav_msgs/msg/Path"

_T = TYPESTORE.types
_Time = _T["builtin_interfaces/msg/Time"]
_Quaternion = _T["geometry_msgs/msg/Quaternion"]

FLOAT32 = 7
FLOAT64 = 8

_KIB, _MIB = 1024, 1024 * 1024
MAX_BYTES: dict[str, int] = {
    TWIST: 1 * _KIB,  # 52 bytes
    ODOMETRY: 64 * _KIB,  # about 700 bytes plus two frame ids
    POINTCLOUD2: 16 * _MIB,  # a VLP-16 scan is 0.5 MB, a 128-beam Ouster's about 12 MB
    COMPRESSED_IMAGE: 8 * _MIB,  # a 1080p JPEG is well under 1 MB
    PATH: 1 * _MIB,  # a plan of a few waypoints; RViz paths of some thousand poses
}
"""Largest CDR sample :func:`deserialize` accepts, per type name."""


class MessageDecodeError(ValueError):
    """A payload that is not a valid CDR sample of the expected type."""


@dataclass(frozen=True)
class Odom:
    """The part of nav_msgs/Odometry that navigation needs: planar pose and body velocities."""

    stamp: float
    x: float
    y: float
    yaw: float
    v: float
    omega: float


@dataclass(frozen=True)
class Image:
    """A compressed camera frame; ``format`` as ROS writes it (``jpeg``, ``rgb8; jpeg``)."""

    stamp: float
    frame_id: str
    format: str
    data: bytes


def to_time(stamp: float, time_type: Any = _Time) -> Any:
    """Seconds since the epoch to builtin_interfaces/Time (of ``time_type``'s typestore)."""
    sec = math.floor(stamp)
    nanosec = round((stamp - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return time_type(sec=int(sec), nanosec=int(nanosec))


def from_time(time: Any) -> float:
    return float(time.sec) + float(time.nanosec) * 1e-9


def yaw_quaternion(yaw: float, quaternion: Any = _Quaternion) -> Any:
    return quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def quaternion_yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def serialize(msg: Any, typename: str) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(msg, typename))


def check_size(size: int, typename: str) -> None:
    """Refuse a sample of ``size`` bytes larger than :data:`MAX_BYTES` allows for its type
    (callers that hold a zenoh payload call it before copying the bytes out)."""
    limit = MAX_BYTES.get(typename)
    if limit is not None and size > limit:
        raise MessageDecodeError(f"{typename}: {size} bytes, more than the {limit} allowed")


def _deserialize_cdr(data: bytes, typename: str) -> Any:
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise MessageDecodeError(f"{typename}: missing or unknown CDR encapsulation header")
    return TYPESTORE.deserialize_cdr(data, typename)


def deserialize(raw: bytes | bytearray | memoryview, typename: str) -> Any:
    """Deserialize CDR bytes, mapping every failure to :class:`MessageDecodeError`."""
    return guarded_deserialize(_deserialize_cdr, raw, typename)


def guarded_deserialize(
    deserializer: Callable[[bytes, str], Any], raw: bytes | bytearray | memoryview, typename: str
) -> Any:
    """``deserializer(raw, typename)`` after the size bound, every failure mapped to
    :class:`MessageDecodeError` (the one place a wire's deserializer is made safe to call)."""
    check_size(len(raw), typename)
    data = bytes(raw) if not isinstance(raw, bytes) else raw
    try:
        return deserializer(data, typename)
    except MessageDecodeError:
        raise
    except Exception as exc:  # rosbags raises struct, index and value errors alike
        raise MessageDecodeError(f"{typename}: {type(exc).__name__}: {exc}") from exc


class Codec:
    """The messages navstudy exchanges with a robot, built from one typestore's types and turned
    into bytes by one wire's serializer.

    ``serialize(msg, typename)`` gives the payload; ``deserialize(raw, typename)`` reads one and
    raises :class:`MessageDecodeError` for anything it cannot read (see
    :func:`guarded_deserialize`). A ``std_msgs/Header`` gets ``seq = 0`` where the typestore's
    Header has one (ROS 1): the ROS 1 bridge and the nodes behind it ignore it.
    """

    def __init__(
        self,
        typestore: Any,
        serialize: Callable[[Any, str], bytes],
        deserialize: Callable[[bytes | bytearray | memoryview, str], Any],
    ) -> None:
        self.typestore = typestore
        self.serialize = serialize
        self.deserialize = deserialize
        types = typestore.types
        self._time = types["builtin_interfaces/msg/Time"]
        self._header = types["std_msgs/msg/Header"]
        self._header_seq = "seq" in self._header.__dataclass_fields__
        self._vector3 = types["geometry_msgs/msg/Vector3"]
        self._point = types["geometry_msgs/msg/Point"]
        self._quaternion = types["geometry_msgs/msg/Quaternion"]
        self._pose = types["geometry_msgs/msg/Pose"]
        self._pose_stamped = types["geometry_msgs/msg/PoseStamped"]
        self._pose_cov = types["geometry_msgs/msg/PoseWithCovariance"]
        self._twist = types[TWIST]
        self._twist_cov = types["geometry_msgs/msg/TwistWithCovariance"]
        self._point_field = types["sensor_msgs/msg/PointField"]
        self._cloud = types[POINTCLOUD2]
        self._image = types[COMPRESSED_IMAGE]
        self._odometry = types[ODOMETRY]
        self._path = types[PATH]

    def header(self, stamp: float, frame_id: str) -> Any:
        time = to_time(stamp, self._time)
        if self._header_seq:
            return self._header(seq=0, stamp=time, frame_id=frame_id)
        return self._header(stamp=time, frame_id=frame_id)

    def _planar_twist(self, v: float, omega: float) -> Any:
        return self._twist(
            linear=self._vector3(x=float(v), y=0.0, z=0.0),
            angular=self._vector3(x=0.0, y=0.0, z=float(omega)),
        )

    def encode_twist(self, v: float, omega: float) -> bytes:
        return self.serialize(self._planar_twist(v, omega), TWIST)

    def decode_twist(self, raw: bytes) -> tuple[float, float]:
        """(linear.x, angular.z) of a Twist: a unicycle robot ignores the other four components."""
        msg = self.deserialize(raw, TWIST)
        v, omega = float(msg.linear.x), float(msg.angular.z)
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise MessageDecodeError(f"{TWIST}: non-finite velocity ({v}, {omega})")
        return v, omega

    def encode_pointcloud2(
        self,
        points: np.ndarray,
        stamp: float,
        frame_id: str = "velodyne",
        *,
        extra_intensity: bool = True,
    ) -> bytes:
        """An unorganized cloud (height 1) of float32 x, y, z, intensity, as a VLP-16 sends."""
        xyz = np.asarray(points, dtype=np.float32)
        if xyz.ndim != 2 or xyz.shape[1] < 3:
            raise ValueError(f"points must have shape (N, >=3), got {xyz.shape}")
        names = ["x", "y", "z"] + (["intensity"] if extra_intensity else [])
        cloud = np.zeros((xyz.shape[0], len(names)), dtype="<f4")
        cloud[:, :3] = xyz[:, :3]
        if extra_intensity and xyz.shape[1] > 3:
            cloud[:, 3] = xyz[:, 3]
        step = 4 * len(names)
        fields = [
            self._point_field(name=name, offset=4 * i, datatype=FLOAT32, count=1)
            for i, name in enumerate(names)
        ]
        msg = self._cloud(
            header=self.header(stamp, frame_id),
            height=1,
            width=int(xyz.shape[0]),
            fields=fields,
            is_bigendian=False,
            point_step=step,
            row_step=step * int(xyz.shape[0]),
            data=np.frombuffer(cloud.tobytes(), dtype=np.uint8),
            is_dense=True,
        )
        return self.serialize(msg, POINTCLOUD2)

    def decode_pointcloud2(self, raw: bytes) -> Any:
        """The PointCloud2 message object; its ``data`` is a uint8 numpy view, not a copy."""
        return self.deserialize(raw, POINTCLOUD2)

    def encode_compressed_image(
        self, data: bytes, stamp: float, frame_id: str = "camera", fmt: str = "jpeg"
    ) -> bytes:
        msg = self._image(
            header=self.header(stamp, frame_id),
            format=fmt,
            data=np.frombuffer(data, dtype=np.uint8),
        )
        return self.serialize(msg, COMPRESSED_IMAGE)

    def decode_compressed_image(self, raw: bytes) -> Image:
        msg = self.deserialize(raw, COMPRESSED_IMAGE)
        return Image(
            stamp=from_time(msg.header.stamp),
            frame_id=msg.header.frame_id,
            format=msg.format,
            data=bytes(msg.data),
        )

    def encode_odometry(
        self,
        stamp: float,
        x: float,
        y: float,
        yaw: float,
        v: float,
        omega: float,
        frame_id: str = "odom",
        child_frame_id: str = "base_link",
    ) -> bytes:
        pose = self._pose_cov(
            pose=self._pose(
                position=self._point(x=float(x), y=float(y), z=0.0),
                orientation=yaw_quaternion(yaw, self._quaternion),
            ),
            covariance=np.zeros(36, dtype=np.float64),
        )
        twist = self._twist_cov(
            twist=self._planar_twist(v, omega), covariance=np.zeros(36, dtype=np.float64)
        )
        msg = self._odometry(
            header=self.header(stamp, frame_id),
            child_frame_id=child_frame_id,
            pose=pose,
            twist=twist,
        )
        return self.serialize(msg, ODOMETRY)

    def decode_odometry(self, raw: bytes) -> Odom:
        msg = self.deserialize(raw, ODOMETRY)
        pose = msg.pose.pose
        odom = Odom(
            stamp=from_time(msg.header.stamp),
            x=float(pose.position.x),
            y=float(pose.position.y),
            yaw=quaternion_yaw(pose.orientation),
            v=float(msg.twist.twist.linear.x),
            omega=float(msg.twist.twist.angular.z),
        )
        values = (odom.x, odom.y, odom.yaw, odom.v, odom.omega)
        if not all(math.isfinite(value) for value in values):
            raise MessageDecodeError(f"{ODOMETRY}: non-finite pose or velocity")
        return odom

    def encode_path(
        self, waypoints: np.ndarray, stamp: float, frame_id: str = "base_link"
    ) -> bytes:
        """Waypoints ``(K, 2)`` in ``frame_id`` as nav_msgs/Path, for RViz."""
        hdr = self.header(stamp, frame_id)
        poses = [
            self._pose_stamped(
                header=hdr,
                pose=self._pose(
                    position=self._point(x=float(px), y=float(py), z=0.0),
                    orientation=yaw_quaternion(0.0, self._quaternion),
                ),
            )
            for px, py in np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
        ]
        return self.serialize(self._path(header=hdr, poses=poses), PATH)

    def decode_path(self, raw: bytes) -> np.ndarray:
        msg = self.deserialize(raw, PATH)
        return np.array(
            [[p.pose.position.x, p.pose.position.y] for p in msg.poses], dtype=np.float64
        )


CDR = Codec(TYPESTORE, serialize, deserialize)
"""ROS 2 messages in CDR with the encapsulation header (zenoh-bridge-ros2dds, rmw_zenoh)."""

header = CDR.header
encode_twist = CDR.encode_twist
decode_twist = CDR.decode_twist
encode_pointcloud2 = CDR.encode_pointcloud2
decode_pointcloud2 = CDR.decode_pointcloud2
encode_compressed_image = CDR.encode_compressed_image
decode_compressed_image = CDR.decode_compressed_image
encode_odometry = CDR.encode_odometry
decode_odometry = CDR.decode_odometry
encode_path = CDR.encode_path
decode_path = CDR.decode_path
