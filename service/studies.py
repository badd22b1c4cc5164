"""Creating studies from protocols, enrolling and withdrawing participants, deleting their data.

Each operation runs in the caller's transaction and writes its audit events there, so that a
failure leaves neither a half-created study nor an unaudited change.
"""

from __future__ import annotations

import secrets
import string
from datetime import UTC, datetime

import yaml
from sqlalchemy import delete, update
from sqlmodel import Session, col, func, select

from questionnaires import load_instrument
from service import audit
from service.access import join_as_creator
from service.db.models import (
    AuditEvent,
    ItemAnswer,
    ItemResponse,
    Participant,
    PlannerCondition,
    QuestionnaireResponse,
    Scenario,
    Study,
    Trial,
)
from service.db.rows import rows_changed, stored_id
from service.errors import Conflict, FieldError, NotFound
from service.phases import PER_TRIAL
from service.schedule import ScheduledTrial, schedule_for
from service.study_protocol import StudyProtocol

CODE_ALPHABET = "".join(c for c in string.ascii_uppercase + string.digits if c not in "01IO")


def create_study(db: Session, protocol: StudyProtocol, actor: str) -> Study:
    """Store a validated protocol as a study with its conditions and scenarios; its creator
    becomes its first member."""
    if db.exec(select(Study).where(Study.slug == protocol.slug)).first() is not None:
        raise FieldError(["slug"], f"a study named {protocol.slug!r} already exists")
    phases = {str(phase): ids for phase, ids in protocol.phases.items()}
    instrument = load_instrument(phases[PER_TRIAL][0])
    study = Study(
        slug=protocol.slug,
        title=protocol.title,
        robot_id=protocol.robot_id,
        seed=protocol.seed,
        goal_distance_m=protocol.goal_distance_m,
        trial_timeout_s=protocol.trial_timeout_s,
        repetitions=protocol.repetitions,
        counterbalancing=protocol.counterbalancing,
        blinded=protocol.blinded,
        instrument_id=instrument.id,
        instrument_version=instrument.version,
        phases=phases,
        languages=list(protocol.languages),
        tablet_one_item_at_a_time=protocol.tablet.one_item_at_a_time,
        protocol_yaml=yaml.safe_dump(protocol.model_dump(mode="json"), sort_keys=False),
        created_by=actor,
    )
    db.add(study)
    db.flush()
    study_id = stored_id(study)
    for position, planner in enumerate(protocol.planners):
        db.add(
            PlannerCondition(
                study_id=study_id,
                position=position,
                name=planner.name,
                kind=planner.kind,
                runtime_planner=planner.runtime_name,
                checkpoint=planner.checkpoint,
                code=string.ascii_uppercase[position],
            )
        )
    for position, scenario in enumerate(protocol.scenarios):
        db.add(
            Scenario(
                study_id=study_id,
                position=position,
                name=scenario.name,
                persons=scenario.persons,
                approaches=list(scenario.approaches),
                instructions={a: scenario.instruction(a) for a in scenario.approaches},
            )
        )
    join_as_creator(db, study, actor)
    audit.record(db, actor, "study.created", "study", study.id, study_id=study.id, slug=study.slug)
    return study


def get_study(db: Session, study_id: int) -> Study:
    study = db.get(Study, study_id)
    if study is None:
        raise NotFound(f"study {study_id} does not exist")
    return study


def planners_of(db: Session, study_id: int) -> list[PlannerCondition]:
    query = select(PlannerCondition).where(PlannerCondition.study_id == study_id)
    return list(db.exec(query.order_by(col(PlannerCondition.position))))


def scenarios_of(db: Session, study_id: int) -> list[Scenario]:
    query = select(Scenario).where(Scenario.study_id == study_id)
    return list(db.exec(query.order_by(col(Scenario.position))))


def participants_of(db: Session, study_id: int) -> list[Participant]:
    """The study's participants in the order they enrolled."""
    query = select(Participant).where(Participant.study_id == study_id)
    return list(db.exec(query.order_by(col(Participant.enrolment_index))))


