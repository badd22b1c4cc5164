"""The service's link to policy runtimes over zenoh (the study control plane).

One zenoh session serves every robot: it follows the runtimes' liveliness tokens, their status
and events, and the simulator's metrics under ``navstudy/*/...``, and sends planner switches,
trial starts and stops, and e-stops as queries. Everything zenoh delivers is read by the link's
own threads (never inside a zenoh callback) and handed to :class:`RobotEventSink`, which writes
to the database. The session is opened and closed by the FastAPI lifespan, never at import time.

What a robot says counts only for that robot: the robot id is the one in the key
(``navstudy/<robot>/...``, a valid :data:`~policy_runtime.protocol.ROBOT_ID_PATTERN`), a status
naming another robot is refused, and the sink checks that a trial a report names belongs to the
key's robot. Everything refused is logged as a warning naming the robot, the key and why; a kind
of refusal that could flood is logged the first time and then every 100th time.

The planner check: :class:`TrialWatch` holds, in memory, the trials armed and running on each
robot with the planner and checkpoint sha256 their arming acknowledged (fed by every committed
trial move, see :func:`service.trials.follow_commits`). Every status, ``planner_switched`` and
``trial_started`` event is compared with it without touching the database; on a difference the
link's guard thread stops the robot's trial (and engages the e-stop when the stop is not
confirmed) and has the sink abort the trial with the reason ``planner_mismatch``. The e-stop
never waits for the database or for the guard.
"""

from __future__ import annotations

import logging
import math
import queue
import re
import threading
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, replace
from typing import Any, Protocol

import zenoh

from policy_runtime import protocol as p
from policy_runtime.protocol.zenoh_config import load_config, open_session
from service.errors import Conflict, RobotUnavailable
from service.robot_safety import latched
from service.settings import Settings
from service.trials import TrialChange

log = logging.getLogger(__name__)

MAX_ROBOTS = 256
"""Robots the link keeps a view of; samples under further robot ids are dropped (and logged)."""
MISMATCH_RETRY_S = 1.0
"""How soon a planner mismatch whose trial could not be aborted is handled again."""
_ROBOT_ID = re.compile(p.ROBOT_ID_PATTERN)
_UNKNOWN = "(not reported)"
Samples = zenoh.Subscriber[zenoh.Handler[zenoh.Sample]]
"""A subscriber whose samples the link's own threads read (a ring channel's handler)."""


class WarningThrottle:
    """Warnings that could flood: each kind is logged the first time, then every ``every``-th
    time with its count. At most ``max_kinds`` kinds are counted (then the counts start over)."""

    def __init__(self, logger: logging.Logger, every: int = 100, max_kinds: int = 4096) -> None:
        self.logger = logger
        self.every = every
        self.max_kinds = max_kinds
        self._counts: dict[Hashable, int] = {}
        self._lock = threading.Lock()

    def warn(
        self,
        kind: Hashable,
        message: str,
        *args: Any,
        level: int = logging.WARNING,
        exc_info: bool = False,
    ) -> None:
        with self._lock:
            if kind not in self._counts and len(self._counts) >= self.max_kinds:
                self._counts.clear()
            count = self._counts[kind] = self._counts.get(kind, 0) + 1
        if count == 1 or count % self.every == 0:
            self.logger.log(
                level, f"{message} [seen {count} time(s)]", *args, exc_info=exc_info, stacklevel=2
            )


def short(text: Any, limit: int = 80) -> str:
    """``repr`` of a value a peer chose, cut to ``limit`` characters for a log line."""
    shown = repr(text)
    return shown if len(shown) <= limit else f"{shown[: limit - 3]}..."


class RobotEventSink(Protocol):
    """Where the link delivers what runtimes report (see ``service.robot_events``)."""

    def trial_ended(self, robot_id: str, event: p.TrialEnded) -> None: ...

    def metrics(self, robot_id: str, metrics: p.TrialMetrics) -> None: ...

    def runtime_lost(self, robot_id: str) -> None: ...

    def planner_mismatch(self, robot_id: str, mismatch: PlannerMismatch) -> None:
        """Abort the mismatching trial (the robot has been stopped already)."""
        ...

    def follow(self, update: Callable[[TrialChange], None]) -> Callable[[], None]:
        """Feed ``update`` the armed and running trials now, then every committed change;
        returns the function that stops it."""
        ...


