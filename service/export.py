"""The tidy export: one row per item response, the one format ``analysis`` reads.

The column names are a contract that ``analysis`` defines (``analysis.tidy.COLUMNS``) and
analysts' own scripts depend on; the export writes exactly those, in that order.

Participants who withdrew are left out unless a caller asks for them (``include_withdrawn``):
withdrawal means their answers no longer go into the study's results. Every reader of the
export (the CSV, the analysis, its files and page) says how many it left out
(:func:`withdrawn_left_out`).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Iterator
from typing import Any

from sqlalchemy.orm import aliased
from sqlmodel import Session, func, select

from analysis.tidy import COLUMNS
from service.db.models import (
    ItemResponse,
    Participant,
    PlannerCondition,
    QuestionnaireResponse,
    Scenario,
    Study,
    Trial,
)
from service.timestamps import utc_iso

TIDY_COLUMNS = COLUMNS  # re-exported for the service's own modules


def tidy_rows(
    db: Session, study_id: int, *, include_withdrawn: bool = False
) -> Iterator[dict[str, Any]]:
    """Rows of the study's export in trial order, then respondent, then item order; a withdrawn
    respondent's rows only with ``include_withdrawn``."""
    respondent = aliased(Participant)
    query = (
        select(
            Study.slug,
            respondent.code,
            Trial.session_id,
            Trial.id,
            Scenario.name,
            Trial.approach,
            PlannerCondition.name,
            Trial.repetition,
            QuestionnaireResponse.instrument_id,
            ItemResponse.item,
            ItemResponse.raw,
            ItemResponse.reversed,
            ItemResponse.coded,
            QuestionnaireResponse.submitted_at,
        )
        .join(QuestionnaireResponse, QuestionnaireResponse.id == ItemResponse.response_id)
        .join(Trial, Trial.id == QuestionnaireResponse.trial_id)
        .join(Study, Study.id == Trial.study_id)
        .join(respondent, respondent.id == QuestionnaireResponse.participant_id)
        .join(Scenario, Scenario.id == Trial.scenario_id)
        .join(PlannerCondition, PlannerCondition.id == Trial.planner_id)
        .where(Trial.study_id == study_id)
        .order_by(Trial.participant_id, Trial.position, respondent.code, ItemResponse.position)
    )
    if not include_withdrawn:
        query = query.where(respondent.withdrawn_at.is_(None))
    for row in db.exec(query):
        values = dict(zip(TIDY_COLUMNS, row, strict=True))
        values["reversed"] = "true" if values["reversed"] else "false"
        values["submitted_at"] = utc_iso(values["submitted_at"])
        yield values


def withdrawn_left_out(db: Session, study_id: int, include_withdrawn: bool) -> int:
    """How many withdrawn participants with stored answers an export leaves out."""
    if include_withdrawn:
        return 0
    query = (
        select(func.count(func.distinct(Participant.id)))
        .join(QuestionnaireResponse, QuestionnaireResponse.participant_id == Participant.id)
        .where(Participant.study_id == study_id, Participant.withdrawn_at.is_not(None))
    )
    return db.exec(query).one()


def tidy_csv(rows: Iterable[dict[str, Any]]) -> str:
    """Export rows (from :func:`tidy_rows`) as CSV text, header first."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=TIDY_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()
