"""Recording questionnaire answers exactly once: per-trial sheets here, and the idempotency
rules that the pre- and post-study forms (:mod:`service.phase_forms`) share.

A tablet on a flaky network retries; a participant double-taps. The client picks an idempotency
key per answer sheet, and the key is unique in the database: a retry with the same key, for the
same sheet (trial or phase, instrument and respondent) with the same answers, returns the stored
response; a different sheet where one is stored is refused, and the response with all its
answers is written in one transaction, so a response is never half-stored.

A refusal (409) names the stored response only when it is this respondent's answer to this sheet
(the tablet takes that as "already stored"); a key that another sheet holds is refused naming
the rule alone, because its response, trial and participant belong to a session that the caller
may have nothing to do with.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlmodel import Session, col, select

from questionnaires import Instrument, Response
from service import audit
from service.db.models import (
    ItemAnswer,
    ItemResponse,
    Participant,
    QuestionnaireResponse,
    Trial,
)
from service.db.models import TrialState as S
from service.db.rows import stored_id
from service.errors import Conflict, FieldError
from service.phases import PER_TRIAL
from service.studies import get_study
from service.study_forms import checked_answers, phase_instruments
from service.trials import get_trial, mark_responded


@dataclass(frozen=True)
class StoredResponse:
    """A stored sheet: its ratings (``items``) and its other answers (``answers``)."""

    response: QuestionnaireResponse
    items: list[ItemResponse]
    answers: list[ItemAnswer]
    created: bool


@dataclass(frozen=True)
class SheetKey:
    """Who submitted which sheet under which key: plain values, valid past a rollback."""

    key: str
    trial_id: int | None
    phase: str
    instrument_id: str
    respondent_id: int
    respondent_code: str
    digest: str
    already: str
    """The refusal when the respondent has answered this sheet under another key."""

    @classmethod
    def of(
        cls,
        key: str,
        respondent: Participant,
        *,
        trial_id: int | None,
        phase: str,
        instrument_id: str,
        answers: dict[str, Any],
        already: str,
    ) -> SheetKey:
        """The key of ``respondent``'s sheet with ``answers``, digest included."""
        return cls(
            key=key,
            trial_id=trial_id,
            phase=phase,
            instrument_id=instrument_id,
            respondent_id=stored_id(respondent),
            respondent_code=respondent.code,
            digest=payload_digest(respondent.code, instrument_id, answers),
            already=already,
        )


def payload_digest(participant: str, instrument: str, answers: dict[str, Any]) -> str:
    body = json.dumps({"p": participant, "i": instrument, "a": answers}, sort_keys=True)
    return hashlib.sha256(body.encode()).hexdigest()


def stored_responses(db: Session, responses: list[QuestionnaireResponse]) -> list[StoredResponse]:
    """The responses with their ratings and other answers in item order: three queries,
    however many responses."""
    ids = [r.id for r in responses]
    items: dict[int | None, list[ItemResponse]] = {}
    for item in db.exec(
        select(ItemResponse)
        .where(col(ItemResponse.response_id).in_(ids))
        .order_by(col(ItemResponse.response_id), col(ItemResponse.position))
    ):
        items.setdefault(item.response_id, []).append(item)
    answers: dict[int | None, list[ItemAnswer]] = {}
    for answer in db.exec(
        select(ItemAnswer)
        .where(col(ItemAnswer.response_id).in_(ids))
        .order_by(col(ItemAnswer.response_id), col(ItemAnswer.position))
    ):
        answers.setdefault(answer.response_id, []).append(answer)
    return [
        StoredResponse(r, items.get(r.id, []), answers.get(r.id, []), created=False)
        for r in responses
    ]


def responses_to(db: Session, trial_id: int) -> list[StoredResponse]:
    """The trial's responses in the order they were stored."""
    query = select(QuestionnaireResponse).where(QuestionnaireResponse.trial_id == trial_id)
    return stored_responses(db, list(db.exec(query.order_by(col(QuestionnaireResponse.id)))))


def expected_respondents(trial: Trial) -> set[int]:
    return {pid for pid in (trial.participant_id, trial.partner_participant_id) if pid}


def record_once(
    db: Session, sheet: SheetKey, store: Callable[[], StoredResponse]
) -> StoredResponse:
    """The stored response ``sheet`` repeats, or what ``store`` writes and commits.

    A refusal on the way (the sheet is no longer awaited, the respondent has answered it, the
    database's unique key) may come from a twin of this request, with the same key, that
    committed in between: :func:`_replay_or_refuse` checks for that once, whichever it was."""
    replay = _replay(db, sheet)
    if replay is not None:
        return replay
    try:
        return store()
    except (Conflict, IntegrityError) as refusal:
        return _replay_or_refuse(db, sheet, refusal)


def _replay(db: Session, sheet: SheetKey) -> StoredResponse | None:
    """The stored response a retry of ``sheet`` repeats, None when its key is new, or 409."""
    stored = db.exec(
        select(QuestionnaireResponse).where(QuestionnaireResponse.idempotency_key == sheet.key)
    ).first()
    if stored is None:
        return None
    if (stored.trial_id, stored.phase, stored.instrument_id, stored.participant_id) != (
        sheet.trial_id,
        sheet.phase,
        sheet.instrument_id,
        sheet.respondent_id,
    ):
        raise Conflict(
            "idempotency_key is already used by another answer sheet: a key names one sheet, "
            "so a new sheet needs a new key"
        )
    if stored.payload_sha256 != sheet.digest:
        raise Conflict(
            "idempotency_key was already used for a different response of this respondent to "
            "this sheet: a retry must repeat the stored answers",
            response_id=stored.id,
        )
    (replayed,) = stored_responses(db, [stored])
    return replayed


