"""Pairing a participant tablet with a session, and the one thing a paired tablet asks: what next.

The pairing rules (one-time codes, the bounds on guessing) are in :mod:`service.pairing`, the
choice and wording of the next answer sheet in :mod:`service.answer_sheets`; these routes parse,
call them and shape the answer. The tablet token travels in the ``X-Tablet-Token`` header from
the tablet's local storage, never in a cookie, so a cross-site page cannot make a browser use it
(the header is the tablet's CSRF defence). Answers themselves go through
``POST /api/trials/{id}/responses``, which already restricts a tablet to its session.
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from sqlmodel import Session

from service import pairing
from service.access import visible_session
from service.answer_sheets import next_sheet
from service.api.params import RowId
from service.api.schemas import (
    PairingCodeOut,
    PairingOut,
    PairRequest,
    TabletNextOut,
    TabletTokenOut,
    TabletWaitingOut,
)
from service.api.views import pairing_out, sheet_out
from service.auth import Experimenter, Tablet, limits_for
from service.deps import get_db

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


@router.get("/tablet/next", response_model=TabletNextOut)
def next_questionnaire(actor: Tablet, db: Session = Depends(get_db)) -> TabletNextOut:
    """``waiting``, or the questionnaire of this session's trial that awaits a response.

    Never names the planner: the participant must stay blind to it (a late rating names the
    condition's blinded code, see :func:`service.answer_sheets.rating_prompt`). In a two-person
    trial the tablet asks each respondent in turn, and ``respondent_label`` says whose sheet it
    is (``respondent``, the code, is what the tablet sends back with the answers).
    """
    session_id = actor.session_id
    assert session_id is not None, "a tablet actor always names its session"
    sheet = next_sheet(db, session_id)
    if sheet is None:
        return TabletWaitingOut(state="waiting", session_id=session_id)
    return sheet_out(sheet)
