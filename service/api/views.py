"""Turning stored rows into API bodies (shared by the routers and the pages)."""

from __future__ import annotations

from fastapi import Query
from sqlmodel import Session

from service.api.schemas import ItemOut, ResponseOut, StudyOut, TrialOut
from service.db.models import Participant, PlannerCondition, Scenario, Study, Trial
from service.responses import StoredResponse
from service.studies import planners_of, scenarios_of

LEFT_OUT_HEADER = "X-Withdrawn-Left-Out"
"""How many withdrawn participants a CSV export or an analysis file left out."""
INCLUDE_WITHDRAWN = Query(
    False, description="also use the answers of participants who withdrew (left out by default)"
)


def study_out(db: Session, study: Study) -> StudyOut:
    return StudyOut(
        **study.model_dump(exclude={"protocol_yaml", "created_by"}),
        planners=[p.model_dump() for p in planners_of(db, study.id)],
        scenarios=[s.model_dump() for s in scenarios_of(db, study.id)],
    )


def trial_out(db: Session, trial: Trial) -> TrialOut:
    scenario = db.get(Scenario, trial.scenario_id)
    planner = db.get(PlannerCondition, trial.planner_id)
    owner = db.get(Participant, trial.participant_id)
    partner = (
        db.get(Participant, trial.partner_participant_id) if trial.partner_participant_id else None
    )
    return TrialOut(
        **trial.model_dump(
            exclude={"participant_id", "partner_participant_id", "scenario_id", "planner_id"}
        ),
        participant=owner.code,
        partner=partner.code if partner else None,
        scenario=scenario.name,
        planner=planner.name,
        planner_code=planner.code,
        instruction=scenario.instructions.get(trial.approach, ""),
    )


def response_out(db: Session, stored: StoredResponse) -> ResponseOut:
    response = stored.response
    respondent = db.get(Participant, response.participant_id)
    return ResponseOut(
        id=response.id,
        trial_id=response.trial_id,
        participant=respondent.code,
        instrument=response.instrument_id,
        instrument_version=response.instrument_version,
        idempotency_key=response.idempotency_key,
        submitted_at=response.submitted_at,
        items=[ItemOut(**item.model_dump()) for item in stored.items],
        created=stored.created,
    )
