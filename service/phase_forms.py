"""Recording a participant's pre- and post-study forms exactly once.

A form is answered once per participant, phase and instrument (the schema's partial unique
index), under the same idempotency rules as a per-trial sheet (:func:`service.responses.
record_once`): a retry returns the stored form, another form under a used key is refused. A
post-study form is refused until the participant has walked their last trial, since it asks
about all of them (a ranking of every condition); a pre-study form is taken whenever it comes,
because a late one is still worth more than none.
"""

from __future__ import annotations

from typing import Any

from sqlmodel import Session, col, select

from service.db.models import Participant, QuestionnaireResponse
from service.db.rows import stored_id
from service.errors import Conflict
from service.phases import FormPhase
from service.responses import (
    SheetKey,
    StoredResponse,
    record_once,
    stored_responses,
    write_response,
)
from service.studies import get_study
from service.study_forms import checked_answers, trials_finished


def record_form(
    db: Session,
    participant: Participant,
    *,
    phase: FormPhase,
    instrument_id: str,
    idempotency_key: str,
    answers: dict[str, Any],
    actor: str,
) -> StoredResponse:
    """Validate, code and store one of the participant's ``phase`` forms; idempotent on
    ``idempotency_key``."""
    sheet = SheetKey.of(
        idempotency_key,
        participant,
        trial_id=None,
        phase=phase,
        instrument_id=instrument_id,
        answers=answers,
        already=f"participant {participant.code} has already answered {instrument_id} ({phase})",
    )
    return record_once(db, sheet, lambda: _store(db, participant, phase, sheet, answers, actor))


def _store(
    db: Session,
    participant: Participant,
    phase: FormPhase,
    sheet: SheetKey,
    answers: dict[str, Any],
    actor: str,
) -> StoredResponse:
    """Check the form is this study's and due, code it, and write and commit it."""
    study = get_study(db, participant.study_id)
    instrument, checked = checked_answers(db, study, phase, sheet.instrument_id, answers)
    if participant.withdrawn_at is not None:
        raise Conflict(f"participant {participant.code} has withdrawn: no more answers")
    if phase == "post_study" and not trials_finished(db, stored_id(participant)):
        raise Conflict(
            f"participant {participant.code} has trials to walk or answer: the post-study "
            "forms come after the last trial"
        )
    stored = write_response(db, sheet, instrument, checked, participant, actor)
    db.commit()
    return stored


def forms_of(db: Session, participant_id: int) -> list[StoredResponse]:
    """The participant's pre- and post-study forms in the order they were stored."""
    query = select(QuestionnaireResponse).where(
        QuestionnaireResponse.participant_id == participant_id,
        col(QuestionnaireResponse.trial_id).is_(None),
    )
    return stored_responses(db, list(db.exec(query.order_by(col(QuestionnaireResponse.id)))))
