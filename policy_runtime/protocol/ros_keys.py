"""The zenoh key of a robot topic on each robot wire, and the key patterns the ACL grants.

This is the key layout alone (strings in, strings out; no ROS types, no rosbags), so that the
access list (:mod:`.zenoh_access`), which the service writes, and the wires
(:mod:`policy_runtime.wires`), which fill in the type names and hashes, share one definition.
A *topic* here is a ROS topic name without its leading ``/`` (``cmd_vel``, ``move_base/cmd_vel``)
and a *namespace* the robot's prefix without slashes around it (``""`` for none).

- ``ros2dds`` (zenoh-bridge-ros2dds): ``<namespace>/<topic>``, the bridge's namespace as prefix.
- ``ros1`` (zenoh-bridge-ros1): ``<hex(datatype)>/<md5>/<bridge_ns>/<topic>``. Read in
  eclipse-zenoh/zenoh-plugin-ros1, ``zenoh-plugin-ros1/src/ros_to_zenoh_bridge/topic_utilities.rs``
  (commit 16ebad5): ``kedefine!(ros_mapping_format: "${data_type:*}/${md5:*}/${bridge_ns:*}/
  ${topic:**}")`` with ``data_type = hex::encode(datatype.as_bytes())`` (the ROS 1 name,
  ``geometry_msgs/Twist``, as lowercase hex), ``md5`` the ROS 1 md5sum and ``topic`` the name
  with leading and trailing ``/`` trimmed; ``bridge_ns`` is ``Environment::bridge_namespace()``
  (``environment.rs``), whose default is ``*``, the wildcard: a bridge left at its default puts
  and subscribes on keys whose third chunk is literally ``*``, so an empty namespace is ``*`` here.
- ``rmw_zenoh``: ``<domain>/<fully qualified topic>/<dds type>/<RIHS01 hash>``. Read in
  ros2/rmw_zenoh, ``rmw_zenoh_cpp/src/detail/liveliness_utils.cpp`` (``TopicInfo::TopicInfo``,
  commit 3411fde): the domain id, the fully qualified name with its leading and trailing ``/``
  stripped (inner ``/`` kept: ``/bot1/cmd_vel`` is ``bot1/cmd_vel``), the DDS type name
  (``geometry_msgs::msg::dds_::Twist_``) and the type hash string. Graph tokens live under
  ``@ros2_lv/<domain>/`` (:data:`RMW_ZENOH_ADMIN_SPACE`); there names are *mangled*, every ``/``
  replaced by ``%`` (:func:`mangle`).
"""

from __future__ import annotations

import argparse
from typing import Literal, get_args

WireName = Literal["ros2dds", "rmw_zenoh", "ros1"]
"""The robot wires navstudy speaks (``navstudy runtime --ros``)."""
WIRE_NAMES: tuple[WireName, ...] = get_args(WireName)
DEFAULT_WIRE: WireName = "ros2dds"

MAX_DOMAIN_ID = 232
"""The largest ROS 2 domain id (ROS 2's own bound, from the DDS port arithmetic)."""

ROS1_WILDCARD_NAMESPACE = "*"
ROS1_DISCOVERY = "ros1_discovery_info/**"
"""zenoh-bridge-ros1's discovery beacons (``discovery.rs``): bridges put and hear them."""
RMW_ZENOH_ADMIN_SPACE = "@ros2_lv"


def qualified(namespace: str, topic: str) -> str:
    """``namespace/topic``, or ``topic`` without a namespace."""
    return f"{namespace}/{topic}" if namespace else topic


def mangle(name: str) -> str:
    """rmw_zenoh's mangling of a name for a liveliness key: every ``/`` becomes ``%``."""
    return name.replace("/", "%")


def ros2dds_key(namespace: str, topic: str) -> str:
    return qualified(namespace, topic)


def ros1_key(namespace: str, topic: str, datatype: str, md5: str) -> str:
    """``datatype`` in ROS 1 spelling (``sensor_msgs/PointCloud2``)."""
    bridge_ns = namespace or ROS1_WILDCARD_NAMESPACE
    return f"{datatype.encode().hex()}/{md5}/{bridge_ns}/{topic}"


def rmw_zenoh_key(domain: int, namespace: str, topic: str, dds_type: str, type_hash: str) -> str:
    return f"{domain}/{qualified(namespace, topic)}/{dds_type}/{type_hash}"


def topic_pattern(wire: WireName, namespace: str, topic: str, domain: int = 0) -> str:
    """Every key a topic can have on ``wire``, whatever its type: what the ACL grants, so that
    a sample of another type (or md5, or hash) on the same topic is refused all the same."""
    if wire == "ros1":
        return f"*/*/{namespace or ROS1_WILDCARD_NAMESPACE}/{topic}"
    if wire == "rmw_zenoh":
        return f"{domain}/{qualified(namespace, topic)}/*/*"
    return ros2dds_key(namespace, topic)


def graph_patterns(wire: WireName, domain: int = 0) -> tuple[str, ...]:
    """The keys a wire's discovery uses besides the topics: rmw_zenoh's liveliness tokens of
    the ROS graph, zenoh-bridge-ros1's beacons; none for zenoh-bridge-ros2dds."""
    if wire == "rmw_zenoh":
        return (f"{RMW_ZENOH_ADMIN_SPACE}/{domain}/**",)
    if wire == "ros1":
        return (ROS1_DISCOVERY,)
    return ()


def _domain(value: str) -> int:
    try:
        domain = int(value)
    except ValueError:
        domain = -1
    if not 0 <= domain <= MAX_DOMAIN_ID:
        raise argparse.ArgumentTypeError(f"--ros-domain: 0 to {MAX_DOMAIN_ID}, got {value!r}")
    return domain


def add_wire_arguments(parser: argparse.ArgumentParser, *, defaults: bool = True) -> None:
    """``--ros`` and ``--ros-domain``, shared by ``navstudy sim`` and ``navstudy runtime``
    (whose config file has the defaults: there ``defaults`` is False and unset means None)."""
    parser.add_argument(
        "--ros",
        choices=WIRE_NAMES,
        default=DEFAULT_WIRE if defaults else None,
        help="the robot wire: ros2dds (zenoh-bridge-ros2dds, the default), rmw_zenoh (ROS 2 "
        "nodes on rmw_zenoh) or ros1 (zenoh-bridge-ros1)",
    )
    parser.add_argument(
        "--ros-domain",
        type=_domain,
        default=0 if defaults else None,
        metavar="N",
        help="ROS domain id of rmw_zenoh's keys (default 0)",
    )
