"""The robot link believes a robot only about itself and its own trials (issue #12).

A scripted runtime (:class:`FakeRuntime`, a real zenoh session listening on a loopback endpoint)
plays the robot: it serves ``planner``, ``trial`` and ``estop``, records every request, and
publishes exactly the statuses, events and metrics a test tells it to, forged ones included. The
service runs with its real robot link and a real SQLite or PostgreSQL database. Every wait is on
a condition with a deadline: a committed trial change (followed on the service's engine), a
warning logged by the link or the sink, a request received by the fake runtime, or the link's
own change counter; a refusal is waited for by its warning, after which nothing else happens.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import pytest
import zenoh
from fastapi.testclient import TestClient
from sqlmodel import Session, select

from policy_runtime import protocol as p
from policy_runtime.protocol.zenoh_config import loopback_config
from service import trials
from service.app import create_app
from service.db.models import AuditEvent, Trial
from service.robot_events import DatabaseSink
from service.robot_link import RobotLink
from service.settings import Settings
from testkit.api_client import Api, create_accounts

T = TypeVar("T")
ROBOT = "jackal1"
LIDAR_SHA = "ab" * 32
OTHER_SHA = "cd" * 32
TIMEOUT = 10.0

PROTOCOL = {
    "slug": "integrity",
    "title": "Robot link integrity",
    "robot_id": ROBOT,
    "seed": 5,
    "goal_distance_m": 3.0,
    "instrument": "pirk2022-social-navigation",
    "counterbalancing": "none",
    "planners": [
        {"name": "classical", "kind": "classical"},
        {"name": "lidar", "kind": "learned", "modality": "lidar"},
    ],
    "scenarios": [{"name": "one_person", "approaches": ["frontal"]}],
}


def wait(condition: Callable[[], T], changed: threading.Condition, what: str) -> T:
    """Wait on ``changed`` until ``condition()`` is truthy (re-checked on every notify)."""
    deadline = time.monotonic() + TIMEOUT
    with changed:
        while not (value := condition()):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"no {what} within {TIMEOUT} s")
            changed.wait(remaining)
        return value


# --- the scripted runtime ------------------------------------------------------------------


@dataclass(frozen=True)
class Request:
    leaf: str
    body: dict[str, Any]


class FakeRuntime:
    """A runtime for ``robot`` that listens on ``endpoint`` (the hub the service connects to).

    ``shas`` gives each planner's checkpoint sha256 in its acknowledgement; with
    ``refuse_stop`` a trial stop is answered with an error (the stop is not confirmed).
    """

    def __init__(self, endpoint: str, robot: str = ROBOT, shas: dict[str, str] | None = None):
        self.keys = p.Keys(robot)
        self.shas = shas if shas is not None else {"lidar": LIDAR_SHA}
        self.refuse_stop = False
        self.active = "idle"
        self.changed = threading.Condition()
        self.requests: list[Request] = []
        self.service_seen = False
        self._threads: list[threading.Thread] = []
        self.session = zenoh.open(zenoh.Config.from_json5(loopback_config(listen=[endpoint])))
        try:
            self._entities: list[Any] = []
            for leaf in ("planner", "trial", "estop"):
                queryable = self.session.declare_queryable(
                    p.key(robot, leaf), zenoh.handlers.FifoChannel(64)
                )
                self._entities.append(queryable)
                self._read(queryable.handler, lambda q, leaf=leaf: self._answer(leaf, q))
            watch = self.session.liveliness().declare_subscriber(
                p.SERVICE_TOKEN, history=True, handler=zenoh.handlers.FifoChannel(64)
            )
            self._entities.append(watch)
            self._read(watch.handler, self._on_service)
            self._entities.append(self.session.liveliness().declare_token(self.keys.runtime))
        except BaseException:
            self.close()
            raise

    def _read(self, handler: Any, handle: Callable[[Any], None]) -> None:
        def run() -> None:
            while True:
                try:
                    item = handler.recv()
                except zenoh.ZError:
                    return
                handle(item)

        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        self._threads.append(thread)

    def _on_service(self, sample: Any) -> None:
        with self.changed:
            self.service_seen = sample.kind == zenoh.SampleKind.PUT
            self.changed.notify_all()

    def _answer(self, leaf: str, query: Any) -> None:
        with query:
            body = json.loads(query.payload.to_bytes())
            reply = self._reply(leaf, body)
            with self.changed:
                self.requests.append(Request(leaf, body))
                self.changed.notify_all()
            query.reply(query.key_expr, reply.to_bytes())

    def _reply(self, leaf: str, body: dict[str, Any]) -> p.Message:
        if leaf == "planner":
            self.active = body["planner"]
            return p.PlannerAck(
                active=self.active, checkpoint_sha256=self.sha, switched_at=time.time()
            )
        if leaf == "estop":
            return p.EstopReply(engaged=body["engage"], at=time.time())
        if body["action"] == "stop" and self.refuse_stop:
            return p.ErrorReply(error="trial_id: another trial is running")
        state = "running" if body["action"] == "start" else "stopped"
        return p.TrialReply(trial_id=body["trial_id"], state=state)

    @property
    def sha(self) -> str | None:
        return self.shas.get(self.active)

    # --- what the tests make it say ---

    def put(self, key: str, message: p.Message) -> None:
        self.session.put(key, message.to_bytes())

    def status(self, key: str | None = None, **changes: Any) -> p.RuntimeStatus:
        """Publish a status (the current planner unless changed) on ``key`` (its own)."""
        fields: dict[str, Any] = {
            "robot_id": self.keys.robot_id,
            "state": "driving",
            "active": self.active,
            "active_checkpoint_sha256": self.sha,
            "planners": [],
            "sensor_age_s": {"odom": 0.01, "lidar": 0.05},
            "cmd_rate_hz": 10.0,
            "safety_stops": 0,
            "malformed": {},
            "estop": False,
            "time": time.time(),
            **changes,
        }
        status = p.RuntimeStatus(**fields)
        self.put(key or self.keys.status, status)
        return status

    def requests_to(self, leaf: str) -> list[dict[str, Any]]:
        with self.changed:
            return [r.body for r in self.requests if r.leaf == leaf]

    def wait_request(self, leaf: str, predicate: Callable[[dict[str, Any]], bool]) -> dict:
        def found() -> dict[str, Any] | None:
            return next((b for b in self.requests_to(leaf) if predicate(b)), None)

        return wait(found, self.changed, f"{leaf} request")

    def close(self) -> None:
        for entity in getattr(self, "_entities", []):
            entity.undeclare()
        self.session.close()
        for thread in self._threads:
            thread.join(timeout=2)

    def __enter__(self) -> FakeRuntime:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def telemetry(planner: str = "classical", sha: str | None = None) -> p.Telemetry:
    return p.Telemetry(
        duration_s=4.0, path_length_m=3.1, safety_stops=0, planner=planner, checkpoint_sha256=sha
    )


def ended(trial_id: object, reason: str = "goal_reached", **changes: Any) -> p.TrialEnded:
    fields = {"telemetry": telemetry(), "time": time.time(), **changes}
    return p.TrialEnded(trial_id=str(trial_id), reason=reason, **fields)


def metrics(trial_id: object, collisions: int = 0) -> p.TrialMetrics:
    return p.TrialMetrics(
        trial_id=str(trial_id),
        time_intimate_s=0.0,
        time_personal_s=1.5,
        collisions=collisions,
        path_length_m=3.0,
        path_irregularity_rad=0.2,
        mean_abs_jerk=0.1,
        goal_reached=True,
    )


# --- what the service did ------------------------------------------------------------------


class Warnings:
    """The warnings ``caplog`` captured, with a condition to wait on: the handler of the test's
    current phase is made to notify after each record it stores (hooked on first use, which is
    in the test's body)."""

    def __init__(self, caplog: pytest.LogCaptureFixture) -> None:
        self.caplog = caplog
        self.changed = threading.Condition()
        self._hooked: logging.Handler | None = None

    def _hook(self) -> None:
        handler = self.caplog.handler
        if handler is self._hooked:
            return
        emit = handler.emit

        def notifying(record: logging.LogRecord) -> None:
            emit(record)
            with self.changed:
                self.changed.notify_all()

        handler.emit = notifying  # type: ignore[method-assign]
        self._hooked = handler

    def lines(self, *parts: str) -> list[str]:
        return [
            message
            for record in self.caplog.records
            if record.levelno == logging.WARNING
            and all(part in (message := record.getMessage()) for part in parts)
        ]

    def wait_for(self, *parts: str) -> str:
        with self.changed:
            self._hook()
        return wait(lambda: next(iter(self.lines(*parts)), None), self.changed, f"{parts}")


class Commits:
    """Trial changes committed on the service's engine (the hook the planner check uses)."""

    def __init__(self) -> None:
        self.changed = threading.Condition()
        self.seen: list[trials.TrialChange] = []

    def __call__(self, change: trials.TrialChange) -> None:
        with self.changed:
            self.seen.append(change)
            self.changed.notify_all()

    def wait_for(self, trial_id: int, state: str) -> trials.TrialChange:
        def found() -> trials.TrialChange | None:
            return next((c for c in self.seen if (c.trial_id, c.state) == (trial_id, state)), None)

        return wait(found, self.changed, f"commit of trial {trial_id} {state}")


@dataclass
class Service:
    api: Api
    link: RobotLink
    engine: Any
    warnings: Warnings
    commits: Commits
    robot: FakeRuntime

    def trial(self, trial_id: int) -> Trial:
        with Session(self.engine) as db:
            return db.get(Trial, trial_id)

    def audit(self, trial_id: int, action: str) -> list[AuditEvent]:
        with Session(self.engine) as db:
            query = select(AuditEvent).where(
                AuditEvent.entity == "trial",
                AuditEvent.entity_id == trial_id,
                AuditEvent.action == action,
            )
            return list(db.exec(query))

    def view_until(self, condition: Callable[[dict[str, Any]], Any], robot: str = ROBOT) -> Any:
        """Wait on the link's change counter until the robot's view satisfies ``condition``."""
        deadline = time.monotonic() + TIMEOUT
        seq = self.link.seq
        while not (value := condition(self.link.snapshot(robot))):
            if time.monotonic() > deadline:
                raise TimeoutError(f"robot view: {self.link.snapshot(robot)}")
            seq = self.link.wait_for_change(seq, deadline - time.monotonic())
        return value

    def schedule(self, slug: str = "integrity", **changes: Any) -> list[dict[str, Any]]:
        protocol = {**PROTOCOL, "slug": slug, **changes}
        study = self.api.check("POST", "/api/studies", 201, json={"protocol": protocol})
        participant = self.api.check(
            "POST",
            f"/api/studies/{study['id']}/participants",
            201,
            json={"consent_given": True, "consent_form_version": "1"},
        )
        self.api.check("POST", f"/api/participants/{participant['id']}/sessions", 201)
        return self.api.check("GET", f"/api/participants/{participant['id']}/schedule")

    def run(self, trial: dict[str, Any]) -> int:
        """Arm and start ``trial`` on the fake runtime; its id once the start is committed."""
        self.api.check("POST", f"/api/trials/{trial['id']}/arm")
        self.api.check("POST", f"/api/trials/{trial['id']}/start")
        self.commits.wait_for(trial["id"], "running")
        return trial["id"]


@pytest.fixture
def service(
    database_url: str, zenoh_endpoint: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> Iterator[Service]:
    caplog.set_level(logging.INFO, logger="service")
    create_accounts(database_url)
    settings = Settings(
        data_dir=tmp_path,
        database_url=database_url,
        zenoh_connect=[zenoh_endpoint],
        robot_timeout_s=1.0,
    )
    with FakeRuntime(zenoh_endpoint) as robot, TestClient(create_app(settings)) as http:
        app: Any = http.app
        commits = Commits()
        unfollow = trials.follow_commits(app.state.engine, commits)
        try:
            svc = Service(
                Api.as_user(http, "exp"),
                app.state.robot,
                app.state.engine,
                Warnings(caplog),
                commits,
                robot,
            )
            wait(lambda: robot.service_seen, robot.changed, "the service's token")
            svc.view_until(lambda view: view["alive"])
            yield svc
        finally:
            unfollow()


# --- reports about somebody else's trial ----------------------------------------------------


def test_trial_ended_for_another_robots_trial_or_one_not_running_changes_nothing(
    service: Service,
) -> None:
    running, scheduled = service.schedule()
    running_id = service.run(running)

    service.robot.put("navstudy/otherbot/events", ended(running_id))
    service.warnings.wait_for("otherbot", "navstudy/otherbot/events", "a trial of robot jackal1")
    service.robot.put(service.robot.keys.events, ended(scheduled["id"]))
    service.warnings.wait_for("navstudy/jackal1/events", "is scheduled, not running")
    service.robot.put(service.robot.keys.events, ended(scheduled["id"], reason="stopped"))
    service.warnings.wait_for("navstudy/jackal1/events", "never ran")
    service.robot.put(service.robot.keys.events, ended("not-a-trial"))
    service.warnings.wait_for("navstudy/jackal1/events", "not a trial id of this service")

    trial = service.trial(running_id)
    assert (trial.state, trial.telemetry, trial.end_reason) == ("running", None, None)
    trial = service.trial(scheduled["id"])
    assert (trial.state, trial.telemetry) == ("scheduled", None)
    assert service.warnings.lines(
        "robot otherbot", "navstudy/otherbot/events", f"trial {running_id}"
    )


def test_a_second_trial_ended_is_refused_and_keeps_the_first_telemetry(service: Service) -> None:
    trial_id = service.run(service.schedule()[0])
    service.robot.put(service.robot.keys.events, ended(trial_id))
    service.commits.wait_for(trial_id, "completed")
    forged = ended(
        trial_id, reason="fault", telemetry=telemetry().model_copy(update={"path_length_m": 99.0})
    )
    service.robot.put(service.robot.keys.events, forged)
    service.warnings.wait_for("navstudy/jackal1/events", f"trial {trial_id}", "not running")
    trial = service.trial(trial_id)
    assert (trial.state, trial.end_reason) == ("awaiting_response", "goal_reached")
    assert trial.telemetry["path_length_m"] == 3.1


def test_metrics_under_another_robots_key_or_for_a_trial_that_never_ran_are_refused(
    service: Service,
) -> None:
    ran, scheduled = service.schedule()
    ran_id = service.run(ran)
    service.robot.put("navstudy/otherbot/sim/metrics", metrics(ran_id))
    service.warnings.wait_for("otherbot", "navstudy/otherbot/sim/metrics", "a trial of robot")
    service.robot.put(service.robot.keys.sim_metrics, metrics(scheduled["id"]))
    service.warnings.wait_for("navstudy/jackal1/sim/metrics", "never ran")
    assert service.trial(ran_id).metrics is None
    assert service.trial(scheduled["id"]).metrics is None
    assert service.audit(ran_id, "trial.metrics") == []
    assert service.warnings.lines("robot jackal1", "navstudy/jackal1/sim/metrics", "never ran")


def test_a_second_metrics_set_is_refused(service: Service) -> None:
    trial_id = service.run(service.schedule()[0])
    service.robot.put(service.robot.keys.sim_metrics, metrics(trial_id, collisions=0))
    service.robot.put(service.robot.keys.sim_metrics, metrics(trial_id, collisions=7))
    service.warnings.wait_for("navstudy/jackal1/sim/metrics", "has its metrics already")
    assert service.trial(trial_id).metrics["collisions"] == 0
    assert len(service.audit(trial_id, "trial.metrics")) == 1


# --- statuses ---------------------------------------------------------------------------------


def test_a_status_naming_another_robot_is_ignored(service: Service) -> None:
    real = service.robot.status(estop=True, safety_stops=3)
    service.view_until(lambda v: (v["status"] or {}).get("time") == real.time)

    service.robot.status(robot_id="otherbot", estop=False)  # on jackal1's key
    service.warnings.wait_for("robot 'jackal1'", "navstudy/jackal1/status", "names robot")
    service.robot.status(key="navstudy/otherbot/status", estop=False)  # says jackal1
    service.warnings.wait_for("robot 'otherbot'", "navstudy/otherbot/status", "names robot")

    view = service.link.snapshot(ROBOT)["status"]
    assert (view["estop"], view["safety_stops"], view["time"]) == (True, 3, real.time)
    assert service.link.snapshot("otherbot")["status"] is None
    assert service.warnings.lines("navstudy/jackal1/status", "'otherbot'")


def test_liveliness_of_an_invalid_robot_id_is_ignored(service: Service) -> None:
    token = service.robot.session.liveliness().declare_token("navstudy/bad.robot/runtime")
    try:
        service.warnings.wait_for("navstudy/bad.robot/runtime", "no valid robot id")
        assert service.link.snapshot("bad.robot")["alive"] is False
        assert service.link.snapshot(ROBOT)["alive"] is True  # the valid one, for contrast
    finally:
        token.undeclare()


# --- the planner check -------------------------------------------------------------------------


def wait_aborted(service: Service, trial_id: int) -> Trial:
    service.commits.wait_for(trial_id, "aborted")
    trial = service.trial(trial_id)
    assert (trial.state, trial.end_reason) == ("aborted", "planner_mismatch")
    assert trial.abort_reason.startswith("planner_mismatch: ")
    return trial


@pytest.mark.parametrize(
    ("changes", "planner", "reported"),
    [
        ({"active": "move_base"}, "classical", {"planner": "move_base", "checkpoint_sha256": None}),
        (
            {"active_checkpoint_sha256": OTHER_SHA},
            "lidar",
            {"planner": "lidar", "checkpoint_sha256": OTHER_SHA},
        ),
    ],
    ids=["planner", "checkpoint"],
)
def test_a_status_with_another_planner_stops_the_robot_and_aborts_the_trial(
    service: Service, changes: dict[str, Any], planner: str, reported: dict[str, Any]
) -> None:
    schedule = service.schedule()
    trial_id = service.run(next(t for t in schedule if t["planner"] == planner))
    service.robot.status(trial_id=str(trial_id), **changes)

    stop = service.robot.wait_request("trial", lambda b: b["action"] == "stop")
    assert (stop["trial_id"], stop["reason"]) == (str(trial_id), "planner_mismatch")
    wait_aborted(service, trial_id)
    (event,) = service.audit(trial_id, "trial.planner_mismatch")
    assert event.detail["reported"] == reported
    assert event.detail["armed"]["planner"] == planner
    assert (event.detail["source"], event.detail["stop_confirmed"]) == ("status", True)
    assert service.robot.requests_to("estop") == []  # the stop was confirmed


def test_a_planner_switch_mid_trial_with_a_refused_stop_engages_the_estop(
    service: Service,
) -> None:
    trial_id = service.run(service.schedule()[0])
    service.robot.refuse_stop = True
    switched = p.PlannerSwitched(previous="classical", active="move_base", time=time.time())
    service.robot.put(service.robot.keys.events, switched)

    service.robot.wait_request("trial", lambda b: b["action"] == "stop")
    estop = service.robot.wait_request("estop", lambda b: True)
    assert estop["engage"] is True
    wait_aborted(service, trial_id)
    (event,) = service.audit(trial_id, "trial.planner_mismatch")
    assert event.detail["source"] == "planner_switched event"
    assert (event.detail["stop_confirmed"], event.detail["estop_confirmed"]) == (False, True)


def test_a_trial_ended_with_another_planners_telemetry_aborts_the_trial(service: Service) -> None:
    trial_id = service.run(service.schedule()[0])
    service.robot.put(service.robot.keys.events, ended(trial_id, telemetry=telemetry("move_base")))
    trial = wait_aborted(service, trial_id)
    assert trial.telemetry["planner"] == "move_base"  # kept, as evidence


def test_a_matching_status_during_a_running_trial_changes_nothing(service: Service) -> None:
    trial_id = service.run(service.schedule()[0])
    for _ in range(5):
        last = service.robot.status(trial_id=str(trial_id))
    service.view_until(lambda v: (v["status"] or {}).get("time") == last.time)
    # a status is checked before the link counts it as seen: this one was checked
    assert service.link.mismatches == 0
    assert service.robot.requests_to("estop") == []
    assert [b["action"] for b in service.robot.requests_to("trial")] == ["start"]
    assert service.trial(trial_id).state == "running"
    assert service.audit(trial_id, "trial.planner_mismatch") == []


def test_a_planner_switched_behind_the_services_back_refuses_the_start(service: Service) -> None:
    trial = service.schedule()[0]
    service.api.check("POST", f"/api/trials/{trial['id']}/arm")
    service.commits.wait_for(trial["id"], "armed")
    switched = service.robot.status(active="move_base")
    service.view_until(lambda v: (v["status"] or {}).get("time") == switched.time)
    refused = service.api.check("POST", f"/api/trials/{trial['id']}/start", 409)
    assert "move_base" in refused["detail"]
    assert service.trial(trial["id"]).state == "armed"
    assert [b["action"] for b in service.robot.requests_to("trial")] == []


# --- a runtime that outlived the service -------------------------------------------------------


def test_a_service_lost_trial_ended_aborts_the_running_trial(service: Service) -> None:
    trial_id = service.run(service.schedule()[0])
    lost = ended(trial_id, reason="service_lost", detail="the study service went away")
    service.robot.put(service.robot.keys.events, lost)
    service.commits.wait_for(trial_id, "aborted")
    trial = service.trial(trial_id)
    assert (trial.state, trial.end_reason) == ("aborted", "service_lost")
    assert trial.abort_reason == "service_lost: the study service went away"
    assert trial.telemetry["path_length_m"] == 3.1


# --- the in-memory record the planner check reads ----------------------------------------------


def test_trial_changes_reach_the_watch_only_once_committed(service: Service) -> None:
    first, second = service.schedule()
    with Session(service.engine, expire_on_commit=False) as db:
        trials.arm(db, first["id"], "exp", service.link)
        db.rollback()  # never committed: never announced
        trials.arm(db, second["id"], "exp", service.link)
        db.commit()
    armed = service.commits.wait_for(second["id"], "armed")
    assert armed.robot_id == ROBOT and armed.ack["active"] == "lidar"
    assert [c for c in service.commits.seen if c.trial_id == first["id"]] == []
    assert service.link.watch.get(ROBOT, first["id"]) is None
    watched = service.link.watch.get(ROBOT, second["id"])
    assert (watched.planner, watched.checkpoint_sha256, watched.running) == (
        "lidar",
        LIDAR_SHA,
        False,
    )


def test_a_restarted_service_watches_the_trials_already_running(service: Service) -> None:
    trial_id = service.run(service.schedule()[0])
    replayed: list[trials.TrialChange] = []
    unfollow = DatabaseSink(service.engine).follow(replayed.append)
    unfollow()
    (change,) = replayed
    assert (change.robot_id, change.trial_id, change.state) == (ROBOT, trial_id, "running")
    assert change.ack["active"] == "classical"
