"""Who may say what on the zenoh network: identities, their access-control list, their configs.

Every zenoh link navstudy opens authenticates with zenoh's own user/password extension
(``transport/auth/usrpwd``: a challenge and response, the password never crosses the wire), and
the session that accepts connections (the demo's runtime, or a lab's router) enforces a
default-deny ``access_control`` list built here from one table, :func:`grants`. The identities:

- ``service``: the study service. Alone it queries ``planner``, ``trial``, ``estop`` and
  ``sim/scenario``, and declares the ``navstudy/service`` token that runtimes watch;
- ``runtime-<robot>``: that robot's policy runtime. Alone it serves the control plane and
  publishes ``cmd_vel``, the plan, ``status`` and ``events``;
- ``robot-<robot>``: the robot: its zenoh-bridge-ros2dds or zenoh-bridge-ros1, or on rmw_zenoh
  every ROS node of the robot (they share the login). It publishes the sensors and
  ``move_base/cmd_vel`` and hears ``cmd_vel`` and the plan;
- ``sim-<robot>``: the simulator in its place, which also serves ``sim/scenario`` and publishes
  ``sim/metrics``;
- ``observer``: subscribes to everything (a bag recorder, a dashboard), publishes nothing.

A robot topic is granted as every key it can have on the robot's wire
(:func:`~policy_runtime.protocol.ros_keys.topic_pattern`): on ROS 1 and rmw_zenoh the key also
names the type and its md5 or hash, and a sample of another type on ``cmd_vel`` is refused all
the same. The wires' discovery keys are granted to whoever takes part in it: rmw_zenoh's graph
tokens (``@ros2_lv/<domain>/**``) to the runtime, the robot and the simulator (tokens name a
session id no one knows in advance, so they cannot be tied to one identity: a graph token says
who is there, never what moves the robot), zenoh-bridge-ros1's beacons to the robot.

A key nobody is granted is refused to everyone. A new key gets its grant here in the change that
adds it; tests check the table against the keys the code declares.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from policy_runtime.protocol import ROBOT_ID_PATTERN, SERVICE_TOKEN, Keys
from policy_runtime.protocol.ros_keys import (
    DEFAULT_WIRE,
    MAX_DOMAIN_ID,
    WIRE_NAMES,
    WireName,
    graph_patterns,
    topic_pattern,
)

CONNECT_ATTEMPT_MS = 1000

SERVICE = "service"
OBSERVER = "observer"
ROLES = ("runtime", "robot", "sim")
"""Per-robot roles; an identity is ``<role>-<robot>``."""

DATA_TOPICS = {
    "lidar": "velodyne_points",
    "image": "image_raw/compressed",
    "odom": "odom",
    "external_cmd": "move_base/cmd_vel",
    "cmd_vel": "cmd_vel",
    "plan": "navstudy/plan",
}
"""The robot's data-plane topics (ROS names without the leading ``/``; on zenoh-bridge-ros2dds
also their keys, before any namespace)."""

DICTIONARY_FILE = "users.txt"

# What a grant lets an identity do, as the zenoh message kinds (and flows, seen from the session
# that enforces the list) that the action needs, in a star topology (clients of one hub).
_ACTIONS: dict[str, tuple[tuple[str, str], ...]] = {
    "publish": (("put", "ingress"),),
    "subscribe": (("declare_subscriber", "ingress"), ("put", "egress")),
    "serve": (("declare_queryable", "ingress"), ("query", "egress"), ("reply", "ingress")),
    "ask": (("query", "ingress"), ("declare_queryable", "egress"), ("reply", "egress")),
    "declare_token": (("liveliness_token", "ingress"),),
    "watch_token": (
        ("declare_liveliness_subscriber", "ingress"),
        ("liveliness_query", "ingress"),
        ("liveliness_token", "egress"),
        ("reply", "egress"),
    ),
}


@dataclass(frozen=True)
class Grant:
    """``identity`` may ``action`` on ``keys``."""

    identity: str
    action: str
    keys: tuple[str, ...]


@dataclass(frozen=True)
class Robot:
    """One robot of a lab: its id, the bridge namespace of its topics ("" for none), the
    topic names it uses where they are not :data:`DATA_TOPICS`' (a real Jackal's camera), its
    wire and, on rmw_zenoh, its ROS domain."""

    robot_id: str
    namespace: str = ""
    topics: Mapping[str, str] = field(default_factory=dict)
    ros: WireName = DEFAULT_WIRE
    ros_domain: int = 0

    def topic(self, name: str) -> str:
        """The key pattern of topic ``name`` on this robot's wire."""
        topic = self.topics.get(name, DATA_TOPICS[name])
        return topic_pattern(self.ros, self.namespace.strip("/"), topic, self.ros_domain)

    def graph(self) -> tuple[str, ...]:
        """The discovery keys of this robot's wire (:func:`.ros_keys.graph_patterns`)."""
        return graph_patterns(self.ros, self.ros_domain)

    def with_runtime_config(self, text: str) -> Robot:
        """This robot with the bridge namespace and topics of a runtime config (its YAML), so
        that the access list grants exactly the keys that runtime will use."""
        data = yaml.safe_load(text) or {}
        if not isinstance(data, dict):
            raise ValueError("runtime config: a mapping expected")
        topics = data.get("topics") or {}
        if not isinstance(topics, dict) or not all(
            name in DATA_TOPICS and isinstance(value, str) and value.strip("/")
            for name, value in topics.items()
        ):
            known = ", ".join(DATA_TOPICS)
            raise ValueError(f"runtime config: topics must map {known} to topic names")
        namespace = data.get("bridge_namespace") or ""
        if not isinstance(namespace, str):
            raise ValueError("runtime config: bridge_namespace must be a string")
        if self.namespace and self.namespace != namespace.strip("/"):
            raise ValueError(
                f"robot {self.robot_id}: namespace {self.namespace!r}, but its runtime config "
                f"says bridge_namespace {namespace!r}"
            )
        ros = data.get("ros", DEFAULT_WIRE)
        if ros not in WIRE_NAMES:
            raise ValueError(f"runtime config: ros must be one of {', '.join(WIRE_NAMES)}")
        domain = data.get("ros_domain", 0)
        if type(domain) is not int or not 0 <= domain <= MAX_DOMAIN_ID:
            raise ValueError(f"runtime config: ros_domain must be an integer, 0 to {MAX_DOMAIN_ID}")
        return Robot(
            self.robot_id,
            namespace.strip("/"),
            {k: v.strip("/") for k, v in topics.items()},
            ros,
            domain,
        )


