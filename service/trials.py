"""Moving trials through their states, with the robot in the loop when a link is configured.

Arming switches the runtime's planner and stores its acknowledgement on the trial; starting sends
the goal; the runtime's trial-ended event completes the trial with its telemetry. The robot is
asked before the state changes, and the state is re-checked under a row lock afterwards, so a
refused switch or a concurrent click never leaves a trial in a state the robot is not in.

Every move into or out of ``armed`` and ``running`` is announced, once its transaction has
committed, to whoever follows the engine (:func:`follow_commits`): the robot link keeps an
in-memory record of what each robot should be running from it, whichever path moved the trial
(the API, the runtime's events, a script), and never reads the database to check a status.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from typing import Any, Literal, NamedTuple, Protocol, TypeVar

from sqlalchemy import Engine, func, update
from sqlalchemy.exc import IntegrityError
from sqlmodel import Session, col, select

from service import audit
from service.db.after_commit import CommitChannel
from service.db.models import (
    Participant,
    PlannerCondition,
    Scenario,
    Study,
    StudySession,
    Trial,
)
from service.db.models import TrialState as S
from service.db.rows import stored_id
from service.errors import Conflict, FieldError, NotFound, RobotUnavailable
from service.study_sessions import open_session_of
from service.trial_end_reasons import EndReason
from service.trial_states import ACTIVE_STATES, IllegalTransition, next_state

log = logging.getLogger(__name__)
Row = TypeVar("Row", Participant, PlannerCondition, Scenario, Study)


class TrialChange(NamedTuple):
    """A committed move of a trial into or out of ``armed`` / ``running``."""

    robot_id: str
    trial_id: int
    state: str
    ack: dict[str, Any] | None


TRIAL_CHANGES: CommitChannel[TrialChange] = CommitChannel("trial_changes")


def follow_commits(engine: Engine, follower: Callable[[TrialChange], None]) -> Callable[[], None]:
    """Call ``follower`` with every :class:`TrialChange` committed on ``engine``; returns the
    function that stops it. It runs on the committing thread: it must be quick and not block."""
    return TRIAL_CHANGES.follow(engine, follower)


def _announce(db: Session, trial: Trial, previous: str) -> None:
    if trial.state not in ACTIVE_STATES and previous not in ACTIVE_STATES:
        return
    change = TrialChange(_robot_id(db, trial), stored_id(trial), str(trial.state), trial.ack)
    TRIAL_CHANGES.note(db, change)


class Robot(Protocol):
    """What the trial flow needs from the robot link (see ``service.robot_link``)."""

    def prepare_trial(
        self, robot_id: str, planner: str, scenario: str, approach: str, seed: int
    ) -> tuple[dict[str, Any], dict[str, Any] | None]: ...

    def start_trial(
        self, robot_id: str, trial_id: int, goal_distance_m: float, timeout_s: float
    ) -> dict[str, Any]: ...

    def stop_trial(self, robot_id: str, trial_id: int, reason: str) -> dict[str, Any]: ...


def _robot_id(db: Session, trial: Trial) -> str:
    return _referenced(db, Study, trial.study_id).robot_id


def _referenced(db: Session, table: type[Row], row_id: int) -> Row:
    """The row a trial's foreign key names: the key guarantees it exists."""
    row = db.get(table, row_id)
    if row is None:
        raise LookupError(f"{table.__name__} {row_id}, which a trial names, does not exist")
    return row


def get_trial(db: Session, trial_id: int, *, lock: bool = False) -> Trial:
    query = select(Trial).where(Trial.id == trial_id)
    trial = db.exec(query.with_for_update() if lock else query).first()
    if trial is None:
        raise NotFound(f"trial {trial_id} does not exist")
    return trial


def _conflict(exc: IllegalTransition, trial: Trial) -> Conflict:
    return Conflict(str(exc), state=trial.state, trial_id=trial.id, allowed_from=exc.allowed_from)


