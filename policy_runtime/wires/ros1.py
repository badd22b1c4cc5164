"""ROS 1 behind zenoh-bridge-ros1: ROS 1 serialisation, and the type and its md5 in the key.

Bytes are rosbags' ROS 1 serialisation with the ROS 1 (Noetic) typestore, whose definitions are
ROS 1's own (``std_msgs/Header`` with ``seq``), without TCPROS's 4-byte length prefix: the bridge
puts ``rosrust::RawMessage.0`` (``abstract_bridge.rs``, ``publisher.put(msg.0)``), and rosrust's
``RosMsg::decode_slice`` skips the prefix before ``RawMessage::decode`` keeps the rest. The md5
sums come from the same definitions (``generate_msgdef``), computed once per type, never written
down. The key layout is
:func:`policy_runtime.protocol.ros_keys.ros1_key` (read in the bridge's ``topic_utilities.rs``).

Nothing beyond the samples is declared: with its default bridging mode (``auto``) the bridge
bridges every topic that a ROS 1 node on its master publishes or subscribes, so a Jackal's base
controller subscribing ``/cmd_vel`` makes the bridge subscribe the key the runtime puts on. Its
discovery beacons (``ros1_discovery_info/**``) are only between bridges.
"""

from __future__ import annotations

import functools
from typing import Any

from rosbags.typesys import Stores, get_typestore

from policy_runtime import rosmsg
from policy_runtime.protocol.ros_keys import ros1_key
from policy_runtime.wires import Wire

TYPESTORE = get_typestore(Stores.ROS1_NOETIC)


def _serialize(msg: Any, typename: str) -> bytes:
    return bytes(TYPESTORE.serialize_ros1(msg, typename))


def _deserialize(raw: bytes | bytearray | memoryview, typename: str) -> Any:
    return rosmsg.guarded_deserialize(TYPESTORE.deserialize_ros1, raw, typename)


CODEC = rosmsg.Codec(TYPESTORE, _serialize, _deserialize)


def ros1_name(typename: str) -> str:
    """``sensor_msgs/msg/PointCloud2`` as ROS 1 writes it: ``sensor_msgs/PointCloud2``."""
    package, _, name = typename.rpartition("/")
    return f"{package.removesuffix('/msg')}/{name}"


@functools.cache
def md5sum(typename: str) -> str:
    """The ROS 1 md5 of ``typename``, from its definition in the ROS 1 typestore."""
    _definition, digest = TYPESTORE.generate_msgdef(typename, ros_version=1)
    return str(digest)


class Ros1Wire(Wire):
    name = "ros1"
    codec = CODEC

    def key(self, topic: str, typename: str) -> str:
        return ros1_key(self.namespace, topic, ros1_name(typename), md5sum(typename))


WIRE = Ros1Wire
