"""Study sessions: a participant's sittings, opened and closed by the experimenter.

A session groups the trials a participant runs in one sitting, and is what a tablet pairs with
(:mod:`service.pairing`). A participant has at most one open session (``ended_at`` unset); the
API, the console's pages and the trials all ask "which is the participant's open session"
through :func:`open_session_of` (or :func:`open_sessions_of` for a page listing many), so the
question has one answer. Every opening and closing is in the audit log.

Like the other domain modules, these functions add to the caller's transaction and never
commit: the router or page commits once the whole request has succeeded.
"""

from __future__ import annotations

from collections.abc import Collection
from datetime import UTC, datetime

from sqlmodel import Session, col, select
from sqlmodel.sql.expression import SelectOfScalar

from service import audit
from service.db.models import Participant, StudySession
from service.db.rows import stored_id
from service.errors import Conflict


def _open_sessions() -> SelectOfScalar[StudySession]:
    """The sessions that have not ended, newest first (a query, to be narrowed)."""
    return (
        select(StudySession)
        .where(col(StudySession.ended_at).is_(None))
        .order_by(col(StudySession.id).desc())
    )


def open_session_of(db: Session, participant_id: int) -> StudySession | None:
    """The participant's open session (the newest, should there ever be two), or None."""
    query = _open_sessions().where(StudySession.participant_id == participant_id)
    return db.exec(query).first()


def open_sessions_of(db: Session, participant_ids: Collection[int]) -> dict[int, StudySession]:
    """Participant id -> their open session, for many participants in one query (a page's
    table); a participant with none is absent."""
    query = _open_sessions().where(col(StudySession.participant_id).in_(participant_ids))
    found: dict[int, StudySession] = {}
    for session in db.exec(query):
        found.setdefault(session.participant_id, session)  # newest first: the first one wins
    return found


def open_session(db: Session, participant: Participant, actor: str) -> StudySession:
    """Open a session (a sitting) for ``participant``: 409 if they have withdrawn or already
    have an open one."""
    if participant.withdrawn_at is not None:
        raise Conflict(f"participant {participant.code} has withdrawn")
    if open_session_of(db, stored_id(participant)) is not None:
        raise Conflict(f"participant {participant.code} already has an open session")
    session = StudySession(
        study_id=participant.study_id, participant_id=stored_id(participant), created_by=actor
    )
    db.add(session)
    db.flush()
    audit.record(db, actor, "session.opened", "session", session.id, study_id=session.study_id)
    return session


def close_session(db: Session, session: StudySession, actor: str) -> StudySession:
    """End ``session`` (409 if it has ended already): its tablet is unpaired and an unused
    pairing code is void, so nothing reaches the session afterwards."""
    if session.ended_at is not None:
        raise Conflict(f"session {session.id} has ended already")
    session.ended_at = datetime.now(UTC)
    session.tablet_token_hash = None
    session.pairing_code = None
    db.add(session)
    audit.record(db, actor, "session.ended", "session", session.id, study_id=session.study_id)
    return session
