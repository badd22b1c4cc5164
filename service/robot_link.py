"""The service's link to policy runtimes over zenoh (the study control plane).

One zenoh session serves every robot: it follows the runtimes' liveliness tokens, their status
and events, and the simulator's metrics under ``navstudy/*/...``, and sends planner switches,
trial starts and stops, and e-stops as queries. Everything zenoh delivers is read by the link's
own threads (never inside a zenoh callback) and handed to :class:`RobotEventSink`, which writes
to the database. The session is opened and closed by the FastAPI lifespan, never at import time.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import zenoh

from policy_runtime import protocol as p
from policy_runtime.protocol.zenoh_config import load_config, open_session
from service.errors import Conflict, RobotUnavailable
from service.settings import Settings

log = logging.getLogger(__name__)


class RobotEventSink(Protocol):
    """Where the link delivers what runtimes report (see ``service.robot_events``)."""

    def trial_ended(self, robot_id: str, event: p.TrialEnded) -> None: ...

    def metrics(self, robot_id: str, metrics: p.TrialMetrics) -> None: ...

    def runtime_lost(self, robot_id: str) -> None: ...


@dataclass
class RobotView:
    """What the service knows about one robot right now."""

    robot_id: str
    alive: bool = False
    status: dict[str, Any] | None = None
    status_at: float | None = None
    last_event: dict[str, Any] | None = None
    events: list[dict[str, Any]] = field(default_factory=list)

    def snapshot(self) -> dict[str, Any]:
        age = None if self.status_at is None else round(time.monotonic() - self.status_at, 3)
        return {
            "robot_id": self.robot_id,
            "link": "connected",
            "alive": self.alive,
            "status": self.status,
            "status_age_s": age,
            "last_event": self.last_event,
        }


def robot_of_key(key: str) -> str:
    """``navstudy/<robot>/...`` -> ``<robot>``."""
    parts = str(key).split("/")
    return parts[1] if len(parts) > 2 and parts[0] == "navstudy" else ""


class RobotLink:
    """Control-plane client for all robots reachable through one zenoh session."""

    def __init__(self, settings: Settings, sink: RobotEventSink) -> None:
        self.settings = settings
        self.sink = sink
        self.timeout = settings.robot_timeout_s
        self._views: dict[str, RobotView] = {}
        self._changed = threading.Condition()
        self._seq = 0
        self._threads: list[threading.Thread] = []
        self._session: zenoh.Session | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._opener: threading.Thread | None = None
        self._token: zenoh.LivelinessToken | None = None

    # --- lifecycle -----------------------------------------------------------------------

    def open(self) -> None:
        """Start connecting in the background: the service must come up while the robot is off."""
        self._stop.clear()
        self._opener = threading.Thread(target=self._connect, name="robot-link-open", daemon=True)
        self._opener.start()

    def _connect(self) -> None:
        session = open_session(
            lambda: load_config(self.settings.zenoh_config, connect=self.settings.zenoh_connect),
            stop=self._stop,
        )
        if session is None:
            return
        with self._lock:
            if self._stop.is_set():
                session.close()
                return
            self._declare(session)
            self._session = session
        self._bump()

    def _declare(self, session: zenoh.Session) -> None:
        channels: list[tuple[str, Any, Callable[[Any], None]]] = [
            (
                "liveliness",
                session.liveliness().declare_subscriber(
                    "navstudy/*/runtime", history=True, handler=zenoh.handlers.FifoChannel(256)
                ),
                self._on_liveliness,
            ),
            (
                "status",
                session.declare_subscriber(
                    "navstudy/*/status", handler=zenoh.handlers.RingChannel(16)
                ),
                self._on_status,
            ),
            (
                "events",
                session.declare_subscriber(
                    "navstudy/*/events", handler=zenoh.handlers.FifoChannel(1024)
                ),
                self._on_event,
            ),
            (
                "metrics",
                session.declare_subscriber(
                    "navstudy/*/sim/metrics", handler=zenoh.handlers.FifoChannel(256)
                ),
                self._on_metrics,
            ),
        ]
        for name, subscriber, handle in channels:
            thread = threading.Thread(
                target=self._pump, args=(subscriber, handle), name=f"robot-link-{name}", daemon=True
            )
            thread.start()
            self._threads.append(thread)
        # Declared last, so a runtime that sees the service arrive can re-send what it missed
        # to subscribers that are already there.
        self._token = session.liveliness().declare_token(p.SERVICE_TOKEN)

    def close(self) -> None:
        """Stop connecting, close the session; the pump threads end when their channels close."""
        self._stop.set()
        if self._opener is not None:
            self._opener.join(timeout=5)
        with self._lock:
            if self._session is not None:
                self._session.close()
                self._session = None
        for thread in self._threads:
            thread.join(timeout=2)
        self._threads.clear()
        self._bump()

    @property
    def connected(self) -> bool:
        return self._session is not None

    def _pump(self, subscriber: Any, handle: Callable[[Any], None]) -> None:
        for sample in subscriber:
            try:
                handle(sample)
            except Exception:  # a bad sample or a DB hiccup must not end the pump
                log.exception("robot link: could not handle a sample on %s", sample.key_expr)

    # --- what runtimes tell us -----------------------------------------------------------

    def _view(self, robot_id: str) -> RobotView:
        view = self._views.get(robot_id)
        if view is None:
            view = self._views[robot_id] = RobotView(robot_id)
        return view

    def _bump(self) -> None:
        with self._changed:
            self._seq += 1
            self._changed.notify_all()

    def _on_liveliness(self, sample: Any) -> None:
        robot_id = robot_of_key(sample.key_expr)
        alive = sample.kind == zenoh.SampleKind.PUT
        view = self._view(robot_id)
        was_alive = view.alive
        view.alive = alive
        if not alive:
            view.status = None
        self._bump()
        if was_alive and not alive:
            self.sink.runtime_lost(robot_id)

    def _on_status(self, sample: Any) -> None:
        status = p.decode(sample.payload.to_bytes(), p.RuntimeStatus)
        view = self._view(robot_of_key(sample.key_expr))
        view.status = status.model_dump(mode="json")
        view.status_at = time.monotonic()
        self._bump()

    def _on_event(self, sample: Any) -> None:
        robot_id = robot_of_key(sample.key_expr)
        event = p.decode(sample.payload.to_bytes(), p.Event)
        view = self._view(robot_id)
        view.last_event = event.model_dump(mode="json")
        view.events = [*view.events[-49:], view.last_event]
        self._bump()
        if isinstance(event, p.TrialEnded):
            self.sink.trial_ended(robot_id, event)

    def _on_metrics(self, sample: Any) -> None:
        metrics = p.decode(sample.payload.to_bytes(), p.TrialMetrics)
        self.sink.metrics(robot_of_key(sample.key_expr), metrics)

    # --- what we ask of them -------------------------------------------------------------

    def snapshot(self, robot_id: str) -> dict[str, Any]:
        view = self._view(robot_id).snapshot()
        if not self.connected:
            view["link"] = "connecting"
        return view

    @property
    def seq(self) -> int:
        return self._seq

    def wait_for_change(self, seq: int, timeout: float) -> int:
        """Block until something changed after ``seq`` (or ``timeout``); for server-sent events."""
        with self._changed:
            self._changed.wait_for(lambda: self._seq != seq, timeout=timeout)
            return self._seq

    def query(self, robot_id: str, leaf: str, message: p.Message) -> dict[str, Any]:
        """Send a control-plane request and return the runtime's JSON reply (ok or error)."""
        return self._reply(robot_id, leaf, self._ask(robot_id, leaf, message))

    def _ask(self, robot_id: str, leaf: str, message: p.Message) -> Any:
        """Send a query and return its reply channel at once (iterating it waits)."""
        if self._session is None:
            raise RobotUnavailable(robot_id, "the service is not connected to the zenoh network")
        return self._session.get(
            p.key(robot_id, leaf), payload=message.to_bytes(), timeout=self.timeout
        )

    def _reply(self, robot_id: str, leaf: str, replies: Any) -> dict[str, Any]:
        for reply in replies:
            if reply.ok is not None:
                return p.decode(reply.ok.payload.to_bytes(), dict[str, Any])
            raise RobotUnavailable(robot_id, f"runtime error: {reply.err.payload.to_string()}")
        reason = "no runtime answers" if not self._view(robot_id).alive else "no reply in time"
        key = p.key(robot_id, leaf)
        raise RobotUnavailable(robot_id, f"{reason} on {key} (timeout {self.timeout:g} s)")

    def _checked(self, robot_id: str, leaf: str, message: p.Message) -> dict[str, Any]:
        return self._accepted(robot_id, self.query(robot_id, leaf, message))

    @staticmethod
    def _accepted(robot_id: str, reply: dict[str, Any]) -> dict[str, Any]:
        if not reply.get("ok"):
            raise Conflict(
                f"the runtime of {robot_id!r} refused: {reply.get('error', 'no reason given')}",
                robot_reply=reply,
            )
        return reply

    def prepare_trial(
        self, robot_id: str, planner: str, scenario: str, approach: str, seed: int
    ) -> tuple[dict[str, Any], dict[str, Any] | None]:
        """Switch the planner and set up the simulated world (``None``: no simulator), with both
        queries in flight at once, so arming waits for the slower of the two, not their sum."""
        switching = self._ask(robot_id, "planner", p.PlannerRequest(planner=planner))
        world = p.ScenarioLoad(scenario=scenario, approach=approach, seed=seed)
        loading = self._ask(robot_id, "sim/scenario", world)
        ack = self._accepted(robot_id, self._reply(robot_id, "planner", switching))
        return ack, self._world(loading)

    def start_trial(
        self, robot_id: str, trial_id: int, goal_distance_m: float, timeout_s: float
    ) -> dict[str, Any]:
        message = p.TrialStart(
            trial_id=str(trial_id), goal_distance_m=goal_distance_m, timeout_s=timeout_s
        )
        return self._checked(robot_id, "trial", message)

    def stop_trial(self, robot_id: str, trial_id: int, reason: str) -> dict[str, Any]:
        return self._checked(robot_id, "trial", p.TrialStop(trial_id=str(trial_id), reason=reason))

    @staticmethod
    def _world(replies: Any) -> dict[str, Any] | None:
        """The simulator's answer to a scenario load; ``None`` when no simulator answers.

        A real robot has no ``sim/scenario`` queryable, and a query nobody serves comes back
        empty at once, so the same arming code serves the robot and the simulator.
        """
        for reply in replies:
            if reply.ok is None:
                return None
            answer = p.decode(reply.ok.payload.to_bytes(), dict[str, Any])
            if not answer.get("ok"):
                raise Conflict(f"the simulator refused the scenario: {answer.get('error')}")
            return answer
        return None

    def estop(self, robot_id: str, engage: bool) -> dict[str, Any]:
        """E-stop; never raises, so the button always gets an answer saying what happened."""
        try:
            reply = self.query(robot_id, "estop", p.EstopRequest(engage=engage))
        except RobotUnavailable as exc:
            return {"robot_id": robot_id, "engage": engage, "confirmed": False, "error": str(exc)}
        return {
            "robot_id": robot_id,
            "engage": engage,
            "confirmed": bool(reply.get("ok")),
            "reply": reply,
        }
