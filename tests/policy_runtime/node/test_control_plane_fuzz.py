"""Garbage on every key the runtime and the simulator read, on real zenoh sessions (loopback).

Each queryable (the runtime's ``planner``, ``trial``, ``estop``; the simulator's
``sim/scenario``) gets more than a thousand payloads generated from a fixed seed: random bytes
and text, nesting past the bound (and the 200 KB one of issue #12), numbers no float holds,
wrong types, unicode and NUL, truncated and padded messages, and one 10 MB body. Every one must
come back as an ErrorReply that names the field or the bound, and be counted. The subscribed keys
(sensors, ``move_base/cmd_vel``, the simulator's ``cmd_vel`` and ``events``) get as many
publications. Afterwards nothing was restarted, the e-stop still answers within its budget
(p99 < 20 ms from request to the first zero Twist, over 200 engagements), a planner switch and a
trial still work, and the status still comes.

Every session is opened from :func:`zenoh_config`, by role (``hub``: the runtime or the
simulator, listening; ``service``: asks the queries and holds the service token; ``robot``: the
bridge's sensors and cmd_vel; ``runtime``: the simulator's view of the runtime, which publishes
``cmd_vel`` and ``events``), each with its own login, the hub enforcing ``navstudy demo``'s
access list. Garbage comes from the role allowed to publish or ask on its key: a buggy or
compromised peer with valid credentials, not an outsider (the access list refuses those).
"""

from __future__ import annotations

import json
import random
import shutil
import string
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Generic, TypeVar

import numpy as np
import pytest
import zenoh

from policy_runtime import rosmsg
from policy_runtime.node.config import parse_config
from policy_runtime.node.node import RuntimeNode
from policy_runtime.protocol import (
    MAX_DEPTH,
    MAX_PAYLOAD_BYTES,
    ErrorReply,
    Keys,
    Point2,
    ScenarioLoad,
    ScenarioReply,
    Telemetry,
    TrialEnded,
    TrialMetrics,
    TrialStarted,
    decode,
)
from policy_runtime.sim.node import SCENARIO_RING, SimNode
from testkit.processes import Network
from testkit.robot_peer import RobotPeer, tiny_jpeg

T = TypeVar("T")

SEED = 12
PER_KEY = 1000
HUGE = 10 * 1024 * 1024
ESTOP_ROUNDS = 200
CONFIG = {"control_rate_hz": 20, "safety": {"event_interval_s": 0.0}}


ROLES = ("hub", "service", "robot", "runtime")


IDENTITIES = {"service": "service", "robot": "robot-{}", "runtime": "runtime-{}"}
_NETWORKS: dict[tuple[str, str], Network] = {}


@pytest.fixture(autouse=True)
def _forget_logins() -> Iterator[None]:
    yield
    for network in _NETWORKS.values():
        shutil.rmtree(network.folder or "", ignore_errors=True)
    _NETWORKS.clear()


def zenoh_config(endpoint: str, role: str, robot_id: str = "jackal1") -> zenoh.Config:
    """The config of the session of ``role`` (see the module docstring), with the logins and
    the access list of ``navstudy demo``: the listening hub enforces them, the others log in."""
    assert role in ROLES, role
    network = _NETWORKS.get((endpoint, robot_id))
    if network is None:
        folder = Path(tempfile.mkdtemp(prefix="nzf-", dir="/tmp"))
        network = _NETWORKS[endpoint, robot_id] = Network.with_logins(folder, endpoint, robot_id)
    if role == "hub":
        assert network.folder is not None
        return zenoh.Config.from_file(str(network.folder / "runtime.json5"))
    return network.config(IDENTITIES[role].format(robot_id))


# --- payloads --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Payload:
    """One generated request body and what its refusal must mention."""

    kind: str
    body: bytes
    mentions: str | None = None  # a substring of the error, when the kind fixes it


