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
from sqlmodel import Session, col, select

from questionnaires import Instrument, InstrumentError, ScoredItem, load_instrument
from service import audit
from service.db.models import ItemResponse, Participant, QuestionnaireResponse, Study, Trial
from service.db.models import TrialState as S
from service.db.rows import stored_id
from service.errors import Conflict, FieldError
from service.trials import get_trial, mark_responded


@dataclass(frozen=True)
class StoredResponse:
    response: QuestionnaireResponse
    items: list[ItemResponse]
    created: bool


@dataclass(frozen=True)
class _Sheet:
    """Who submitted which answer sheet under which key: plain values, valid past a rollback."""

    key: str
    trial_id: int
    respondent_id: int
    respondent_code: str
    digest: str


def payload_digest(participant: str, instrument: str, answers: dict[str, Any]) -> str:
    body = json.dumps({"p": participant, "i": instrument, "a": answers}, sort_keys=True)
    return hashlib.sha256(body.encode()).hexdigest()


def items_of(db: Session, response_id: int) -> list[ItemResponse]:
    query = select(ItemResponse).where(ItemResponse.response_id == response_id)
    return list(db.exec(query.order_by(col(ItemResponse.position))))


def responses_to(db: Session, trial_id: int) -> list[StoredResponse]:
    """The trial's responses in the order they were stored, each with its items in their
    order: two queries, however many responses."""
    query = select(QuestionnaireResponse).where(QuestionnaireResponse.trial_id == trial_id)
    responses = list(db.exec(query.order_by(col(QuestionnaireResponse.id))))
    ids = [r.id for r in responses]
    query_items = select(ItemResponse).where(col(ItemResponse.response_id).in_(ids))
    items: dict[int | None, list[ItemResponse]] = {}
    for item in db.exec(
        query_items.order_by(col(ItemResponse.response_id), col(ItemResponse.position))
    ):
        items.setdefault(item.response_id, []).append(item)
    return [StoredResponse(r, items.get(r.id, []), created=False) for r in responses]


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
    """Validate, score and store one answer sheet; idempotent on ``idempotency_key``.

    A sheet stored under its key is answered again (a replay); otherwise it is stored. A refusal
    on the way (the trial no longer awaits a response, the respondent has answered it, the
    database's unique key) may come from a twin of this request, with the same key, that
    committed in between: :func:`_replay_or_refuse` checks for that once, whichever it was."""
    trial = get_trial(db, trial_id)
    respondent = _respondent(db, trial, participant_code)
    sheet = _Sheet(
        key=idempotency_key,
        trial_id=trial_id,
        respondent_id=stored_id(respondent),
        respondent_code=respondent.code,
        digest=payload_digest(respondent.code, instrument_id, answers),
    )
    replay = _replay(db, sheet)
    if replay is not None:
        return replay
    try:
        return _store(db, trial, sheet, instrument_id, answers, actor)
    except (Conflict, IntegrityError) as refusal:
        return _replay_or_refuse(db, sheet, refusal)


def _replay(db: Session, sheet: _Sheet) -> StoredResponse | None:
    """The stored response a retry of ``sheet`` repeats, None when its key is new, or 409."""
    stored = db.exec(
        select(QuestionnaireResponse).where(QuestionnaireResponse.idempotency_key == sheet.key)
    ).first()
    if stored is None:
        return None
    if stored.trial_id != sheet.trial_id or stored.participant_id != sheet.respondent_id:
        raise Conflict(
            "idempotency_key is already used by another answer sheet: a key names one sheet, "
            "so a new sheet needs a new key"
        )
    if stored.payload_sha256 != sheet.digest:
        raise Conflict(
            "idempotency_key was already used for a different response of this respondent to "
            "this trial: a retry must repeat the stored answers",
            response_id=stored.id,
        )
    return StoredResponse(stored, items_of(db, stored_id(stored)), created=False)


