"""The control loop: one thread that ticks at the control rate and owns all driving state.

Every tick publishes exactly one Twist on ``cmd_vel`` (zero when not driving), so the robot's
base sees a steady stream and its own timeout never fires while the runtime is up. Deadlines are
``start + k * period`` on the monotonic clock, so a late tick does not shift the later ones; a
tick that overruns a whole period skips the deadlines it missed instead of bursting.

Control-plane requests (switch planner, start or stop a trial) are handed to the loop through
:meth:`ControlLoop.submit`; the loop wakes at once, applies them between two ticks and answers.
Because only this thread reads the active planner, "the ack was sent" implies "every later
command comes from the new planner".

The e-stop does not queue behind them: :meth:`ControlLoop.set_estop` runs in the e-stop's own
serving thread, latches (or releases) the flag and publishes the zero Twist itself, under the
lock every publication of ``cmd_vel`` takes, so that no command computed before the e-stop can go
out after its zero. The loop then does the bookkeeping (the safety-stop event, ending the trial)
at its next turn.

The study service is followed through :class:`~policy_runtime.node.link.ServiceWatch`: a running
trial ends with ``service_lost`` once no service token has been present for
``safety.service_loss_s``, and trial-ended events sent while no token is present are kept (the
last :data:`KEPT_EVENTS`) and sent again when one appears, so that a service restarted after a
crash learns how the trial it was running ended.

The loop runs under the runtime's :class:`~policy_runtime.protocol.supervised.Supervisor`: a bug
that escapes a tick stops the robot at once (a zero Twist from the failure hook), and the
restarted loop ends the trial that was running with ``fault``.
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from policy_runtime import rosmsg
from policy_runtime.node.clearance import EMPTY as EMPTY_CLEARANCE
from policy_runtime.node.config import RuntimeConfig
from policy_runtime.node.link import ServiceWatch
from policy_runtime.node.planners import PlannerEntry
from policy_runtime.node.planners.base import STOP, Observation, Plan
from policy_runtime.node.safety import SafetyLayer, StopMonitor
from policy_runtime.node.sensors import LIDAR, ODOM, SensorHub
from policy_runtime.node.trial import Trial, goal_ahead, to_robot_frame
from policy_runtime.protocol import (
    TRIAL_END_REASONS,
    ErrorReply,
    EstopReply,
    EstopRequest,
    Message,
    PlannerAck,
    PlannerRequest,
    PlannerSwitched,
    RuntimeState,
    RuntimeStatus,
    SafetyRule,
    SafetyStop,
    TrialEnded,
    TrialEndReason,
    TrialReply,
    TrialStart,
    TrialStarted,
    TrialStop,
    shorten,
)
from policy_runtime.protocol.supervised import Supervisor

log = logging.getLogger(__name__)

_NO_OBSTACLES = np.empty((0, 2), dtype=np.float32)
_RATE_WINDOW_S = 1.0
_LATENESS_WINDOW = 100
KEPT_EVENTS = 32
"""Trial-ended events kept while the study service is away, to be sent again when it is back."""
NO_SERVICE = "trial: the study service is not present (no liveliness token on navstudy/service)"


@dataclass(frozen=True)
class Outputs:
    """Where the loop publishes: raw bytes to the four output keys (cmd_vel and the plan in the
    robot wire's bytes, which the loop makes with its sensor hub's codec)."""

    cmd_vel: Callable[[bytes], None]
    plan: Callable[[bytes], None]
    status: Callable[[bytes], None]
    events: Callable[[bytes], None]


class _EstopEngaged:
    """The loop's share of an e-stop that :meth:`ControlLoop.set_estop` already applied."""


@dataclass
class _Pending:
    """A request waiting for the loop. ``claim`` and ``cancel`` race under a lock, so a request
    whose caller gave up is never applied afterwards."""

    request: Message | _EstopEngaged
    done: threading.Event = field(default_factory=threading.Event)
    result: Message | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _state: str = "waiting"

    def claim(self) -> bool:
        with self._lock:
            if self._state != "waiting":
                return False
            self._state = "claimed"
            return True

    def cancel(self) -> bool:
        with self._lock:
            if self._state != "waiting":
                return False
            self._state = "cancelled"
            return True


