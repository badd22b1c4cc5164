"""The session runner's live data: its blinded schedule, and robot status as server-sent events.

The JSON API speaks planner names (scripts and analysts need them); the runner's page must not
show them in a blinded study, so it reads the schedule and the robot status through these two
endpoints, which replace every planner name by its condition label.
"""

from __future__ import annotations

import json
from collections.abc import AsyncIterator
from typing import Any

import anyio
from fastapi import APIRouter, Depends, HTTPException, Request
from fastapi.responses import JSONResponse, StreamingResponse
from pydantic import BaseModel, Field, JsonValue
from sqlmodel import Session, select

from service.access import visible_participant, visible_study
from service.api.params import RowId
from service.auth import Actor, require
from service.db.models import Participant, Scenario, Study, Trial, TrialState
from service.db.rows import stored_id
from service.deps import get_db, release_db
from service.labels import (
    APPROACH_LABELS,
    END_REASON_LABELS,
    EVENT_LABELS,
    RUNTIME_STATE_LABELS,
    SAFETY_RULE_LABELS,
    SCENARIO_LABELS,
)
from service.labels import label as label_of
from service.limits import StreamSlots
from service.robot_safety import safety_of
from service.robots import disabled_snapshot
from service.studies import get_study, planners_of, scenarios_of, schedule_of
from service.study_sessions import open_session_of
from service.trial_states import STATE_LABELS
from service.trials import progress, replaced_ids
from service.web.pages import condition_label

router = APIRouter(prefix="/web", include_in_schema=False)
EXPERIMENTER = require("experimenter")
READER = require("experimenter", "analyst")
FINISHED = frozenset({TrialState.responded, TrialState.aborted})
TICK_S = 1.0  # the longest an SSE stream goes without checking for trial changes
KEEPALIVE_S = 10.0
TELEMETRY_SHOWN = ("duration_s", "path_length_m", "nearest_obstacle_m", "safety_stops")


class AckView(BaseModel):
    """The runtime's acknowledgement of a planner switch, as the runner shows it."""

    ok: bool
    active: str = Field(description="the active planner's condition label")
    checkpoint: str | None = Field(description="the checkpoint hash's start; None if blinded")
    switched_at: JsonValue = Field(description="epoch seconds, as the runtime sent it")


class TrialView(BaseModel):
    """A trial of the runner's schedule: labels instead of names, the planner as its condition."""

    id: int
    position: int
    scenario: str
    persons: int
    approach: str
    instruction: str
    condition: str
    repetition: int
    state: TrialState
    state_label: str
    armed: bool
    partner: str | None
    ack: AckView | None
    abort_reason: str | None
    end_reason: str | None
    replaces: int | None
    replaced_by: int | None
    may_rerun: bool
    telemetry: dict[str, JsonValue] | None


class RunnerView(BaseModel):
    """What ``static/runner.js`` shows: the schedule, the current trial, progress, pairing."""

    session_id: int | None
    tablet_paired: bool
    trials: list[TrialView]
    current: int | None
    done: int
    total: int
    aborted: int


def _ack_view(trial: Trial, labels: dict[str, str], blinded: bool) -> AckView | None:
    """The runtime's acknowledgement with the planner name replaced by its label.

    Only a learned planner has a checkpoint, so its hash would tell a blinded experimenter
    which conditions are learned: in a blinded study every confirmation reads the same. The
    hash stays stored on the trial (``Trial.ack``) for the record."""
    if trial.ack is None:
        return None
    sha = trial.ack.get("checkpoint_sha256")
    return AckView(
        ok=bool(trial.ack.get("ok")),
        active=labels.get(trial.ack.get("active", ""), "another planner"),
        checkpoint=sha[:12] if sha and not blinded else None,
        switched_at=trial.ack.get("switched_at"),
    )


def trial_view(
    trial: Trial,
    scenario: Scenario,
    label: str,
    labels: dict[str, str],
    *,
    blinded: bool,
    partner: str | None,
    replaced_by: int | None,
) -> TrialView:
    """A trial as the runner shows it: labels instead of names, the planner as its condition."""
    telemetry = trial.telemetry or {}
    return TrialView(
        id=trial.id,
        position=trial.position,
        scenario=label_of(SCENARIO_LABELS, scenario.name),
        persons=scenario.persons,
        approach=label_of(APPROACH_LABELS, trial.approach),
        instruction=scenario.instructions.get(trial.approach, ""),
        condition=label,
        repetition=trial.repetition,
        state=trial.state,
        state_label=STATE_LABELS[trial.state],
        armed=trial.armed_at is not None,
        partner=partner,
        ack=_ack_view(trial, labels, blinded),
        abort_reason=trial.abort_reason,
        end_reason=label_of(END_REASON_LABELS, trial.end_reason) if trial.end_reason else None,
        replaces=trial.replaces_trial_id,
        replaced_by=replaced_by,
        may_rerun=trial.abort_reason is not None and replaced_by is None,
        telemetry={k: telemetry[k] for k in TELEMETRY_SHOWN if k in telemetry} or None,
    )


def runtime_labels(db: Session, study: Study) -> dict[str, str]:
    """Runtime planner name -> condition label, for the acks and the status the runtime sends."""
    planners = planners_of(db, stored_id(study))
    return {p.runtime_planner: condition_label(p, study.blinded) for p in planners}


