"""Browser sessions: a signed cookie naming the logged-in user, and its CSRF token.

The cookie holds ``{"uid": user id or None, "csrf": random token}`` signed with
``settings.signing_key`` (itsdangerous), so the server keeps no session table and a tampered
cookie is simply anonymous. Every visitor gets a CSRF token before logging in, so that even the
login form carries one. A request that changes something and is authenticated by the cookie must
repeat the token: as the ``X-CSRF-Token`` header (fetch from the pages) or the ``csrf_token``
form field (HTML forms). A cross-site page can make the browser send the cookie, but it cannot
read the token, so it cannot forge either.
"""

from __future__ import annotations

import hmac
import secrets
from dataclasses import dataclass

from fastapi import HTTPException, Request, Response, status
from itsdangerous import BadSignature, URLSafeTimedSerializer
from sqlmodel import Session

from service.auth import Actor
from service.db.models import User

COOKIE = "navstudy_session"
CSRF_HEADER = "x-csrf-token"
CSRF_FIELD = "csrf_token"
MAX_AGE_S = 12 * 3600  # one lab day; an experimenter logs in again the next morning
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


@dataclass
class BrowserSession:
    """What the cookie says; ``dirty`` means the response must (re)set the cookie."""

    user_id: int | None
    csrf: str
    dirty: bool = False


def _serializer(request: Request) -> URLSafeTimedSerializer:
    return URLSafeTimedSerializer(request.app.state.settings.signing_key, salt="navstudy-session")


def browser_session(request: Request) -> BrowserSession:
    """The request's session (cached on the request); a fresh anonymous one if none is valid."""
    cached = getattr(request.state, "browser_session", None)
    if cached is not None:
        return cached
    session = BrowserSession(None, secrets.token_urlsafe(24), dirty=True)
    raw = request.cookies.get(COOKIE)
    if raw:
        try:
            data = _serializer(request).loads(raw, max_age=MAX_AGE_S)
            session = BrowserSession(data.get("uid"), str(data["csrf"]))
        except (BadSignature, KeyError, TypeError, AttributeError):
            pass
    request.state.browser_session = session
    return session


def start_session(request: Request, user: User) -> BrowserSession:
    """Log ``user`` in with a new CSRF token (a token seen before login is not reused)."""
    session = BrowserSession(user.id, secrets.token_urlsafe(24), dirty=True)
    request.state.browser_session = session
    return session


def end_session(request: Request) -> BrowserSession:
    session = BrowserSession(None, secrets.token_urlsafe(24), dirty=True)
    request.state.browser_session = session
    return session


def save_session(request: Request, response: Response) -> Response:
    """Write the cookie when the session is new or changed (HttpOnly, SameSite=Lax)."""
    session = browser_session(request)
    if session.dirty:
        value = _serializer(request).dumps({"uid": session.user_id, "csrf": session.csrf})
        response.set_cookie(
            COOKIE, value, max_age=MAX_AGE_S, httponly=True, samesite="lax", path="/"
        )
    return response


def csrf_matches(request: Request, given: str | None) -> bool:
    expected = browser_session(request).csrf
    return bool(given) and hmac.compare_digest(given, expected)


def require_csrf(request: Request, given: str | None) -> None:
    if not csrf_matches(request, given):
        raise HTTPException(
            status.HTTP_403_FORBIDDEN,
            "the form's security token is missing or out of date: reload the page and try again",
        )


def logged_in_user(request: Request, db: Session) -> Actor | None:
    """The user the cookie names, if it is valid and the account still enabled."""
    if COOKIE not in request.cookies:
        return None
    session = browser_session(request)
    if session.user_id is None:
        return None
    user = db.get(User, session.user_id)
    if user is None or user.disabled:
        return None
    return Actor(name=user.username, role=user.role, user_id=user.id, via="cookie")


def cookie_actor(request: Request, db: Session) -> Actor | None:
    """The auth resolver for the JSON API called from the pages: a changing request must carry
    the CSRF header, else it is refused (403) rather than treated as anonymous."""
    actor = logged_in_user(request, db)
    if actor is not None and request.method not in SAFE_METHODS:
        require_csrf(request, request.headers.get(CSRF_HEADER))
    return actor