class ControlLoop:
    """Ticks, applies control-plane requests and publishes commands, plans, status and events."""

    def __init__(
        self,
        *,
        robot_id: str,
        config: RuntimeConfig,
        hub: SensorHub,
        planners: dict[str, PlannerEntry],
        outputs: Outputs,
        service: ServiceWatch,
        supervisor: Supervisor,
        encode_rates: Callable[[float], dict[str, float]] = lambda now: {},
    ) -> None:
        self.robot_id = robot_id
        self.config = config
        self.hub = hub
        self.planners = planners
        self.outputs = outputs
        self.encode_rates = encode_rates
        self.service = service
        self.supervisor = supervisor
        self.malformed_sources: list[Callable[[], dict[str, int]]] = [hub.malformed_counts]
        self.period_s = 1.0 / config.control_rate_hz
        self.safety = SafetyLayer(config.safety, self.period_s)
        self.stops = StopMonitor(config.safety.event_interval_s)
        self.active: PlannerEntry = planners[config.start_planner]
        # The e-stop latch and every cmd_vel publication share this lock (see the module doc).
        self._send_lock = threading.RLock()
        self.estop = False
        self._estop_unreported = False  # engaged, and the loop has not reported it yet
        self.trial: Trial | None = None
        self.last_cmd: tuple[float, float] = (0.0, 0.0)
        self.nearest_obstacle_m: float | None = None
        self._sent_at: collections.deque[float] = collections.deque()
        self._late_s: collections.deque[float] = collections.deque(maxlen=_LATENESS_WINDOW)
        self._fault_seen: PlannerEntry | None = None
        self._next_status = 0.0
        self._cond = threading.Condition()
        self._mailbox: list[_Pending] = []
        self._stopping = False
        self._crash: str | None = None
        self._kept: collections.deque[bytes] = collections.deque(maxlen=KEPT_EVENTS)
        self._service_appearances = 0
        self._thread: threading.Thread | None = None

    # --- lifecycle -------------------------------------------------------------------------

    def start(self) -> None:
        self._thread = self.supervisor.start("control-loop", self._run, on_failure=self._crashed)

    def stop(self) -> None:
        """Stop ticking and send one last zero Twist, so the robot is left standing."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._send(0.0, 0.0)

    def submit(self, request: Message, timeout_s: float = 2.0) -> Message:
        """Hand a request to the loop and wait for its answer (called from query threads)."""
        pending = _Pending(request)
        with self._cond:
            if self._stopping:
                return ErrorReply(error="runtime is shutting down")
            self._mailbox.append(pending)
            self._cond.notify_all()
        if not pending.done.wait(timeout_s) and pending.cancel():
            return ErrorReply(error=f"control loop did not answer within {timeout_s:.1f} s")
        pending.done.wait()
        assert pending.result is not None
        return pending.result

    def set_estop(self, engage: bool) -> EstopReply:
        """Engage (latched) or release the e-stop now, from the caller's thread.

        Engaging publishes the zero Twist before it returns and leaves the safety-stop event and
        the end of a running trial to the loop. Called from one thread (the e-stop queryable's),
        so engagements and releases take effect in the order they were asked for.
        """
        with self._send_lock:
            fresh = engage and not self.estop
            self.estop = engage
            if engage:
                self._send(0.0, 0.0)
            if fresh:
                self._estop_unreported = True
        if fresh:
            with self._cond:
                self._mailbox.append(_Pending(_EstopEngaged()))
                self._cond.notify_all()
        return EstopReply(engaged=engage, at=time.time())

    def _crashed(self, exc: Exception) -> None:
        """Failure hook: the robot stops now, before the supervisor's back-off; the restarted
        loop ends the trial."""
        self._send(0.0, 0.0)
        self._crash = f"{type(exc).__name__}: {exc}"

    def _run(self) -> None:
        if self._crash is not None:
            detail, self._crash = self._crash, None
            self._safety_event(
                "fault", f"control loop restarted after {detail}", time.monotonic(), force=True
            )
            self._end_trial("fault", f"control loop failed: {detail}")
        start = time.monotonic()
        k = 0
        while True:
            deadline = start + k * self.period_s
            with self._cond:
                while not self._stopping and not self._mailbox:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0.0:
                        break
                    self._cond.wait(remaining)
                if self._stopping:
                    return
                mailbox, self._mailbox = self._mailbox, []
            for pending in mailbox:
                if pending.claim():
                    pending.result = self._answer(pending.request)
                    pending.done.set()
            now = time.monotonic()
            if now < deadline:
                continue
            self._tick(now, deadline)
            k = max(k + 1, math.floor((time.monotonic() - start) / self.period_s) + 1)

    # --- requests --------------------------------------------------------------------------

    def _answer(self, request: Message | _EstopEngaged) -> Message:
        try:
            if isinstance(request, PlannerRequest):
                return self._switch(request.planner)
            if isinstance(request, TrialStart):
                return self._start_trial(request)
            if isinstance(request, TrialStop):
                return self._stop_trial(request)
            if isinstance(request, EstopRequest):
                return self.set_estop(request.engage)
            if isinstance(request, _EstopEngaged):
                return self._after_estop()
            return ErrorReply(error=f"unsupported request {type(request).__name__}")
        except Exception as exc:  # a bug answering one request must not stop the loop
            log.exception("control loop failed to answer %r", request)
            return ErrorReply(error=f"internal error: {type(exc).__name__}: {exc}")

    def _switch(self, name: str) -> Message:
        entry = self.planners.get(name)
        if entry is None:
            known = ", ".join(self.planners)
            return ErrorReply(error=f"planner: unknown planner {name!r}; known: {known}")
        refusal = entry.refusal
        if refusal is not None:
            return ErrorReply(error=f"planner: {refusal}")
        if self.trial is not None:
            return ErrorReply(
                error=f"planner: trial running ({self.trial.trial_id}); stop it before switching"
            )
        assert entry.planner is not None
        previous = self.active
        if entry is not previous:
            entry.planner.activate()
            self.active = entry
        now = time.time()
        sha = entry.planner.checkpoint_sha256
        if entry is not previous:
            self._event(
                PlannerSwitched(
                    previous=previous.name, active=name, checkpoint_sha256=sha, time=now
                )
            )
        return PlannerAck(
            active=name, checkpoint_sha256=sha, switched_at=now, untrained=entry.planner.untrained
        )

    def _start_trial(self, request: TrialStart) -> Message:
        if not self.service.present():
            return ErrorReply(error=NO_SERVICE)
        if self.estop:
            return ErrorReply(error="trial: e-stop engaged; release it before starting a trial")
        if self.trial is not None:
            return ErrorReply(error=f"trial: trial {self.trial.trial_id} is already running")
        refusal = self.active.refusal
        if refusal is not None:
            return ErrorReply(error=f"trial: {refusal}")
        odom, _, _ = self.hub.odom.get()
        age = self.hub.odom.age(time.monotonic())
        if odom is None or age is None or age > self.config.safety.watchdog_s:
            state = "never received" if age is None else f"{age:.2f} s old"
            return ErrorReply(error=f"trial: no fresh odometry to place the goal ({state})")
        goal = goal_ahead(odom, request.goal_distance_m)
        sha = self.active.planner.checkpoint_sha256 if self.active.planner else None
        self.trial = Trial(
            trial_id=request.trial_id,
            goal=goal,
            planner=self.active.name,
            checkpoint_sha256=sha,
            started_at=time.monotonic(),
            timeout_s=request.timeout_s,
            stops_at_start=self.stops.count,
        )
        self.trial.observe(odom, None)
        self._event(
            TrialStarted(
                trial_id=request.trial_id, planner=self.active.name, goal=goal, time=time.time()
            )
        )
        return TrialReply(trial_id=request.trial_id, state="running", goal=goal)

    def _stop_trial(self, request: TrialStop) -> Message:
        if self.trial is None:
            return TrialReply(trial_id=request.trial_id, state="stopped")
        if self.trial.trial_id != request.trial_id:
            return ErrorReply(
                error=f"trial_id: trial {self.trial.trial_id} is running, not {request.trial_id}"
            )
        reason = next((known for known in TRIAL_END_REASONS if known == request.reason), None)
        if reason is not None:
            self._end_trial(reason, None)
        else:
            self._end_trial("stopped", request.reason)
        return TrialReply(trial_id=request.trial_id, state="stopped")

    def _after_estop(self) -> Message:
        """Report an e-stop engaged by :meth:`set_estop` and end the trial it interrupted."""
        self._estop_unreported = False
        self._safety_event("estop", "e-stop engaged by request", time.monotonic())
        if self.trial is not None:
            self._end_trial("estop", "e-stop engaged")
        return EstopReply(engaged=self.estop, at=time.time())

    # --- ticks -----------------------------------------------------------------------------

    def _tick(self, now: float, deadline: float) -> None:
        frame, _, _ = self.hub.lidar.get()
        odom, _, _ = self.hub.odom.get()
        obstacles = frame.obstacles if frame is not None else _NO_OBSTACLES
        clearance = frame.clearance if frame is not None else EMPTY_CLEARANCE
        self.nearest_obstacle_m = (
            float(np.sqrt(np.einsum("ij,ij->i", obstacles, obstacles).min()))
            if obstacles.shape[0]
            else None
        )
        self._check_fault(now)
        self._follow_service(now)
        self._update_trial(now, odom)
        plan = self._plan(Observation(now, None, obstacles, clearance, self.last_cmd), odom)
        ages = self.hub.ages(now)
        verdict = self.safety.apply(
            plan.v,
            plan.omega,
            previous=self.last_cmd,
            lidar_age_s=ages[LIDAR],
            odom_age_s=ages[ODOM],
            obstacles=obstacles,
            estop=self.estop,
        )
        if verdict.rule == "estop" and self._estop_unreported:
            pass  # engaged a moment ago: _after_estop counts and reports it, as requested
        elif verdict.rule is not None:
            self._safety_event(verdict.rule, verdict.detail, now)
        else:
            self.stops.observe(None, now)
        self._send(verdict.v, verdict.omega)
        self._late_s.append(time.monotonic() - deadline)
        if plan.waypoints is not None:
            self.outputs.plan(self.hub.codec.encode_path(plan.waypoints, time.time()))
        if now >= self._next_status:
            self._next_status = now + 1.0 / self.config.status_rate_hz
            self.outputs.status(self.status(now).to_bytes())

    def _plan(self, observation: Observation, odom: rosmsg.Odom | None) -> Plan:
        """The active planner's plan for ``observation`` with the trial's goal filled in."""
        entry = self.active
        planner = entry.planner
        if planner is None or entry.fault is not None:
            return STOP
        goal = None
        if self.trial is not None and odom is not None:
            goal = to_robot_frame(self.trial.goal, odom)
        if planner.needs_goal and goal is None:
            return STOP
        try:
            plan = planner.plan(dataclasses.replace(observation, goal=goal))
            if not (math.isfinite(plan.v) and math.isfinite(plan.omega)):
                raise ValueError(f"non-finite command ({plan.v}, {plan.omega})")
        except Exception as exc:  # a planner's bug stops the robot, never the runtime
            log.exception("planner %s raised", entry.name)
            entry.fault = f"{type(exc).__name__}: {exc}"
            self._check_fault(observation.now)
            return STOP
        return plan

    def _check_fault(self, now: float) -> None:
        """React once to the active planner's fault (raised here or by its encoder thread)."""
        entry = self.active
        if entry.fault is None or self._fault_seen is entry:
            return
        self._fault_seen = entry
        self._safety_event("fault", f"planner {entry.name} faulted: {entry.fault}", now, force=True)
        if self.trial is not None:
            self._end_trial("fault", entry.fault)

    def _follow_service(self, now: float) -> None:
        """End the trial of a service that is gone; resend kept events to one that is back."""
        absent, appearances = self.service.state(now)
        if absent is None and appearances != self._service_appearances:
            self._service_appearances = appearances
            while self._kept:
                self.outputs.events(self._kept.popleft())
        if (
            self.trial is not None
            and absent is not None
            and absent > self.config.safety.service_loss_s
        ):
            self._end_trial(
                "service_lost", f"no study service token on navstudy/service for {absent:.1f} s"
            )

    def _update_trial(self, now: float, odom: rosmsg.Odom | None) -> None:
        trial = self.trial
        if trial is None:
            return
        fresh = self.hub.odom.age(now)
        usable = odom if fresh is not None and fresh <= self.config.safety.watchdog_s else None
        trial.observe(usable, self.nearest_obstacle_m)
        if (
            usable is not None
            and trial.goal_distance(usable) <= self.config.safety.goal_tolerance_m
        ):
            self._end_trial("goal_reached", None)
        elif trial.timed_out(now):
            self._end_trial("timeout", f"no goal within {trial.timeout_s:.1f} s")

    def _end_trial(self, reason: TrialEndReason, detail: str | None) -> None:
        trial = self.trial
        if trial is None:
            return
        self.trial = None
        now = time.monotonic()
        if self.active.planner is not None and self.active.planner.needs_goal:
            self._send(0.0, 0.0)
        self._event(
            TrialEnded(
                trial_id=trial.trial_id,
                reason=reason,
                detail=shorten(detail),
                telemetry=trial.telemetry(now, self.stops.count),
                time=time.time(),
            )
        )

    # --- publishing ------------------------------------------------------------------------

    def _send(self, v: float, omega: float) -> None:
        """Publish one Twist; zero while the e-stop is engaged, whatever was computed."""
        with self._send_lock:
            if self.estop:
                v = omega = 0.0
            self.outputs.cmd_vel(self.hub.codec.encode_twist(v, omega))
            self.last_cmd = (v, omega)
            now = time.monotonic()
            self._sent_at.append(now)
            while self._sent_at and self._sent_at[0] < now - _RATE_WINDOW_S:
                self._sent_at.popleft()

    def _safety_event(
        self, rule: SafetyRule, detail: str, now: float, *, force: bool = False
    ) -> None:
        if self.stops.observe(rule, now) or force:
            trial_id = self.trial.trial_id if self.trial is not None else None
            event = SafetyStop(
                rule=rule,
                detail=shorten(detail),
                trial_id=trial_id,
                time=time.time(),
            )
            self._event(event)

    def _event(self, message: Message) -> None:
        payload = message.to_bytes()
        self.outputs.events(payload)
        if isinstance(message, TrialEnded) and not self.service.present():
            self._kept.append(payload)

    def state(self) -> RuntimeState:
        if self.estop:
            return "estopped"
        if self.active.fault is not None:
            return "faulted"
        planner = self.active.planner
        if self.trial is not None or (planner is not None and planner.kind == "external"):
            return "driving"
        return "idle"

    def status(self, now: float) -> RuntimeStatus:
        ages = self.hub.ages(now)
        with self._send_lock:
            recent = [t for t in self._sent_at if t >= now - _RATE_WINDOW_S]
        malformed: dict[str, int] = {}
        for source in self.malformed_sources:
            malformed.update(source())
        return RuntimeStatus(
            robot_id=self.robot_id,
            state=self.state(),
            active=self.active.name,
            planners=[entry.info() for entry in self.planners.values()],
            trial_id=self.trial.trial_id if self.trial is not None else None,
            sensor_age_s={
                name: None if age is None else round(age, 4) for name, age in ages.items()
            },
            cmd_rate_hz=len(recent) / _RATE_WINDOW_S,
            safety_stops=self.stops.count,
            nearest_obstacle_m=self.nearest_obstacle_m,
            malformed=malformed,
            estop=self.estop,
            time=time.time(),
            encoded_hz=self.encode_rates(now),
            tick_late_p99_ms=(
                round(float(np.percentile(self._late_s, 99)) * 1e3, 3) if self._late_s else None
            ),
            active_checkpoint_sha256=(
                self.active.planner.checkpoint_sha256 if self.active.planner else None
            ),
            thread_restarts=self.supervisor.restarts(),
        )
