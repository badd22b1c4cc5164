"""The robot wire: how navstudy's ROS messages travel on zenoh, one module per wire.

A robot speaks one of three wires (``navstudy runtime --ros``):

- :mod:`.ros2dds`: ROS 2 over DDS behind zenoh-bridge-ros2dds (the default, and the wire of
  every release before this package: its keys and bytes are unchanged);
- :mod:`.ros1`: ROS 1 behind zenoh-bridge-ros1 (the paper's Jackal with move_base);
- :mod:`.rmw_zenoh`: ROS 2 nodes on rmw_zenoh, no bridge at all.

A :class:`Wire` is everything that differs between them, so that the runtime, the simulator and
the tests never ask which one they speak: :attr:`Wire.codec` builds and reads the messages
(:class:`policy_runtime.rosmsg.Codec`), :meth:`Wire.key` names the zenoh key of a topic of a type,
and :meth:`Wire.open` gives a :class:`WireNode`, which declares the publishers and subscribers
and whatever a wire needs beside the samples (rmw_zenoh's graph tokens and per-sample
attachment). The control plane (``navstudy/<robot>/...``, JSON) is not part of any wire.

Wire modules are imported on first use (:func:`wire`): building the ROS 1 typestore costs a
fifth of a second that a ROS 2 robot should not pay.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

from policy_runtime import rosmsg
from policy_runtime.protocol.ros_keys import (
    DEFAULT_WIRE,
    MAX_DOMAIN_ID,
    WIRE_NAMES,
    WireName,
)

if TYPE_CHECKING:  # zenoh only for annotations: training imports the config, never zenoh
    import zenoh

__all__ = [
    "DEFAULT_WIRE",
    "MAX_DOMAIN_ID",
    "WIRE_NAMES",
    "Publisher",
    "Wire",
    "WireName",
    "WireNode",
    "wire",
]


class Publisher(Protocol):
    """What the node and the simulator put samples through."""

    def put(self, payload: bytes) -> None: ...

    def undeclare(self) -> None: ...


class Wire(ABC):
    """One robot wire for one robot: its namespace (``""`` for none) and, for rmw_zenoh, its
    ROS domain. Subclasses set :attr:`name` and :attr:`codec` and implement :meth:`key`."""

    name: ClassVar[WireName]
    codec: ClassVar[rosmsg.Codec]

    def __init__(self, namespace: str = "", domain: int = 0) -> None:
        if not 0 <= domain <= MAX_DOMAIN_ID:
            raise ValueError(f"ros_domain: 0 to {MAX_DOMAIN_ID}, got {domain}")
        self.namespace = namespace.strip("/")
        self.domain = domain

    @abstractmethod
    def key(self, topic: str, typename: str) -> str:
        """The zenoh key of ``topic`` carrying ``typename`` (a ROS 2 type name)."""

    def open(self, session: zenoh.Session, node_name: str) -> WireNode:
        """The declarations of one ROS node, ``node_name``, on ``session``."""
        return WireNode(self, session, node_name)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(namespace={self.namespace!r}, domain={self.domain})"


class WireNode:
    """Publishers and subscribers of one node on a wire, each with what the wire declares
    beside it (a graph token); :meth:`undeclare` ends one, :meth:`close` all of them.

    The base declares plain zenoh publishers and subscribers on :meth:`Wire.key`: all a bridge
    needs, since the bridge is the ROS node. Thread-safe as zenoh's declarations are.
    """

    def __init__(self, wire: Wire, session: zenoh.Session, node_name: str) -> None:
        self.wire = wire
        self.session = session
        self.node_name = node_name
        self._declared: list[tuple[Any, ...]] = []
        """Groups undeclared together, the entity first, in declaration order."""

    def keep(self, *group: Any) -> None:
        """Own ``group`` (an entity and its companions) until it is undeclared."""
        self._declared.append(group)

    def publisher(self, topic: str, typename: str) -> Publisher:
        publisher = self.session.declare_publisher(self.wire.key(topic, typename))
        self.keep(publisher)
        return publisher

    def subscriber(self, topic: str, typename: str, handler: Any) -> zenoh.Subscriber:
        """A subscriber of ``topic`` with a zenoh ``handler`` (a channel or a callback)."""
        subscriber = self.session.declare_subscriber(self.wire.key(topic, typename), handler)
        self.keep(subscriber)
        return subscriber

    def undeclare(self, entity: Any) -> None:
        """Undeclare ``entity`` and its companions now (a subscriber's reader then stops)."""
        for group in self._declared:
            if group[0] is entity:
                self._declared.remove(group)
                for declared in group:
                    declared.undeclare()
                return

    def close(self) -> None:
        """Undeclare everything, newest first (idempotent; the session stays open)."""
        while self._declared:
            for declared in self._declared.pop():
                declared.undeclare()


def wire(name: WireName = DEFAULT_WIRE, *, namespace: str = "", domain: int = 0) -> Wire:
    """The wire called ``name`` for a robot with this namespace and domain."""
    if name not in WIRE_NAMES:
        raise ValueError(f"ros: one of {', '.join(WIRE_NAMES)}, got {name!r}")
    module = importlib.import_module(f"{__name__}.{name}")
    wire_class: type[Wire] = module.WIRE
    return wire_class(namespace, domain)