def _replay_or_refuse(
    db: Session, sheet: SheetKey, refusal: Conflict | IntegrityError
) -> StoredResponse:
    """The stored response if a twin of this request (same key) won the race, else the
    refusal; a unique-key clash becomes "already answered"."""
    db.rollback()
    replay = _replay(db, sheet)
    if replay is not None:
        return replay
    if isinstance(refusal, IntegrityError):
        raise Conflict(sheet.already) from None
    raise refusal


def _refuse_a_second_sheet(db: Session, sheet: SheetKey) -> None:
    """409 naming the stored response when the respondent has answered the sheet already."""
    query = select(QuestionnaireResponse.id).where(
        QuestionnaireResponse.participant_id == sheet.respondent_id,
        QuestionnaireResponse.phase == sheet.phase,
        QuestionnaireResponse.instrument_id == sheet.instrument_id,
    )
    if sheet.trial_id is None:
        query = query.where(col(QuestionnaireResponse.trial_id).is_(None))
    else:
        query = query.where(QuestionnaireResponse.trial_id == sheet.trial_id)
    already = db.exec(query).first()
    if already is not None:
        raise Conflict(sheet.already, response_id=already)


def write_response(
    db: Session,
    sheet: SheetKey,
    instrument: Instrument,
    checked: Response,
    respondent: Participant,
    actor: str,
) -> StoredResponse:
    """Add the response with its ratings (``item_response``), its other answers
    (``item_answer``; a blank optional item has no row) and its audit event, in the
    respondent's language and study; not committed. 409 naming the stored response when the
    respondent has answered this sheet already."""
    _refuse_a_second_sheet(db, sheet)
    response = QuestionnaireResponse(
        trial_id=sheet.trial_id,
        participant_id=sheet.respondent_id,
        phase=sheet.phase,
        language=respondent.language,
        instrument_id=instrument.id,
        instrument_version=instrument.version,
        idempotency_key=sheet.key,
        payload_sha256=sheet.digest,
        submitted_by=actor,
    )
    db.add(response)
    db.flush()
    items, answers = _answer_rows(stored_id(response), checked)
    db.add_all([*items, *answers])
    audit.record(
        db,
        actor,
        "response.recorded",
        "questionnaire_response",
        response.id,
        study_id=respondent.study_id,
        trial_id=sheet.trial_id,
        phase=sheet.phase,
        instrument=instrument.id,
        participant=sheet.respondent_code,
        raw={i.item: i.raw for i in items} | {a.item: a.value for a in answers},
    )
    return StoredResponse(response, items, answers, created=True)


def _answer_rows(
    response_id: int, checked: Response
) -> tuple[list[ItemResponse], list[ItemAnswer]]:
    """The sheet's ratings (integers, coded) and its other answers, in item order; an optional
    item left blank has no row."""
    items, answers = [], []
    for position, answer in enumerate(checked.answers.values()):
        raw = answer.raw
        if raw is None:
            continue
        if isinstance(raw, int):
            assert answer.coded is not None, "a rating is coded"
            items.append(
                ItemResponse(
                    response_id=response_id,
                    position=position,
                    item=answer.item,
                    raw=raw,
                    reversed=answer.reversed,
                    coded=answer.coded,
                )
            )
        else:
            value = raw if isinstance(raw, str) else list(raw)
            answers.append(
                ItemAnswer(
                    response_id=response_id,
                    position=position,
                    item=answer.item,
                    kind=answer.kind,
                    value=value,
                )
            )
    return items, answers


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
    """Validate, code and store one per-trial sheet; idempotent on ``idempotency_key``."""
    trial = get_trial(db, trial_id)
    respondent = _respondent(db, trial, participant_code)
    sheet = SheetKey.of(
        idempotency_key,
        respondent,
        trial_id=trial_id,
        phase=PER_TRIAL,
        instrument_id=instrument_id,
        answers=answers,
        already=f"participant {respondent.code} has already answered trial {trial_id}"
        f" ({instrument_id})",
    )
    return record_once(
        db, sheet, lambda: _store(db, trial, respondent, sheet, instrument_id, answers, actor)
    )


def _store(
    db: Session,
    trial: Trial,
    respondent: Participant,
    sheet: SheetKey,
    instrument_id: str,
    answers: dict[str, Any],
    actor: str,
) -> StoredResponse:
    """Check that the trial awaits this respondent's sheet, code it, and write it; the trial is
    responded once every respondent answered every per-trial instrument."""
    if trial.state != S.awaiting_response:
        raise Conflict(
            f"trial {trial.id} is {trial.state}, not awaiting a response",
            state=trial.state,
            trial_id=trial.id,
        )
    study = get_study(db, trial.study_id)
    instrument, checked = checked_answers(db, study, PER_TRIAL, instrument_id, answers)
    stored = write_response(db, sheet, instrument, checked, respondent, actor)
    _respond_when_all_answered(db, trial, phase_instruments(study, PER_TRIAL), actor)
    db.commit()
    return stored


def _respond_when_all_answered(
    db: Session, trial: Trial, instruments: list[str], actor: str
) -> None:
    """Move the trial to responded (under its row lock) once each respondent has answered each
    per-trial instrument."""
    answered = set(
        db.exec(
            select(QuestionnaireResponse.participant_id, QuestionnaireResponse.instrument_id).where(
                QuestionnaireResponse.trial_id == trial.id
            )
        ).all()
    )
    owed = {(r, i) for r in expected_respondents(trial) for i in instruments}
    if owed <= answered:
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