def _move(db: Session, trial: Trial, action: str, actor: str, **detail: Any) -> Trial:
    try:
        target = next_state(action, trial.state)
    except IllegalTransition as exc:
        raise _conflict(exc, trial) from exc
    previous = trial.state
    trial.state = target
    trial.updated_at = datetime.now(UTC)
    db.add(trial)
    audit.record(
        db,
        actor,
        f"trial.{action}",
        "trial",
        trial.id,
        study_id=trial.study_id,
        previous=previous,
        state=target.value,
        **detail,
    )
    _announce(db, trial, previous)
    return trial


def _check(trial: Trial, action: str) -> None:
    try:
        next_state(action, trial.state)
    except IllegalTransition as exc:
        raise _conflict(exc, trial) from exc


def _open_session(db: Session, participant_id: int, session_id: int | None) -> StudySession:
    if session_id is not None:
        session = db.get(StudySession, session_id)
        if session is None or session.participant_id != participant_id:
            raise FieldError(["session_id"], "must be an open session of the trial's participant")
    else:
        session = open_session_of(db, participant_id)
        if session is None:
            raise Conflict("open a session for this participant before arming a trial")
    if session.ended_at is not None:
        raise Conflict(f"session {session.id} has ended; open a new one")
    return session


def arm(
    db: Session,
    trial_id: int,
    actor: str,
    robot: Robot | None,
    *,
    session_id: int | None = None,
    partner: str | None = None,
) -> Trial:
    trial = get_trial(db, trial_id)
    _check(trial, "arm")
    participant = _referenced(db, Participant, trial.participant_id)
    if participant.withdrawn_at is not None:
        raise Conflict(f"participant {participant.code} has withdrawn; their trials cannot run")
    session = _open_session(db, trial.participant_id, session_id)
    busy = db.exec(
        select(Trial).where(
            Trial.study_id == trial.study_id,
            col(Trial.state).in_([s.value for s in ACTIVE_STATES]),
            Trial.id != trial.id,
        )
    ).first()
    if busy is not None:
        raise Conflict(
            f"trial {busy.id} is {busy.state}; finish or abort it first", active_trial=busy.id
        )
    partner_id = _partner_id(db, trial, participant, partner)
    ack = world = None
    if robot is not None:
        study = _referenced(db, Study, trial.study_id)
        ack, world = robot.prepare_trial(
            study.robot_id,
            _referenced(db, PlannerCondition, trial.planner_id).runtime_planner,
            _referenced(db, Scenario, trial.scenario_id).name,
            trial.approach,
            seed=study.seed * 1000 + trial_id,
        )
    trial = get_trial(db, trial_id, lock=True)
    trial.session_id = session.id
    trial.partner_participant_id = partner_id
    trial.armed_at = datetime.now(UTC)
    trial.ack = ack
    return _move(db, trial, "arm", actor, session_id=session.id, ack=ack, simulator=world)


def _partner_id(
    db: Session, trial: Trial, participant: Participant, partner: str | None
) -> int | None:
    """The second participant of a two-person trial, who must be named at every arming: a
    partner is never carried over from an earlier trial, so the record says who walked."""
    scenario = _referenced(db, Scenario, trial.scenario_id)
    if partner is None:
        if scenario.persons >= 2:
            raise FieldError(
                ["partner"], "a two-person trial needs the second participant; choose who walks"
            )
        return None
    if scenario.persons < 2:
        raise FieldError(["partner"], "only two-person scenarios take a partner")
    match = db.exec(
        select(Participant).where(
            Participant.study_id == trial.study_id, Participant.code == partner
        )
    ).first()
    if match is None or match.id == participant.id:
        raise FieldError(["partner"], f"{partner!r} is not another participant of this study")
    if match.withdrawn_at is not None:
        raise FieldError(["partner"], f"participant {partner} has withdrawn")
    return match.id


def disarm(db: Session, trial_id: int, actor: str) -> Trial:
    trial = get_trial(db, trial_id, lock=True)
    _check(trial, "disarm")
    trial.ack = None
    trial.armed_at = None
    return _move(db, trial, "disarm", actor)


