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
from sqlmodel import Session, func, select

from questionnaires import load_instrument
from service import audit
from service.access import join_as_creator
from service.db.models import (
    AuditEvent,
    ItemResponse,
    Participant,
    PlannerCondition,
    QuestionnaireResponse,
    Scenario,
    Study,
    Trial,
)
from service.errors import Conflict, FieldError, NotFound
from service.schedule import schedule_for
from service.study_protocol import StudyProtocol

CODE_ALPHABET = "".join(c for c in string.ascii_uppercase + string.digits if c not in "01IO")


def create_study(db: Session, protocol: StudyProtocol, actor: str) -> Study:
    """Store a validated protocol as a study with its conditions and scenarios; its creator
    becomes its first member."""
    if db.exec(select(Study).where(Study.slug == protocol.slug)).first() is not None:
        raise FieldError(["slug"], f"a study named {protocol.slug!r} already exists")
    instrument = load_instrument(protocol.instrument)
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
        protocol_yaml=yaml.safe_dump(protocol.model_dump(mode="json"), sort_keys=False),
        created_by=actor,
    )
    db.add(study)
    db.flush()
    for position, planner in enumerate(protocol.planners):
        db.add(
            PlannerCondition(
                study_id=study.id,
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
                study_id=study.id,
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
    return list(db.exec(query.order_by(PlannerCondition.position)))


def scenarios_of(db: Session, study_id: int) -> list[Scenario]:
    query = select(Scenario).where(Scenario.study_id == study_id)
    return list(db.exec(query.order_by(Scenario.position)))


def _new_code(db: Session, study_id: int) -> str:
    while True:
        code = "P-" + "".join(secrets.choice(CODE_ALPHABET) for _ in range(5))
        clash = select(Participant).where(
            Participant.study_id == study_id, Participant.code == code
        )
        if db.exec(clash).first() is None:
            return code


def enrol(
    db: Session,
    study: Study,
    *,
    consent_form_version: str,
    consent_given: bool,
    actor: str,
    code: str | None = None,
    label: str | None = None,
) -> Participant:
    """Enrol a consenting participant and create their counterbalanced trial schedule.

    ``label`` is what the tablet calls them (their code means nothing to them); the audit trail
    records only that one was given, since a label may be a first name.

    The next enrolment index is the number enrolled so far, so two enrolments must not count at
    once: a no-op update of the study row first takes its row lock on PostgreSQL and the
    database's write lock on SQLite, and concurrent enrolments into one study queue there, each
    counting the ones committed before it (distinct indices, no unique-index clash). The update
    leaves the key alone, so the lock does not hold up rows that merely refer to the study."""
    if not consent_given:
        raise FieldError(["consent_given"], "must be true: no enrolment without consent")
    db.execute(update(Study).where(Study.id == study.id).values(seed=Study.seed))
    if code is not None:
        clash = select(Participant).where(
            Participant.study_id == study.id, Participant.code == code
        )
        if db.exec(clash).first() is not None:
            raise FieldError(["code"], f"participant code {code!r} is already used in this study")
    count_query = select(func.count()).select_from(Participant)
    index = db.exec(count_query.where(Participant.study_id == study.id)).one()
    planners = planners_of(db, study.id)
    scenarios = scenarios_of(db, study.id)
    assignment, trials = schedule_for(
        index,
        planners,
        scenarios,
        seed=study.seed,
        scheme=study.counterbalancing,
        repetitions=study.repetitions,
    )
    participant = Participant(
        study_id=study.id,
        code=code or _new_code(db, study.id),
        label=label,
        enrolment_index=index,
        order_row=assignment.order_row,
        planner_order=assignment.planner_order,
        scenario_order=assignment.scenario_order,
        consent_given_at=datetime.now(UTC),
        consent_form_version=consent_form_version,
    )
    db.add(participant)
    db.flush()
    planner_ids = {p.name: p.id for p in planners}
    scenario_ids = {s.name: s.id for s in scenarios}
    for item in trials:
        db.add(
            Trial(
                study_id=study.id,
                participant_id=participant.id,
                position=item.position,
                scenario_id=scenario_ids[item.scenario],
                approach=item.approach,
                planner_id=planner_ids[item.planner],
                repetition=item.repetition,
            )
        )
    audit.record(
        db,
        actor,
        "participant.enrolled",
        "participant",
        participant.id,
        study_id=study.id,
        code=participant.code,
        labelled=label is not None,
        consent_form_version=consent_form_version,
        order_row=assignment.order_row,
        planner_order=assignment.planner_order,
        scenario_order=assignment.scenario_order,
    )
    return participant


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
            select(QuestionnaireResponse.id).where(
                QuestionnaireResponse.participant_id == participant.id
            )
        )
    )
    items = 0
    audits = 0
    if response_ids:
        items = db.execute(
            delete(ItemResponse).where(ItemResponse.response_id.in_(response_ids))
        ).rowcount
        db.execute(delete(QuestionnaireResponse).where(QuestionnaireResponse.id.in_(response_ids)))
        recorded = db.exec(
            select(AuditEvent).where(
                AuditEvent.action == "response.recorded",
                AuditEvent.entity == "questionnaire_response",
                AuditEvent.entity_id.in_(response_ids),
            )
        )
        for event in recorded:
            event.detail = {"trial_id": event.detail.get("trial_id"), "data_deleted": True}
            db.add(event)
            audits += 1
    labelled = participant.label is not None
    participant.label = None  # the name they gave for the tablet is their data too
    db.add(participant)
    counts = {"responses": len(response_ids), "item_responses": items, "audit_events": audits}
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