# A valid message per key (or per action), and for each field values it can never take.
BASES: dict[str, list[dict[str, object]]] = {
    "planner": [{"v": 1, "planner": "classical"}],
    "trial": [
        {"v": 1, "action": "start", "trial_id": "t1", "goal_distance_m": 5.0, "timeout_s": 60.0},
        {"v": 1, "action": "stop", "trial_id": "t1", "reason": "stopped"},
    ],
    "estop": [{"v": 1, "engage": True}],
    "sim/scenario": [
        {"v": 1, "action": "load", "scenario": "one_person", "approach": "frontal", "seed": 0},
        {"v": 1, "action": "reset"},
    ],
    "events": [
        {"v": 1, "event": "trial_started", "trial_id": "t1", "planner": "p", "time": 0.0,
         "goal": {"x": 1.0, "y": 0.0}},
        {"v": 1, "event": "trial_ended", "trial_id": "t1", "reason": "goal_reached", "time": 0.0,
         "telemetry": {"duration_s": 1.0, "path_length_m": 1.0, "safety_stops": 0,
                       "planner": "p"}},
    ],
}  # fmt: skip
_NOT_STRINGS = [None, 7, 2.5, [], {}, ["x"], {"x": 1}]
_NOT_NUMBERS = [None, "far#", [], {}, [1.0], {"m": 1.0}]
INVALID: dict[str, list[object]] = {
    "v": [None, 0, 2, "1", "one", [], {}, [1], -1, 1.5],
    "planner": [*_NOT_STRINGS, "", "p" * 65, "ü" * 65],
    "action": [None, 1, "", "jump", "START", ["start"], "stärt"],
    "trial_id": [*_NOT_STRINGS, "", "t" * 65, "\u0000" * 65],
    "goal_distance_m": [*_NOT_NUMBERS, 0, 0.0, -1, 50.001, 1e308, float("nan")],
    "timeout_s": [*_NOT_NUMBERS, 0, -5, 600.5, float("inf")],
    "reason": _NOT_STRINGS,
    "engage": [None, 0.5, 2, -1, "maybe#", "", "tru", [], {}, [True], {"engage": True}],
    "scenario": [*_NOT_STRINGS, "crowd", "", "ONE_PERSON"],
    "approach": [*_NOT_STRINGS, "sideways", ""],
    "seed": [None, 1.5, "seven#", [], {}, float("inf")],
    "event": [None, 1, "", "nonsense", ["trial_ended"]],
    "time": _NOT_NUMBERS,
    "goal": [None, 1, "here", [], {"x": 1.0}, {"x": "a#", "y": 0.0}],
    "telemetry": [None, 1, "t", [], {}],
}
UNICODE_FIELDS = {  # str fields that refuse any long unicode value (bounded or a literal)
    "planner": ["planner"],
    "trial": ["action", "trial_id"],
    "estop": [],
    "sim/scenario": ["action", "scenario", "approach"],
    "events": ["event", "reason"],
}
LOOSE = {  # event fields any string or number fits: only wrong types are invalid there
    "events": {"planner": _NOT_STRINGS, "trial_id": _NOT_STRINGS, "time": _NOT_NUMBERS},
}
OPTIONAL = {"timeout_s", "reason", "seed"}  # fields whose absence leaves a valid message
ISSUE_12 = b"[" * 100_000 + b"]" * 100_000
_HUGE_LITERALS = ["1e999", "-1e999", "NaN", "Infinity", "-Infinity", "9" * 5000, "1" + "0" * 4400]


def _json(message: dict[str, object]) -> bytes:
    return json.dumps(message).encode()


def _raw_field(message: dict[str, object], field: str, literal: str) -> bytes:
    """``message`` as JSON with ``field`` set to a raw JSON literal (numbers json can't write)."""
    marker = "__raw__"
    return _json({**message, field: marker}).replace(f'"{marker}"'.encode(), literal.encode())


def _text(rng: random.Random, size: int) -> str:
    alphabet = string.printable + "\u0000\u00e9\u00fc\u4e2d\u0627\u200f\U0001f916\ufeff\u2028"
    return "".join(rng.choice(alphabet) for _ in range(size))