def identity(role: str, robot_id: str) -> str:
    return f"{role}-{robot_id}"


def grants(robots: Sequence[Robot]) -> list[Grant]:
    """The whole access-control table: every grant of every identity, for these robots."""
    table: list[Grant] = []
    for robot in robots:
        k = Keys(robot.robot_id)
        runtime, bridge, sim = (identity(role, robot.robot_id) for role in ROLES)
        sensors = tuple(robot.topic(name) for name in ("lidar", "image", "odom"))
        control = (k.planner, k.trial, k.estop)
        outputs = (robot.topic("cmd_vel"), robot.topic("plan"), k.status, k.events)
        table += [
            Grant(runtime, "serve", control),
            Grant(runtime, "publish", outputs),
            Grant(runtime, "declare_token", (k.runtime,)),
            Grant(runtime, "subscribe", (*sensors, robot.topic("external_cmd"))),
            Grant(runtime, "watch_token", (SERVICE_TOKEN,)),
            Grant(bridge, "publish", (*sensors, robot.topic("external_cmd"))),
            Grant(bridge, "subscribe", (robot.topic("cmd_vel"), robot.topic("plan"))),
            Grant(sim, "publish", (*sensors, k.sim_metrics)),
            Grant(sim, "serve", (k.sim_scenario,)),
            Grant(sim, "subscribe", (robot.topic("cmd_vel"), k.events)),
        ]
        graph = robot.graph()
        if robot.ros == "rmw_zenoh":  # every ROS node takes part in the graph
            table += [
                Grant(name, action, graph)
                for name in (runtime, bridge, sim)
                for action in ("declare_token", "watch_token")
            ]
        elif graph:  # zenoh-bridge-ros1's beacons: between bridges
            table += [Grant(bridge, action, graph) for action in ("publish", "subscribe")]
    rmw_graphs = sorted({g for r in robots if r.ros == "rmw_zenoh" for g in r.graph()})
    every = Keys("*")  # the service follows and controls every robot of the lab
    table += [
        Grant(SERVICE, "ask", (every.planner, every.trial, every.estop, every.sim_scenario)),
        Grant(SERVICE, "subscribe", (every.status, every.events, every.sim_metrics)),
        Grant(SERVICE, "watch_token", (every.runtime,)),
        Grant(SERVICE, "declare_token", (SERVICE_TOKEN,)),
        Grant(OBSERVER, "subscribe", ("**",)),
        Grant(OBSERVER, "watch_token", ("navstudy/**", *rmw_graphs)),
    ]
    return table


