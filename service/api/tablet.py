"""Pairing a participant tablet with a session, and the one thing a paired tablet asks: what next.

The console asks for a short code (shown with a QR code, valid for ``pairing_code_ttl_s``, ten
minutes by default); the tablet trades it once for a tablet token that authenticates it as role
``tablet`` for that session only. The token travels in the ``X-Tablet-Token`` header from the
tablet's local storage, never in a cookie, so a cross-site page cannot make a browser use it (the
header is the tablet's CSRF defence). Answers themselves go through
``POST /api/trials/{id}/responses``, which already restricts a tablet to its session.

Guessing is bounded (in memory, this process): an address with
``NAVSTUDY_PAIRING_ADDRESS_FAILURES`` (10) wrong codes is refused (429, with back-off), and after
``NAVSTUDY_PAIRING_GLOBAL_FAILURES`` (100) wrong codes from anywhere within an hour every
outstanding code is burned (the console issues a new one), so that no code can be guessed by
spreading tries over many addresses.
"""

from __future__ import annotations

import secrets
from datetime import UTC, datetime, timedelta
from typing import Any

import qrcode
import qrcode.image.svg
from fastapi import APIRouter, Depends, HTTPException, Request, status
from pydantic import BaseModel, ConfigDict
from sqlalchemy import update
from sqlmodel import Session, select

from questionnaires import load_instrument
from service import audit
from service.access import visible_session
from service.api.params import RowId
from service.auth import Experimenter, Tablet, limits_for, tablet_actor
from service.db.models import (
    Participant,
    PlannerCondition,
    QuestionnaireResponse,
    Scenario,
    Study,
    StudySession,
    Trial,
)
from service.db.models import TrialState as S
from service.deps import get_db
from service.errors import Conflict
from service.labels import walk_phrase
from service.login_limits import TooManyAttempts
from service.security import token_digest
from service.studies import CODE_ALPHABET
from service.timestamps import as_utc, utc_iso

router = APIRouter(prefix="/api", tags=["tablet"])
TABLET_HEADER = "x-tablet-token"
TABLET_TOKEN_PREFIX = "ntt_"
PAIRING_LENGTH = 6
__all__ = ["normalise_code", "pairing_state", "qr_svg", "router", "tablet_actor"]


class PairRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    code: str | None = None


def normalise_code(code: str) -> str:
    """People type codes in lower case and with spaces or dashes; the stored form has neither."""
    return "".join(c for c in code.upper() if c.isalnum())


def qr_svg(text: str) -> str:
    """An inline SVG QR code (no image files, no CDN: it works on an offline lab network)."""
    image = qrcode.make(text, image_factory=qrcode.image.svg.SvgPathImage, box_size=10, border=2)
    return image.to_string(encoding="unicode")


def _new_pairing_code(db: Session) -> str:
    while True:
        code = "".join(secrets.choice(CODE_ALPHABET) for _ in range(PAIRING_LENGTH))
        clash = select(StudySession).where(StudySession.pairing_code == code)
        if db.exec(clash).first() is None:
            return code


def pairing_state(db: Session, session: StudySession) -> dict[str, Any]:
    participant = db.get(Participant, session.participant_id)
    return {
        "session_id": session.id,
        "participant": participant.code,
        "paired": session.tablet_token_hash is not None,
        "code": session.pairing_code,
        "code_expires_at": (
            utc_iso(session.pairing_expires_at)
            if session.pairing_code and session.pairing_expires_at
            else None
        ),
        "ended": session.ended_at is not None,
    }


@router.post("/sessions/{session_id}/pairing", status_code=201)
def create_pairing(
    session_id: RowId,
    request: Request,
    actor: Experimenter,
    db: Session = Depends(get_db),
) -> dict[str, Any]:
    """A new one-time pairing code for the session; a tablet paired before is unpaired.

    The code travels in the link's fragment (``/tablet#code=...``): a browser never sends a
    fragment, so the code cannot land in the access log or a proxy's."""
    session = visible_session(db, actor, session_id)
    if session.ended_at is not None:
        raise Conflict(f"session {session_id} has ended; open a new session to pair a tablet")
    session.pairing_code = _new_pairing_code(db)
    ttl = timedelta(seconds=request.app.state.settings.pairing_code_ttl_s)
    session.pairing_expires_at = datetime.now(UTC) + ttl
    session.tablet_token_hash = None
    db.add(session)
    audit.record(
        db, actor.name, "tablet.code_issued", "session", session.id, study_id=session.study_id
    )
    db.commit()
    url = f"{str(request.base_url).rstrip('/')}/tablet#code={session.pairing_code}"
    return {**pairing_state(db, session), "url": url, "qr_svg": qr_svg(url)}


@router.get("/sessions/{session_id}/pairing")
def read_pairing(
    session_id: RowId, actor: Experimenter, db: Session = Depends(get_db)
) -> dict[str, Any]:
    """Whether a tablet is paired (the console shows it once the tablet has entered the code)."""
    return pairing_state(db, visible_session(db, actor, session_id))


def _minutes(seconds: int) -> str:
    return f"{seconds // 60} minutes" if seconds % 60 == 0 else f"{seconds} s"


def _wrong_code(db: Session, limits: Any, address: str) -> None:
    """Count a wrong code; past the global bound every outstanding code is burned."""
    limits.pairing_addresses.fail(address)
    if limits.pairing_failures.fail("all") > 0:
        burned = db.execute(
            update(StudySession)
            .where(StudySession.pairing_code.is_not(None))
            .values(pairing_code=None, pairing_expires_at=None)
        ).rowcount
        limits.pairing_failures.reset("all")
        audit.record(db, "tablet", "tablet.codes_burned", "session", None, codes=burned or 0)
        db.commit()
        raise TooManyAttempts(
            "too many wrong pairing codes: every outstanding code is void, "
            "ask the experimenter for a new one",
            retry_after_s=1,
        )