def start(db: Session, trial_id: int, actor: str, robot: Robot | None) -> Trial:
    trial = get_trial(db, trial_id)
    _check(trial, "start")
    reply = None
    if robot is not None:
        study = _referenced(db, Study, trial.study_id)
        reply = robot.start_trial(
            study.robot_id, trial_id, study.goal_distance_m, study.trial_timeout_s
        )
    trial = get_trial(db, trial_id, lock=True)
    trial.started_at = datetime.now(UTC)
    return _move(db, trial, "start", actor, robot_reply=reply)


def stop_robot(db: Session, trial_id: int, actor: str, robot: Robot | None) -> Trial:
    """Stop the robot mid-trial; the trial stays running until completed or aborted."""
    trial = get_trial(db, trial_id)
    if trial.state != S.running:
        raise Conflict(f"cannot stop a trial that is {trial.state}", state=trial.state)
    reply = None
    if robot is not None:
        reply = robot.stop_trial(_robot_id(db, trial), trial_id, "stopped by experimenter")
    audit.record(
        db, actor, "trial.stop", "trial", trial.id, study_id=trial.study_id, robot_reply=reply
    )
    return trial


def _halt(db: Session, trial: Trial, robot: Robot | None, reason: str) -> str | None:
    """Stop the robot's side of a running trial; what went wrong, if anything.

    Ending a trial must always work, also when the runtime is gone (that may be *why* it is
    ended), so a refusal or an absent runtime is returned for the audit trail, not raised.
    """
    if trial.state != S.running or robot is None:
        return None
    try:
        robot.stop_trial(_robot_id(db, trial), stored_id(trial), reason)
    except (RobotUnavailable, Conflict) as exc:
        return str(exc)
    return None


def complete(
    db: Session,
    trial_id: int,
    actor: str,
    robot: Robot | None = None,
    *,
    end_reason: EndReason = "completed_by_experimenter",
    telemetry: dict[str, Any] | None = None,
) -> Trial:
    """Complete a running trial (stopping the robot) and open its questionnaire."""
    _check(get_trial(db, trial_id), "complete")
    robot_note = _halt(db, get_trial(db, trial_id), robot, end_reason)
    trial = get_trial(db, trial_id, lock=True)
    _check(trial, "complete")
    trial.ended_at = datetime.now(UTC)
    trial.end_reason = end_reason
    if telemetry is not None:
        trial.telemetry = telemetry
    _move(db, trial, "complete", actor, end_reason=end_reason, robot=robot_note)
    return _move(db, trial, "request_response", actor)


def abort(db: Session, trial_id: int, actor: str, reason: str, robot: Robot | None = None) -> Trial:
    if not reason.strip():
        raise FieldError(["reason"], "an abort needs a reason")
    trial = get_trial(db, trial_id)
    _check(trial, "abort")
    robot_note = _halt(db, trial, robot, reason)
    trial = get_trial(db, trial_id, lock=True)
    trial.abort_reason = reason
    trial.ended_at = datetime.now(UTC)
    return _move(db, trial, "abort", actor, reason=reason, robot=robot_note)


def request_response(db: Session, trial_id: int, actor: str) -> Trial:
    trial = get_trial(db, trial_id, lock=True)
    return _move(db, trial, "request_response", actor)


def mark_responded(db: Session, trial: Trial, actor: str) -> Trial:
    return _move(db, trial, "respond", actor)


def store_metrics(db: Session, trial_id: int, metrics: dict[str, Any], actor: str) -> Trial:
    """Attach the simulator's ground-truth metrics to a trial (any state after it ran), once:
    a trial that never started, or one that has its metrics already, refuses (409)."""
    trial = get_trial(db, trial_id, lock=True)
    if trial.started_at is None:
        raise Conflict(f"trial {trial_id} is {trial.state} and never ran", state=trial.state)
    if trial.metrics is not None:
        raise Conflict(f"trial {trial_id} has its metrics already", state=trial.state)
    trial.metrics = metrics
    db.add(trial)
    audit.record(db, actor, "trial.metrics", "trial", trial.id, study_id=trial.study_id)
    return trial


# --- running an aborted trial again ------------------------------------------------------------