def _replay_or_refuse(
    db: Session, sheet: _Sheet, refusal: Conflict | IntegrityError
) -> StoredResponse:
    """The stored response if a twin of this request (same key) won the race, else the
    refusal; a unique-key clash becomes "already answered"."""
    db.rollback()
    replay = _replay(db, sheet)
    if replay is not None:
        return replay
    if isinstance(refusal, IntegrityError):
        raise Conflict(
            f"participant {sheet.respondent_code} has already answered trial {sheet.trial_id}"
        ) from None
    raise refusal


def _store(
    db: Session,
    trial: Trial,
    sheet: _Sheet,
    instrument_id: str,
    answers: dict[str, Any],
    actor: str,
) -> StoredResponse:
    """Check that the trial awaits this respondent's sheet, score it, and write the response,
    its items and its audit event; the trial is responded once every respondent answered."""
    if trial.state != S.awaiting_response:
        raise Conflict(
            f"trial {trial.id} is {trial.state}, not awaiting a response",
            state=trial.state,
            trial_id=trial.id,
        )
    instrument, scored = _scored(db, trial, instrument_id, answers)
    _refuse_a_second_sheet(db, sheet)
    response = QuestionnaireResponse(
        trial_id=sheet.trial_id,
        participant_id=sheet.respondent_id,
        instrument_id=instrument.id,
        instrument_version=instrument.version,
        idempotency_key=sheet.key,
        payload_sha256=sheet.digest,
        submitted_by=actor,
    )
    db.add(response)
    db.flush()
    items = [
        ItemResponse(
            response_id=stored_id(response),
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
        trial_id=sheet.trial_id,
        participant=sheet.respondent_code,
        raw={i.item: i.raw for i in scored},
    )
    _respond_when_all_answered(db, trial, actor)
    db.commit()
    return StoredResponse(response, items, created=True)


def _scored(
    db: Session, trial: Trial, instrument_id: str, answers: dict[str, Any]
) -> tuple[Instrument, list[ScoredItem]]:
    """The study's instrument and the answers scored by it; 422 naming the field otherwise."""
    study = db.get(Study, trial.study_id)
    assert study is not None, "a trial's study exists"
    if instrument_id != study.instrument_id:
        raise FieldError(["instrument"], f"must be this study's instrument {study.instrument_id!r}")
    instrument = load_instrument(study.instrument_id)
    try:
        return instrument, instrument.score(answers)
    except InstrumentError as exc:
        raise FieldError(["answers", exc.field], exc.rule) from exc


def _refuse_a_second_sheet(db: Session, sheet: _Sheet) -> None:
    """409 naming the stored response when the respondent has answered the trial already."""
    already = db.exec(
        select(QuestionnaireResponse).where(
            QuestionnaireResponse.trial_id == sheet.trial_id,
            QuestionnaireResponse.participant_id == sheet.respondent_id,
        )
    ).first()
    if already is not None:
        raise Conflict(
            f"participant {sheet.respondent_code} has already answered trial {sheet.trial_id}",
            response_id=already.id,
        )


def _respond_when_all_answered(db: Session, trial: Trial, actor: str) -> None:
    """Move the trial to responded (under its row lock) once each respondent has answered."""
    answered = set(
        db.exec(
            select(QuestionnaireResponse.participant_id).where(
                QuestionnaireResponse.trial_id == trial.id
            )
        )
    )
    if expected_respondents(trial) <= answered:
        mark_responded(db, get_trial(db, stored_id(trial), lock=True), actor)


def _respondent(db: Session, trial: Trial, code: str | None) -> Participant:
    """The trial's owner, or the one of its respondents whose code is ``code``; 422 otherwise."""
    query = select(Participant)
    if code is None:
        query = query.where(Participant.id == trial.participant_id)
    else:
        ids = expected_respondents(trial)
        query = query.where(col(Participant.id).in_(ids), Participant.code == code)
    respondent = db.exec(query).first()
    if respondent is None:
        raise FieldError(["participant"], f"{code!r} did not take part in trial {trial.id}")
    return respondent