@router.get("/participants/{participant_id}/runner", response_model=RunnerView)
def runner_state(
    participant_id: RowId, actor: Actor = Depends(EXPERIMENTER), db: Session = Depends(get_db)
) -> RunnerView:
    """The participant's schedule (blinded), which trial is the current one, and progress:
    trials run out of those that count (a trial run again counts once, as its replacement)."""
    participant = visible_participant(db, actor, participant_id)
    study = get_study(db, participant.study_id)
    labels = runtime_labels(db, study)
    planners = planners_of(db, participant.study_id)
    planner_labels = {p.id: condition_label(p, study.blinded) for p in planners}
    scenarios = {s.id: s for s in scenarios_of(db, participant.study_id)}
    codes: dict[int | None, str] = dict(
        db.exec(
            select(Participant.id, Participant.code).where(
                Participant.study_id == participant.study_id
            )
        ).all()
    )
    rows = schedule_of(db, participant_id)
    replaced = replaced_ids(rows)
    trials = [
        trial_view(
            t,
            scenarios[t.scenario_id],
            planner_labels[t.planner_id],
            labels,
            blinded=study.blinded,
            partner=codes.get(t.partner_participant_id),
            replaced_by=replaced.get(stored_id(t)),
        )
        for t in rows
    ]
    current = next((t.id for t in trials if t.state not in FINISHED), None)
    session = open_session_of(db, participant_id)
    counts = progress(rows)
    return RunnerView(
        session_id=session.id if session else None,
        tablet_paired=bool(session and session.tablet_token_hash),
        trials=trials,
        current=current,
        done=counts.done,
        total=counts.total,
        aborted=counts.aborted,
    )


def _event_text(event: dict[str, Any]) -> str | None:
    """The runtime's last event in words: "Trial ended: Reached the goal"."""
    if not event:
        return None
    kind = label_of(EVENT_LABELS, str(event.get("event", "")))
    if event.get("rule"):
        return f"{kind}: {label_of(SAFETY_RULE_LABELS, str(event['rule']))}"
    if event.get("reason"):
        return f"{kind}: {label_of(END_REASON_LABELS, str(event['reason']))}"
    return kind


def status_view(snapshot: dict[str, Any], labels: dict[str, str]) -> dict[str, Any]:
    """A robot snapshot as the console shows it: planner names become condition labels."""
    status = snapshot.get("status") or {}
    event = snapshot.get("last_event") or {}
    active = status.get("active")
    state = status.get("state")
    return {
        "robot_id": snapshot.get("robot_id"),
        "link": snapshot.get("link"),
        "alive": bool(snapshot.get("alive")),
        "state": state,
        "state_label": label_of(RUNTIME_STATE_LABELS, state) if state else None,
        "safety": safety_of(snapshot),
        "active": labels.get(active, active) if isinstance(active, str) else active,
        "nearest_obstacle_m": status.get("nearest_obstacle_m"),
        "safety_stops": status.get("safety_stops"),
        "estop": status.get("estop"),
        "trial_id": status.get("trial_id"),
        "cmd_rate_hz": status.get("cmd_rate_hz"),
        "status_age_s": snapshot.get("status_age_s"),
        "event": {k: event[k] for k in ("event", "reason", "rule", "trial_id") if k in event}
        or None,
        "event_text": _event_text(event),
    }


@router.get("/studies/{study_id}/robot-events")
async def robot_events(
    study_id: RowId,
    request: Request,
    actor: Actor = Depends(READER),
    db: Session = Depends(get_db),
) -> StreamingResponse:
    """Server-sent events: the study robot's status each time the link hears something new,
    and ``trials_version``, so the runner refreshes its schedule when a tablet answers.

    A stream waits on the event loop for the link's notification (:class:`service.limits.
    Notifier`) and reads only memory: the robot link's snapshot and the in-memory trials'
    version. Streams are counted per user and in all (429 / 503 past the settings' caps)."""

    def read() -> tuple[str, dict[str, str]]:
        study = visible_study(db, actor, study_id)
        return study.robot_id, runtime_labels(db, study)

    robot_id, labels = await anyio.to_thread.run_sync(read)
    await release_db(request)  # the stream holds no database slot, connection or thread
    robot = request.app.state.robot
    notifier = request.app.state.notifier
    versions = request.app.state.trial_versions
    streams = request.app.state.streams

    async def stream() -> AsyncIterator[str]:
        yield "retry: 2000\n\n"
        seq = notifier.seq
        sent, sent_at = "", 0.0
        while not notifier.closing and not await request.is_disconnected():
            snapshot = robot.snapshot(robot_id) if robot else disabled_snapshot(robot_id)
            version = versions.of(study_id)
            message = json.dumps({**status_view(snapshot, labels), "trials_version": version})
            now = anyio.current_time()
            if message != sent or now - sent_at > KEEPALIVE_S:
                yield f"data: {message}\n\n"
                sent, sent_at = message, now
            seq = await notifier.wait(seq, TICK_S)

    return _CountedStream(
        streams,
        actor.name,
        stream(),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"},
    )


class _CountedStream(StreamingResponse):
    """A stream that holds one of ``slots`` while, and only while, it is being sent.

    The slot is taken when the response starts, not when the route returns it: a browser that
    gives up on a stream in between (a page reloaded at once) would otherwise leave a slot that
    no stream ever gives back, and after a few reloads its user could open no stream at all."""

    def __init__(self, slots: StreamSlots, user: str, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._slots, self._user = slots, user

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        try:
            self._slots.take(self._user)  # 429 / 503 past the caps
        except HTTPException as refused:
            answer = JSONResponse(
                {"detail": refused.detail}, refused.status_code, headers=refused.headers
            )
            await answer(scope, receive, send)
            return
        try:
            await super().__call__(scope, receive, send)
        finally:
            self._slots.give(self._user)