def generate(leaf: str, rng: random.Random, count: int = PER_KEY) -> list[Payload]:
    """``count`` invalid bodies for ``leaf`` (every kind in turn), then one of 10 MB."""
    bases = BASES[leaf]
    invalid = {**INVALID, **LOOSE.get(leaf, {})}
    kinds: list[Callable[[], Payload]] = []

    def base() -> dict[str, object]:
        return dict(rng.choice(bases))

    def random_bytes() -> Payload:
        return Payload("random bytes", rng.randbytes(rng.randint(0, 600)))

    def random_text() -> Payload:
        return Payload("random text", _text(rng, rng.randint(1, 300)).encode())

    def deep() -> Payload:
        depth = rng.randint(MAX_DEPTH + 1, 40_000)
        opener, closer = rng.choice([(b"[", b"]"), (b'{"a":', b"}"), (b'[{"a":', b"}]")])
        body = opener * depth + b"1" + closer * depth
        if rng.random() < 0.5:  # inside a message, where a field's value should be
            body = _raw_field(base(), rng.choice(list(base())), body.decode())
        bound = "bytes, more than" if len(body) > MAX_PAYLOAD_BYTES else "nested deeper than"
        return Payload("deep nesting", body, bound)

    def huge_number() -> Payload:
        message = base()
        fields = [f for f in message if f != "event" and f not in LOOSE.get(leaf, {})]
        return Payload(
            "huge number", _raw_field(message, rng.choice(fields), rng.choice(_HUGE_LITERALS))
        )

    def wrong_type() -> Payload:
        message = base()
        field = rng.choice([f for f in message if f in invalid and f != "event"])
        value = rng.choice(invalid[field])
        return Payload("wrong type", _json({**message, field: value}), field)

    def wrong_shape() -> Payload:
        message = base()
        choice = rng.randrange(5)
        if choice == 0:
            body = _json(rng.choice([[message], "text", 1, None, True, []]))  # type: ignore[arg-type]
        elif choice == 1:
            message.pop(rng.choice([f for f in message if f not in OPTIONAL and f != "v"]))
            body = _json(message)
        elif choice == 2:
            body = _json({**message, _text(rng, rng.randint(1, 20)) + "#": 1})
        elif choice == 3:
            message.pop("v")
            body = _json(message)
        else:
            body = _json({**message, "v": rng.choice(invalid["v"])})
        return Payload("wrong shape", body)

    def unicode() -> Payload:
        message = base()
        candidates = [f for f in UNICODE_FIELDS[leaf] if f in message]
        value = _text(rng, rng.randint(65, 200)) + "\u0000"
        if candidates and rng.random() < 0.5:
            mangled = {**message, rng.choice(candidates): value}
        else:  # a unicode field name: never one of the message's
            mangled = {**message, _text(rng, rng.randint(1, 30)) + "\u0000": value}
        ascii_only = rng.random() < 0.5
        return Payload("unicode", json.dumps(mangled, ensure_ascii=ascii_only).encode())

    def truncated() -> Payload:
        body = _json(base())
        if rng.random() < 0.5:
            return Payload("truncated", body[: rng.randint(1, len(body) - 1)], "not JSON")
        return Payload("padded", body + rng.choice([b"x", b"}", b"\x00", b" []"]), "not JSON")

    def bad_utf8() -> Payload:
        message = base()
        body = _json(message).replace(b'"v"', b'"v\xff\xfe"', 1)
        return Payload("bad utf-8", body, "not JSON")

    def empty() -> Payload:
        return Payload("empty", b"", None)

    kinds = [random_bytes, random_text, deep, huge_number, wrong_type, wrong_shape]
    kinds += [unicode, truncated, bad_utf8, empty]
    payloads = [kinds[i % len(kinds)]() for i in range(count)]
    payloads.append(Payload("issue 12", ISSUE_12, f"(body): {len(ISSUE_12)} bytes, more than"))
    huge = b'{"v": 1, "x": "' + b"a" * HUGE + b'"}'
    payloads.append(Payload("10 MB", huge, f"(body): {len(huge)} bytes, more than the"))
    return payloads


