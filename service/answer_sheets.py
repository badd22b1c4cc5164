"""The answer sheets a session's tablet asks for: which one is next, whose it is, how it reads.

A sheet is owed for every per-trial instrument and every respondent of a trial awaiting a
response (the session's participant, and the partner in a two-person trial) who has not answered
it yet. The tablet shows them one at a time, in schedule order, each respondent's instruments in
the protocol's order before the next respondent's; the wording never names the planner, since
the participant must stay blind to it. What is worded here (the sentence naming the walk, a
respondent without a label) is worded in the respondent's language (:data:`WORDING`; a language
without a table is worded in English), as the instrument's own texts are.
:mod:`service.tablet_forms` puts these sheets between the pre- and post-study forms.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlmodel import Session, col, select

from questionnaires import Instrument, load_instrument
from service.db.models import (
    Participant,
    PlannerCondition,
    QuestionnaireResponse,
    Scenario,
    StudySession,
    Trial,
)
from service.db.models import TrialState as S
from service.labels import walk_phrase
from service.phases import PER_TRIAL
from service.studies import get_participant, get_study
from service.study_forms import phase_instruments


@dataclass(frozen=True)
class Wording:
    """The tablet's sentences that the service words, in one language."""

    place: str
    """A respondent without a label, by their place in the trial (``{n}``: 1 or 2)."""
    just_done: str
    """The walk that has just ended."""
    named: str
    """Any other walk: ``{condition}`` is its blinded code, ``{walk}`` the walk in words."""
    prompt: str
    """The sentence above a sheet; ``{walk}`` is one of the two above."""


WORDING: dict[str, Wording] = {
    "en": Wording(
        place="Participant {n}",
        just_done="the walk you just did",
        named="the walk with condition {condition}, {walk}",
        prompt="Please rate each statement about {walk}.",
    ),
    "de": Wording(
        place="Person {n}",
        just_done="den Durchgang, den Sie gerade gelaufen sind",
        named="den Durchgang mit Bedingung {condition} ({walk})",
        prompt="Bitte bewerten Sie jede Aussage über {walk}.",
    ),
}


def wording(language: str) -> Wording:
    """The wording in ``language``, English where there is none."""
    return WORDING.get(language, WORDING["en"])


@dataclass(frozen=True)
class Sheet:
    """The next sheet a tablet shows: the trial it rates, who answers it and how it is worded."""

    trial: Trial
    respondent: Participant
    respondent_label: str
    prompt: str
    instrument: Instrument


def respondent_label(respondent: Participant, trial: Trial | None) -> str:
    """What the tablet calls a respondent: the label given at enrolment, else their place in the
    trial ("Participant 1" is the session's own participant, and the one who answers the pre-
    and post-study forms, which have no trial; "Participant 2" the partner), in the
    respondent's language; never the pseudonymous code, which means nothing to them."""
    if respondent.label:
        return respondent.label
    own = trial is None or respondent.id == trial.participant_id
    return wording(respondent.language).place.format(n=1 if own else 2)


def _just_finished(db: Session, trial: Trial) -> bool:
    """Whether ``trial`` is the walk the participant has just done: it ended without an abort and
    no trial of its session ended after it."""
    if trial.abort_reason is not None or trial.ended_at is None:
        return False
    latest = db.exec(
        select(Trial.id)
        .where(Trial.session_id == trial.session_id, col(Trial.ended_at).is_not(None))
        .order_by(col(Trial.ended_at).desc(), col(Trial.id).desc())
        .limit(1)
    ).first()
    return latest == trial.id


def rating_prompt(db: Session, trial: Trial, language: str) -> str:
    """The sentence above a sheet, saying which walk it rates, in ``language``.

    Right after a walk that is "the walk you just did"; a sheet for any other walk (rated later,
    or after an abort) names it by the condition's blinded code and the walk in words, so that
    nobody rates the wrong walk: "the walk with condition B, two people walking towards one
    side". The blinded code reveals nothing of the planner."""
    words = wording(language)
    if _just_finished(db, trial):
        walk = words.just_done
    else:
        condition, scenario = db.exec(
            select(PlannerCondition.code, Scenario.name)
            .select_from(Trial)
            .join(PlannerCondition, col(PlannerCondition.id) == Trial.planner_id)
            .join(Scenario, col(Scenario.id) == Trial.scenario_id)
            .where(Trial.id == trial.id)
        ).one()
        walk = words.named.format(
            condition=condition, walk=walk_phrase(scenario, trial.approach, language)
        )
    return words.prompt.format(walk=walk)


def _first_unanswered(
    db: Session, session_id: int, instruments: list[str]
) -> tuple[Trial, int, str] | None:
    """The session's first trial (in schedule order) awaiting a response with a respondent who
    has not answered one of ``instruments``, that respondent's id and the instrument; the
    answers of every awaiting trial are read in one query."""
    trials = db.exec(
        select(Trial)
        .where(Trial.session_id == session_id, Trial.state == S.awaiting_response)
        .order_by(col(Trial.position))
    ).all()
    answered = set(
        db.exec(
            select(
                QuestionnaireResponse.trial_id,
                QuestionnaireResponse.participant_id,
                QuestionnaireResponse.instrument_id,
            ).where(col(QuestionnaireResponse.trial_id).in_([t.id for t in trials]))
        ).all()
    )
    for trial in trials:
        for respondent_id in (trial.participant_id, trial.partner_participant_id):
            for instrument in instruments:
                if respondent_id and (trial.id, respondent_id, instrument) not in answered:
                    return trial, respondent_id, instrument
    return None


def next_trial_sheet(db: Session, session_id: int) -> Sheet | None:
    """The per-trial sheet the session's tablet shows next, or None while nothing awaits an
    answer."""
    session = db.get(StudySession, session_id)
    assert session is not None, "a tablet's session exists"
    instruments = phase_instruments(get_study(db, session.study_id), PER_TRIAL)
    found = _first_unanswered(db, session_id, instruments)
    if found is None:
        return None
    trial, respondent_id, instrument_id = found
    respondent = get_participant(db, respondent_id)
    return Sheet(
        trial=trial,
        respondent=respondent,
        respondent_label=respondent_label(respondent, trial),
        prompt=rating_prompt(db, trial, respondent.language),
        instrument=load_instrument(instrument_id),
    )
