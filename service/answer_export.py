"""The exports of what the tidy export (:mod:`service.export`) does not hold, each tidy.

``export.csv`` holds the per-trial ratings, the contract ``analysis`` reads. The other answers
go to files of their own, one row per answer, so that no numeric column ever holds a text:

- ``forms.csv``: the ratings of the pre- and post-study forms, and every choice (an option's
  code; one row per chosen option of a multiple choice), whatever the phase;
- ``free_text.csv``: every free-text answer, as written;
- ``rankings.csv``: every ranking, one row per rank, with the blinded label ranked and the
  planner behind it (an analyst's file: the participant saw only the label).

Each row names study, participant (code), phase, trial (blank for a pre/post form),
instrument, the language the form was shown in, item and submission time, so the files join
with each other, with ``export.csv`` and with ``trials.csv``. A withdrawn participant's rows
are left out unless a caller asks for them, and every download is audited, as ``export.csv``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import sqlalchemy as sa
from sqlmodel import Session, col

from service.db.models import (
    ItemAnswer,
    ItemResponse,
    Participant,
    QuestionnaireResponse,
    Study,
)
from service.db.rows import stored_id
from service.export import AuditedExport, record_export, withdrawn_left_out
from service.studies import planners_of
from service.timestamps import utc_iso

KEY_COLUMNS = ("study", "participant", "phase", "trial", "instrument", "language", "item")
FORM_COLUMNS = (*KEY_COLUMNS, "kind", "raw", "reversed", "coded", "choice", "submitted_at")
FREE_TEXT_COLUMNS = (*KEY_COLUMNS, "text", "submitted_at")
RANKING_COLUMNS = (*KEY_COLUMNS, "rank", "label", "planner", "submitted_at")
CHOICE_KINDS = ("single_choice", "multiple_choice")

Row = dict[str, Any]
Order = tuple[int, int, int]
"""Where a row goes: the participant's enrolment, the response's id, the item's position."""


def _stored(
    db: Session, study_id: int, answer: type[ItemAnswer] | type[ItemResponse], include: bool
) -> Iterable[tuple[Any, QuestionnaireResponse, str, str, int]]:
    """Each stored answer of ``answer``'s table with its response, the study's slug, the
    respondent's code and enrolment index; a withdrawn respondent's only with ``include``."""
    query = (
        sa.select(
            answer,
            QuestionnaireResponse,
            col(Study.slug),
            col(Participant.code),
            col(Participant.enrolment_index),
        )
        .join(QuestionnaireResponse, col(QuestionnaireResponse.id) == answer.response_id)
        .join(Participant, col(Participant.id) == QuestionnaireResponse.participant_id)
        .join(Study, col(Study.id) == Participant.study_id)
        .where(col(Participant.study_id) == study_id)
    )
    if not include:
        query = query.where(col(Participant.withdrawn_at).is_(None))
    return db.execute(query).all()


def _keys(
    response: QuestionnaireResponse, study: str, participant: str, item: str
) -> dict[str, Any]:
    return {
        "study": study,
        "participant": participant,
        "phase": response.phase,
        "trial": "" if response.trial_id is None else response.trial_id,
        "instrument": response.instrument_id,
        "language": response.language,
        "item": item,
        "submitted_at": utc_iso(response.submitted_at),
    }


def _sorted(rows: list[tuple[Order, Row]]) -> list[Row]:
    return [row for _, row in sorted(rows, key=lambda pair: pair[0])]


def form_rows(db: Session, study_id: int, include_withdrawn: bool) -> list[Row]:
    """``forms.csv``: the pre/post ratings and every choice, one row per answer or option."""
    rows: list[tuple[Order, Row]] = []
    for item, response, study, code, index in _stored(
        db, study_id, ItemResponse, include_withdrawn
    ):
        if response.trial_id is not None:
            continue  # a per-trial rating: export.csv holds it
        row = {
            **_keys(response, study, code, item.item),
            "kind": "rating",
            "raw": item.raw,
            "reversed": "true" if item.reversed else "false",
            "coded": item.coded,
            "choice": "",
        }
        rows.append(((index, stored_id(response), item.position), row))
    for answer, response, study, code, index in _stored(
        db, study_id, ItemAnswer, include_withdrawn
    ):
        if answer.kind not in CHOICE_KINDS:
            continue
        codes = [answer.value] if isinstance(answer.value, str) else answer.value
        for choice in codes:
            row = {
                **_keys(response, study, code, answer.item),
                "kind": answer.kind,
                "raw": "",
                "reversed": "",
                "coded": "",
                "choice": choice,
            }
            rows.append(((index, stored_id(response), answer.position), row))
    return _sorted(rows)


def free_text_rows(db: Session, study_id: int, include_withdrawn: bool) -> list[Row]:
    """``free_text.csv``: every free-text answer as written."""
    rows: list[tuple[Order, Row]] = []
    for answer, response, study, code, index in _stored(
        db, study_id, ItemAnswer, include_withdrawn
    ):
        if answer.kind == "free_text":
            row = {**_keys(response, study, code, answer.item), "text": answer.value}
            rows.append(((index, stored_id(response), answer.position), row))
    return _sorted(rows)


def ranking_rows(db: Session, study_id: int, include_withdrawn: bool) -> list[Row]:
    """``rankings.csv``: every ranking, one row per rank (1: the most preferred)."""
    planners = {p.code: p.name for p in planners_of(db, study_id)}
    rows: list[tuple[Order, Row]] = []
    for answer, response, study, code, index in _stored(
        db, study_id, ItemAnswer, include_withdrawn
    ):
        if answer.kind != "ranking":
            continue
        for rank, label in enumerate(answer.value, start=1):
            row = {
                **_keys(response, study, code, answer.item),
                "rank": rank,
                "label": label,
                "planner": planners.get(label, ""),
            }
            rows.append(((index, stored_id(response), answer.position), row))
    return _sorted(rows)


@dataclass(frozen=True)
class AnswerFile:
    """One of the downloads: its rows, its columns and what it holds (its API description)."""

    rows: Callable[[Session, int, bool], list[Row]]
    columns: tuple[str, ...]
    description: str


ANSWER_FILES: dict[str, AnswerFile] = {
    "forms.csv": AnswerFile(
        form_rows,
        FORM_COLUMNS,
        "The pre- and post-study ratings and every choice, one row per answer (per chosen option)",
    ),
    "free_text.csv": AnswerFile(
        free_text_rows, FREE_TEXT_COLUMNS, "Every free-text answer as written, one row each"
    ),
    "rankings.csv": AnswerFile(
        ranking_rows,
        RANKING_COLUMNS,
        "Every ranking, one row per rank (1: most preferred), with the blinded label and the "
        "planner behind it",
    ),
}
"""Each download by its name, which is also the action of its audit event."""


def audited_answer_export(
    db: Session, study: Study, name: str, actor: str, *, include_withdrawn: bool
) -> AuditedExport:
    """The rows of the download ``name``, with the audit event that records who took them,
    committed together (as the tidy export's download is audited)."""
    study_id = stored_id(study)
    rows = ANSWER_FILES[name].rows(db, study_id, include_withdrawn)
    left_out = withdrawn_left_out(db, study_id, include_withdrawn)
    return record_export(db, study_id, actor, name, rows, include_withdrawn, left_out)