def cdr_garbage(typename: str, valid: bytes, rng: random.Random, count: int) -> list[bytes]:
    """Invalid samples for a topic of ``typename`` (``valid`` is a good one to mangle)."""
    wrong_type = {
        rosmsg.TWIST: rosmsg.encode_odometry(0.0, 1.0, 2.0, 0.0, 0.0, 0.0),
        rosmsg.ODOMETRY: rosmsg.encode_twist(1.0, 0.0),
        rosmsg.POINTCLOUD2: rosmsg.encode_compressed_image(b"\xff\xd8\xffjunk", 0.0),
        rosmsg.COMPRESSED_IMAGE: rosmsg.encode_twist(1.0, 0.0),
    }[typename]
    makers: list[Callable[[], bytes]] = [
        lambda: rng.randbytes(rng.randint(0, 600)),
        lambda: b"\x00\x01\x00\x00" + rng.randbytes(rng.randint(0, 600)),
        lambda: valid[: rng.randint(0, len(valid) - 1)],
        lambda: bytes(b ^ 0xFF if rng.random() < 0.05 else b for b in valid[:4]) + valid[4:64],
        lambda: wrong_type,
        lambda: b"",
    ]
    samples = [makers[i % len(makers)]() for i in range(count)]
    return [*samples, b"\x00\x01\x00\x00" + b"\x00" * HUGE]


# --- the runtime -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Peers:
    """``control`` plays the study service, ``robot`` the robot's bridge (see the docstring)."""

    control: RobotPeer
    robot: RobotPeer


@pytest.fixture
def peers(zenoh_endpoint: str) -> Iterator[Peers]:
    """A runtime listening on the endpoint, and the service and the robot connected to it."""
    config = parse_config(CONFIG)
    with (
        RuntimeNode("jackal1", config, zenoh_config(zenoh_endpoint, "hub")),
        RobotPeer(zenoh_endpoint, zenoh_config=zenoh_config(zenoh_endpoint, "service")) as control,
        RobotPeer(
            zenoh_endpoint, zenoh_config=zenoh_config(zenoh_endpoint, "robot"), service=False
        ) as robot,
    ):
        control.wait_until(control.runtime_alive, 5.0, "runtime liveliness")
        yield Peers(control, robot)


def ask(peer: RobotPeer, leaf: str, body: bytes) -> dict:
    replies = list(peer.session.get(f"navstudy/jackal1/{leaf}", payload=body, timeout=5.0))
    assert len(replies) == 1 and replies[0].ok is not None, (leaf, body[:80])
    return json.loads(replies[0].ok.payload.to_bytes())


def estop_p99_ms(peers: Peers, rounds: int) -> float:
    """p99 of e-stop request -> first zero Twist at the robot, each time from a moving robot."""
    latencies = []
    for _ in range(rounds):
        peers.robot.wait_command(lambda c: c.v > 0.0, since=time.monotonic())
        sent_at = time.monotonic()
        assert peers.control.estop(True)["engaged"] is True
        zero = peers.robot.wait_command(lambda c: c.v == 0.0, since=sent_at)
        latencies.append(zero.at - sent_at)
        assert peers.control.estop(False)["engaged"] is False
    return float(np.percentile(latencies, 99)) * 1e3


class Flood:
    """A thread that keeps many garbage planner and trial queries in flight (more than their
    rings hold), until the ``with`` block ends; ``answers`` are the kinds of reply seen."""

    def __init__(self, session: zenoh.Session, rng: random.Random) -> None:
        self.session = session
        self.bodies = [p.body for leaf in ("planner", "trial") for p in generate(leaf, rng, 64)]
        self.sent = 0
        self.answers: set[str] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="flood", daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            pending = [
                self.session.get(f"navstudy/jackal1/{leaf}", payload=body, timeout=5.0)
                for leaf in ("planner", "trial")
                for body in self.bodies[:48]
            ]
            self.sent += len(pending)
            for replies in pending:
                answers = [json.loads(r.ok.payload.to_bytes()) for r in replies if r.ok]
                self.answers.add("error" if answers and not answers[0]["ok"] else "dropped")
                if answers and answers[0]["ok"]:
                    self.answers.add(f"ok: {answers[0]}")

    def __enter__(self) -> Flood:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=10.0)


