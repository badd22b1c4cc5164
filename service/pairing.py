"""Pairing a participant tablet with a study session: one-time codes traded for a tablet token.

The console asks for a short code (shown with a QR code, valid for ``pairing_code_ttl_s``, ten
minutes by default); the tablet trades it once for a tablet token that authenticates it as role
``tablet`` for that session only (:func:`service.auth.tablet_actor`). Only the token's digest is
stored, and issuing a new code unpairs the tablet paired before.

Guessing is bounded (in memory, this process, :class:`service.login_limits.Limits`): an address
with ``NAVSTUDY_PAIRING_ADDRESS_FAILURES`` (10) wrong codes is refused (429, with back-off), and
after ``NAVSTUDY_PAIRING_GLOBAL_FAILURES`` (100) wrong codes from anywhere within an hour every
outstanding code is burned (the console issues a new one), so that no code can be guessed by
spreading tries over many addresses.
"""

from __future__ import annotations

import secrets
from datetime import UTC, datetime, timedelta
from typing import NamedTuple, cast

import qrcode
import qrcode.image.svg
from sqlalchemy import update
from sqlmodel import Session, col, select

from service import audit
from service.db.models import StudySession
from service.db.rows import rows_changed
from service.errors import Conflict, DomainError
from service.login_limits import Limits, TooManyAttempts
from service.security import token_digest
from service.studies import CODE_ALPHABET
from service.timestamps import as_utc

PAIRING_LENGTH = 6
TABLET_TOKEN_PREFIX = "ntt_"


class PairingRefused(DomainError):
    """401: the code cannot be traded (unknown, used, replaced, expired, or its session ended);
    the message says to ask the experimenter for a new one."""

    status_code = 401


class PairedTablet(NamedTuple):
    """What a tablet gets for its code: the token (shown once, never stored) and its session."""

    token: str
    session: StudySession


def normalize_code(code: str) -> str:
    """People type codes in lower case and with spaces or dashes; the stored form has neither."""
    return "".join(c for c in code.upper() if c.isalnum())


def qr_svg(text: str) -> str:
    """An inline SVG QR code (no image files, no CDN: it works on an offline lab network)."""
    image = qrcode.make(text, image_factory=qrcode.image.svg.SvgPathImage, box_size=10, border=2)
    return cast(str, image.to_string(encoding="unicode"))  # qrcode has no type information


def _new_pairing_code(db: Session) -> str:
    while True:
        code = "".join(secrets.choice(CODE_ALPHABET) for _ in range(PAIRING_LENGTH))
        clash = select(StudySession).where(StudySession.pairing_code == code)
        if db.exec(clash).first() is None:
            return code


def issue_code(db: Session, session: StudySession, ttl_s: int, actor: str) -> StudySession:
    """A new one-time pairing code for ``session``, valid for ``ttl_s``; the tablet paired
    before, if any, is unpaired (409 for a session that has ended)."""
    if session.ended_at is not None:
        raise Conflict(f"session {session.id} has ended; open a new session to pair a tablet")
    session.pairing_code = _new_pairing_code(db)
    session.pairing_expires_at = datetime.now(UTC) + timedelta(seconds=ttl_s)
    session.tablet_token_hash = None
    db.add(session)
    audit.record(db, actor, "tablet.code_issued", "session", session.id, study_id=session.study_id)
    return session


def _minutes(seconds: int) -> str:
    return f"{seconds // 60} minutes" if seconds % 60 == 0 else f"{seconds} s"


def _refuse_locked_address(limits: Limits, address: str) -> None:
    wait = limits.pairing_addresses.retry_after(address)
    if wait > 0:
        raise TooManyAttempts(
            f"too many wrong pairing codes from this tablet: try again in {int(wait) + 1} s",
            retry_after_s=wait,
        )


def _session_with_code(db: Session, code: str) -> StudySession | None:
    if len(code) != PAIRING_LENGTH:
        return None
    return db.exec(select(StudySession).where(StudySession.pairing_code == code)).first()


def _wrong_code(db: Session, limits: Limits, address: str) -> None:
    """Count a wrong code; past the global bound every outstanding code is burned (committed
    here, since the request itself fails) and the tablet is told so (429)."""
    limits.pairing_addresses.fail(address)
    if limits.pairing_failures.fail("all") > 0:
        burned = rows_changed(
            db,
            update(StudySession)
            .where(col(StudySession.pairing_code).is_not(None))
            .values(pairing_code=None, pairing_expires_at=None),
        )
        limits.pairing_failures.reset("all")
        audit.record(db, "tablet", "tablet.codes_burned", "session", None, codes=burned)
        db.commit()
        raise TooManyAttempts(
            "too many wrong pairing codes: every outstanding code is void, "
            "ask the experimenter for a new one",
            retry_after_s=1,
        )


def pair_tablet(db: Session, limits: Limits, address: str, code: str, ttl_s: int) -> PairedTablet:
    """Trade a pairing code, as the tablet at ``address`` typed it, for a tablet token; the code
    is spent. A wrong or expired code counts against the address and against all (see above)."""
    _refuse_locked_address(limits, address)
    session = _session_with_code(db, normalize_code(code))
    if session is None or session.ended_at is not None:
        _wrong_code(db, limits, address)
        raise PairingRefused(
            "this pairing code is not valid (used, replaced, or its session ended): "
            "ask the experimenter for the code shown on the console"
        )
    expires = session.pairing_expires_at
    if expires is None or as_utc(expires) <= datetime.now(UTC):
        _wrong_code(db, limits, address)
        raise PairingRefused(
            f"code: this pairing code has expired (codes last {_minutes(ttl_s)}): "
            "ask the experimenter for a new one"
        )
    token = TABLET_TOKEN_PREFIX + secrets.token_urlsafe(32)
    session.pairing_code = None
    session.pairing_expires_at = None
    session.tablet_token_hash = token_digest(token)
    db.add(session)
    audit.record(db, "tablet", "tablet.paired", "session", session.id, study_id=session.study_id)
    return PairedTablet(token, session)
