"""What a paired tablet shows next across the study's phases, in the participant's language.

The order is the protocol's: the session's participant first answers the pre-study forms
(before trial 1), then after each trial the per-trial sheets (:mod:`service.answer_sheets`:
each respondent's instruments in order, the partner's too in a two-person trial), and once
their last trial is walked and answered the post-study forms. In between there is nothing to
answer (``waiting``); after the last form, ``done``. Each form is shown in its respondent's
language, and a ranking orders the study's blinded condition labels, never planner names; the
study says whether the tablet shows a form whole or one item at a time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from sqlmodel import Session, col, select

from questionnaires import Instrument, load_instrument
from service.answer_sheets import next_trial_sheet, respondent_label
from service.db.models import Participant, QuestionnaireResponse, Study, StudySession, Trial
from service.db.rows import stored_id
from service.phases import FORM_PHASES, PER_TRIAL, Phase
from service.studies import get_participant, get_study
from service.study_forms import condition_labels, phase_instruments, trials_finished


@dataclass(frozen=True)
class NextForm:
    """A form to show: its phase, instrument, respondent, the trial it follows (per-trial
    sheets only, with the sentence naming the walk), the labels a ranking orders and how the
    study has the tablet show it."""

    phase: Phase
    instrument: Instrument
    respondent: Participant
    respondent_label: str
    trial: Trial | None
    prompt: str | None
    conditions: tuple[str, ...]
    one_item_at_a_time: bool


Idle = Literal["waiting", "done"]


def _answered_forms(db: Session, participant_id: int) -> set[tuple[str, str]]:
    """The (phase, instrument) of every pre- or post-study form the participant answered."""
    query = select(QuestionnaireResponse.phase, QuestionnaireResponse.instrument_id).where(
        QuestionnaireResponse.participant_id == participant_id,
        col(QuestionnaireResponse.trial_id).is_(None),
    )
    return set(db.exec(query).all())


def _form(db: Session, study: Study, phase: Phase, participant: Participant) -> NextForm | None:
    """The participant's first unanswered form of ``phase``, if any."""
    answered = _answered_forms(db, stored_id(participant))
    for instrument_id in phase_instruments(study, phase):
        if (phase, instrument_id) not in answered:
            return NextForm(
                phase=phase,
                instrument=load_instrument(instrument_id),
                respondent=participant,
                respondent_label=respondent_label(participant, None),
                trial=None,
                prompt=None,
                conditions=condition_labels(db, stored_id(study)),
                one_item_at_a_time=study.tablet_one_item_at_a_time,
            )
    return None


def session_participant(db: Session, session_id: int) -> Participant:
    """The participant whose sitting the (tablet's) session is."""
    session = db.get(StudySession, session_id)
    assert session is not None, "a tablet's session exists"
    return get_participant(db, session.participant_id)


def next_form(db: Session, session_id: int) -> NextForm | Idle:
    """The form the session's tablet shows next, or ``waiting`` / ``done``."""
    participant = session_participant(db, session_id)
    study = get_study(db, participant.study_id)
    pre, post = FORM_PHASES
    form = _form(db, study, pre, participant)
    if form is not None:
        return form
    sheet = next_trial_sheet(db, session_id)
    if sheet is not None:
        return NextForm(
            phase=PER_TRIAL,
            instrument=sheet.instrument,
            respondent=sheet.respondent,
            respondent_label=sheet.respondent_label,
            trial=sheet.trial,
            prompt=sheet.prompt,
            conditions=condition_labels(db, stored_id(study)),
            one_item_at_a_time=study.tablet_one_item_at_a_time,
        )
    if not trials_finished(db, stored_id(participant)):
        return "waiting"
    return _form(db, study, post, participant) or "done"
