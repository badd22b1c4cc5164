"""ROS 2 on rmw_zenoh, no bridge: the runtime and the simulator are ROS 2 nodes themselves.

What rmw_zenoh expects of a node, as read in ros2/rmw_zenoh (``rmw_zenoh_cpp/src/detail/``):

- **Keys** (``liveliness_utils.cpp``, ``TopicInfo``): ``<domain>/<fully qualified topic>/<DDS
  type>/<type hash>``, :func:`policy_runtime.protocol.ros_keys.rmw_zenoh_key`. The DDS type of
  ``pkg/msg/Name`` is ``pkg::msg::dds_::Name_``; the hash is the RIHS01 hash of the type
  description, computed by rosbags (``hash_rihs01``) from the ROS 2 typestore's definitions.
- **Payload**: the CDR sample with its encapsulation header, as zenoh-bridge-ros2dds carries it
  (:data:`policy_runtime.rosmsg.CDR`).
- **Attachment** (``attachment_helpers.cpp``, ``AttachmentData::serialize_to_zbytes``): every
  sample carries zenoh-ext serialisation of ``int64 sequence_number``, ``int64
  source_timestamp`` (ns since the epoch) and the 16-byte ``source_gid`` (a byte array, so its
  length 16 as a LEB128 varint, then the bytes); rmw_zenoh's subscriptions drop samples without
  one. zenoh-python's ``zenoh.ext.z_serialize`` writes exactly that for ``(Int64, Int64,
  bytes)``. The sequence number starts at 1, per publisher.
- **Graph tokens** (``liveliness_utils.cpp``, ``Entity::Entity``): a liveliness token per node,
  ``@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<name>``, and per publisher
  (``MP``) and subscription (``MS``) the node's key with the entity id, then ``/<topic>/<type>/
  <hash>/<qos>``; names mangled (``/`` to ``%``, an empty namespace or enclave is ``%``), the
  QoS written as ``qos_to_keyexpr`` does, empty where it is the default (reliable, volatile,
  keep last 10): ``::,:,:,:,,``. With them ``ros2 node list`` and ``ros2 topic info`` on the robot
  show the runtime and its publishers.

rmw_zenoh derives a gid from the XXH3-128 hash of the entity's token; XXH3 is not in the
standard library, so the gid here is a BLAKE2b-128 of the same token: equally unique and stable,
and only ever compared for equality by the receivers.
"""

from __future__ import annotations

import hashlib
import itertools
import threading
import time
from typing import Any

import zenoh
import zenoh.ext

from policy_runtime import rosmsg
from policy_runtime.protocol.ros_keys import RMW_ZENOH_ADMIN_SPACE, mangle, rmw_zenoh_key
from policy_runtime.wires import Publisher, Wire, WireNode

DEFAULT_QOS = "::,:,:,:,,"
"""rmw_zenoh's QoS field of a token for the default profile (every component left empty)."""
GID_BYTES = 16
ENCLAVE = "/"


def dds_type(typename: str) -> str:
    """``geometry_msgs/msg/Twist`` to the DDS name rmw_zenoh keys on:
    ``geometry_msgs::msg::dds_::Twist_``."""
    package, kind, name = typename.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def type_hash(typename: str) -> str:
    """The RIHS01 hash of ``typename`` in the ROS 2 typestore (``RIHS01_<64 hex>``)."""
    return str(rosmsg.TYPESTORE.hash_rihs01(typename))


def attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """The per-sample attachment rmw_zenoh writes and requires (see the module docstring)."""
    if len(gid) != GID_BYTES:
        raise ValueError(f"gid: {GID_BYTES} bytes, got {len(gid)}")
    fields = (zenoh.ext.Int64(sequence_number), zenoh.ext.Int64(source_timestamp_ns), gid)
    return bytes(zenoh.ext.z_serialize(fields).to_bytes())


def gid(token: str) -> bytes:
    return hashlib.blake2b(token.encode(), digest_size=GID_BYTES).digest()


class RmwZenohWire(Wire):
    name = "rmw_zenoh"
    codec = rosmsg.CDR

    def key(self, topic: str, typename: str) -> str:
        return rmw_zenoh_key(
            self.domain, self.namespace, topic, dds_type(typename), type_hash(typename)
        )

    def open(self, session: zenoh.Session, node_name: str) -> WireNode:
        return RmwZenohNode(self, session, node_name)


class RmwZenohPublisher:
    """A zenoh publisher that attaches rmw_zenoh's attachment to every sample."""

    def __init__(self, publisher: zenoh.Publisher, gid: bytes) -> None:
        self._publisher = publisher
        self._gid = gid
        self._sequence = itertools.count(1)
        self._lock = threading.Lock()  # sequence numbers leave in the order they were taken

    def put(self, payload: bytes) -> None:
        with self._lock:
            extra = attachment(next(self._sequence), time.time_ns(), self._gid)
            self._publisher.put(payload, attachment=extra)

    def undeclare(self) -> None:
        self._publisher.undeclare()


class RmwZenohNode(WireNode):
    """A ROS 2 node on rmw_zenoh: its node token at once, an endpoint token per publisher and
    subscription, undeclared with them."""

    def __init__(self, wire: Wire, session: zenoh.Session, node_name: str) -> None:
        super().__init__(wire, session, node_name)
        self._ids = itertools.count(1)  # the node is entity 0 of its session
        namespace = f"/{wire.namespace}" if wire.namespace else "/"
        self._node_key = "/".join(
            (
                RMW_ZENOH_ADMIN_SPACE,
                str(wire.domain),
                str(session.zid()),
                "0",
                "0",
                "NN",
                mangle(ENCLAVE),
                mangle(namespace),
                mangle(node_name),
            )
        )
        self.keep(session.liveliness().declare_token(self._node_key))

    def endpoint_token(self, kind: str, topic: str, typename: str) -> str:
        """The liveliness key of a new publisher (``MP``) or subscription (``MS``)."""
        parts = self._node_key.split("/")
        parts[4], parts[5] = str(next(self._ids)), kind
        qualified = "/" + (f"{self.wire.namespace}/{topic}" if self.wire.namespace else topic)
        endpoint = (mangle(qualified), dds_type(typename), type_hash(typename), DEFAULT_QOS)
        return "/".join((*parts, *endpoint))

    def publisher(self, topic: str, typename: str) -> Publisher:
        token = self.endpoint_token("MP", topic, typename)
        inner = self.session.declare_publisher(self.wire.key(topic, typename))
        publisher = RmwZenohPublisher(inner, gid(token))
        self.keep(publisher, self.session.liveliness().declare_token(token))
        return publisher

    def subscriber(self, topic: str, typename: str, handler: Any) -> zenoh.Subscriber:
        token = self.endpoint_token("MS", topic, typename)
        key = self.wire.key(topic, typename)
        subscriber = self.session.declare_subscriber(key, handler)
        self.keep(subscriber, self.session.liveliness().declare_token(token))
        return subscriber


WIRE = RmwZenohWire
