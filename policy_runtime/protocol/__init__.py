"""The study control plane: zenoh keys and JSON messages between the service and the runtime.

Everything here is plain data (pydantic, no torch, no zenoh), so that the service can import it
without pulling the model in. Every message carries ``"v": 1``; a peer that receives another
version or a malformed body answers with an error reply instead of guessing.

Keys live under ``navstudy/<robot_id>/`` (requests -> replies; errors are :class:`ErrorReply`):

- ``runtime``: liveliness token, the runtime is up;
- ``planner``: queryable, :class:`PlannerRequest` -> :class:`PlannerAck`;
- ``trial``: queryable, :class:`TrialStart` / :class:`TrialStop` -> :class:`TrialReply`;
- ``estop``: queryable, :class:`EstopRequest` -> :class:`EstopReply`;
- ``status``: publication at ~5 Hz, :class:`RuntimeStatus`;
- ``events``: publication, :class:`TrialStarted`, :class:`TrialEnded`, :class:`SafetyStop`,
  :class:`PlannerSwitched`;
- ``sim/scenario``: queryable (simulator), :class:`ScenarioLoad` / :class:`ScenarioReset`;
- ``sim/metrics``: publication (simulator), :class:`TrialMetrics`;

and one key outside any robot, ``navstudy/service``: the study service's liveliness token, which
runtimes follow so that a trial whose service has gone away stops the robot.

The words both sides use (scenarios, approaches, trial end reasons, modalities, planner kinds,
runtime states, safety rules) are defined here once, each a ``Literal`` with its values as a
tuple (``typing.get_args``), and imported by the runtime, the simulator, training and the service.

Every payload is bounded before it is parsed (:data:`MAX_PAYLOAD_BYTES`, :data:`MAX_DEPTH`), so a
peer that sends a huge or deeply nested body gets an error reply, never a dead serving thread.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal, get_args, overload

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

VERSION: Literal[1] = 1
ROBOT_ID_PATTERN = r"^[A-Za-z0-9_-]{1,64}$"

Scenario = Literal["one_person", "two_person"]
"""A study scenario: how many people walk towards the robot."""
SCENARIOS: tuple[Scenario, ...] = get_args(Scenario)
Approach = Literal["frontal", "direct", "diverge", "one_side"]
"""How the people of a scenario walk: one person frontally; two directly at the robot, forward
then apart, or towards one side of it."""
APPROACHES: tuple[Approach, ...] = get_args(Approach)
SCENARIO_APPROACHES: dict[Scenario, tuple[Approach, ...]] = {
    "one_person": ("frontal",),
    "two_person": ("direct", "diverge", "one_side"),
}
"""The approaches each scenario has; every approach belongs to exactly one scenario."""
APPROACH_SCENARIO: dict[Approach, Scenario] = {
    approach: scenario
    for scenario, approaches in SCENARIO_APPROACHES.items()
    for approach in approaches
}
"""The scenario an approach belongs to (:data:`SCENARIO_APPROACHES` inverted)."""

TrialEndReason = Literal[
    "goal_reached", "stopped", "timeout", "estop", "fault", "runtime_lost", "service_lost"
]
"""Why a trial ended, as the runtime reports it in :class:`TrialEnded` (``runtime_lost`` is the
service's own, for a runtime that disappeared mid-trial)."""
TRIAL_END_REASONS: tuple[TrialEndReason, ...] = get_args(TrialEndReason)

Modality = Literal["multimodal", "lidar", "rgb"]
"""The sensors a learned planner's policy fuses: LiDAR and RGB, LiDAR only, or RGB only."""
MODALITIES: tuple[Modality, ...] = get_args(Modality)
PlannerKind = Literal["learned", "classical", "external", "idle"]
"""How a planner drives: a learned policy, the built-in classical planner, the robot's own
planner relayed (move_base), or not at all."""
RuntimeState = Literal["idle", "driving", "estopped", "faulted"]
"""What the runtime is doing, as its :class:`RuntimeStatus` says."""
SafetyRule = Literal["obstacle", "watchdog", "estop", "fault"]
"""The rule of the safety layer (or the fault) that stopped a planner's command."""

SERVICE_TOKEN = "navstudy/service"
"""Liveliness token of the study service (one per service session, whatever the robot)."""

MAX_PAYLOAD_BYTES = 64 * 1024
"""Largest control-plane JSON body accepted; every message of this protocol is far smaller."""
MAX_DEPTH = 16
"""Deepest nesting of arrays and objects accepted; the deepest message here nests 3 levels."""


DETAIL_MAX_CHARS = 500
TrialId = Annotated[str, Field(min_length=1, max_length=64)]
Detail = Annotated[str, Field(max_length=DETAIL_MAX_CHARS)]
"""Free text in a message (a stop reason, a trial end's detail): bounded like the service's
column that stores it; a sender shortens its own text with :func:`shorten`."""


@overload
def shorten(text: str) -> str: ...
@overload
def shorten(text: None) -> None: ...
def shorten(text: str | None) -> str | None:
    """``text`` cut to :data:`DETAIL_MAX_CHARS` (an exception's message can be any length)."""
    if text is None or len(text) <= DETAIL_MAX_CHARS:
        return text
    return text[: DETAIL_MAX_CHARS - 3] + "..."


class ProtocolError(ValueError):
    """A control-plane payload that is not valid JSON or does not match its message schema."""


def key(robot_id: str, leaf: str) -> str:
    """The zenoh key ``navstudy/<robot_id>/<leaf>``."""
    return f"navstudy/{robot_id}/{leaf}"


class Keys:
    """All control-plane keys of one robot, so both sides spell them the same way."""

    def __init__(self, robot_id: str) -> None:
        self.robot_id = robot_id
        self.runtime = key(robot_id, "runtime")
        self.planner = key(robot_id, "planner")
        self.trial = key(robot_id, "trial")
        self.estop = key(robot_id, "estop")
        self.status = key(robot_id, "status")
        self.events = key(robot_id, "events")
        self.sim_scenario = key(robot_id, "sim/scenario")
        self.sim_metrics = key(robot_id, "sim/metrics")


class Message(BaseModel):
    """Base of every control-plane message: versioned, strict (no ``"yes"`` for a boolean, no
    ``"7"`` for an integer), unknown fields refused."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)
    v: Literal[1] = VERSION

    def to_bytes(self) -> bytes:
        return self.model_dump_json().encode()


# --- planner switching ---------------------------------------------------------------------


class PlannerRequest(Message):
    planner: str = Field(min_length=1, max_length=64)


class PlannerAck(Message):
    ok: Literal[True] = True
    active: str
    checkpoint_sha256: str | None = None
    switched_at: float
    untrained: bool = False


class ErrorReply(Message):
    ok: Literal[False] = False
    error: str


class PlannerInfo(BaseModel):
    """One planner the runtime hosts, as listed in its status."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)
    name: str
    kind: PlannerKind
    available: bool
    reason: str | None = None
    checkpoint_sha256: str | None = None


# --- trials --------------------------------------------------------------------------------


class TrialStart(Message):
    action: Literal["start"] = "start"
    trial_id: TrialId
    goal_distance_m: float = Field(gt=0.0, le=50.0)
    timeout_s: float = Field(default=60.0, gt=0.0, le=600.0)


class TrialStop(Message):
    action: Literal["stop"] = "stop"
    trial_id: TrialId
    reason: Detail = "stopped"


TrialRequest = Annotated[TrialStart | TrialStop, Field(discriminator="action")]


class Point2(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)
    x: float
    y: float


class TrialReply(Message):
    ok: Literal[True] = True
    trial_id: TrialId
    state: Literal["running", "stopped"]
    goal: Point2 | None = None


# --- emergency stop ------------------------------------------------------------------------


class EstopRequest(Message):
    engage: bool


class EstopReply(Message):
    ok: Literal[True] = True
    engaged: bool
    at: float


# --- publications --------------------------------------------------------------------------


class RuntimeStatus(Message):
    robot_id: str
    state: RuntimeState
    active: str
    planners: list[PlannerInfo]
    trial_id: TrialId | None = None
    sensor_age_s: dict[str, float | None]
    cmd_rate_hz: float
    safety_stops: int
    nearest_obstacle_m: float | None = None
    malformed: dict[str, int]
    estop: bool
    time: float
    # frames the encoder process encoded per second, per modality (empty: no learned planner)
    encoded_hz: dict[str, float] = {}
    # how late the tick's cmd_vel went out after its deadline, p99 over the last 100 ticks
    tick_late_p99_ms: float | None = None
    # the sha256 of the active planner's checkpoint (None: no checkpoint), checked by the service
    # against the armed trial's during a running trial
    active_checkpoint_sha256: str | None = None
    # serving threads that died and were restarted, per thread name
    thread_restarts: dict[str, int] = {}


class Telemetry(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)
    duration_s: float
    path_length_m: float
    nearest_obstacle_m: float | None = None
    safety_stops: int
    planner: str
    checkpoint_sha256: str | None = None


class TrialStarted(Message):
    """Sent once a trial's goal is fixed, so the simulator can measure the trial from its start."""

    event: Literal["trial_started"] = "trial_started"
    trial_id: TrialId
    planner: str
    goal: Point2
    time: float


class TrialEnded(Message):
    event: Literal["trial_ended"] = "trial_ended"
    trial_id: TrialId
    reason: TrialEndReason
    detail: Detail | None = None
    telemetry: Telemetry
    time: float


class SafetyStop(Message):
    event: Literal["safety_stop"] = "safety_stop"
    rule: SafetyRule
    detail: Detail
    trial_id: TrialId | None = None
    time: float


class PlannerSwitched(Message):
    event: Literal["planner_switched"] = "planner_switched"
    previous: str
    active: str
    checkpoint_sha256: str | None = None
    time: float


Event = Annotated[
    TrialStarted | TrialEnded | SafetyStop | PlannerSwitched, Field(discriminator="event")
]


# --- simulator -----------------------------------------------------------------------------


class ScenarioLoad(Message):
    action: Literal["load"] = "load"
    scenario: Scenario
    approach: Approach
    seed: int = 0


class ScenarioReset(Message):
    action: Literal["reset"] = "reset"


ScenarioRequest = Annotated[ScenarioLoad | ScenarioReset, Field(discriminator="action")]


class ScenarioReply(Message):
    ok: Literal[True] = True
    scenario: str | None = None
    approach: str | None = None
    seed: int | None = None


class TrialMetrics(Message):
    """Ground truth of one trial, measured by the simulator (never by the robot)."""

    trial_id: TrialId
    scenario: str | None = None
    approach: str | None = None
    min_person_distance_m: float | None = None
    time_intimate_s: float
    time_personal_s: float
    collisions: int
    time_to_goal_s: float | None = None
    path_length_m: float
    path_irregularity_rad: float
    mean_abs_jerk: float
    goal_reached: bool


_ADAPTERS: dict[Any, TypeAdapter[Any]] = {}


def _depth_exceeds(data: Any, limit: int) -> bool:
    """Whether ``data`` nests arrays and objects deeper than ``limit`` (iterative: no recursion)."""
    stack: list[tuple[Any, int]] = [(data, 1)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict):
            children: Any = node.values()
        elif isinstance(node, list):
            children = node
        else:
            continue
        if depth > limit:
            return True
        stack.extend((child, depth + 1) for child in children)
    return False


def decode(payload: bytes | bytearray | memoryview | str, schema: Any) -> Any:
    """Parse a JSON payload into ``schema`` (a message class or a discriminated union).

    The size is checked before anything is parsed and the nesting before anything is validated;
    every failure raises :class:`ProtocolError` naming the offending field or bound, so that a
    queryable can reply with a useful error and keep running.
    """
    adapter = _ADAPTERS.get(schema)
    if adapter is None:
        adapter = _ADAPTERS[schema] = TypeAdapter(schema)
    size = len(payload.encode() if isinstance(payload, str) else payload)
    if size > MAX_PAYLOAD_BYTES:
        raise ProtocolError(f"(body): {size} bytes, more than the {MAX_PAYLOAD_BYTES} allowed")
    try:
        text = payload if isinstance(payload, str) else bytes(payload).decode("utf-8")
        data = json.loads(text)
    except ValueError as exc:  # not UTF-8, not JSON, or an integer of more than 4300 digits
        raise ProtocolError(f"payload is not JSON: {exc}") from exc
    except RecursionError as exc:
        raise ProtocolError(f"(body): nested deeper than {MAX_DEPTH} levels") from exc
    if _depth_exceeds(data, MAX_DEPTH):
        raise ProtocolError(f"(body): nested deeper than {MAX_DEPTH} levels")
    version = data.get("v") if isinstance(data, dict) else None
    if isinstance(data, dict) and (type(version) is not int or version != VERSION):
        raise ProtocolError(f"v: must be {VERSION} (an integer), got {version!r}")
    try:
        return adapter.validate_python(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(part) for part in first["loc"]) or "(body)"
        raise ProtocolError(f"{where}: {first['msg']}") from exc
