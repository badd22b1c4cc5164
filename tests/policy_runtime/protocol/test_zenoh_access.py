"""Who may say what on a lab's zenoh router, checked with real traffic.

The compose topology on loopback: a session in ``router`` mode opened from the router.json5 that
``navstudy zenoh credentials`` writes for the compose stack (only its listen endpoint and the
path of its password file changed), and client sessions that log in with the passwords the same
call made, one identity each: the service, the observer and, for robot ``jackal1``, its runtime,
its robot bridge and its simulator; plus the runtime of a second robot, ``jackal2``, whose topics
carry the bridge namespace ``jackal2``; and the runtime and robot of ``jackal3``, a ROS 2 robot on
rmw_zenoh in domain 7, and of ``jackal4``, a ROS 1 robot behind zenoh-bridge-ros1 with the bridge
namespace ``jackal4``, whose keys carry the type and its hash or md5. (Compose runs the router as
zenohd; login checks and access control are the same zenoh code in both.)

A "reaches nobody" passes just as well on a network that delivers nothing, so every such check
comes with a positive control on the same key from the identity that may send it, and runs in an
order that would let a leak show:

1. the allowed sender sends until every identity that may hear it has (the routes are up);
2. each refused sender sends, then completes a ``get`` through the router, which answers only
   after it has handled what came before on that link: by then the message was refused or
   forwarded;
3. the allowed sender sends once more, and that arrives; a leaked message was forwarded before
   it, on the same links;
4. each identity that may not hear completes a ``get`` as well, which arrives after anything the
   router had forwarded to it;

and only then does the test look at what each identity received. Refused senders use
``Session.put`` and ``Session.get`` without a declared publisher or querier, which zenoh sends to
the router unfiltered, as a hostile client would, so that the router's ingress check is what
stops them; they send from a second session of their identity that serves and subscribes to
nothing of the kind, so that nothing is answered or delivered locally. Allowed senders use
declared publishers and queriers, as the runtime and the simulator do, which send only to the
subscribers and queryables the router has declared to them: so these tests also show that the
list lets the router make those declarations.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import zenoh

from policy_runtime import rosmsg
from policy_runtime.protocol import SERVICE_TOKEN, Keys
from policy_runtime.protocol.zenoh_access import (
    DICTIONARY_FILE,
    OBSERVER,
    SERVICE,
    Robot,
    client_config,
    identity,
    parse_robot,
    write_lab_configs,
)
from policy_runtime.wires import wire
from testkit.processes import free_port

TIMEOUT_S = 10.0
"""Longest wait for anything that must happen; a passing run waits milliseconds."""

JACKAL1, JACKAL2 = Keys("jackal1"), Keys("jackal2")
RUNTIME, BRIDGE, SIM = (identity(role, "jackal1") for role in ("runtime", "robot", "sim"))
RUNTIME2 = identity("runtime", "jackal2")
RMW_ZENOH = Robot("jackal3", ros="rmw_zenoh", ros_domain=7)
ROS1 = Robot("jackal4", namespace="jackal4", ros="ros1")
RUNTIME3, BRIDGE3 = (identity(role, RMW_ZENOH.robot_id) for role in ("runtime", "robot"))
RUNTIME4, BRIDGE4 = (identity(role, ROS1.robot_id) for role in ("runtime", "robot"))
IDENTITIES = (
    SERVICE,
    RUNTIME,
    SIM,
    BRIDGE,
    OBSERVER,
    RUNTIME2,
    RUNTIME3,
    BRIDGE3,
    RUNTIME4,
    BRIDGE4,
)
"""Who is connected: every identity of jackal1, jackal2's runtime, and the runtime and the
robot (its rmw_zenoh nodes, its ROS 1 bridge) of jackal3 and jackal4."""
RMW_WIRE = wire(RMW_ZENOH.ros, domain=RMW_ZENOH.ros_domain)
ROS1_WIRE = wire(ROS1.ros, namespace=ROS1.namespace)

BARRIER_KEY = "navstudy/acl-test/barrier"
"""Nobody serves it and nobody may query it: the router answers at once with the final reply."""

PUT, DELETE = str(zenoh.SampleKind.PUT), str(zenoh.SampleKind.DELETE)
"""How :meth:`Inbox.token` records a liveliness sample's kind (zenoh's kinds do not hash)."""

_nonce = itertools.count()


@dataclass
class Lab:
    folder: Path
    endpoint: str
    passwords: dict[str, str]
    sessions: dict[str, zenoh.Session]
    """One session per identity: it listens, serves and publishes what it may."""
    senders: dict[str, zenoh.Session]
    """A second session per identity: it sends what is refused, and hears its identity's own
    publications through the router."""

    def client(self, user: str, password: str) -> zenoh.Config:
        config = client_config(user, password, [self.endpoint], wait_for_hub=False)
        return zenoh.Config.from_json5(json.dumps(config))


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lab]:
    folder = tmp_path_factory.mktemp("zenoh-secrets")
    # What `docker compose run --rm zenoh-credentials --robot jackal1 --robot jackal2=jackal2`
    # writes (see docker/compose.yaml).
    write_lab_configs(
        folder,
        [parse_robot("jackal1"), parse_robot("jackal2=jackal2"), RMW_ZENOH, ROS1],
        router_listen=["tcp/0.0.0.0:7447"],
        router_endpoint="tcp/zenoh-router:7447",
        dictionary_path="/etc/navstudy/zenoh/users.txt",
    )
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = zenoh.Config.from_file(str(folder / "router.json5"))
    router.insert_json5("listen/endpoints", json.dumps([endpoint]))
    dictionary = str(folder / DICTIONARY_FILE)
    router.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(dictionary))
    passwords = {}
    for name in IDENTITIES:  # each identity's own generated config holds its login
        login = json.loads(
            "".join(
                line
                for line in (folder / f"{name}.json5").read_text().splitlines(keepends=True)
                if not line.lstrip().startswith("//")
            )
        )["transport"]["auth"]["usrpwd"]
        assert login["user"] == name
        passwords[name] = login["password"]
    with contextlib.ExitStack() as stack:
        stack.enter_context(zenoh.open(router))
        lab = Lab(folder, endpoint, passwords, {}, {})
        for name in IDENTITIES:
            lab.sessions[name] = stack.enter_context(zenoh.open(lab.client(name, passwords[name])))
            lab.senders[name] = stack.enter_context(zenoh.open(lab.client(name, passwords[name])))
        yield lab


class Inbox:
    """What one subscriber, queryable or liveliness subscriber received, in order.

    ``record`` runs on zenoh's thread: it appends and wakes the waiters, nothing else.
    """

    def __init__(self) -> None:
        self._changed = threading.Condition()
        self.items: list[Any] = []

    def record(self, item: Any) -> None:
        with self._changed:
            self.items.append(item)
            self._changed.notify_all()

    def sample(self, sample: zenoh.Sample) -> None:
        self.record(sample.payload.to_bytes())

    def token(self, sample: zenoh.Sample) -> None:
        self.record((str(sample.kind), str(sample.key_expr)))

    def wait_for(self, item: Any, timeout: float = TIMEOUT_S) -> bool:
        with self._changed:
            return self._changed.wait_for(lambda: item in self.items, timeout)


class Server:
    """A queryable that records each request's payload and answers ``<identity>:<payload>``;
    served from a thread of its own (zenoh's threads must not block)."""

    def __init__(self, name: str, session: zenoh.Session, key: str) -> None:
        self.name = name
        self.asked = Inbox()
        self._queryable = session.declare_queryable(key, zenoh.handlers.FifoChannel(64))
        # Requests are read from the handler: close() undeclares the queryable meanwhile.
        self._requests = self._queryable.handler
        self._thread = threading.Thread(target=self._serve, name=f"serve-{name}", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while True:
            try:
                query = self._requests.recv()
            except zenoh.ZError:  # undeclared
                return
            with query:  # dropping the query sends the final reply
                payload = query.payload.to_bytes() if query.payload is not None else b""
                self.asked.record(payload)
                query.reply(query.key_expr, answer(self.name, payload))

    def close(self) -> None:
        self._queryable.undeclare()
        self._thread.join(timeout=5)


def answer(name: str, payload: bytes) -> bytes:
    return f"{name}:".encode() + payload


def nonce(what: str) -> bytes:
    """A payload no other test (or earlier attempt) sends."""
    return f"{what}-{next(_nonce)}".encode()


def ask(session: zenoh.Session, key: str, payload: bytes) -> list[bytes]:
    replies = session.get(key, payload=payload, target=zenoh.QueryTarget.ALL, timeout=TIMEOUT_S)
    return [reply.ok.payload.to_bytes() for reply in replies if reply.ok is not None]


def settle(session: zenoh.Session) -> None:
    """Return once the router has handled everything ``session`` sent before, and ``session``
    has received everything the router forwarded to it before: a get's final reply comes back
    on the same links, after both."""
    start = time.monotonic()
    assert list(session.get(BARRIER_KEY, timeout=TIMEOUT_S)) == []
    assert time.monotonic() - start < TIMEOUT_S / 2, "the router did not answer the barrier"


def until(condition: Callable[[], Any], what: str) -> Any:
    """Repeat ``condition`` (each try waits on the network) until it is truthy."""
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
    raise AssertionError(f"waited {TIMEOUT_S} s for {what}")


def deliver(publisher: zenoh.Publisher, payload: bytes, inboxes: Sequence[Inbox]) -> None:
    """Put ``payload`` until every inbox has it: a new subscriber's route takes a moment."""

    def arrived() -> bool:
        publisher.put(payload)
        return all(inbox.wait_for(payload, timeout=0.1) for inbox in inboxes)

    until(arrived, f"{payload!r} to reach every allowed subscriber")


# --- logins --------------------------------------------------------------------------------


def test_only_a_known_user_with_its_own_password_can_connect(lab: Lab) -> None:
    anonymous = client_config(SERVICE, "", [lab.endpoint], wait_for_hub=False)
    del anonymous["transport"]
    refused = {
        "no credentials": zenoh.Config.from_json5(json.dumps(anonymous)),
        "a wrong password": lab.client(SERVICE, lab.passwords[SERVICE] + "x"),
        "another identity's password": lab.client(SERVICE, lab.passwords[RUNTIME]),
        "an unknown user": lab.client("intruder", lab.passwords[SERVICE]),
    }
    with zenoh.open(lab.client(SERVICE, lab.passwords[SERVICE])):
        pass  # the positive control: the same endpoint, the right login
    for what, config in refused.items():
        try:
            session = zenoh.open(config)
        except zenoh.ZError as exc:
            assert "Unable to connect" in str(exc), f"{what}: {exc}"
            continue
        session.close()
        pytest.fail(f"a client with {what} connected")


# --- queries -------------------------------------------------------------------------------


def check_query(lab: Lab, key: str, *, server: str, asker: str, impostors: Sequence[str]) -> None:
    """Only ``asker``'s queries on ``key`` reach ``server``'s queryable and get its answers;
    a queryable that an impostor declares on ``key`` is never reached."""
    refused_askers = [name for name in IDENTITIES if name != asker]
    serving = Server(server, lab.sessions[server], key)
    fakes: list[Server] = []
    try:
        first = nonce("control")
        assert until(lambda: ask(lab.senders[asker], key, first), f"{asker}'s answer on {key}") == [
            answer(server, first)
        ]
        refusals = {name: nonce(name) for name in refused_askers}
        for name, payload in refusals.items():
            assert ask(lab.senders[name], key, payload) == [], f"{name} was answered on {key}"
        second = nonce("control")
        assert ask(lab.senders[asker], key, second) == [answer(server, second)]
        # A declared querier sends only to queryables the router has declared to it.
        querier = lab.sessions[asker].declare_querier(
            key, target=zenoh.QueryTarget.ALL, timeout=TIMEOUT_S
        )
        try:
            by_querier = nonce("querier")
            replies = until(
                lambda: [r.ok.payload.to_bytes() for r in querier.get(payload=by_querier) if r.ok],
                f"{asker}'s querier to be answered on {key}",
            )
            assert replies == [answer(server, by_querier)]
        finally:
            querier.undeclare()
        leaked = [name for name, payload in refusals.items() if payload in serving.asked.items]
        assert not leaked, f"{leaked}' queries on {key} reached {server}"

        fakes = [Server(name, lab.sessions[name], key) for name in impostors]
        for name in impostors:
            settle(lab.sessions[name])  # the router has refused (or taken) each declaration
        third = nonce("control")
        assert ask(lab.senders[asker], key, third) == [answer(server, third)], (
            f"an impostor answered {asker} on {key}"
        )
        assert all(fake.asked.items == [] for fake in fakes)
    finally:
        for each in (serving, *fakes):
            each.close()


@pytest.mark.parametrize("leaf", ["planner", "trial", "estop"])
def test_only_the_service_reaches_the_runtimes_control_plane(lab: Lab, leaf: str) -> None:
    check_query(
        lab,
        f"navstudy/jackal1/{leaf}",
        server=RUNTIME,
        asker=SERVICE,
        impostors=(SIM, BRIDGE, OBSERVER, RUNTIME2),
    )


def test_only_the_service_reaches_the_simulators_scenarios(lab: Lab) -> None:
    check_query(
        lab,
        JACKAL1.sim_scenario,
        server=SIM,
        asker=SERVICE,
        impostors=(RUNTIME, BRIDGE, OBSERVER, RUNTIME2),
    )


def test_the_service_reaches_the_second_robots_runtime_and_no_other(lab: Lab) -> None:
    check_query(
        lab, JACKAL2.estop, server=RUNTIME2, asker=SERVICE, impostors=(RUNTIME, SIM, BRIDGE)
    )


# --- publications --------------------------------------------------------------------------

PUBLICATIONS: dict[str, tuple[tuple[str, ...], frozenset[str]]] = {
    # key: (who may publish it, who hears it); everyone else may do neither.
    JACKAL1.status: ((RUNTIME,), frozenset({SERVICE, OBSERVER})),
    JACKAL1.events: ((RUNTIME,), frozenset({SERVICE, SIM, OBSERVER})),
    "cmd_vel": ((RUNTIME,), frozenset({BRIDGE, SIM, OBSERVER})),
    "navstudy/plan": ((RUNTIME,), frozenset({BRIDGE, OBSERVER})),
    "velodyne_points": ((BRIDGE, SIM), frozenset({RUNTIME, OBSERVER})),
    "image_raw/compressed": ((BRIDGE, SIM), frozenset({RUNTIME, OBSERVER})),
    "odom": ((BRIDGE, SIM), frozenset({RUNTIME, OBSERVER})),
    "move_base/cmd_vel": ((BRIDGE,), frozenset({RUNTIME, OBSERVER})),
    JACKAL1.sim_metrics: ((SIM,), frozenset({SERVICE, OBSERVER})),
    # The second robot's commands, under its bridge namespace (its bridge is not connected).
    "jackal2/cmd_vel": ((RUNTIME2,), frozenset({OBSERVER})),
    # rmw_zenoh: the robot's own nodes read cmd_vel and no one but the runtime may write it, in
    # its own type or another (an attacker need not match the hash).
    RMW_WIRE.key("cmd_vel", rosmsg.TWIST): ((RUNTIME3,), frozenset({BRIDGE3, OBSERVER})),
    RMW_WIRE.key("cmd_vel", rosmsg.ODOMETRY): ((RUNTIME3,), frozenset({BRIDGE3, OBSERVER})),
    RMW_WIRE.key("navstudy/plan", rosmsg.PATH): ((RUNTIME3,), frozenset({BRIDGE3, OBSERVER})),
    RMW_WIRE.key("velodyne_points", rosmsg.POINTCLOUD2): (
        (BRIDGE3,),
        frozenset({RUNTIME3, OBSERVER}),
    ),
    # zenoh-bridge-ros1, under its namespace: the same rules on its keys.
    ROS1_WIRE.key("cmd_vel", rosmsg.TWIST): ((RUNTIME4,), frozenset({BRIDGE4, OBSERVER})),
    ROS1_WIRE.key("cmd_vel", rosmsg.PATH): ((RUNTIME4,), frozenset({BRIDGE4, OBSERVER})),
    ROS1_WIRE.key("odom", rosmsg.ODOMETRY): ((BRIDGE4,), frozenset({RUNTIME4, OBSERVER})),
}


@pytest.mark.parametrize(
    ("key", "sender"),
    [(key, sender) for key, (senders, _) in PUBLICATIONS.items() for sender in senders],
)
def test_a_publication_reaches_exactly_who_may_hear_it_from_exactly_who_may_send_it(
    lab: Lab, key: str, sender: str
) -> None:
    senders, hearers = PUBLICATIONS[key]
    refused = [name for name in IDENTITIES if name not in senders]
    # Everyone listens; the sender's own identity from its second session, so that what it
    # hears comes through the router.
    listening = {name: lab.sessions[name] for name in IDENTITIES if name != sender}
    listening[sender] = lab.senders[sender]
    inboxes = {name: Inbox() for name in listening}
    subscribers = [
        session.declare_subscriber(key, inboxes[name].sample) for name, session in listening.items()
    ]
    publisher = lab.sessions[sender].declare_publisher(key)
    try:
        allowed = [inboxes[name] for name in hearers]
        controls = [nonce("control"), nonce("control")]
        deliver(publisher, controls[0], allowed)
        refusals = {name: nonce(name) for name in refused}
        for name, payload in refusals.items():
            lab.senders[name].put(key, payload)
            settle(lab.senders[name])
        deliver(publisher, controls[1], allowed)
        for name in listening.keys() - hearers:
            settle(listening[name])
        for name, inbox in inboxes.items():
            heard = set(inbox.items)
            expected = set(controls) if name in hearers else set()
            assert heard == expected, (
                f"{key}: {name} heard {sorted(heard - expected)} and missed "
                f"{sorted(expected - heard)} (controls {controls}, refused {refusals})"
            )
    finally:
        publisher.undeclare()
        for subscriber in subscribers:
            subscriber.undeclare()


WILDCARD_SUBSCRIPTIONS = [
    # (publisher, key, listener, the key expression it subscribes to, as the code does)
    (RUNTIME, JACKAL1.status, SERVICE, "navstudy/*/status"),
    (RUNTIME, JACKAL1.events, SERVICE, "navstudy/*/events"),
    (SIM, JACKAL1.sim_metrics, SERVICE, "navstudy/*/sim/metrics"),
    (SIM, "odom", OBSERVER, "**"),
    (RUNTIME, "cmd_vel", OBSERVER, "**"),
]


@pytest.mark.parametrize(("sender", "key", "listener", "pattern"), WILDCARD_SUBSCRIPTIONS)
def test_a_wildcard_subscriber_alone_hears_a_declared_publisher(
    lab: Lab, sender: str, key: str, listener: str, pattern: str
) -> None:
    """A declared publisher sends only to subscriptions the router has declared to it; with the
    wildcard subscriber as the only one, that declaration is what the grants must allow."""
    inbox = Inbox()
    subscriber = lab.sessions[listener].declare_subscriber(pattern, inbox.sample)
    publisher = lab.sessions[sender].declare_publisher(key)
    try:
        deliver(publisher, nonce("control"), [inbox])
    finally:
        publisher.undeclare()
        subscriber.undeclare()


# --- liveliness ----------------------------------------------------------------------------


def alive(session: zenoh.Session, key: str) -> list[str]:
    replies = session.liveliness().get(key, timeout=TIMEOUT_S)
    return [str(reply.ok.key_expr) for reply in replies if reply.ok is not None]


def check_token(
    lab: Lab, key: str, *, owner: str, watchers: dict[str, str], blind: Sequence[str]
) -> None:
    """Only ``owner`` can declare the liveliness token ``key``: ``watchers`` (identity ->
    the key expression it follows, as the code does) see the owner's token come and go, and
    never one that another identity declares; ``blind`` identities see not even the owner's."""
    impostors = [name for name in IDENTITIES if name != owner]
    follows = {**watchers, **{name: key for name in blind}}

    def of_key(items: list[Any]) -> list[Any]:
        """What concerns ``key``: a wildcard watcher may still hear of an earlier test's token."""
        return [item for item in items if item[1] == key]

    def alive_keys(session: zenoh.Session, pattern: str) -> list[str]:
        return [found for found in alive(session, pattern) if found == key]

    inboxes = {name: Inbox() for name in follows}
    with contextlib.ExitStack() as stack:
        for name in impostors:
            fake = lab.senders[name].liveliness().declare_token(key)
            stack.callback(fake.undeclare)
        for name in impostors:
            settle(lab.senders[name])  # every fake declaration has been handled
        for name, pattern in follows.items():
            subscriber = (
                lab.sessions[name]
                .liveliness()
                .declare_subscriber(pattern, inboxes[name].token, history=True)
            )
            stack.callback(subscriber.undeclare)
        for name in follows:
            # The router sends a new liveliness subscriber the tokens already there before it
            # answers a later get: a fake that got through would be in the inbox now.
            settle(lab.sessions[name])
            seen = of_key(inboxes[name].items)
            assert seen == [], f"{name} sees a fake {key}: {seen}"
        # Liveliness gets also from sessions of their own: a session with a liveliness
        # subscriber answers a get from what that subscriber learnt; these ask the router.
        askers = {
            name: stack.enter_context(zenoh.open(lab.client(name, lab.passwords[name])))
            for name in follows
        }
        live = [lab.sessions[owner].liveliness().declare_token(key)]
        stack.callback(lambda: [token.undeclare() for token in live])
        for name in watchers:
            assert inboxes[name].wait_for((PUT, key)), f"{name} missed {key}"
            # A liveliness get within a few milliseconds of the token's arrival may miss it
            # (zenoh 1.10, with or without access control), hence the retries.
            for session in (lab.sessions[name], askers[name]):
                until(lambda s=session, name=name: alive_keys(s, watchers[name]) == [key], name)
        live.pop().undeclare()
        for name in watchers:
            assert inboxes[name].wait_for((DELETE, key)), f"{name}: no DELETE"
        for name in follows:
            for session in (lab.sessions[name], askers[name]):
                settle(session)
                # The fakes are old by now, past the window in which a get may miss a token.
                assert alive_keys(session, follows[name]) == [], f"{name} sees a fake {key}"
        for name in watchers:
            # The owner's PUT may come twice (the subscriber's history and the declaration).
            items = of_key(inboxes[name].items)
            assert set(items) == {(PUT, key), (DELETE, key)}
            assert items[-1] == (DELETE, key), f"{name}: {items}"
        for name in blind:
            assert of_key(inboxes[name].items) == [], f"{name} follows {key}: {inboxes[name].items}"


def test_only_the_runtime_can_say_that_it_is_up(lab: Lab) -> None:
    check_token(
        lab,
        JACKAL1.runtime,
        owner=RUNTIME,
        watchers={SERVICE: "navstudy/*/runtime", OBSERVER: "navstudy/**"},
        blind=(SIM, BRIDGE, RUNTIME2),
    )


def test_only_the_service_can_say_that_it_is_up(lab: Lab) -> None:
    check_token(
        lab,
        SERVICE_TOKEN,
        owner=SERVICE,
        watchers={RUNTIME: SERVICE_TOKEN, RUNTIME2: SERVICE_TOKEN, OBSERVER: "navstudy/**"},
        blind=(SIM, BRIDGE),
    )


def test_only_the_rmw_zenoh_robots_nodes_and_runtime_join_its_ros_graph(lab: Lab) -> None:
    """rmw_zenoh's graph tokens (``@ros2_lv/<domain>/...``, what ``ros2 node list`` reads) are
    declared by the robot's nodes and its runtime, and seen by them and the observer; a token
    that any other identity declares there is seen by no one."""
    graph = f"@ros2_lv/{RMW_ZENOH.ros_domain}"

    def token(name: str) -> str:
        return f"{graph}/{nonce(name).decode()}/0/0/NN/%/%/{name.replace('-', '_')}"

    members, watchers = (RUNTIME3, BRIDGE3), (RUNTIME3, BRIDGE3, OBSERVER)
    keys = {name: token(name) for name in IDENTITIES if name != OBSERVER}
    with contextlib.ExitStack() as stack:
        for name, key in keys.items():
            declared = lab.senders[name].liveliness().declare_token(key)
            stack.callback(declared.undeclare)
            settle(lab.senders[name])
        expected = {keys[name] for name in members}
        for name in watchers:
            session = lab.sessions[name]
            until(lambda s=session: expected <= set(alive(s, f"{graph}/**")), f"{name}'s graph")
            settle(session)
            seen = set(alive(session, f"{graph}/**")) & set(keys.values())
            assert seen == expected, f"{name} sees {sorted(seen - expected)} in the ROS graph"


def test_each_bridge_login_carries_the_namespace_in_its_own_plugins_words(lab: Lab) -> None:
    def plugins(name: str) -> Any:
        text = (lab.folder / f"{name}.json5").read_text().splitlines(keepends=True)
        config = json.loads("".join(line for line in text if not line.lstrip().startswith("//")))
        return config.get("plugins")

    assert plugins(identity("robot", "jackal2")) == {"ros2dds": {"namespace": "/jackal2"}}
    assert plugins(BRIDGE4) == {"ros1": {"bridge_namespace": "jackal4"}}
    assert plugins(BRIDGE3) is None and plugins(BRIDGE) is None


def test_a_runtime_config_gives_the_access_list_its_wire_and_domain() -> None:
    text = "ros: rmw_zenoh\nros_domain: 7\nbridge_namespace: bot1\ntopics: {odom: odometry}\n"
    robot = parse_robot("jackal3").with_runtime_config(text)
    assert (robot.ros, robot.ros_domain, robot.namespace) == ("rmw_zenoh", 7, "bot1")
    assert robot.topic("odom") == "7/bot1/odometry/*/*"
    assert robot.graph() == ("@ros2_lv/7/**",)
    ros1 = parse_robot("jackal4").with_runtime_config("ros: ros1\n")
    assert (ros1.topic("cmd_vel"), ros1.graph()) == ("*/*/*/cmd_vel", ("ros1_discovery_info/**",))
    assert parse_robot("jackal1").with_runtime_config("").topic("cmd_vel") == "cmd_vel"
    for bad, why in (("ros: ros3", "ros must be one of"), ("ros_domain: 300", "ros_domain must")):
        with pytest.raises(ValueError, match=why):
            parse_robot("jackal1").with_runtime_config(bad)