@dataclass(frozen=True)
class ArmedTrial:
    """A trial armed (or running) on a robot and what its arming acknowledged."""

    trial_id: int
    running: bool
    planner: str
    checkpoint_sha256: str | None
    switched_at: float | None

    @classmethod
    def of(cls, change: TrialChange) -> ArmedTrial | None:
        ack = change.ack or {}
        planner = ack.get("active")
        if change.state not in ("armed", "running") or not isinstance(planner, str):
            return None
        sha = ack.get("checkpoint_sha256")
        switched_at = ack.get("switched_at")
        return cls(
            trial_id=change.trial_id,
            running=change.state == "running",
            planner=planner,
            checkpoint_sha256=sha if isinstance(sha, str) else None,
            switched_at=float(switched_at) if isinstance(switched_at, int | float) else None,
        )


class TrialWatch:
    """What each robot should be running, in memory: the check of every status reads only this.

    Updated by :meth:`update` from committed trial changes; its lock is held for a dict
    operation only, never while the database or zenoh is being waited on.
    """

    def __init__(self) -> None:
        self._trials: dict[str, dict[int, ArmedTrial]] = {}
        self._lock = threading.Lock()

    def update(self, change: TrialChange) -> None:
        armed = ArmedTrial.of(change)
        with self._lock:
            trials = self._trials.setdefault(change.robot_id, {})
            if armed is not None:
                trials[change.trial_id] = armed
            else:
                trials.pop(change.trial_id, None)
            if not trials:
                del self._trials[change.robot_id]

    def of(self, robot_id: str) -> list[ArmedTrial]:
        with self._lock:
            return list(self._trials.get(robot_id, {}).values())

    def get(self, robot_id: str, trial_id: int) -> ArmedTrial | None:
        with self._lock:
            return self._trials.get(robot_id, {}).get(trial_id)


@dataclass(frozen=True)
class PlannerMismatch:
    """A runtime that reports another planner or checkpoint than the trial's arming acked."""

    trial_id: int
    source: str  # "status", "planner_switched event", "trial_started event", "trial_ended event"
    armed_planner: str
    armed_checkpoint_sha256: str | None
    planner: str
    checkpoint_sha256: str | None
    stop_confirmed: bool | None = None
    stop_error: str | None = None
    estop: dict[str, Any] | None = None

    def describe(self) -> str:
        return (
            f"trial {self.trial_id} was armed with planner {self.armed_planner!r} "
            f"(checkpoint {self.armed_checkpoint_sha256}), the runtime's {self.source} says "
            f"{self.planner!r} (checkpoint {self.checkpoint_sha256})"
        )

    def detail(self) -> dict[str, Any]:
        """For the audit trail."""
        return {
            "source": self.source,
            "armed": {
                "planner": self.armed_planner,
                "checkpoint_sha256": self.armed_checkpoint_sha256,
            },
            "reported": {"planner": self.planner, "checkpoint_sha256": self.checkpoint_sha256},
            "stop_confirmed": self.stop_confirmed,
            "stop_error": self.stop_error,
            "estop_confirmed": None if self.estop is None else self.estop.get("confirmed"),
        }


@dataclass
class RobotView:
    """What the service knows about one robot right now."""

    robot_id: str
    alive: bool = False
    status: dict[str, Any] | None = None
    status_at: float | None = None
    last_event: dict[str, Any] | None = None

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


def _close(session: zenoh.Session) -> None:
    session.close()  # type: ignore[no-untyped-call]  # unannotated in zenoh's stub


def robot_of_key(key: str) -> str:
    """``navstudy/<robot>/...`` -> ``<robot>``; ``""`` when the key names no valid robot id."""
    parts = str(key).split("/")
    if len(parts) > 2 and parts[0] == "navstudy" and _ROBOT_ID.fullmatch(parts[1]):
        return parts[1]
    return ""


