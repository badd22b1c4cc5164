"""What a study asks its participants in each phase, and a participant's answers checked by it.

The per-trial sheets, the pre- and post-study forms, the tablet's choice of what comes next and
the codebook all read a study's instruments from here (``Study.phases``, fixed at creation from
the protocol), so that an instrument the protocol does not name for a phase is refused the same
way wherever it is sent, and a ranking always orders the same blinded labels.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sqlmodel import Session, col, select

from questionnaires import Instrument, InstrumentError, Response, load_instrument
from service.db.models import PlannerCondition, Study, Trial
from service.db.models import TrialState as S
from service.db.rows import stored_id
from service.errors import FieldError
from service.phases import Phase

FINISHED = frozenset({S.responded, S.aborted})
"""A trial in these states asks nothing more of its participant (an abort that is to be rated
first waits for its sheet; one that is run again adds a new, scheduled trial)."""


def phase_instruments(study: Study, phase: Phase) -> list[str]:
    """The ids of the instruments the study asks in ``phase``, in the protocol's order."""
    return list(study.phases.get(phase, []))


def condition_labels(db: Session, study_id: int) -> tuple[str, ...]:
    """The study's blinded condition labels (A, B, ...) in condition order: what a ranking
    item orders, so that a participant never sees a planner's name."""
    query = select(PlannerCondition.code).where(PlannerCondition.study_id == study_id)
    return tuple(db.exec(query.order_by(col(PlannerCondition.position))))


def instrument_of(study: Study, phase: Phase, instrument_id: str) -> Instrument:
    """The study's instrument ``instrument_id`` of ``phase``; 422 naming ``instrument``."""
    asked = phase_instruments(study, phase)
    if instrument_id not in asked:
        raise FieldError(
            ["instrument"], f"must be this study's instrument for {phase}: one of {asked}"
        )
    return load_instrument(instrument_id)


def checked_answers(
    db: Session, study: Study, phase: Phase, instrument_id: str, answers: Mapping[str, Any]
) -> tuple[Instrument, Response]:
    """The answers validated and coded by the phase's instrument; a bad answer is a 422 naming
    ``answers.<item>`` and the rule, before anything is written."""
    instrument = instrument_of(study, phase, instrument_id)
    try:
        return instrument, instrument.respond(answers, condition_labels(db, stored_id(study)))
    except InstrumentError as exc:
        raise FieldError(["answers", exc.field], exc.rule) from exc


def trials_finished(db: Session, participant_id: int) -> bool:
    """Whether the participant has walked their last trial: they have trials, and each is
    answered or aborted for good. The post-study forms come after that."""
    states = set(db.exec(select(Trial.state).where(Trial.participant_id == participant_id)))
    return bool(states) and states <= FINISHED
