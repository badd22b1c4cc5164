"""Browser sessions: a signed cookie naming a server-side login session, and its CSRF token.

The cookie holds ``{"sid": random session id or None, "csrf": random token}`` signed with
``settings.signing_key`` (itsdangerous). The session itself is a row of ``login_session``
(only the id's SHA-256 is stored): logging out, an administrator, or disabling the account ends
it on the server, so an old copy of the cookie no longer logs in; it also ends after
``NAVSTUDY_SESSION_IDLE_S`` without a request and ``NAVSTUDY_SESSION_MAX_S`` after the login
(see :mod:`service.auth`, which resolves the cookie's user).

Every visitor gets a CSRF token before logging in, so that even the login form carries one. A
request that changes something and is authenticated by the cookie must repeat the token: as the
``X-CSRF-Token`` header (fetch from the pages) or the ``csrf_token`` form field (HTML forms). A
cross-site page can make the browser send the cookie, but it cannot read the token, so it cannot
forge either.

The cookie is ``Secure`` (sent back over HTTPS only) whenever the request came over HTTPS:
directly, or through a TLS-terminating reverse proxy whose ``X-Forwarded-Proto`` uvicorn trusts
(``NAVSTUDY_FORWARDED_ALLOW_IPS``, see ``navstudy serve``); ``NAVSTUDY_COOKIE_SECURE=always``
forces it. A login also deletes a bounded batch of login sessions past their retention
(:func:`service.auth.prune_login_sessions`), so the table stays as small as a month of logins.
"""

from __future__ import annotations

import hmac
import secrets
from dataclasses import dataclass

from fastapi import HTTPException, Request, Response, status
from itsdangerous import BadSignature, URLSafeTimedSerializer
from sqlalchemy.orm import object_session
from sqlmodel import Session, select

from service import audit
from service.audit import Action
from service.auth import prune_login_sessions
from service.db.models import LoginSession, User
from service.db.rows import stored_id
from service.security import token_digest
from service.timestamps import utcnow

COOKIE = "navstudy_session"
CSRF_HEADER = "x-csrf-token"
MAX_AGE_S = 12 * 3600  # the cookie's own life; the server-side session decides (service.auth)
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


@dataclass
class BrowserSession:
    """What the cookie says; ``dirty`` means the response must (re)set the cookie."""

    sid: str | None
    csrf: str
    dirty: bool = False


def _serializer(request: Request) -> URLSafeTimedSerializer:
    return URLSafeTimedSerializer(request.app.state.settings.signing_key, salt="navstudy-session")


def browser_session(request: Request) -> BrowserSession:
    """The request's session (cached on the request); a fresh anonymous one if none is valid."""
    cached = getattr(request.state, "browser_session", None)
    if isinstance(cached, BrowserSession):
        return cached
    session = BrowserSession(None, secrets.token_urlsafe(24), dirty=True)
    raw = request.cookies.get(COOKIE)
    if raw:
        try:
            data = _serializer(request).loads(raw, max_age=MAX_AGE_S)
            sid = data.get("sid")
            session = BrowserSession(sid if isinstance(sid, str) else None, str(data["csrf"]))
        except (BadSignature, KeyError, TypeError, AttributeError):
            pass
    request.state.browser_session = session
    return session


def _db_of(request: Request, user: User | None = None) -> tuple[Session, bool]:
    db = object_session(user) if user is not None else None
    if isinstance(db, Session):
        return db, False
    return Session(request.app.state.engine, expire_on_commit=False), True


def start_session(request: Request, user: User) -> BrowserSession:
    """Log ``user`` in: a new server-side session and a new CSRF token (none seen before login
    is reused); the session this browser had before, if any, ends."""
    log_out(request, reason="replaced", record=False)
    sid = secrets.token_urlsafe(32)
    db, own = _db_of(request, user)
    try:
        login = LoginSession(user_id=stored_id(user), token_hash=token_digest(sid))
        db.add(login)
        db.flush()
        audit.record(db, user.username, Action.SESSION_STARTED, "user", user.id, session=login.id)
        prune_login_sessions(db, utcnow())
        db.commit()
    finally:
        if own:
            db.close()
    session = BrowserSession(sid, secrets.token_urlsafe(24), dirty=True)
    request.state.browser_session = session
    request.state.cookie_actor = False
    return session


def log_out(request: Request, reason: str = "logout", record: bool = True) -> BrowserSession:
    """Log out: the server-side session ends (an old copy of the cookie no longer logs in).

    ``reason`` is stored on the login session; a login replacing the browser's session calls
    this with ``record=False`` (its own audit event says so)."""
    old = browser_session(request) if COOKIE in request.cookies else None
    if old is not None and old.sid:
        db, _ = _db_of(request)
        with db:
            login = db.exec(
                select(LoginSession).where(LoginSession.token_hash == token_digest(old.sid))
            ).first()
            if login is not None and login.ended_at is None:
                login.ended_at = utcnow()
                login.end_reason = reason
                db.add(login)
                user = db.get(User, login.user_id)
                if record and user is not None:
                    audit.record(
                        db, user.username, Action.LOGOUT, "user", user.id, session=login.id
                    )
                db.commit()
    session = BrowserSession(None, secrets.token_urlsafe(24), dirty=True)
    request.state.browser_session = session
    request.state.cookie_actor = None
    return session


def cookie_secure(request: Request) -> bool:
    """Whether the cookie must be ``Secure``: the request came over HTTPS (uvicorn has already
    taken a trusted proxy's ``X-Forwarded-Proto`` into the scheme), or the lab forces it."""
    return request.app.state.settings.cookie_secure == "always" or request.url.scheme == "https"


def save_session(request: Request, response: Response) -> Response:
    """Write the cookie when the session is new or changed (HttpOnly, SameSite=Lax, Secure over
    HTTPS)."""
    session = browser_session(request)
    if session.dirty:
        value = _serializer(request).dumps({"sid": session.sid, "csrf": session.csrf})
        response.set_cookie(
            COOKIE,
            value,
            max_age=MAX_AGE_S,
            httponly=True,
            samesite="lax",
            path="/",
            secure=cookie_secure(request),
        )
    return response


def csrf_matches(request: Request, given: str | None) -> bool:
    if not given:
        return False
    return hmac.compare_digest(given, browser_session(request).csrf)


def require_csrf(request: Request, given: str | None) -> None:
    if not csrf_matches(request, given):
        raise HTTPException(
            status.HTTP_403_FORBIDDEN,
            "the form's security token is missing or out of date: reload the page and try again",
        )
