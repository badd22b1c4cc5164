"""The runtime on rmw_zenoh against zenoh-ros2-sdk, an rmw_zenoh implementation no one here wrote.

zenoh-ros2-sdk (PyPI; a dev dependency) plays the robot's ROS 2 nodes: it publishes PointCloud2
on ``/velodyne_points`` and Odometry on ``/odom`` as an rmw_zenoh node does (keys, CDR,
attachments, graph tokens) and subscribes to ``/cmd_vel``. The runtime must hear its sensors,
it must hear the runtime's commands, its keys must be ours, and its discovery (what ``ros2 topic
info`` would print) must show the runtime's node publishing ``cmd_vel``.

The SDK computes type hashes from ``.msg`` files, which it clones from git unless it has them
(no network here), and a definition missing a dependency gives another hash: it gets every
definition, written from rosbags' ROS 2 typestore, before its first use. It keeps one process-wide
session and registry; the session is closed at the end.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh
import zenoh_ros2_sdk as sdk
from zenoh_ros2_sdk import discovery

from policy_runtime import rosmsg
from policy_runtime.node.config import parse_config
from policy_runtime.node.node import NODE_NAME, RuntimeNode
from policy_runtime.protocol.zenoh_config import loopback_config
from testkit.processes import free_port

TIMEOUT_S = 10.0
DOMAIN = 4
SEPARATOR = "=" * 80 + "\n"


def write_definitions(folder: Path, typenames: tuple[str, ...]) -> None:
    """``<folder>/<package>/msg/<Name>.msg`` for ``typenames`` and everything they use, split
    out of rosbags' concatenated definitions (``MSG: pkg/Name`` sections)."""
    for typename in typenames:
        text, _ = rosmsg.TYPESTORE.generate_msgdef(typename, ros_version=2)
        main, *others = text.split(SEPARATOR)
        package, _, name = typename.split("/")
        sections = {f"{package}/{name}": main}
        for other in others:
            header, _, body = other.partition("\n")
            sections[header.removeprefix("MSG: ")] = body
        for qualified, body in sections.items():
            package, name = qualified.split("/")
            path = folder / package / "msg" / f"{name}.msg"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(body)


@pytest.fixture
def runtime(tmp_path: Path) -> Iterator[tuple[RuntimeNode, int]]:
    port = free_port()
    write_definitions(tmp_path, (rosmsg.TWIST, rosmsg.POINTCLOUD2, rosmsg.ODOMETRY))
    registry = sdk.get_registry(str(tmp_path))  # the SDK's one registry, before its first use
    assert registry.messages_dir == tmp_path, "the SDK's registry was made elsewhere before"
    listen = zenoh.Config.from_json5(loopback_config(listen=[f"tcp/127.0.0.1:{port}"]))
    config = parse_config({"ros": "rmw_zenoh", "ros_domain": DOMAIN, "control_rate_hz": 20})
    with RuntimeNode("jackal1", config, listen) as node:
        yield node, port


def test_the_sdk_and_the_runtime_hear_each_other_and_agree_on_keys(
    runtime: tuple[RuntimeNode, int],
) -> None:
    node, port = runtime
    on = node.ros.wire
    commands: list[tuple[float, float]] = []
    commanded = threading.Event()

    def on_twist(msg: Any) -> None:
        commands.append((msg.linear.x, msg.angular.z))
        commanded.set()

    where = {"domain_id": DOMAIN, "router_port": port}
    cloud = sdk.ROS2Publisher("/velodyne_points", rosmsg.POINTCLOUD2, **where)
    session = cloud.session_mgr
    try:
        odom = sdk.ROS2Publisher("/odom", rosmsg.ODOMETRY, **where)
        cmd_vel = sdk.ROS2Subscriber("/cmd_vel", rosmsg.TWIST, on_twist, **where)
        assert cloud.keyexpr == on.key("velodyne_points", rosmsg.POINTCLOUD2)
        assert odom.keyexpr == on.key("odom", rosmsg.ODOMETRY)
        assert cmd_vel.keyexpr == on.key("cmd_vel", rosmsg.TWIST)

        types = session.store.types
        header = types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="velodyne"
        )
        fields = [
            types["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1)
            for i, n in enumerate("xyz")
        ]
        points = np.array([[3.0, 0.0, 0.0], [0.0, 3.0, 0.2]], dtype="<f4")
        pose = types["geometry_msgs/msg/PoseWithCovariance"](
            pose=types["geometry_msgs/msg/Pose"](
                position=types["geometry_msgs/msg/Point"](x=1.5, y=0.0, z=0.0),
                orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            covariance=np.zeros(36),
        )
        vector = types["geometry_msgs/msg/Vector3"]
        twist = types["geometry_msgs/msg/TwistWithCovariance"](
            twist=types["geometry_msgs/msg/Twist"](
                linear=vector(x=0.0, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.0)
            ),
            covariance=np.zeros(36),
        )
        hub = node.hub
        deadline = time.monotonic() + TIMEOUT_S
        while hub.lidar.get()[0] is None or hub.odom.get()[0] is None:
            assert time.monotonic() < deadline, "the runtime never heard the SDK's sensors"
            _, _, seq = hub.odom.get()
            cloud.publish(
                header=header,
                height=1,
                width=2,
                fields=fields,
                is_bigendian=False,
                point_step=12,
                row_step=24,
                data=np.frombuffer(points.tobytes(), np.uint8),
                is_dense=True,
            )
            odom.publish(header=header, child_frame_id="base_link", pose=pose, twist=twist)
            hub.odom.wait_newer(seq, 0.1)
        assert hub.odom.get()[0] == rosmsg.Odom(1.0, 1.5, 0.0, 0.0, 0.0, 0.0)
        assert hub.lidar.get()[0].points.tolist() == points.tolist()
        assert hub.malformed_counts() == dict.fromkeys(hub.malformed, 0)

        assert commanded.wait(TIMEOUT_S), "the SDK never heard the runtime's cmd_vel"
        assert commands[0] == (0.0, 0.0)  # idle: zero Twists at the control rate

        info = discovery.get_topic_info("/cmd_vel", verbose=True, timeout=2.0, **where)
        assert info is not None and info.topic_types == [rosmsg.TWIST]
        assert [(p.node_name, p.node_namespace) for p in info.publishers] == [(NODE_NAME, "/")]
        assert info.subscriber_count == 1  # the SDK's own
        listed = dict(discovery.get_topic_names_and_types(timeout=2.0, **where))
        assert listed["/navstudy/plan"] == ["nav_msgs/msg/Path"]
        assert listed["/velodyne_points"] == [rosmsg.POINTCLOUD2]
    finally:
        session.close()  # the SDK's one session: its publishers and tokens go with it
