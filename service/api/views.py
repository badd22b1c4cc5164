"""Turning stored rows into API bodies (shared by the routers and the pages).

A list is shaped with the rows it refers to loaded together (one ``IN`` query per kind of row),
never with a query per row.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any, TypeVar

from fastapi import Query
from sqlmodel import Session, col, select

from questionnaires import Instrument
from service.api.schemas import (
    AnswerOut,
    ItemOut,
    PairingOut,
    PlannerOut,
    ResponseOut,
    ScenarioOut,
    StudyOut,
    TabletFormOut,
    TrialOut,
)
from service.db.models import Participant, PlannerCondition, Scenario, Study, StudySession, Trial
from service.responses import StoredResponse
from service.studies import get_participant
from service.tablet_forms import NextForm

LEFT_OUT_HEADER = "X-Withdrawn-Left-Out"
"""How many withdrawn participants a CSV export or an analysis file left out."""
INCLUDE_WITHDRAWN = Query(
    False, description="also use the answers of participants who withdrew (left out by default)"
)


def study_outs(db: Session, studies: Sequence[Study]) -> list[StudyOut]:
    """The studies with their planner conditions and scenarios (two queries in all)."""
    ids = [s.id for s in studies]
    planners = db.exec(
        select(PlannerCondition)
        .where(col(PlannerCondition.study_id).in_(ids))
        .order_by(col(PlannerCondition.position))
    ).all()
    scenarios = db.exec(
        select(Scenario).where(col(Scenario.study_id).in_(ids)).order_by(col(Scenario.position))
    ).all()
    return [
        StudyOut(
            **study.model_dump(exclude={"protocol_yaml", "created_by"}),
            planners=[PlannerOut(**p.model_dump()) for p in planners if p.study_id == study.id],
            scenarios=[ScenarioOut(**s.model_dump()) for s in scenarios if s.study_id == study.id],
        )
        for study in studies
    ]


def study_out(db: Session, study: Study) -> StudyOut:
    (out,) = study_outs(db, [study])
    return out


Row = TypeVar("Row", Participant, PlannerCondition, Scenario)


def _by_id(db: Session, model: type[Row], ids: Iterable[int | None]) -> dict[int | None, Row]:
    """The rows of ``model`` with these ids, in one query."""
    wanted = {i for i in ids if i is not None}
    rows = db.exec(select(model).where(col(model.id).in_(wanted))).all() if wanted else []
    return {row.id: row for row in rows}


def trial_outs(db: Session, trials: Sequence[Trial]) -> list[TrialOut]:
    """The trials with their scenario, planner and participants' codes (three queries in all)."""
    scenarios = _by_id(db, Scenario, (t.scenario_id for t in trials))
    planners = _by_id(db, PlannerCondition, (t.planner_id for t in trials))
    people = _by_id(
        db, Participant, [i for t in trials for i in (t.participant_id, t.partner_participant_id)]
    )
    outs = []
    for trial in trials:
        scenario, planner = scenarios[trial.scenario_id], planners[trial.planner_id]
        partner = people.get(trial.partner_participant_id)
        outs.append(
            TrialOut(
                **trial.model_dump(
                    exclude={
                        "participant_id",
                        "partner_participant_id",
                        "scenario_id",
                        "planner_id",
                    }
                ),
                participant=people[trial.participant_id].code,
                partner=partner.code if partner else None,
                scenario=scenario.name,
                planner=planner.name,
                planner_code=planner.code,
                instruction=scenario.instructions.get(trial.approach, ""),
            )
        )
    return outs


def trial_out(db: Session, trial: Trial) -> TrialOut:
    (out,) = trial_outs(db, [trial])
    return out


def response_outs(db: Session, responses: Sequence[StoredResponse]) -> list[ResponseOut]:
    """The responses with their respondents' codes (one query for all the codes)."""
    people = _by_id(db, Participant, (stored.response.participant_id for stored in responses))
    return [
        ResponseOut(
            id=stored.response.id,
            trial_id=stored.response.trial_id,
            phase=stored.response.phase,
            participant=people[stored.response.participant_id].code,
            instrument=stored.response.instrument_id,
            instrument_version=stored.response.instrument_version,
            language=stored.response.language,
            idempotency_key=stored.response.idempotency_key,
            submitted_at=stored.response.submitted_at,
            items=[ItemOut(**item.model_dump()) for item in stored.items],
            other_answers=[AnswerOut(**answer.model_dump()) for answer in stored.answers],
            created=stored.created,
        )
        for stored in responses
    ]


def response_out(db: Session, stored: StoredResponse) -> ResponseOut:
    (out,) = response_outs(db, [stored])
    return out


def pairing_out(db: Session, session: StudySession) -> PairingOut:
    """Whether a tablet is paired with ``session``, and its outstanding code if any."""
    return PairingOut(
        session_id=session.id,
        participant=get_participant(db, session.participant_id).code,
        paired=session.tablet_token_hash is not None,
        code=session.pairing_code,
        code_expires_at=session.pairing_expires_at if session.pairing_code else None,
        ended=session.ended_at is not None,
    )


SCORING = ("reversed",)
"""What an item of a form carries for its scoring only: the tablet shows texts, not codes."""


def _as_shown(instrument: Instrument, language: str) -> dict[str, Any]:
    """The instrument in ``language`` without its scoring (the subscales, which items are
    reversed): a participant's page has no use for it, and a participant who read it could
    answer to the score rather than to the question."""
    shown = instrument.to_dict(language)
    shown.pop("subscales", None)
    shown["items"] = [
        {key: value for key, value in item.items() if key not in SCORING} for item in shown["items"]
    ]
    return shown


def form_out(session_id: int, form: NextForm) -> TabletFormOut:
    """The next form as the tablet shows it: every text in the respondent's language, and
    where its answers go (a per-trial sheet to its trial, a pre/post form to the session)."""
    language = form.respondent.language
    trial = form.trial
    return TabletFormOut(
        state="form",
        session_id=session_id,
        phase=form.phase,
        respondent=form.respondent.code,
        respondent_label=form.respondent_label,
        language=language,
        trial_id=trial.id if trial else None,
        two_person=trial is not None and trial.partner_participant_id is not None,
        prompt=form.prompt,
        conditions=list(form.conditions),
        submit_path=f"/api/trials/{trial.id}/responses" if trial else "/api/tablet/forms",
        one_item_at_a_time=form.one_item_at_a_time,
        instrument=_as_shown(form.instrument, language),
    )
