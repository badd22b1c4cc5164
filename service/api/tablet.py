"""Pairing a participant tablet with a session, and what a paired tablet asks: what next.

The pairing rules (one-time codes, the bounds on guessing) are in :mod:`service.pairing`, the
next form of any phase in :mod:`service.tablet_forms` (the choice and wording of a per-trial
sheet in :mod:`service.answer_sheets`), a pre/post form's recording in
:mod:`service.phase_forms`; these routes parse, call them and shape the answer. The tablet token
travels in the ``X-Tablet-Token`` header from the tablet's local storage, never in a cookie, so
a cross-site page cannot make a browser use it (the header is the tablet's CSRF defence).
Per-trial sheets go through ``POST /api/trials/{id}/responses``, which already restricts a
tablet to its session; pre- and post-study forms through ``POST /api/tablet/forms``, for the
session's own participant only.
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request, Response
from sqlmodel import Session

from service import pairing
from service.access import visible_session
from service.api.params import RowId
from service.api.schemas import (
    FormCreate,
    PairingCodeOut,
    PairingOut,
    PairRequest,
    ResponseOut,
    TabletFormNextOut,
    TabletIdleOut,
    TabletTokenOut,
)
from service.api.views import form_out, pairing_out, response_out
from service.auth import Experimenter, Tablet, limits_for
from service.deps import get_db
from service.phase_forms import record_form
from service.tablet_forms import next_form, session_participant

router = APIRouter(prefix="/api", tags=["tablet"])


@router.post("/sessions/{session_id}/pairing", response_model=PairingCodeOut, status_code=201)
def create_pairing(
    session_id: RowId,
    request: Request,
    actor: Experimenter,
    db: Session = Depends(get_db),
) -> PairingCodeOut:
    """A new one-time pairing code for the session; a tablet paired before is unpaired.

    The code travels in the link's fragment (``/tablet#code=...``): a browser never sends a
    fragment, so the code cannot land in the access log or a proxy's."""
    ttl_s = request.app.state.settings.pairing_code_ttl_s
    session = pairing.issue_code(db, visible_session(db, actor, session_id), ttl_s, actor.name)
    db.commit()
    url = f"{str(request.base_url).rstrip('/')}/tablet#code={session.pairing_code}"
    return PairingCodeOut(
        **pairing_out(db, session).model_dump(), url=url, qr_svg=pairing.qr_svg(url)
    )


@router.get("/sessions/{session_id}/pairing", response_model=PairingOut)
def read_pairing(
    session_id: RowId, actor: Experimenter, db: Session = Depends(get_db)
) -> PairingOut:
    """Whether a tablet is paired (the console shows it once the tablet has entered the code)."""
    return pairing_out(db, visible_session(db, actor, session_id))


@router.post("/tablet/pair", response_model=TabletTokenOut)
def pair_tablet(
    request: Request, body: PairRequest | None = None, db: Session = Depends(get_db)
) -> TabletTokenOut:
    """Trade a pairing code for a tablet token (shown once, stored hashed); the code is spent."""
    paired = pairing.pair_tablet(
        db,
        limits_for(request.app.state.engine),
        address=request.client.host if request.client else "?",
        code=(body.code or "") if body else "",
        ttl_s=request.app.state.settings.pairing_code_ttl_s,
    )
    db.commit()
    return TabletTokenOut(token=paired.token, session_id=paired.session.id)


def _session_of(actor: Tablet) -> int:
    session_id = actor.session_id
    assert session_id is not None, "a tablet actor always names its session"
    return session_id


@router.get("/tablet/forms/next", response_model=TabletFormNextOut)
def next_phase_form(actor: Tablet, db: Session = Depends(get_db)) -> TabletFormNextOut:
    """The next form of any phase: the pre-study forms before trial 1, the per-trial sheets
    (every kind) after each trial, the post-study forms after the last; ``waiting`` in between,
    ``done`` at the end. Texts are in the respondent's language (``language``); a ranking
    orders ``conditions``, the blinded labels. The answers go to ``submit_path``.

    Never names the planner: the participant must stay blind to it (a late rating names the
    condition's blinded code, see :func:`service.answer_sheets.rating_prompt`). In a two-person
    trial the tablet asks each respondent in turn, and ``respondent_label`` says whose sheet it
    is (``respondent``, the code, is what the tablet sends back with the answers). ``waiting``
    and ``done`` carry the participant's language too, for the tablet's own words."""
    session_id = _session_of(actor)
    form = next_form(db, session_id)
    if isinstance(form, str):
        language = session_participant(db, session_id).language
        return TabletIdleOut(state=form, session_id=session_id, language=language)
    return form_out(session_id, form)


@router.post("/tablet/forms", response_model=ResponseOut, status_code=201)
def post_phase_form(
    body: FormCreate, response: Response, actor: Tablet, db: Session = Depends(get_db)
) -> ResponseOut:
    """Store one pre- or post-study form of the session's participant; a retry with the same
    idempotency key returns it again (200). A post-study form before the last trial is 409."""
    stored = record_form(
        db,
        session_participant(db, _session_of(actor)),
        phase=body.phase,
        instrument_id=body.instrument,
        idempotency_key=body.idempotency_key,
        answers=body.answers,
        actor=actor.name,
    )
    if not stored.created:
        response.status_code = 200
    return response_out(db, stored)
