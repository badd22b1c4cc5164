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
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import aliased
from sqlmodel import Session, col, func, select

from analysis.tidy import COLUMNS
from service import audit
from service.db.models import (
    ItemResponse,
    Participant,
    PlannerCondition,
    QuestionnaireResponse,
    Scenario,
    Study,
    Trial,
)
from service.db.rows import stored_id
from service.timestamps import utc_iso

TIDY_COLUMNS = COLUMNS  # re-exported for the service's own modules


def tidy_rows(
    db: Session, study_id: int, *, include_withdrawn: bool = False, instrument: str | None = None
) -> Iterator[dict[str, Any]]:
    """Rows of the study's export in trial order, then respondent, then item order; a withdrawn
    respondent's rows only with ``include_withdrawn``; only ``instrument``'s where one is named
    (the analysis reads one instrument, a study may rate several after each trial). The
    per-trial ratings only: a pre- or post-study form has no trial, and its ratings are in
    ``forms.csv`` (:mod:`service.answer_export`)."""
    respondent = aliased(Participant)
    query = (
        sa.select(  # sqlmodel's select types at most four columns: an export row has fourteen
            col(Study.slug),
            col(respondent.code),
            col(Trial.session_id),
            col(Trial.id),
            col(Scenario.name),
            col(Trial.approach),
            col(PlannerCondition.name),
            col(Trial.repetition),
            col(QuestionnaireResponse.instrument_id),
            col(ItemResponse.item),
            col(ItemResponse.raw),
            col(ItemResponse.reversed),
            col(ItemResponse.coded),
            col(QuestionnaireResponse.submitted_at),
        )
        .join(QuestionnaireResponse, col(QuestionnaireResponse.id) == ItemResponse.response_id)
        .join(Trial, col(Trial.id) == QuestionnaireResponse.trial_id)
        .join(Study, col(Study.id) == Trial.study_id)
        .join(respondent, col(respondent.id) == QuestionnaireResponse.participant_id)
        .join(Scenario, col(Scenario.id) == Trial.scenario_id)
        .join(PlannerCondition, col(PlannerCondition.id) == Trial.planner_id)
        .where(col(Trial.study_id) == study_id)
        .order_by(
            col(Trial.participant_id),
            col(Trial.position),
            col(respondent.code),
            col(ItemResponse.position),
        )
    )
    if not include_withdrawn:
        query = query.where(col(respondent.withdrawn_at).is_(None))
    if instrument is not None:
        query = query.where(col(QuestionnaireResponse.instrument_id) == instrument)
    for row in db.execute(query):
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
        .join(QuestionnaireResponse, col(QuestionnaireResponse.participant_id) == Participant.id)
        .where(Participant.study_id == study_id, col(Participant.withdrawn_at).is_not(None))
    )
    return db.exec(query).one()


def tidy_csv(rows: Iterable[dict[str, Any]]) -> str:
    """Export rows (from :func:`tidy_rows`) as CSV text, header first."""
    return csv_text(rows, TIDY_COLUMNS)


def csv_text(rows: Iterable[dict[str, Any]], columns: Sequence[str]) -> str:
    """Rows as CSV text with a header of ``columns``: every export download's format."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


@dataclass(frozen=True)
class AuditedExport:
    """The rows an export handed out, and how many withdrawn participants it left out."""

    rows: list[dict[str, Any]]
    withdrawn_left_out: int


def audited_export(
    db: Session,
    study: Study,
    actor: str,
    action: str,
    *,
    include_withdrawn: bool,
    progress: Callable[[Iterator[dict[str, Any]]], Iterable[dict[str, Any]]] = iter,
) -> AuditedExport:
    """A study's export rows, with the audit event ``action`` that records who took them,
    committed together: the API's download and the CLI's file are audited the same way.
    ``progress`` wraps the rows as they are read (the CLI's progress bar)."""
    study_id = stored_id(study)
    rows = list(progress(tidy_rows(db, study_id, include_withdrawn=include_withdrawn)))
    left_out = withdrawn_left_out(db, study_id, include_withdrawn)
    return record_export(db, study_id, actor, action, rows, include_withdrawn, left_out)


def record_export(
    db: Session,
    study_id: int,
    actor: str,
    action: str,
    rows: list[dict[str, Any]],
    include_withdrawn: bool,
    left_out: int,
) -> AuditedExport:
    """Audit an export's hand-out (who, which file, how many rows, who was left out) and commit,
    so that no download of a study's data goes unrecorded."""
    audit.record(
        db,
        actor,
        action,
        "study",
        study_id,
        study_id=study_id,
        rows=len(rows),
        include_withdrawn=include_withdrawn,
        withdrawn_left_out=left_out,
    )
    db.commit()
    return AuditedExport(rows, left_out)
