"""Recording questionnaire responses exactly once.

A tablet on a flaky network retries; a participant double-taps. The client picks an idempotency
key per answer sheet, and the key is unique in the database: a retry with the same key, for the
same trial and respondent with the same answers, returns the stored response; a different sheet
for the same trial and respondent is refused, and the response with all its items is written in
one transaction, so a response is never half-stored.

A refusal (409) names the stored response only when it is this respondent's answer to this trial
(the tablet takes that as "already stored"); a key that another trial's or another respondent's
sheet holds is refused naming the rule alone, because its response, trial and participant belong
to a session that the caller may have nothing to do with.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlmodel import Session, select

from questionnaires import InstrumentError, load_instrument
from service import audit
from service.db.models import (
    ItemResponse,
    Participant,
    QuestionnaireResponse,
    Study,
    Trial,
)
from service.db.models import TrialState as S
from service.errors import Conflict, FieldError
from service.trials import get_trial, mark_responded


@dataclass(frozen=True)
class StoredResponse:
    response: QuestionnaireResponse
    items: list[ItemResponse]
    created: bool


def payload_digest(participant: str, instrument: str, answers: dict[str, Any]) -> str:
    body = json.dumps({"p": participant, "i": instrument, "a": answers}, sort_keys=True)
    return hashlib.sha256(body.encode()).hexdigest()


def items_of(db: Session, response_id: int) -> list[ItemResponse]:
    query = select(ItemResponse).where(ItemResponse.response_id == response_id)
    return list(db.exec(query.order_by(ItemResponse.position)))


def _replay(
    db: Session, key: str, trial_id: int, respondent_id: int, digest: str
) -> StoredResponse | None:
    """The stored response a retry with ``key`` repeats, None when the key is new, or 409."""
    stored = db.exec(
        select(QuestionnaireResponse).where(QuestionnaireResponse.idempotency_key == key)
    ).first()
    if stored is None:
        return None
    if stored.trial_id != trial_id or stored.participant_id != respondent_id:
        raise Conflict(
            "idempotency_key is already used by another answer sheet: a key names one sheet, "
            "so a new sheet needs a new key"
        )
    if stored.payload_sha256 != digest:
        raise Conflict(
            "idempotency_key was already used for a different response of this respondent to "
            "this trial: a retry must repeat the stored answers",
            response_id=stored.id,
        )
    return StoredResponse(stored, items_of(db, stored.id), created=False)


def expected_respondents(trial: Trial) -> set[int]:
    return {pid for pid in (trial.participant_id, trial.partner_participant_id) if pid}


def record_response(
    db: Session,
    trial_id: int,
    *,
    idempotency_key: str,
    participant_code: str | None,
    instrument_id: str,
    answers: dict[str, Any],
    actor: str,
) -> StoredResponse:
    """Validate, score and store one answer sheet; idempotent on ``idempotency_key``."""
    trial = get_trial(db, trial_id)
    study = db.get(Study, trial.study_id)
    respondent = _respondent(db, trial, participant_code)
    respondent_id, respondent_code = respondent.id, respondent.code  # as read, past a rollback
    digest = payload_digest(respondent_code, instrument_id, answers)
    replay = _replay(db, idempotency_key, trial_id, respondent_id, digest)
    if replay is not None:
        return replay
    if trial.state != S.awaiting_response:
        # A twin of this request (same key) may have committed since the replay check above.
        replay = _replay(db, idempotency_key, trial_id, respondent_id, digest)
        if replay is not None:
            return replay
        raise Conflict(
            f"trial {trial.id} is {trial.state}, not awaiting a response",
            state=trial.state,
            trial_id=trial.id,
        )
    if instrument_id != study.instrument_id:
        raise FieldError(["instrument"], f"must be this study's instrument {study.instrument_id!r}")
    instrument = load_instrument(study.instrument_id)
    try:
        scored = instrument.score(answers)
    except InstrumentError as exc:
        raise FieldError(["answers", exc.field], exc.rule) from exc
    already = db.exec(
        select(QuestionnaireResponse).where(
            QuestionnaireResponse.trial_id == trial.id,
            QuestionnaireResponse.participant_id == respondent_id,
        )
    ).first()
    if already is not None:
        replay = _replay(db, idempotency_key, trial_id, respondent_id, digest)
        if replay is not None:
            return replay
        raise Conflict(
            f"participant {respondent_code} has already answered trial {trial.id}",
            response_id=already.id,
        )
    response = QuestionnaireResponse(
        trial_id=trial.id,
        participant_id=respondent_id,
        instrument_id=instrument.id,
        instrument_version=instrument.version,
        idempotency_key=idempotency_key,
        payload_sha256=digest,
        submitted_by=actor,
    )
    try:
        db.add(response)
        db.flush()
        items = [
            ItemResponse(
                response_id=response.id,
                position=position,
                item=item.item,
                raw=item.raw,
                reversed=item.reversed,
                coded=item.coded,
            )
            for position, item in enumerate(scored)
        ]
        db.add_all(items)
        audit.record(
            db,
            actor,
            "response.recorded",
            "questionnaire_response",
            response.id,
            study_id=trial.study_id,
            trial_id=trial.id,
            participant=respondent_code,
            raw={i.item: i.raw for i in scored},
        )
        answered = set(
            db.exec(
                select(QuestionnaireResponse.participant_id).where(
                    QuestionnaireResponse.trial_id == trial.id
                )
            )
        )
        if expected_respondents(trial) <= answered:
            locked = get_trial(db, trial.id, lock=True)
            mark_responded(db, locked, actor)
        db.commit()
    except IntegrityError:
        # A concurrent request with the same key (or for the same respondent) won the race.
        db.rollback()
        replay = _replay(db, idempotency_key, trial_id, respondent_id, digest)
        if replay is not None:
            return replay
        raise Conflict(
            f"participant {respondent_code} has already answered trial {trial_id}"
        ) from None
    return StoredResponse(response, items, created=True)


def _respondent(db: Session, trial: Trial, code: str | None) -> Participant:
    if code is None:
        return db.get(Participant, trial.participant_id)
    for pid in expected_respondents(trial):
        candidate = db.get(Participant, pid)
        if candidate.code == code:
            return candidate
    raise FieldError(["participant"], f"{code!r} did not take part in trial {trial.id}")