def test_runtime_answers_every_garbage_request_and_still_drives(peers: Peers) -> None:
    control, robot = peers.control, peers.robot
    rng = random.Random(SEED)
    sent: dict[str, int] = {}
    for leaf in ("planner", "trial", "estop"):
        payloads = generate(leaf, rng)
        for payload in payloads:
            reply = ask(control, leaf, payload.body)
            assert reply["ok"] is False, (leaf, payload)
            error = ErrorReply.model_validate(reply).error
            assert error and len(error) < 1000, (payload.kind, error)
            if payload.kind == "empty":
                assert error.startswith("payload: missing"), error
            elif payload.mentions is not None:
                assert payload.mentions in error, (payload.kind, payload.body[:80], error)
        sent[leaf] = len(payloads)
    garbage = {
        "lidar": (rosmsg.POINTCLOUD2, robot.cloud_payload()),
        "image": (rosmsg.COMPRESSED_IMAGE, rosmsg.encode_compressed_image(tiny_jpeg(), 0.0)),
        "odom": (rosmsg.ODOMETRY, robot.odom_payload()),
        "external_cmd": (rosmsg.TWIST, rosmsg.encode_twist(0.3, 0.0)),
    }
    for role, (typename, valid) in garbage.items():
        for sample in cdr_garbage(typename, valid, rng, PER_KEY):
            robot.publish_raw(role, sample)

    status = control.wait_status(
        lambda s: (
            all(s["malformed"][leaf] == n for leaf, n in sent.items())
            and all(s["malformed"][role] > 0 for role in garbage)
        ),
        since=time.monotonic(),
        timeout=10.0,
    )
    assert set(status["thread_restarts"]) >= {"control-loop", "query-estop", "sensor-lidar"}
    assert not any(status["thread_restarts"].values()), status["thread_restarts"]
    assert status["state"] == "idle" and status["estop"] is False

    robot.stream_odom(rate_hz=50)
    robot.stream_lidar(rate_hz=20)
    robot.stream_move_base(0.42, 0.0, rate_hz=50)
    control.wait_status(lambda s: s["sensor_age_s"]["lidar"] is not None, timeout=5.0)
    assert control.switch("external")["ok"]
    p99_ms = estop_p99_ms(peers, ESTOP_ROUNDS)
    print(f"e-stop request -> first zero Twist: p99 {p99_ms:.2f} ms over {ESTOP_ROUNDS}")
    assert p99_ms < 20.0
    with Flood(control.session, rng) as flood:  # planner and trial traffic cannot starve it
        flooded_ms = estop_p99_ms(peers, ESTOP_ROUNDS // 2)
    print(f"  the same during a flood of {flood.sent} planner/trial queries: {flooded_ms:.2f} ms")
    assert flood.sent > ESTOP_ROUNDS and flood.answers <= {"error", "dropped"}, flood.answers
    assert flooded_ms < 20.0

    assert control.switch("classical")["ok"]
    started = control.start_trial("t-after-fuzz", goal_distance_m=5.0)
    assert started["ok"] and started["state"] == "running", started
    robot.wait_command(lambda c: c.v > 0.0)
    stopped_at = time.monotonic()
    assert control.stop_trial("t-after-fuzz")["ok"]
    ended = control.wait_event(lambda e: e["event"] == "trial_ended", since=stopped_at)
    assert (ended["trial_id"], ended["reason"]) == ("t-after-fuzz", "stopped")
    final = control.wait_status(lambda s: True, since=time.monotonic())
    assert not any(final["thread_restarts"].values()) and final["active"] == "classical"


# --- the simulator ---------------------------------------------------------------------------


class Inbox(Generic[T]):
    """Samples of one key, decoded as they arrive; waits are for a condition, with a deadline."""

    def __init__(self, session: zenoh.Session, key_expr: str, decode: Callable[[bytes], T]):
        self.items: list[T] = []
        self._changed = threading.Condition()
        self._decode = decode
        self._subscriber = session.declare_subscriber(key_expr, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        item = self._decode(sample.payload.to_bytes())
        with self._changed:
            self.items.append(item)
            self._changed.notify_all()

    def wait(self, predicate: Callable[[list[T]], bool], timeout: float, what: str) -> None:
        with self._changed:
            if not self._changed.wait_for(lambda: predicate(self.items), timeout):
                raise TimeoutError(f"no {what} within {timeout} s")

    def next(self, timeout: float = 5.0) -> T:
        with self._changed:
            count = len(self.items)
        self.wait(lambda items: len(items) > count, timeout, "new sample")
        return self.items[-1]


def test_simulator_answers_every_garbage_request_and_still_steps(zenoh_endpoint: str) -> None:
    keys = Keys("simfuzz")
    with (
        zenoh.open(zenoh_config(zenoh_endpoint, "hub", keys.robot_id)) as node_session,
        zenoh.open(zenoh_config(zenoh_endpoint, "service", keys.robot_id)) as client,
        zenoh.open(zenoh_config(zenoh_endpoint, "runtime", keys.robot_id)) as runtime,
    ):
        node = SimNode(node_session, keys.robot_id)
        odom = Inbox(runtime, "odom", rosmsg.decode_odometry)
        metrics = Inbox(client, keys.sim_metrics, lambda raw: decode(raw, TrialMetrics))
        node.start()
        try:
            odom.next()
            rng = random.Random(SEED + 1)
            payloads = generate("sim/scenario", rng)
            # The stepping thread serves queries once a step: ask in batches that fit its ring.
            batch = SCENARIO_RING // 2
            for first in range(0, len(payloads), batch):
                asked = [
                    (p, client.get(keys.sim_scenario, payload=p.body, timeout=5.0))
                    for p in payloads[first : first + batch]
                ]
                for payload, pending in asked:
                    replies = list(pending)
                    assert len(replies) == 1 and replies[0].ok is not None, payload
                    reply = decode(replies[0].ok.payload.to_bytes(), ScenarioReply | ErrorReply)
                    assert isinstance(reply, ErrorReply), (payload, reply)
                    if payload.mentions is not None and payload.kind != "empty":
                        assert payload.mentions in reply.error, (payload.kind, reply.error)
            assert node.malformed["scenario"] == len(payloads)

            for payload in generate("events", rng):
                runtime.put(keys.events, payload.body)
            valid_twist = rosmsg.encode_twist(0.5, 0.0)
            garbage = cdr_garbage(rosmsg.TWIST, valid_twist, rng, PER_KEY)
            for sample in garbage:
                runtime.put("cmd_vel", sample)
            deadline = time.monotonic() + 10.0
            while not (node.malformed["events"] and node.malformed["cmd_vel"]):
                assert time.monotonic() < deadline, node.malformed
                odom.next()  # a step went by
                # a loaded machine may drop a burst of puts (zenoh's default congestion control
                # for data): keep offering garbage until one has been read
                runtime.put("cmd_vel", garbage[-1])

            load = ScenarioLoad(scenario="one_person", approach="frontal", seed=1)
            replies = list(client.get(keys.sim_scenario, payload=load.to_bytes(), timeout=5.0))
            assert decode(replies[0].ok.payload.to_bytes(), ScenarioReply).scenario == "one_person"
            goal = Point2(x=1.0, y=0.0)
            started = TrialStarted(trial_id="t-fuzz", planner="p", goal=goal, time=0)
            runtime.put(keys.events, started.to_bytes())
            deadline = time.monotonic() + 10.0
            while odom.next().x < 0.5:  # it drives from cmd_vel after all that garbage
                assert time.monotonic() < deadline, "the simulated robot never drove"
                runtime.put("cmd_vel", valid_twist)
            telemetry = Telemetry(duration_s=1.0, path_length_m=1.0, safety_stops=0, planner="p")
            ended = TrialEnded(trial_id="t-fuzz", reason="stopped", telemetry=telemetry, time=0)
            runtime.put(keys.events, ended.to_bytes())
            metrics.wait(lambda items: len(items) > 0, 5.0, "metrics")
            assert metrics.items[0].trial_id == "t-fuzz" and metrics.items[0].path_length_m > 0.3
            assert node.restarts() == {"sim-step": 0}
            assert node.failure is None and not node.stopped.is_set()
        finally:
            node.close()
