"""ROS 2 messages as CDR bytes, exactly as zenoh-bridge-ros2dds carries them.

The runtime, the simulator, the tests and the dataset tools all go through this module, so that
there is one definition of what a Twist or a PointCloud2 looks like on the wire. Serialization is
done by ``rosbags`` (no ROS install); payloads include the 4-byte CDR encapsulation header.
Decoding failures of any kind surface as :class:`MessageDecodeError`, so that a long-running node
can count and drop a malformed sample instead of dying on it. Every decode is bounded first:
:data:`MAX_BYTES` gives the largest sample accepted per type, far above what a real sensor sends
and far below what would let one sample cost a subscriber seconds or gigabytes.
"""

from __future__ import annotations

import math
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
_Header = _T["std_msgs/msg/Header"]
_Vector3 = _T["geometry_msgs/msg/Vector3"]
_Point = _T["geometry_msgs/msg/Point"]
_Quaternion = _T["geometry_msgs/msg/Quaternion"]
_Pose = _T["geometry_msgs/msg/Pose"]
_PoseStamped = _T["geometry_msgs/msg/PoseStamped"]
_PoseWithCovariance = _T["geometry_msgs/msg/PoseWithCovariance"]
_Twist = _T[TWIST]
_TwistWithCovariance = _T["geometry_msgs/msg/TwistWithCovariance"]
_PointField = _T["sensor_msgs/msg/PointField"]
_PointCloud2 = _T[POINTCLOUD2]
_CompressedImage = _T[COMPRESSED_IMAGE]
_Odometry = _T[ODOMETRY]
_Path = _T[PATH]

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


def to_time(stamp: float) -> Any:
    """Seconds since the epoch to builtin_interfaces/Time."""
    sec = math.floor(stamp)
    nanosec = round((stamp - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return _Time(sec=int(sec), nanosec=int(nanosec))


def from_time(time: Any) -> float:
    return float(time.sec) + float(time.nanosec) * 1e-9


def header(stamp: float, frame_id: str) -> Any:
    return _Header(stamp=to_time(stamp), frame_id=frame_id)


def yaw_quaternion(yaw: float) -> Any:
    return _Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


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


def deserialize(raw: bytes | bytearray | memoryview, typename: str) -> Any:
    """Deserialize CDR bytes, mapping every failure to :class:`MessageDecodeError`."""
    check_size(len(raw), typename)
    data = bytes(raw) if not isinstance(raw, bytes) else raw
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise MessageDecodeError(f"{typename}: missing or unknown CDR encapsulation header")
    try:
        return TYPESTORE.deserialize_cdr(data, typename)
    except Exception as exc:  # rosbags raises struct, index and value errors alike
        raise MessageDecodeError(f"{typename}: {type(exc).__name__}: {exc}") from exc


def encode_twist(v: float, omega: float) -> bytes:
    msg = _Twist(
        linear=_Vector3(x=float(v), y=0.0, z=0.0), angular=_Vector3(x=0.0, y=0.0, z=float(omega))
    )
    return serialize(msg, TWIST)


def decode_twist(raw: bytes) -> tuple[float, float]:
    """(linear.x, angular.z) of a Twist: a unicycle robot ignores the other four components."""
    msg = deserialize(raw, TWIST)
    v, omega = float(msg.linear.x), float(msg.angular.z)
    if not (math.isfinite(v) and math.isfinite(omega)):
        raise MessageDecodeError(f"{TWIST}: non-finite velocity ({v}, {omega})")
    return v, omega


def encode_pointcloud2(
    points: np.ndarray, stamp: float, frame_id: str = "velodyne", *, extra_intensity: bool = True
) -> bytes:
    """An unorganized cloud (height 1) of float32 x, y, z, intensity, as a VLP-16 driver sends."""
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
        _PointField(name=name, offset=4 * i, datatype=FLOAT32, count=1)
        for i, name in enumerate(names)
    ]
    msg = _PointCloud2(
        header=header(stamp, frame_id),
        height=1,
        width=int(xyz.shape[0]),
        fields=fields,
        is_bigendian=False,
        point_step=step,
        row_step=step * int(xyz.shape[0]),
        data=np.frombuffer(cloud.tobytes(), dtype=np.uint8),
        is_dense=True,
    )
    return serialize(msg, POINTCLOUD2)


def decode_pointcloud2(raw: bytes) -> Any:
    """The PointCloud2 message object; its ``data`` is a uint8 numpy view, not a copy."""
    return deserialize(raw, POINTCLOUD2)


def encode_compressed_image(
    data: bytes, stamp: float, frame_id: str = "camera", fmt: str = "jpeg"
) -> bytes:
    msg = _CompressedImage(
        header=header(stamp, frame_id), format=fmt, data=np.frombuffer(data, dtype=np.uint8)
    )
    return serialize(msg, COMPRESSED_IMAGE)


def decode_compressed_image(raw: bytes) -> Image:
    msg = deserialize(raw, COMPRESSED_IMAGE)
    return Image(
        stamp=from_time(msg.header.stamp),
        frame_id=msg.header.frame_id,
        format=msg.format,
        data=bytes(msg.data),
    )


def encode_odometry(
    stamp: float,
    x: float,
    y: float,
    yaw: float,
    v: float,
    omega: float,
    frame_id: str = "odom",
    child_frame_id: str = "base_link",
) -> bytes:
    pose = _PoseWithCovariance(
        pose=_Pose(position=_Point(x=float(x), y=float(y), z=0.0), orientation=yaw_quaternion(yaw)),
        covariance=np.zeros(36, dtype=np.float64),
    )
    twist = _TwistWithCovariance(
        twist=_Twist(
            linear=_Vector3(x=float(v), y=0.0, z=0.0),
            angular=_Vector3(x=0.0, y=0.0, z=float(omega)),
        ),
        covariance=np.zeros(36, dtype=np.float64),
    )
    msg = _Odometry(
        header=header(stamp, frame_id), child_frame_id=child_frame_id, pose=pose, twist=twist
    )
    return serialize(msg, ODOMETRY)


def decode_odometry(raw: bytes) -> Odom:
    msg = deserialize(raw, ODOMETRY)
    pose = msg.pose.pose
    odom = Odom(
        stamp=from_time(msg.header.stamp),
        x=float(pose.position.x),
        y=float(pose.position.y),
        yaw=quaternion_yaw(pose.orientation),
        v=float(msg.twist.twist.linear.x),
        omega=float(msg.twist.twist.angular.z),
    )
    if not all(math.isfinite(value) for value in (odom.x, odom.y, odom.yaw, odom.v, odom.omega)):
        raise MessageDecodeError(f"{ODOMETRY}: non-finite pose or velocity")
    return odom


def encode_path(waypoints: np.ndarray, stamp: float, frame_id: str = "base_link") -> bytes:
    """Waypoints ``(K, 2)`` in ``frame_id`` as nav_msgs/Path, for RViz."""
    hdr = header(stamp, frame_id)
    poses = [
        _PoseStamped(
            header=hdr,
            pose=_Pose(
                position=_Point(x=float(px), y=float(py), z=0.0), orientation=yaw_quaternion(0.0)
            ),
        )
        for px, py in np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    ]
    return serialize(_Path(header=hdr, poses=poses), PATH)


def decode_path(raw: bytes) -> np.ndarray:
    msg = deserialize(raw, PATH)
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], dtype=np.float64)