RerunWhen = Literal["next", "end"]
RAN = frozenset({S.completed, S.awaiting_response, S.responded})
LEFT_TO_RUN = frozenset({S.scheduled, S.armed, S.running})


def rerun(db: Session, trial_id: int, actor: str, when: RerunWhen) -> Trial:
    """Add a trial that runs an aborted one again, with the same scenario, approach, planner and
    repetition: ``next`` puts it before the participant's next scheduled trial, ``end`` after
    their last. The aborted trial stays as it is, in the record and in the exports.

    Positions are unique per participant, so making room for ``next`` moves the later trials
    one down, in this transaction, through negative positions (one UPDATE each way never meets
    a position still taken). The participant's row is locked first, so two re-runs for one
    participant queue instead of computing the same free position."""
    aborted = get_trial(db, trial_id)
    db.exec(select(Participant).where(Participant.id == aborted.participant_id).with_for_update())
    aborted = get_trial(db, trial_id, lock=True)
    if aborted.abort_reason is None:
        raise Conflict(
            f"trial {trial_id} was not aborted; only an aborted trial is run again",
            state=aborted.state,
        )
    replacement = db.exec(select(Trial).where(Trial.replaces_trial_id == aborted.id)).first()
    if replacement is not None:
        raise Conflict(
            f"trial {trial_id} is run again already, as trial {replacement.id}",
            replaced_by=replacement.id,
        )
    position = _free_position(db, aborted, when)
    trial = Trial(
        study_id=aborted.study_id,
        participant_id=aborted.participant_id,
        position=position,
        scenario_id=aborted.scenario_id,
        approach=aborted.approach,
        planner_id=aborted.planner_id,
        repetition=aborted.repetition,
        replaces_trial_id=aborted.id,
    )
    db.add(trial)
    try:
        db.flush()
    except IntegrityError as exc:
        raise Conflict(f"trial {trial_id} is run again already") from exc
    audit.record(
        db,
        actor,
        "trial.rerun",
        "trial",
        trial.id,
        study_id=trial.study_id,
        replaces=aborted.id,
        when=when,
        position=position,
    )
    return trial


def _free_position(db: Session, aborted: Trial, when: RerunWhen) -> int:
    """The position the replacement takes; for ``next``, the later trials move one down."""
    mine = col(Trial.participant_id) == aborted.participant_id
    last = db.exec(select(func.max(Trial.position)).where(mine)).one()
    if when == "end":
        return last + 1
    upcoming = db.exec(
        select(func.min(Trial.position)).where(
            mine, col(Trial.position) > aborted.position, col(Trial.state) == S.scheduled
        )
    ).one()
    if upcoming is None:
        return last + 1
    position = col(Trial.position)
    db.exec(update(Trial).where(mine, position >= upcoming).values(position=-(position + 1)))
    db.exec(update(Trial).where(mine, position < 0).values(position=-position))
    db.expire_all()  # the moved rows' positions in this session are stale
    return upcoming


class Progress(NamedTuple):
    """How far a participant is: trials run, trials that still count, aborted ones not run again.

    A trial that was run again no longer counts (its replacement does); an aborted trial that
    was not is not done either, so "done" never hides a trial that cost the participant a walk
    without a result."""

    done: int
    total: int
    aborted: int
    left: int

    @property
    def finished(self) -> bool:
        return self.total > 0 and self.left == 0


def progress(trials: Sequence[Trial]) -> Progress:
    replaced = {t.replaces_trial_id for t in trials if t.replaces_trial_id is not None}
    counted = [t for t in trials if t.id not in replaced]
    return Progress(
        done=sum(t.abort_reason is None and t.state in RAN for t in counted),
        total=len(counted),
        aborted=sum(t.abort_reason is not None for t in counted),
        left=sum(t.state in LEFT_TO_RUN for t in counted),
    )


def replaced_ids(trials: Sequence[Trial]) -> dict[int, int]:
    """Aborted trial id -> the id of the trial that runs it again."""
    return {t.replaces_trial_id: stored_id(t) for t in trials if t.replaces_trial_id is not None}