def schedule_of(db: Session, participant_id: int) -> list[Trial]:
    """The participant's trials in the order their schedule runs them."""
    query = select(Trial).where(Trial.participant_id == participant_id)
    return list(db.exec(query.order_by(col(Trial.position))))


def _new_code(db: Session, study_id: int) -> str:
    while True:
        code = "P-" + "".join(secrets.choice(CODE_ALPHABET) for _ in range(5))
        if not _code_taken(db, study_id, code):
            return code


def _code_taken(db: Session, study_id: int, code: str) -> bool:
    clash = select(Participant.id).where(Participant.study_id == study_id, Participant.code == code)
    return db.exec(clash).first() is not None


def enrol(
    db: Session,
    study: Study,
    *,
    consent_form_version: str,
    consent_given: bool,
    actor: str,
    code: str | None = None,
    label: str | None = None,
    language: str | None = None,
) -> Participant:
    """Enrol a consenting participant and create their counterbalanced trial schedule.

    ``label`` is what the tablet calls them (their code means nothing to them); the audit trail
    records only that one was given, since a label may be a first name. ``language`` is the one
    of the study's languages their forms are shown in (default: the study's first).

    The next enrolment index is the number enrolled so far, so two enrolments must not count at
    once: :func:`_queue_on_study` first takes the study row's lock, and concurrent enrolments
    into one study queue there, each counting the ones committed before it (distinct indices,
    no unique-index clash)."""
    if not consent_given:
        raise FieldError(["consent_given"], "must be true: no enrolment without consent")
    if language is not None and language not in study.languages:
        raise FieldError(["language"], f"must be one of the study's languages {study.languages}")
    study_id = stored_id(study)
    _queue_on_study(db, study_id)
    if code is not None and _code_taken(db, study_id, code):
        raise FieldError(["code"], f"participant code {code!r} is already used in this study")
    index = db.exec(
        select(func.count()).select_from(Participant).where(Participant.study_id == study_id)
    ).one()
    planners, scenarios = planners_of(db, study_id), scenarios_of(db, study_id)
    assignment, schedule = schedule_for(
        index,
        planners,
        scenarios,
        seed=study.seed,
        scheme=study.counterbalancing,
        repetitions=study.repetitions,
    )
    participant = Participant(
        study_id=study_id,
        code=code or _new_code(db, study_id),
        label=label,
        enrolment_index=index,
        order_row=assignment.order_row,
        planner_order=assignment.planner_order,
        scenario_order=assignment.scenario_order,
        consent_given_at=datetime.now(UTC),
        consent_form_version=consent_form_version,
        language=language or study.languages[0],
    )
    db.add(participant)
    db.flush()
    _add_trials(db, participant, schedule, planners, scenarios)
    _audit_enrolment(db, participant, actor)
    return participant


def _audit_enrolment(db: Session, participant: Participant, actor: str) -> None:
    """The ``participant.enrolled`` event: whether a label was given, never the label."""
    audit.record(
        db,
        actor,
        "participant.enrolled",
        "participant",
        participant.id,
        study_id=participant.study_id,
        code=participant.code,
        labelled=participant.label is not None,
        language=participant.language,
        consent_form_version=participant.consent_form_version,
        order_row=participant.order_row,
        planner_order=participant.planner_order,
        scenario_order=participant.scenario_order,
    )


def _queue_on_study(db: Session, study_id: int) -> None:
    """Take the study row's lock with a no-op update: its row lock on PostgreSQL, the
    database's write lock on SQLite. The update leaves the key alone, so the lock does not hold
    up rows that merely refer to the study."""
    db.execute(update(Study).where(col(Study.id) == study_id).values(seed=Study.seed))