class RobotLink:
    """Control-plane client for all robots reachable through one zenoh session."""

    def __init__(self, settings: Settings, sink: RobotEventSink) -> None:
        self.settings = settings
        self.sink = sink
        self.timeout = settings.robot_timeout_s
        self.watch = TrialWatch()
        self._views: dict[str, RobotView] = {}
        self._views_lock = threading.Lock()
        self._changed = threading.Condition()
        self._seq = 0
        self._listeners: list[Callable[[], None]] = []  # told of every change, on its thread
        self._threads: list[threading.Thread] = []
        self._session: zenoh.Session | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._opener: threading.Thread | None = None
        self._token: zenoh.LivelinessToken | None = None
        self._warnings = WarningThrottle(log)
        self._unfollow: Callable[[], None] | None = None
        self._guard: threading.Thread | None = None
        self._mismatches: queue.SimpleQueue[tuple[str, PlannerMismatch] | None] = (
            queue.SimpleQueue()
        )
        self._guarding: dict[tuple[str, int], float] = {}  # -> when it may be handled again
        self._guard_lock = threading.Lock()
        self.mismatches = 0  # reports that differed from what was armed (monitoring, tests)

    # --- lifecycle -----------------------------------------------------------------------

    def open(self) -> None:
        """Start connecting in the background: the service must come up while the robot is off."""
        self._stop.clear()
        self._unfollow = self.sink.follow(self.watch.update)
        self._guard = threading.Thread(
            target=self._guard_loop, name="robot-link-guard", daemon=True
        )
        self._guard.start()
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
                _close(session)
                return
            self._declare(session)
            self._session = session
        self._bump()

    def _declare(self, session: zenoh.Session) -> None:
        # Ring channels throughout: a flood drops the oldest samples instead of blocking
        # zenoh's own threads (which also carry the e-stop's reply).
        channels: list[tuple[str, Samples, Callable[[zenoh.Sample], None]]] = [
            (
                "liveliness",
                session.liveliness().declare_subscriber(
                    "navstudy/*/runtime", history=True, handler=zenoh.handlers.RingChannel(256)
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
                    "navstudy/*/events", handler=zenoh.handlers.RingChannel(1024)
                ),
                self._on_event,
            ),
            (
                "metrics",
                session.declare_subscriber(
                    "navstudy/*/sim/metrics", handler=zenoh.handlers.RingChannel(256)
                ),
                self._on_metrics,
            ),
        ]
        for name, subscriber, handle in channels:
            thread = threading.Thread(
                target=self._pump,
                args=(name, subscriber, handle),
                name=f"robot-link-{name}",
                daemon=True,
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
                _close(self._session)
                self._session = None
        for thread in self._threads:
            thread.join(timeout=2)
        self._threads.clear()
        if self._guard is not None:
            self._mismatches.put(None)
            self._guard.join(timeout=5)
            self._guard = None
        if self._unfollow is not None:
            self._unfollow()
            self._unfollow = None
        self._bump()

    @property
    def connected(self) -> bool:
        return self._session is not None

    def _pump(self, name: str, subscriber: Samples, handle: Callable[[zenoh.Sample], None]) -> None:
        for sample in subscriber:
            try:
                handle(sample)
            except p.ProtocolError as exc:
                key = str(sample.key_expr)
                robot_id = robot_of_key(key)
                self._warnings.warn(
                    (name, "malformed", robot_id if robot_id in self._views else "?"),
                    "robot link: refused a malformed %s sample of robot %s on %s: %s",
                    name,
                    short(robot_id or key),
                    short(key, 200),
                    exc,
                )
            except Exception as exc:  # a bug or a DB hiccup must not end the pump
                self._warnings.warn(
                    (name, "error", type(exc).__name__),
                    "robot link: could not handle a %s sample on %s",
                    name,
                    short(str(sample.key_expr), 200),
                    level=logging.ERROR,
                    exc_info=True,
                )

    def _refuse(
        self, robot_id: str, key: str, why: str, *detail: Any, kind: Hashable = None
    ) -> None:
        """Log a refused sample: the robot, the key and why. ``why`` is a format string of ours
        (never a peer's text, which goes in ``detail``); ``kind`` (default: the robot and
        ``why``) is what is counted for the rate limit."""
        self._warnings.warn(
            kind if kind is not None else (robot_id, why),
            f"robot link: refused a sample of robot %s on %s: {why}",
            short(robot_id),
            short(key, 200),
            *detail,
        )

    # --- what runtimes tell us -----------------------------------------------------------

    def _view(self, robot_id: str) -> RobotView | None:
        """The robot's view, made on first use; ``None`` past :data:`MAX_ROBOTS` robots."""
        view = self._views.get(robot_id)
        if view is None:
            with self._views_lock:
                view = self._views.get(robot_id)
                if view is None:
                    if len(self._views) >= MAX_ROBOTS and not self._evict():
                        return None
                    view = self._views[robot_id] = RobotView(robot_id)
        return view

    def _evict(self) -> bool:
        """Make room by forgetting the robot without a runtime that reported least recently."""
        idle = [v for v in self._views.values() if not v.alive]
        if not idle:
            return False
        oldest = min(idle, key=lambda v: v.status_at or 0.0)
        del self._views[oldest.robot_id]
        return True

    def _robot(self, sample: zenoh.Sample, what: str) -> tuple[str, str, RobotView | None]:
        """The robot of a sample's key and its view; ``("", key, None)`` when refused."""
        key = str(sample.key_expr)
        robot_id = robot_of_key(key)
        if not robot_id:
            why = f"the key names no valid robot id ({p.ROBOT_ID_PATTERN}); {what} ignored"
            named = key.split("/")[1] if key.count("/") >= 2 else key
            self._refuse(named, key, why, kind=("no robot id", what))
            return "", key, None
        view = self._view(robot_id)
        if view is None:
            why = f"{MAX_ROBOTS} robots are known already; {what} ignored"
            self._refuse(robot_id, key, why, kind=("too many robots", what))
            return "", key, None
        return robot_id, key, view

    def _bump(self) -> None:
        with self._changed:
            self._seq += 1
            self._changed.notify_all()
        for listener in list(self._listeners):
            try:
                listener()
            except Exception:  # a listener's bug must not stop the link's thread
                log.exception("robot link listener failed")

    def add_listener(self, listener: Callable[[], None]) -> None:
        """Call ``listener()`` after every change a snapshot would show; it runs on the link's
        thread, so it must be quick (the service hands it to the event loop)."""
        self._listeners.append(listener)

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        robot_id, _, view = self._robot(sample, "liveliness token")
        if view is None:
            return
        alive = sample.kind == zenoh.SampleKind.PUT
        was_alive = view.alive
        view.alive = alive
        if not alive:
            view.status = None
        self._bump()
        if was_alive and not alive:
            self.sink.runtime_lost(robot_id)

    def _on_status(self, sample: zenoh.Sample) -> None:
        robot_id, key, view = self._robot(sample, "status")
        if view is None:
            return
        status = p.decode(sample.payload.to_bytes(), p.RuntimeStatus)
        if status.robot_id != robot_id:
            self._refuse(robot_id, key, "the status names robot %s", short(status.robot_id))
            return
        self._check_planner(
            robot_id,
            "status",
            status.active,
            status.active_checkpoint_sha256,
            at=status.time,
        )
        # Shown after its check: whoever sees this status knows it has been checked.
        view.status = status.model_dump(mode="json")
        view.status_at = time.monotonic()
        self._bump()

    def _on_event(self, sample: zenoh.Sample) -> None:
        robot_id, _, view = self._robot(sample, "event")
        if view is None:
            return
        event = p.decode(sample.payload.to_bytes(), p.Event)
        view.last_event = event.model_dump(mode="json")
        if isinstance(event, p.TrialEnded):
            self.sink.trial_ended(robot_id, event)
        elif isinstance(event, p.PlannerSwitched):
            self._check_planner(
                robot_id,
                "planner_switched event",
                event.active,
                event.checkpoint_sha256,
                at=event.time,
            )
        elif isinstance(event, p.TrialStarted):
            self._check_planner(
                robot_id, "trial_started event", event.planner, _UNKNOWN, trial_id=event.trial_id
            )
        self._bump()

    def _on_metrics(self, sample: zenoh.Sample) -> None:
        robot_id, _, view = self._robot(sample, "metrics")
        if view is None:
            return
        metrics = p.decode(sample.payload.to_bytes(), p.TrialMetrics)
        self.sink.metrics(robot_id, metrics)

    # --- the planner check ---------------------------------------------------------------

    def _check_planner(
        self,
        robot_id: str,
        source: str,
        planner: str,
        sha: str | None,
        *,
        at: float | None = None,
        trial_id: str | None = None,
    ) -> None:
        """Compare what the runtime reports with what was armed (memory only).

        Without ``trial_id``, every trial running on the robot is compared; with it (a
        ``trial_started`` event), that trial, armed or running. A report older than the
        arming's switch (``at`` before ``switched_at``, both runtime clock) says nothing.
        """
        for armed in self.watch.of(robot_id):
            if trial_id is None and not armed.running:
                continue
            if trial_id is not None and str(armed.trial_id) != trial_id:
                continue
            if at is not None and armed.switched_at is not None and at < armed.switched_at:
                continue
            same_sha = sha == _UNKNOWN or sha == armed.checkpoint_sha256
            if planner == armed.planner and same_sha:
                continue
            self._mismatch(
                robot_id,
                PlannerMismatch(
                    trial_id=armed.trial_id,
                    source=source,
                    armed_planner=armed.planner,
                    armed_checkpoint_sha256=armed.checkpoint_sha256,
                    planner=planner[:64],
                    checkpoint_sha256=None if sha is None else sha[:64],
                ),
            )

    def _mismatch(self, robot_id: str, mismatch: PlannerMismatch) -> None:
        """Hand a mismatch to the guard thread, once per trial (again only if it lasts)."""
        key = (robot_id, mismatch.trial_id)
        with self._guard_lock:
            self.mismatches += 1
            if self._guarding.get(key, 0.0) > time.monotonic():
                return
            self._guarding[key] = math.inf  # in the guard's hands
        self._mismatches.put((robot_id, mismatch))

    def _guard_loop(self) -> None:
        while (item := self._mismatches.get()) is not None:
            robot_id, mismatch = item
            try:
                self._halt_mismatched(robot_id, mismatch)
            except Exception:
                log.exception("robot link: could not handle the planner mismatch %s", mismatch)
            finally:
                now = time.monotonic()
                with self._guard_lock:
                    self._guarding[(robot_id, mismatch.trial_id)] = now + MISMATCH_RETRY_S
                    if len(self._guarding) > 1024:
                        self._guarding = {k: t for k, t in self._guarding.items() if t > now}

    def _halt_mismatched(self, robot_id: str, mismatch: PlannerMismatch) -> None:
        """Stop the robot's trial, e-stop it if the stop is not confirmed, then abort the trial."""
        log.warning(
            "robot link: planner mismatch on robot %s (key %s): %s; stopping the robot",
            robot_id,
            p.key(robot_id, "status" if mismatch.source == "status" else "events"),
            mismatch.describe(),
        )
        confirmed, error = False, None
        try:
            reply = self.stop_trial(robot_id, mismatch.trial_id, "planner_mismatch")
            confirmed = reply.get("state") == "stopped"
        except Exception as exc:  # absent, refused, undecodable: the e-stop takes over
            error = str(exc)
        estop = None
        if not confirmed:
            estop = self.estop(robot_id, True)
            log.warning(
                "robot link: the trial stop of robot %s was not confirmed (%s); e-stop %s",
                robot_id,
                error or "no stopped state in the reply",
                "engaged" if estop["confirmed"] else f"NOT confirmed: {estop.get('error')}",
            )
        self.sink.planner_mismatch(
            robot_id, replace(mismatch, stop_confirmed=confirmed, stop_error=error, estop=estop)
        )

    # --- what we ask of them -------------------------------------------------------------

    def snapshot(self, robot_id: str) -> dict[str, Any]:
        view = (self._views.get(robot_id) or RobotView(robot_id)).snapshot()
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

    def _ask(self, robot_id: str, leaf: str, message: p.Message) -> zenoh.Handler[zenoh.Reply]:
        """Send a query and return its reply channel at once (iterating it waits)."""
        session = self._session
        if session is None:
            raise RobotUnavailable(robot_id, "the service is not connected to the zenoh network")
        return session.get(p.key(robot_id, leaf), payload=message.to_bytes(), timeout=self.timeout)

    def _reply(
        self, robot_id: str, leaf: str, replies: zenoh.Handler[zenoh.Reply]
    ) -> dict[str, Any]:
        for reply in replies:
            if reply.ok is not None:
                answer: dict[str, Any] = p.decode(reply.ok.payload.to_bytes(), dict[str, Any])
                return answer
            error = "no reason given" if reply.err is None else reply.err.payload.to_string()
            raise RobotUnavailable(robot_id, f"runtime error: {error}")
        view = self._views.get(robot_id)
        reason = "no reply in time" if view is not None and view.alive else "no runtime answers"
        key = p.key(robot_id, leaf)
        raise RobotUnavailable(robot_id, f"{reason} on {key} (timeout {self.timeout:g} s)")

    def _checked(self, robot_id: str, leaf: str, message: p.Message) -> dict[str, Any]:
        return self._accepted(robot_id, leaf, self.query(robot_id, leaf, message))

    def _accepted(self, robot_id: str, leaf: str, reply: dict[str, Any]) -> dict[str, Any]:
        """The reply, or a 409 whose ``advice`` names what to do about the refusal's cause."""
        if not reply.get("ok"):
            raise Conflict(
                f"the runtime of {robot_id!r} refused: {reply.get('error', 'no reason given')}",
                robot_reply=reply,
                advice=self._advice(robot_id, leaf),
            )
        return reply

    def _advice(self, robot_id: str, leaf: str) -> str:
        if latched(self.snapshot(robot_id)):
            return "Release the e-stop (the red banner) once the way is clear, then try again."
        if leaf == "planner":
            return "Check the runtime's planner configuration, or abort this trial with a reason."
        return "Read the runtime's log on the robot, or abort this trial with a reason."

    def prepare_trial(
        self, robot_id: str, planner: str, scenario: str, approach: str, seed: int
    ) -> tuple[dict[str, Any], dict[str, Any] | None]:
        """Switch the planner and set up the simulated world (``None``: no simulator), with both
        queries in flight at once, so arming waits for the slower of the two, not their sum."""
        switching = self._ask(robot_id, "planner", p.PlannerRequest(planner=planner))
        # validated here: the trial's scenario and approach come from the database as text
        world = p.ScenarioLoad.model_validate(
            {"scenario": scenario, "approach": approach, "seed": seed}
        )
        loading = self._ask(robot_id, "sim/scenario", world)
        ack = self._accepted(robot_id, "planner", self._reply(robot_id, "planner", switching))
        return ack, self._world(loading)

    def start_trial(
        self, robot_id: str, trial_id: int, goal_distance_m: float, timeout_s: float
    ) -> dict[str, Any]:
        """Send the goal; refused (409) when the runtime's latest status shows another planner or
        checkpoint than the trial's arming acknowledged (switched since, by someone else)."""
        self._check_still_armed(robot_id, trial_id)
        message = p.TrialStart(
            trial_id=str(trial_id), goal_distance_m=goal_distance_m, timeout_s=timeout_s
        )
        return self._checked(robot_id, "trial", message)

    def _check_still_armed(self, robot_id: str, trial_id: int) -> None:
        armed = self.watch.get(robot_id, trial_id)
        view = self._views.get(robot_id)
        status = view.status if view is not None else None
        if armed is None or status is None:
            return
        if armed.switched_at is not None and status["time"] < armed.switched_at:
            return  # published before the arming's switch: says nothing about it
        reported = (status["active"], status.get("active_checkpoint_sha256"))
        if reported == (armed.planner, armed.checkpoint_sha256):
            return
        log.warning(
            "robot link: not starting trial %s on robot %s: its status (%s) reports planner %s "
            "(checkpoint %s), armed was %r (checkpoint %s)",
            trial_id,
            robot_id,
            p.key(robot_id, "status"),
            short(reported[0]),
            short(reported[1]),
            armed.planner,
            armed.checkpoint_sha256,
        )
        raise Conflict(
            f"the runtime of {robot_id!r} now runs planner {short(reported[0])} (checkpoint "
            f"{short(reported[1])}), not the armed {armed.planner!r} (checkpoint "
            f"{armed.checkpoint_sha256}); disarm the trial and arm it again",
            planner_mismatch=True,
        )

    def stop_trial(self, robot_id: str, trial_id: int, reason: str) -> dict[str, Any]:
        return self._checked(robot_id, "trial", p.TrialStop(trial_id=str(trial_id), reason=reason))

    @staticmethod
    def _world(replies: zenoh.Handler[zenoh.Reply]) -> dict[str, Any] | None:
        """The simulator's answer to a scenario load; ``None`` when no simulator answers.

        A real robot has no ``sim/scenario`` queryable, and a query nobody serves comes back
        empty at once, so the same arming code serves the robot and the simulator.
        """
        for reply in replies:
            if reply.ok is None:
                return None
            answer: dict[str, Any] = p.decode(reply.ok.payload.to_bytes(), dict[str, Any])
            if not answer.get("ok"):
                raise Conflict(f"the simulator refused the scenario: {answer.get('error')}")
            return answer
        return None

    def estop(self, robot_id: str, engage: bool) -> dict[str, Any]:
        """E-stop; never raises, so the button always gets an answer saying what happened."""
        try:
            reply = self.query(robot_id, "estop", p.EstopRequest(engage=engage))
        except Exception as exc:  # absent, refused, or an undecodable reply: not confirmed
            return {"robot_id": robot_id, "engage": engage, "confirmed": False, "error": str(exc)}
        return {
            "robot_id": robot_id,
            "engage": engage,
            "confirmed": reply.get("ok") is True and reply.get("engaged") is engage,
            "reply": reply,
        }
