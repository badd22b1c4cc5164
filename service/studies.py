"""Creating studies from protocols, enrolling and withdrawing participants.

Each operation runs in the caller's transaction and writes its audit events there, so that a
failure leaves neither a half-created study nor an unaudited change.
"""

from __future__ import annotations

import secrets
import string
from datetime import UTC, datetime

import yaml
from sqlmodel import Session, func, select

from questionnaires import load_instrument
from service import audit
from service.db.models import Participant, PlannerCondition, Scenario, Study, Trial
from service.errors import Conflict, FieldError, NotFound
from service.schedule import schedule_for
from service.study_protocol import StudyProtocol

CODE_ALPHABET = "".join(c for c in string.ascii_uppercase + string.digits if c not in "01IO")


def create_study(db: Session, protocol: StudyProtocol, actor: str) -> Study:
    """Store a validated protocol as a study with its conditions and scenarios."""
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
) -> Participant:
    """Enrol a consenting participant and create their counterbalanced trial schedule."""
    if not consent_given:
        raise FieldError(["consent_given"], "must be true: no enrolment without consent")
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


def withdraw(db: Session, participant: Participant, reason: str | None, actor: str) -> Participant:
    """Mark a participant withdrawn; their scheduled trials can no longer be armed."""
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
    return participant
