"""More answered participants for a study, straight through the domain (no robot, no browser).

The analyst page needs several participants to show error bars; driving each through the
browser would only repeat what the end-to-end test already covers.
"""

from __future__ import annotations

import random

from sqlmodel import Session, select

from questionnaires import load_instrument
from service import trials
from service.db.engine import make_engine
from service.db.models import Participant, Scenario, StudySession, Trial
from service.responses import record_response
from service.studies import enrol, get_study

# A planner's "true" rating per item, so the figure shows the kind of differences a study finds.
LEANING = {0: 4.2, 1: 3.1}


def answered_participants(database_url: str, study_id: int, count: int, seed: int = 7) -> None:
    rng = random.Random(seed)
    engine = make_engine(database_url)
    instrument = None
    try:
        with Session(engine, expire_on_commit=False) as db:
            study = get_study(db, study_id)
            instrument = load_instrument(study.instrument_id)
            for _ in range(count):
                participant = enrol(
                    db, study, consent_form_version="1.0", consent_given=True, actor="seed"
                )
                db.flush()
                session = StudySession(
                    study_id=study.id, participant_id=participant.id, created_by="seed"
                )
                db.add(session)
                db.flush()
                schedule = db.exec(
                    select(Trial)
                    .where(Trial.participant_id == participant.id)
                    .order_by(Trial.position)
                ).all()
                partner = db.exec(
                    select(Participant.code).where(
                        Participant.study_id == study.id, Participant.id != participant.id
                    )
                ).first()
                for trial in schedule:
                    pair = db.get(Scenario, trial.scenario_id).persons == 2
                    trials.arm(
                        db,
                        trial.id,
                        "seed",
                        None,
                        session_id=session.id,
                        partner=partner if pair else None,
                    )
                    trials.start(db, trial.id, "seed", None)
                    trials.complete(db, trial.id, "seed")
                    db.commit()
                    centre = LEANING[trial.planner_id % 2]
                    answers = {}
                    for item in instrument.items:
                        good = min(5, max(1, round(rng.gauss(centre, 0.8))))
                        answers[item.id] = 6 - good if item.reversed else good
                    record_response(
                        db,
                        trial.id,
                        idempotency_key=f"seed-{trial.id}",
                        participant_code=None,
                        instrument_id=instrument.id,
                        answers=answers,
                        actor="seed",
                    )
    finally:
        engine.dispose()