@router.post("/tablet/pair")
def pair_tablet(
    request: Request, body: PairRequest | None = None, db: Session = Depends(get_db)
) -> dict[str, Any]:
    """Trade a pairing code for a tablet token (shown once, stored hashed); the code is spent."""
    address = request.client.host if request.client else "?"
    limits = limits_for(request.app.state.engine)
    wait = limits.pairing_addresses.retry_after(address)
    if wait > 0:
        raise TooManyAttempts(
            f"too many wrong pairing codes from this tablet: try again in {int(wait) + 1} s",
            retry_after_s=wait,
        )
    code = normalise_code(body.code or "") if body else ""
    session = None
    if code and len(code) == PAIRING_LENGTH:
        query = select(StudySession).where(StudySession.pairing_code == code)
        session = db.exec(query).first()
    if session is None or session.ended_at is not None:
        _wrong_code(db, limits, address)
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "this pairing code is not valid (used, replaced, or its session ended): "
            "ask the experimenter for the code shown on the console",
        )
    expires = session.pairing_expires_at
    if expires is None or as_utc(expires) <= datetime.now(UTC):
        _wrong_code(db, limits, address)
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "code: this pairing code has expired (codes last "
            f"{_minutes(request.app.state.settings.pairing_code_ttl_s)}): "
            "ask the experimenter for a new one",
        )
    token = TABLET_TOKEN_PREFIX + secrets.token_urlsafe(32)
    session.pairing_code = None
    session.pairing_expires_at = None
    session.tablet_token_hash = token_digest(token)
    db.add(session)
    audit.record(db, "tablet", "tablet.paired", "session", session.id, study_id=session.study_id)
    db.commit()
    return {"token": token, "session_id": session.id}


def _instrument_for_tablet(instrument_id: str) -> dict[str, Any]:
    """The instrument as the tablet shows it: texts and scale labels, nothing about scoring."""
    instrument = load_instrument(instrument_id)
    scale = instrument.scale
    return {
        "id": instrument.id,
        "version": instrument.version,
        "title": instrument.title,
        "scale": [
            {"value": value, "label": scale.labels.get(value, str(value))} for value in scale.points
        ],
        "items": [{"id": item.id, "text": item.text} for item in instrument.items],
    }


def respondent_label(respondent: Participant, trial: Trial) -> str:
    """What the tablet calls a respondent: the label given at enrolment, else their place in the
    trial ("Participant 1" is the session's own participant, "Participant 2" the partner); never
    the pseudonymous code, which means nothing to them."""
    if respondent.label:
        return respondent.label
    return "Participant 1" if respondent.id == trial.participant_id else "Participant 2"


def _just_finished(db: Session, trial: Trial) -> bool:
    """Whether ``trial`` is the walk the participant has just done: it ended without an abort and
    no trial of its session ended after it."""
    if trial.abort_reason is not None or trial.ended_at is None:
        return False
    latest = db.exec(
        select(Trial.id)
        .where(Trial.session_id == trial.session_id, Trial.ended_at.is_not(None))
        .order_by(Trial.ended_at.desc(), Trial.id.desc())
        .limit(1)
    ).first()
    return latest == trial.id


def rating_prompt(db: Session, trial: Trial) -> str:
    """The sentence above a sheet, saying which walk it rates.

    Right after a walk that is "the walk you just did"; a sheet for any other walk (rated later,
    or after an abort) names it by the condition's blinded code and the walk in words, so that
    nobody rates the wrong walk: "the walk with condition B, two people walking towards one
    side". The blinded code reveals nothing of the planner."""
    if _just_finished(db, trial):
        walk = "the walk you just did"
    else:
        condition = db.get(PlannerCondition, trial.planner_id)
        scenario = db.get(Scenario, trial.scenario_id)
        walk = (
            f"the walk with condition {condition.code}, "
            f"{walk_phrase(scenario.name, trial.approach)}"
        )
    return f"Please rate each statement about {walk}."


@router.get("/tablet/next")
def next_questionnaire(actor: Tablet, db: Session = Depends(get_db)) -> dict:
    """``waiting``, or the questionnaire of this session's trial that awaits a response.

    Never names the planner: the participant must stay blind to it (a late rating names the
    condition's blinded code, see :func:`rating_prompt`). In a two-person trial the tablet asks
    each respondent in turn, and ``respondent_label`` says whose sheet it is (``respondent``, the
    code, is what the tablet sends back with the answers).
    """
    trials = db.exec(
        select(Trial)
        .where(Trial.session_id == actor.session_id, Trial.state == S.awaiting_response)
        .order_by(Trial.position)
    )
    for trial in trials:
        answered = set(
            db.exec(
                select(QuestionnaireResponse.participant_id).where(
                    QuestionnaireResponse.trial_id == trial.id
                )
            )
        )
        pending = [pid for pid in (trial.participant_id, trial.partner_participant_id) if pid]
        pending = [pid for pid in pending if pid not in answered]
        if not pending:
            continue
        respondent = db.get(Participant, pending[0])
        study = db.get(Study, trial.study_id)
        return {
            "state": "questionnaire",
            "trial_id": trial.id,
            "respondent": respondent.code,
            "respondent_label": respondent_label(respondent, trial),
            "two_person": trial.partner_participant_id is not None,
            "prompt": rating_prompt(db, trial),
            "instrument": _instrument_for_tablet(study.instrument_id),
        }
    return {"state": "waiting", "session_id": actor.session_id}
