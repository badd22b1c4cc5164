"""Writing demonstrations as bags in SCAND's layout (ROS 1, or ROS 2 for tests of both readers).

``navstudy sim-record`` writes the simulator's episodes through this class, and the tests write
their small bags through it, so that both go through exactly the reader real SCAND bags go through.
The joystick is written with the inverse of SCAND's mapping, so labels come back through the same
code as a human demonstrator's. ``/tf_static`` (stream ``"tf_static"``) carries the sensor mounts,
so that ``navstudy dataset build`` finds the extrinsics in the bag as it does in a real one.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from policy_runtime.training.extrinsics import DEFAULT_BASE_FRAME, TF_STATIC_TOPIC
from policy_runtime.training.profiles import SCAND_SPOT, TopicProfile
from policy_runtime.transforms import matrix_quaternion

Storage = Literal["ros1", "ros2"]
Stream = Literal["lidar", "image", "odom", "joy", "cmd_vel", "tf_static"]
_TYPES: dict[Stream, str] = {
    "lidar": "sensor_msgs/msg/PointCloud2",
    "image": "sensor_msgs/msg/CompressedImage",
    "odom": "nav_msgs/msg/Odometry",
    "joy": "sensor_msgs/msg/Joy",
    "cmd_vel": "geometry_msgs/msg/Twist",
    "tf_static": "tf2_msgs/msg/TFMessage",
}
_FLOAT32 = 7
# rosbags' ROS 1 store lacks tf2_msgs: its definition (md5 94810edda583a504dfda3829e70d7eec).
_TF_MESSAGE_DEFINITION = "geometry_msgs/TransformStamped[] transforms"


class DemonstrationBagWriter:
    """A bag with the profile's topics; ``streams`` picks which of them it gets (tests leave one
    out). Use as a context manager; every ``write_*`` takes the stamp in seconds, which is both the
    header stamp and the bag's record time."""

    def __init__(
        self,
        path: Path,
        storage: Storage = "ros1",
        profile: TopicProfile = SCAND_SPOT,
        streams: tuple[Stream, ...] = ("lidar", "image", "odom", "joy"),
        cmd_vel_topic: str = "/cmd_vel",
    ) -> None:
        if storage == "ros1":
            from rosbags.rosbag1 import Writer

            self._store = get_typestore(Stores.ROS1_NOETIC)
            self._store.register(get_types_from_msg(_TF_MESSAGE_DEFINITION, _TYPES["tf_static"]))
            self._writer: Any = Writer(path)
            self._serialize = self._store.serialize_ros1
        else:
            from rosbags.rosbag2 import Writer as Writer2

            self._store = get_typestore(Stores.ROS2_HUMBLE)
            self._writer = Writer2(path, version=9)
            self._serialize = self._store.serialize_cdr
        self.storage = storage
        self.profile = profile
        topics: dict[Stream, str | None] = {
            "lidar": profile.lidar_topic,
            "image": profile.image_topic,
            "odom": profile.odom_topic,
            "joy": profile.joy_topic,
            "cmd_vel": cmd_vel_topic,
            "tf_static": TF_STATIC_TOPIC,
        }
        self._topics = {stream: topics[stream] for stream in streams}
        self._connections: dict[Stream, Any] = {}
        self._seq = 0

    def __enter__(self) -> DemonstrationBagWriter:
        self._writer.open()
        for stream, topic in self._topics.items():
            if topic is None:
                raise ValueError(f"profile {self.profile.name!r} has no topic for {stream}")
            latched = {"latching": 1} if stream == "tf_static" and self.storage == "ros1" else {}
            self._connections[stream] = self._writer.add_connection(
                topic, _TYPES[stream], typestore=self._store, **latched
            )
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._writer.close()

    def write_scan(self, stamp: float, points: np.ndarray, frame_id: str = "velodyne") -> None:
        cloud = np.zeros((len(points), 4), dtype="<f4")
        cloud[:, :3] = np.asarray(points, dtype=np.float32)[:, :3]
        fields = [
            self._type("sensor_msgs/msg/PointField")(
                name=n, offset=4 * i, datatype=_FLOAT32, count=1
            )
            for i, n in enumerate(("x", "y", "z", "intensity"))
        ]
        msg = self._type(_TYPES["lidar"])(
            header=self._header(stamp, frame_id),
            height=1,
            width=len(cloud),
            fields=fields,
            is_bigendian=False,
            point_step=16,
            row_step=16 * len(cloud),
            data=np.frombuffer(cloud.tobytes(), dtype=np.uint8),
            is_dense=True,
        )
        self._write("lidar", stamp, msg)

    def write_frame(self, stamp: float, jpeg: bytes, frame_id: str = "camera") -> None:
        msg = self._type(_TYPES["image"])(
            header=self._header(stamp, frame_id), format="jpeg", data=np.frombuffer(jpeg, np.uint8)
        )
        self._write("image", stamp, msg)

    def write_odom(
        self, stamp: float, x: float, y: float, yaw: float, v: float, omega: float
    ) -> None:
        t = self._type
        vector = t("geometry_msgs/msg/Vector3")
        twist = t("geometry_msgs/msg/Twist")(
            linear=vector(x=float(v), y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=float(omega))
        )
        pose = t("geometry_msgs/msg/Pose")(
            position=t("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=0.0),
            orientation=t("geometry_msgs/msg/Quaternion")(
                x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2))
            ),
        )
        msg = t(_TYPES["odom"])(
            header=self._header(stamp, "odom"),
            child_frame_id="base_link",
            pose=t("geometry_msgs/msg/PoseWithCovariance")(pose=pose, covariance=np.zeros(36)),
            twist=t("geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=np.zeros(36)),
        )
        self._write("odom", stamp, msg)

    def write_joystick(self, stamp: float, v: float, omega: float) -> None:
        """The Joy message a SCAND demonstrator's stick gives for (v, omega)."""
        self.write_axes(stamp, self.profile.joystick.axes_for(v, omega))

    def write_axes(self, stamp: float, axes: list[float]) -> None:
        msg = self._type(_TYPES["joy"])(
            header=self._header(stamp, ""),
            axes=np.asarray(axes, dtype=np.float32),
            buttons=np.zeros(11, dtype=np.int32),
        )
        self._write("joy", stamp, msg)

    def write_cmd_vel(self, stamp: float, v: float, omega: float) -> None:
        vector = self._type("geometry_msgs/msg/Vector3")
        msg = self._type(_TYPES["cmd_vel"])(
            linear=vector(x=float(v), y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=float(omega))
        )
        self._write("cmd_vel", stamp, msg)

    def write_static_transforms(
        self,
        stamp: float,
        mounts: Mapping[str, np.ndarray],
        parent: str = DEFAULT_BASE_FRAME,
    ) -> None:
        """One ``/tf_static`` message: each frame's 4x4 frame-to-``parent`` transform, as
        robot_state_publisher sends a URDF's fixed joints."""
        t = self._type
        transforms = []
        for child, matrix in mounts.items():
            x, y, z = (float(v) for v in np.asarray(matrix)[:3, 3])
            qx, qy, qz, qw = matrix_quaternion(np.asarray(matrix)[:3, :3])
            transforms.append(
                t("geometry_msgs/msg/TransformStamped")(
                    header=self._header(stamp, parent),
                    child_frame_id=child,
                    transform=t("geometry_msgs/msg/Transform")(
                        translation=t("geometry_msgs/msg/Vector3")(x=x, y=y, z=z),
                        rotation=t("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw),
                    ),
                )
            )
        self._write("tf_static", stamp, t(_TYPES["tf_static"])(transforms=transforms))

    def _type(self, name: str) -> Any:
        return self._store.types[name]

    def _header(self, stamp: float, frame_id: str) -> Any:
        sec = int(np.floor(stamp))
        time = self._type("builtin_interfaces/msg/Time")(
            sec=sec, nanosec=min(round((stamp - sec) * 1e9), 999_999_999)
        )
        header = self._type("std_msgs/msg/Header")
        if self.storage == "ros1":
            self._seq += 1
            return header(seq=self._seq, stamp=time, frame_id=frame_id)
        return header(stamp=time, frame_id=frame_id)

    def _write(self, stream: Stream, stamp: float, msg: Any) -> None:
        if stream not in self._connections:
            return  # a stream this bag leaves out
        data = self._serialize(msg, _TYPES[stream])
        self._writer.write(self._connections[stream], round(stamp * 1e9), data)