def _add_trials(
    db: Session,
    participant: Participant,
    schedule: list[ScheduledTrial],
    planners: list[PlannerCondition],
    scenarios: list[Scenario],
) -> None:
    """Add the participant's scheduled trials, naming their conditions by row id."""
    planner_ids = {p.name: stored_id(p) for p in planners}
    scenario_ids = {s.name: stored_id(s) for s in scenarios}
    db.add_all(
        Trial(
            study_id=participant.study_id,
            participant_id=stored_id(participant),
            position=item.position,
            scenario_id=scenario_ids[item.scenario],
            approach=item.approach,
            planner_id=planner_ids[item.planner],
            repetition=item.repetition,
        )
        for item in schedule
    )


def get_participant(db: Session, participant_id: int) -> Participant:
    participant = db.get(Participant, participant_id)
    if participant is None:
        raise NotFound(f"participant {participant_id} does not exist")
    return participant


def withdraw(
    db: Session,
    participant: Participant,
    reason: str | None,
    actor: str,
    *,
    delete_data: bool = False,
) -> Participant:
    """Mark a participant withdrawn; their scheduled trials can no longer be armed. With
    ``delete_data`` their answers go as well (:func:`delete_participant_data`), in the same
    transaction."""
    if participant.withdrawn_at is not None:
        raise Conflict(f"participant {participant.code} withdrew already")
    participant.withdrawn_at = datetime.now(UTC)
    participant.withdrawal_reason = reason
    db.add(participant)
    audit.record(
        db,
        actor,
        "participant.withdrawn",
        "participant",
        participant.id,
        study_id=participant.study_id,
        reason=reason,
    )
    if delete_data:
        delete_participant_data(db, participant, actor)
    return participant


def delete_participant_data(db: Session, participant: Participant, actor: str) -> dict[str, int]:
    """Delete a withdrawn participant's questionnaire answers: their responses with every item,
    the raw answers that the ``response.recorded`` audit events hold (those events keep only
    that a response existed and was deleted), and the label they were called by on the tablet.
    A ``participant.data_deleted`` event with the counts records the deletion itself. Runs in
    the caller's transaction: all or nothing.
    """
    if participant.withdrawn_at is None:
        raise Conflict(
            f"participant {participant.code} has not withdrawn: withdraw them (with their "
            "data) rather than deleting the answers of someone still taking part"
        )
    response_ids = list(
        db.exec(
            select(col(QuestionnaireResponse.id)).where(
                QuestionnaireResponse.participant_id == participant.id
            )
        )
    )
    items, answers, audits = _delete_responses(db, response_ids) if response_ids else (0, 0, 0)
    labelled = participant.label is not None
    participant.label = None  # the name they gave for the tablet is their data too
    db.add(participant)
    counts = {
        "responses": len(response_ids),
        "item_responses": items,
        "item_answers": answers,
        "audit_events": audits,
    }
    audit.record(
        db,
        actor,
        "participant.data_deleted",
        "participant",
        participant.id,
        study_id=participant.study_id,
        code=participant.code,
        label_deleted=labelled,
        **counts,
    )
    return counts


def _delete_responses(db: Session, response_ids: list[int | None]) -> tuple[int, int, int]:
    """Delete the responses (per-trial sheets and forms) with their ratings and other answers,
    and strip the raw answers from their ``response.recorded`` events; how many ratings,
    other answers and events."""
    items = rows_changed(
        db, delete(ItemResponse).where(col(ItemResponse.response_id).in_(response_ids))
    )
    answers = rows_changed(
        db, delete(ItemAnswer).where(col(ItemAnswer.response_id).in_(response_ids))
    )
    db.execute(delete(QuestionnaireResponse).where(col(QuestionnaireResponse.id).in_(response_ids)))
    recorded = list(
        db.exec(
            select(AuditEvent).where(
                AuditEvent.action == "response.recorded",
                AuditEvent.entity == "questionnaire_response",
                col(AuditEvent.entity_id).in_(response_ids),
            )
        )
    )
    for event in recorded:
        event.detail = {"trial_id": event.detail.get("trial_id"), "data_deleted": True}
        db.add(event)
    return items, answers, len(recorded)