def identities(robots: Sequence[Robot]) -> list[str]:
    """Every identity of the table, in a stable order."""
    return list(dict.fromkeys(grant.identity for grant in grants(robots)))


def access_control(robots: Sequence[Robot]) -> dict[str, Any]:
    """The ``access_control`` section for the session that accepts connections: default deny."""
    rules: list[dict[str, Any]] = []
    by_identity: dict[str, list[str]] = {}
    for number, grant in enumerate(grants(robots)):
        for flow in ("ingress", "egress"):
            messages = [m for m, f in _ACTIONS[grant.action] if f == flow]
            if not messages:
                continue
            rule_id = f"{grant.identity}.{grant.action}.{flow}.{number}"
            rules.append(
                {
                    "id": rule_id,
                    "messages": messages,
                    "flows": [flow],
                    "permission": "allow",
                    "key_exprs": list(grant.keys),
                }
            )
            by_identity.setdefault(grant.identity, []).append(rule_id)
    # A publisher must hear of the subscriptions to send to them, whatever their key expression
    # (the service's ``navstudy/*/status``, an observer's ``**``); knowing that someone listens
    # lets it say nothing that its own grants do not allow.
    rules.append(
        {
            "id": "everyone.hears_interest.egress",
            "messages": ["declare_subscriber"],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": ["**"],
        }
    )
    for ids in by_identity.values():
        ids.append("everyone.hears_interest.egress")
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [{"id": name, "usernames": [name]} for name in by_identity],
        "policies": [
            {"id": f"{name}.policy", "rules": ids, "subjects": [name]}
            for name, ids in by_identity.items()
        ],
    }


# --- credentials and configs ---------------------------------------------------------------


