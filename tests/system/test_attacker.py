"""An attacker against ``navstudy demo``'s real configuration: three processes, logins, the ACL.

The demo runs as a user would start it. The experimenter arms a trial and engages the e-stop;
then, from outside, an unauthenticated client, clients with a wrong password or an unknown user,
and valid identities in the wrong role (the simulator's, the observer's, the service's for what
only the runtime or the robot may say) try every control-plane key and forge every publication.
Afterwards the e-stop is still engaged, the planner is the armed one, no trial changed state, no
metrics were stored, no forged command reached ``cmd_vel``, and the runtime's log names every
refusal. Each "no effect" has a positive control: the same act by the right identity works.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
import zenoh

from policy_runtime import rosmsg
from policy_runtime.protocol import Keys
from testkit.processes import Network, free_port, wait_for
from testkit.study_http import new_participant_schedule, ok

pytestmark = pytest.mark.slow

ROBOT = "jackal1"
KEYS = Keys(ROBOT)
DEMO_LOGIN = ("demo", "navstudy-demo")


@dataclass
class Demo:
    http: httpx.Client
    network: Network
    log: Path

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def robot(self) -> dict:
        return self.http.get(f"/api/robots/{ROBOT}/status").json()


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Demo]:
    folder = tmp_path_factory.mktemp("attacked-demo")
    port = free_port()
    log = folder / "demo.log"
    command = ["service.cli", "demo", "--port", str(port), "--data-dir", str(folder / "data")]
    with log.open("wb") as out:
        process = subprocess.Popen(
            [sys.executable, "-m", *command],
            stdout=out,
            stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    try:
        wait_for(lambda: "navstudy demo is up" in log.read_text(), 180, "the demo banner")
        zenoh_dir = folder / "data" / "zenoh"
        endpoint = json.loads(_json_of(zenoh_dir / "service.json5"))["connect"]["endpoints"][0]
        base = f"http://127.0.0.1:{port}"
        token = httpx.post(f"{base}/api/auth/token", auth=DEMO_LOGIN, timeout=30).json()["token"]
        headers = {"Authorization": f"Bearer {token}"}
        with httpx.Client(base_url=base, headers=headers, timeout=30) as http:
            demo = Demo(http, Network(endpoint, ROBOT, zenoh_dir), log)
            wait_for(
                lambda: (demo.robot().get("status") or {}).get("sensor_age_s", {}).get("lidar"),
                120,
                "the runtime to see the simulated robot",
            )
            yield demo
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _json_of(path: Path) -> str:
    return "\n".join(line for line in path.read_text().splitlines() if not line.startswith("//"))


class Observer:
    """The observer identity, recording cmd_vel and status as the network delivers them."""

    def __init__(self, network: Network) -> None:
        self.session = zenoh.open(network.config("observer"))
        self.twists: list[tuple[float, float]] = []
        self.statuses: list[dict] = []
        self._changed = threading.Condition()
        self._subscribers = [
            self.session.declare_subscriber("cmd_vel", self._on_twist),
            self.session.declare_subscriber(KEYS.status, self._on_status),
        ]

    def _on_twist(self, sample: zenoh.Sample) -> None:
        with self._changed:
            self.twists.append(rosmsg.decode_twist(sample.payload.to_bytes()))
            self._changed.notify_all()

    def _on_status(self, sample: zenoh.Sample) -> None:
        with self._changed:
            self.statuses.append(json.loads(sample.payload.to_bytes()))
            self._changed.notify_all()

    def wait_statuses(self, more: int, timeout: float = 10.0) -> list[dict]:
        """Wait for ``more`` statuses after the ones already recorded, and return those."""
        with self._changed:
            start = len(self.statuses)
            if not self._changed.wait_for(lambda: len(self.statuses) >= start + more, timeout):
                raise TimeoutError(f"observer: fewer than {more} statuses in {timeout} s")
            return self.statuses[start:]

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self.session.close()


def replies(session: zenoh.Session, key: str, body: dict | bytes) -> list[bytes]:
    payload = body if isinstance(body, bytes) else json.dumps({"v": 1, **body}).encode()
    return [
        reply.ok.payload.to_bytes()
        for reply in session.get(key, payload=payload, timeout=1.0)
        if reply.ok is not None
    ]


CONTROL = [
    (KEYS.estop, {"engage": False}),
    (KEYS.planner, {"planner": "move_base"}),
    (KEYS.trial, {"action": "start", "trial_id": "1", "goal_distance_m": 50, "timeout_s": 600}),
    (KEYS.trial, {"action": "stop", "trial_id": "1"}),
    (KEYS.sim_scenario, {"action": "load", "scenario": "two_person", "approach": "diverge"}),
]


def test_logins_without_the_right_credentials_are_refused_and_logged(demo: Demo) -> None:
    network = demo.network
    for identity, password in ((None, None), ("service", "not-the-password"), ("mallory", "x")):
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            zenoh.open(network.config(identity, password)).close()
    # the positive control: the right password opens
    zenoh.open(network.config("service")).close()
    wait_for(
        lambda: all(
            what in demo.text()
            for what in ("Expected extension", "Invalid password", "Invalid user")
        ),
        20,
        "the runtime's log of the three refused logins",
    )


def _put(session: zenoh.Session, key: str, payload: bytes | str) -> None:
    """Put that waits rather than drops under congestion (data's default is to drop): a
    forged sample lost on a loaded machine would make a refusal pass without being tested, and
    the positive control wait for a sample that never left."""
    session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)


def test_wrong_roles_have_no_effect_and_every_refusal_is_logged(demo: Demo) -> None:
    http, network = demo.http, demo.network
    study = next(s for s in ok(http.get("/api/studies")) if s["robot_id"] == ROBOT)
    schedule = new_participant_schedule(http, study["id"])
    first, second = [t for t in schedule if t["scenario"] == "one_person"][:2]  # arm alone
    armed = ok(http.post(f"/api/trials/{first['id']}/arm", json={}))
    assert ok(http.post(f"/api/robots/{ROBOT}/estop", json={"engage": True}))["confirmed"]
    observer = Observer(network)
    try:
        before = observer.wait_statuses(2)[-1]
        assert before["estop"] and before["active"] == first["planner"]
        malformed_lidar = before["malformed"]["lidar"]
        garbage_cloud = b"\x00\x01\x00\x00not a point cloud"
        attackers = {name: zenoh.open(network.config(name)) for name in ("sim-jackal1", "observer")}
        service = zenoh.open(network.config("service"))
        try:
            for name, session in attackers.items():
                for key, body in CONTROL:
                    assert replies(session, key, body) == [], f"{name} got a reply on {key}"
                forged_status = {**before, "estop": False, "active": "move_base", "v": 1}
                forged_end = {
                    "v": 1,
                    "event": "trial_ended",
                    "trial_id": str(first["id"]),
                    "reason": "goal_reached",
                    "telemetry": {
                        "duration_s": 1.0,
                        "path_length_m": 1.0,
                        "safety_stops": 0,
                        "planner": first["planner"],
                    },
                    "time": 0.0,
                }
                metrics = {
                    "v": 1,
                    "trial_id": str(second["id"]),
                    "time_intimate_s": 0.0,
                    "time_personal_s": 0.0,
                    "collisions": 0,
                    "path_length_m": 1.0,
                    "path_irregularity_rad": 0.0,
                    "mean_abs_jerk": 0.0,
                    "goal_reached": True,
                }
                _put(session, KEYS.status, json.dumps(forged_status))
                _put(session, KEYS.events, json.dumps(forged_end))
                _put(session, "navstudy/otherbot/sim/metrics", json.dumps(metrics))
                _put(session, "cmd_vel", rosmsg.encode_twist(1.0, 0.5))
            for session in (attackers["observer"], service):
                _put(session, "velodyne_points", garbage_cloud)
                _put(session, "cmd_vel", rosmsg.encode_twist(1.0, 0.5))
                _put(session, KEYS.status, json.dumps({**before, "estop": False}))
            # The simulator may publish its metrics, but only for a trial that ran (the service
            # refuses the rest): the scheduled second trial gets none.
            _put(attackers["sim-jackal1"], KEYS.sim_metrics, json.dumps(metrics))
            # Positive control for the sensor keys: the robot's own identity does reach the
            # runtime, which counts the garbage.
            _put(attackers["sim-jackal1"], "velodyne_points", garbage_cloud)
            after = wait_for(
                lambda: next(
                    (s for s in observer.wait_statuses(1) if s["malformed"]["lidar"] > 0), None
                ),
                10,
                "the runtime to count the simulator's garbage cloud",
            )
            assert after["malformed"]["lidar"] == malformed_lidar + 1  # the observer's was dropped
            later = observer.wait_statuses(3)
            assert all(s["estop"] and s["active"] == first["planner"] for s in later)
            assert all(s["trial_id"] is None for s in later)
            assert all(twist == (0.0, 0.0) for twist in observer.twists)
            assert observer.twists, "the observer heard no cmd_vel at all"
            view = demo.robot()["status"]
            assert view["estop"] and view["active"] == armed["ack"]["active"]
            assert ok(http.get(f"/api/trials/{first['id']}"))["state"] == "armed"
            assert ok(http.get(f"/api/trials/{second['id']}"))["metrics"] is None
            # Positive control for the control plane: the service's own identity is answered.
            assert replies(service, KEYS.planner, {"planner": first["planner"]}) != []
        finally:
            for session in (*attackers.values(), service):
                session.close()
        refusals = [
            "REFUSED sim-jackal1: Query (ingress) on navstudy/jackal1/estop",
            "REFUSED sim-jackal1: Query (ingress) on navstudy/jackal1/planner",
            "REFUSED sim-jackal1: Put (ingress) on navstudy/jackal1/status",
            "REFUSED sim-jackal1: Put (ingress) on navstudy/jackal1/events",
            "REFUSED sim-jackal1: Put (ingress) on navstudy/otherbot/sim/metrics",
            "REFUSED sim-jackal1: Put (ingress) on cmd_vel",
            "REFUSED observer: Query (ingress) on navstudy/jackal1/trial",
            "REFUSED observer: Put (ingress) on velodyne_points",
            "REFUSED service: Put (ingress) on cmd_vel",
            "REFUSED service: Put (ingress) on navstudy/jackal1/status",
        ]
        wait_for(lambda: all(line in demo.text() for line in refusals), 20, "the logged refusals")
        released = ok(http.post(f"/api/robots/{ROBOT}/estop", json={"engage": False}))
        assert released["confirmed"] and released["reply"]["engaged"] is False
        assert not observer.wait_statuses(2)[-1]["estop"]
    finally:
        observer.close()
