"""ROS 2 over DDS behind zenoh-bridge-ros2dds: the key is the topic under the bridge namespace
and the payload the CDR sample as DDS carries it, encapsulation header included.

The bridge is the ROS node, so nothing beyond the samples is declared.
"""

from __future__ import annotations

from policy_runtime import rosmsg
from policy_runtime.protocol.ros_keys import ros2dds_key
from policy_runtime.wires import Wire


class Ros2DdsWire(Wire):
    name = "ros2dds"
    codec = rosmsg.CDR

    def key(self, topic: str, typename: str) -> str:
        return ros2dds_key(self.namespace, topic)


WIRE = Ros2DdsWire