def parse_robot(text: str) -> Robot:
    """``jackal1`` or ``jackal1=bot1`` (robot id, bridge namespace), as the CLI takes it."""
    import re

    robot_id, _, namespace = text.partition("=")
    if not re.fullmatch(ROBOT_ID_PATTERN, robot_id):
        raise ValueError(f"robot: {robot_id!r} must match {ROBOT_ID_PATTERN}")
    if namespace and not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_/-]{0,63}", namespace.strip("/")):
        raise ValueError(f"robot {robot_id}: namespace {namespace!r} is not a key prefix")
    return Robot(robot_id, namespace.strip("/"))


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to a file only its owner can read, created so from the start."""
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(descriptor, "w") as out:
        out.write(text)
    path.chmod(0o600)


def load_or_create_passwords(folder: Path, names: Iterable[str]) -> dict[str, str]:
    """The passwords of ``names`` from ``folder/users.txt``, new ones made for those missing.

    Existing passwords are kept, so adding a robot to a lab does not log everyone else out.
    """
    path = folder / DICTIONARY_FILE
    passwords: dict[str, str] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            user, sep, password = line.partition(":")
            if sep and user:
                passwords[user] = password
    wanted = list(names)
    missing = [name for name in wanted if name not in passwords]
    for name in missing:
        passwords[name] = secrets.token_urlsafe(24)
    if missing or not path.exists():
        _write_private(path, "".join(f"{u}:{p}\n" for u, p in passwords.items()))
    return {name: passwords[name] for name in wanted}


_NO_SCOUTING = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def hub_config(
    robots: Sequence[Robot], dictionary: str, listen: Sequence[str], *, mode: str
) -> dict[str, Any]:
    """The session that accepts connections: ``router`` for a lab, ``peer`` for the demo's runtime.

    It checks every login against ``dictionary`` and enforces the access-control list. The demo
    runtime's own publications are its local session's and need no grant; a router has none.
    """
    return {
        "mode": mode,
        "listen": {"endpoints": list(listen)},
        "scouting": _NO_SCOUTING,
        "transport": {"auth": {"usrpwd": {"dictionary_file": dictionary}}},
        "access_control": access_control(robots),
    }


def client_config(
    user: str, password: str, connect: Sequence[str], *, wait_for_hub: bool = True
) -> dict[str, Any]:
    """A client of the hub that logs in as ``user``.

    A long-lived process waits for the hub and reconnects by itself after it restarts; with
    ``wait_for_hub`` False, opening fails after a second instead (tests, one-shot tools).
    """
    return {
        "mode": "client",
        "connect": {
            "endpoints": list(connect),
            "timeout_ms": {"client": -1 if wait_for_hub else CONNECT_ATTEMPT_MS},
            "exit_on_failure": {"client": not wait_for_hub},
        },
        "scouting": _NO_SCOUTING,
        "transport": {"auth": {"usrpwd": {"user": user, "password": password}}},
    }


def write_config(path: Path, config: dict[str, Any], comment: str) -> Path:
    """A zenoh JSON5 file (plain JSON after whole-line comments), readable by its owner only."""
    lines = "".join(f"// {line}\n" for line in comment.splitlines())
    _write_private(path, lines + json.dumps(config, indent=2) + "\n")
    return path


def write_demo_configs(folder: Path, robot: Robot, endpoint: str) -> dict[str, Path]:
    """The demo's three configs: the runtime as the hub on ``endpoint``, service and simulator as
    its clients. Passwords are made on the first start and kept; the files are rewritten on
    every start, since the endpoint's port is chosen anew."""
    passwords = load_or_create_passwords(folder, identities([robot]))
    sim = identity("sim", robot.robot_id)
    note = "navstudy demo: written on every start; the passwords live in users.txt (0600)."
    return {
        "runtime": write_config(
            folder / "runtime.json5",
            hub_config([robot], str(folder / DICTIONARY_FILE), [endpoint], mode="peer"),
            f"{note}\nThe runtime is the hub: it checks logins and enforces the access list.",
        ),
        "service": write_config(
            folder / "service.json5", client_config(SERVICE, passwords[SERVICE], [endpoint]), note
        ),
        "sim": write_config(
            folder / "sim.json5", client_config(sim, passwords[sim], [endpoint]), note
        ),
    }


def bridge_plugins(robot: Robot) -> dict[str, Any]:
    """The ``plugins`` section of a robot's login config that gives its bridge the robot's
    namespace: zenoh-bridge-ros2dds reads ``plugins.ros2dds.namespace`` (``/ns``),
    zenoh-bridge-ros1 ``plugins.ros1.bridge_namespace`` (``ns``; ``*`` when unset). rmw_zenoh
    has no bridge: there the namespace is the ROS nodes' own."""
    if not robot.namespace:
        return {}
    if robot.ros == "ros2dds":
        return {"ros2dds": {"namespace": f"/{robot.namespace}"}}
    if robot.ros == "ros1":
        return {"ros1": {"bridge_namespace": robot.namespace}}
    return {}


def write_lab_configs(
    folder: Path,
    robots: Sequence[Robot],
    *,
    router_listen: Sequence[str],
    router_endpoint: str,
    dictionary_path: str,
) -> list[Path]:
    """A lab's configs: the router's (logins and the access list) and one client config per
    identity, each connecting to ``router_endpoint``; the passwords already in ``folder`` stay."""
    names = identities(robots)
    passwords = load_or_create_passwords(folder, names)
    written = [
        write_config(
            folder / "router.json5",
            hub_config(robots, dictionary_path, router_listen, mode="router"),
            "zenoh router of a navstudy lab (zenohd -c router.json5): checks every login against\n"
            f"{dictionary_path} and enforces the access list, default deny.\n"
            "Made by 'navstudy zenoh credentials'; run it again to add a robot.",
        )
    ]
    bridges = {identity("robot", robot.robot_id): robot for robot in robots}
    for name in names:
        config = client_config(name, passwords[name], [router_endpoint])
        plugins = bridge_plugins(bridges[name]) if name in bridges else {}
        if plugins:
            config["plugins"] = plugins
        written.append(
            write_config(
                folder / f"{name}.json5",
                config,
                f"zenoh client config of the identity {name!r} (keep it secret: it holds the\n"
                "password). Made by 'navstudy zenoh credentials'.",
            )
        )
    return written
