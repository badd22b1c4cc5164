"""Who is asking: one dependency, :func:`caller`, resolves every request's :class:`Actor`.

It tries, in this order: an API token (``Authorization: Bearer nst_...``, via FastAPI's
``HTTPBearer``), a paired tablet's token (``X-Tablet-Token``), the browser's session cookie (a
row of ``login_session``: revocable, with idle and absolute time-outs; a changing request must
carry the CSRF header). HTTP Basic is accepted only where a password is traded for a token
(``POST /api/auth/token``), because every Basic request costs an argon2 hash.

Routers use the ``Annotated`` aliases: ``Caller`` (anyone authenticated), ``Staff`` (any user
account), ``Admin``, ``Experimenter``, ``Reader`` (experimenter or analyst), ``Tablet``; or
:func:`require` for another set of roles. An admin may do everything an experimenter or analyst
may.

Passwords are checked by :func:`login` (async: argon2 runs in the hash pool of
:mod:`service.login_limits`, never in the shared thread pool). It applies the per-address and
per-account lock-outs, verifies an unknown or disabled user against a dummy hash (same time as a
wrong password), and audits the outcome (a failure says the lock-out it started, if any).
Issuing and revoking a token is audited here too, so that every issuer leaves the same trace.

Time-outs (environment): ``NAVSTUDY_SESSION_IDLE_S`` (7200), ``NAVSTUDY_SESSION_MAX_S``
(43200, one lab day), ``NAVSTUDY_TOKEN_MAX_DAYS`` (365; default lifetime 90 days). Login
sessions are deleted ``NAVSTUDY_SESSION_RETENTION_DAYS`` (30) after they could last have been
used (see :func:`prune_login_sessions`).
"""

from __future__ import annotations

import weakref
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Annotated, Literal

import anyio
from fastapi import Depends, HTTPException, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import delete, update
from sqlalchemy.engine import Engine
from sqlmodel import Session, col, select

from service import audit
from service.audit import Action
from service.db.models import ApiToken, LoginSession, Role, StudySession, User
from service.db.rows import rows_changed, stored_id
from service.deps import get_db, on_priority_lane
from service.login_limits import Limits
from service.security import needs_rehash, new_token, rehash, token_digest, verify_or_dummy
from service.settings import env_int
from service.timestamps import as_utc, utcnow

GRANTS: dict[str, frozenset[str]] = {
    Role.admin: frozenset({"admin", "experimenter", "analyst"}),
    Role.experimenter: frozenset({"experimenter"}),
    Role.analyst: frozenset({"analyst"}),
    "tablet": frozenset({"tablet"}),
}
TABLET_HEADER = "x-tablet-token"


SESSION_IDLE = timedelta(seconds=env_int("NAVSTUDY_SESSION_IDLE_S", 7200))
SESSION_MAX = timedelta(seconds=env_int("NAVSTUDY_SESSION_MAX_S", 12 * 3600))
TOKEN_MAX_DAYS = env_int("NAVSTUDY_TOKEN_MAX_DAYS", 365)
SESSION_RETENTION = timedelta(days=env_int("NAVSTUDY_SESSION_RETENTION_DAYS", 30))
PRUNE_BATCH = 100
TOUCH_EVERY = timedelta(seconds=60)


Via = Literal["token", "cookie", "tablet"]
"""How a caller authenticated: an API token, the browser's session cookie, a paired tablet."""


@dataclass(frozen=True)
class Actor:
    """An authenticated caller: a user (by token or cookie) or a paired tablet."""

    name: str
    role: str
    user_id: int | None = None
    via: Via = "token"
    session_id: int | None = None
    token_id: int | None = None
    login_session_id: int | None = None

    def may(self, *roles: str) -> bool:
        return bool(GRANTS.get(self.role, frozenset()) & set(roles))


# --- the limits of this process, one per database engine ----------------------------------------

_limits: weakref.WeakKeyDictionary[Engine, Limits] = weakref.WeakKeyDictionary()


def limits_for(engine: Engine) -> Limits:
    """The login and pairing limits of the app on ``engine`` (in memory, this process only)."""
    limits = _limits.get(engine)
    if limits is None:
        limits = _limits.setdefault(engine, Limits())
    return limits


def use_limits(engine: Engine, limits: Limits) -> None:
    """Replace the limits (tests: a controllable clock)."""
    _limits[engine] = limits


# --- resolving the caller ------------------------------------------------------------------------


def token_actor(db: Session, token: str) -> Actor | None:
    row = db.exec(
        select(ApiToken, User)
        .join(User, col(User.id) == col(ApiToken.user_id))
        .where(col(ApiToken.token_hash) == token_digest(token.strip()))
    ).first()
    if row is None:
        return None
    api_token, user = row
    if api_token.revoked_at is not None or user.disabled:
        return None
    if as_utc(api_token.expires_at) <= utcnow():
        return None
    return Actor(
        name=user.username, role=user.role, user_id=user.id, via="token", token_id=api_token.id
    )


def tablet_actor(request: Request, db: Session) -> Actor | None:
    """A paired tablet: the token of an open session, else nobody."""
    token = request.headers.get(TABLET_HEADER, "").strip()
    if not token:
        return None
    query = select(StudySession).where(col(StudySession.tablet_token_hash) == token_digest(token))
    session = db.exec(query).first()
    if session is None or session.ended_at is not None:
        return None
    return Actor(
        name=f"tablet:session-{session.id}", role="tablet", via="tablet", session_id=session.id
    )


def session_expired(
    login: LoginSession, now: datetime
) -> Literal["ended", "expired", "idle"] | None:
    """Why a login session no longer counts (``ended``, ``idle``, ``expired``), or None."""
    if login.ended_at is not None:
        return "ended"
    if now - as_utc(login.created_at) >= SESSION_MAX:
        return "expired"
    if now - as_utc(login.last_seen_at) >= SESSION_IDLE:
        return "idle"
    return None


def logged_in_user(request: Request, db: Session) -> Actor | None:
    """The user of the request's cookie session, if the session is live and the account enabled
    (looked up once per request: the answer is kept on ``request.state``)."""
    from service.web import browser_session as cookies  # late: service.web imports this module

    if hasattr(request.state, "cookie_actor"):
        cached: Actor | None = request.state.cookie_actor
        return cached
    actor = None
    sid = cookies.browser_session(request).sid if cookies.COOKIE in request.cookies else None
    if sid:
        actor = _live_login(db, sid)
    request.state.cookie_actor = actor
    return actor


def _live_login(db: Session, sid: str) -> Actor | None:
    """The user of the login session ``sid`` if it is live and the account enabled; its
    ``last_seen_at`` is moved on (at most every :data:`TOUCH_EVERY`)."""
    row = db.exec(
        select(LoginSession, User)
        .join(User, col(User.id) == col(LoginSession.user_id))
        .where(col(LoginSession.token_hash) == token_digest(sid))
    ).first()
    now = utcnow()
    if row is None:
        return None
    login, user = row
    if user.disabled or session_expired(login, now) is not None:
        return None
    if now - as_utc(login.last_seen_at) >= TOUCH_EVERY:
        db.execute(
            update(LoginSession).where(col(LoginSession.id) == login.id).values(last_seen_at=now)
        )
        db.commit()
    return Actor(
        name=user.username,
        role=user.role,
        user_id=user.id,
        via="cookie",
        login_session_id=login.id,
    )


def cookie_actor(request: Request, db: Session) -> Actor | None:
    """The cookie's user for the JSON API: a changing request must carry the CSRF header, else
    it is refused (403) rather than treated as anonymous."""
    from service.web import browser_session as cookies  # late: service.web imports this module

    actor = logged_in_user(request, db)
    if actor is not None and request.method not in cookies.SAFE_METHODS:
        cookies.require_csrf(request, request.headers.get(cookies.CSRF_HEADER))
    return actor


_bearer = HTTPBearer(auto_error=False, description="an API token: nst_...")


def _resolve(
    request: Request, db: Session, bearer: HTTPAuthorizationCredentials | None
) -> Actor | None:
    actor = None
    if bearer is not None:
        actor = token_actor(db, bearer.credentials)
    if actor is None:
        actor = tablet_actor(request, db)
    if actor is None:
        actor = cookie_actor(request, db)
    return actor


async def caller(
    request: Request,
    db: Annotated[Session, Depends(get_db)],
    bearer: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> Actor:
    """The one dependency that says who is asking (401 when nobody is). The lookups run in a
    worker thread: the e-stop's own (:func:`service.deps.on_priority_lane`), else the shared
    pool."""
    gate = request.app.state.db_gate
    limiter = gate.priority_threads if on_priority_lane(request) else None
    actor = await anyio.to_thread.run_sync(_resolve, request, db, bearer, limiter=limiter)
    if actor is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "authentication required: send 'Authorization: Bearer <token>' or log in",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return actor


def require(*roles: str) -> Callable[[Actor], Awaitable[Actor]]:
    """A dependency that admits a caller holding any of ``roles`` (401 anonymous, 403 other)."""

    async def dependency(actor: Annotated[Actor, Depends(caller)]) -> Actor:  # no I/O: no thread
        if not actor.may(*roles):
            raise HTTPException(
                status.HTTP_403_FORBIDDEN,
                f"role {actor.role!r} may not do this (needs one of: {', '.join(roles)})",
            )
        return actor

    return dependency


Caller = Annotated[Actor, Depends(caller)]
Staff = Annotated[Actor, Depends(require(*Role))]
Admin = Annotated[Actor, Depends(require("admin"))]
Experimenter = Annotated[Actor, Depends(require("experimenter"))]
Reader = Annotated[Actor, Depends(require("experimenter", "analyst"))]
Tablet = Annotated[Actor, Depends(require("tablet"))]


# --- passwords -----------------------------------------------------------------------------------


def _find_user(db: Session, username: str) -> User | None:
    from service.users import valid_username

    try:
        if not valid_username(username):
            return None  # never sent to the database: NUL and friends break PostgreSQL queries
        return db.exec(select(User).where(col(User.username) == username)).first()
    finally:
        # Give the connection back before the hash: a flood of logins waiting for the hash pool
        # must not hold every connection of the engine's pool (the user stays loaded, detached).
        db.close()


def _outcome(
    db: Session,
    limits: Limits,
    address: str | None,
    via: str,
    username: str,
    user: User | None,
    ok: bool,
    rehashed: bool = False,
) -> User | None:
    if ok and user is not None and not user.disabled:
        limits.login_succeeded(username)
        if rehashed:  # made with older parameters: stored as new hashes are
            db.execute(
                update(User).where(col(User.id) == user.id).values(password_hash=user.password_hash)
            )
        audit.record(
            db,
            user.username,
            Action.LOGIN_OK,
            "user",
            user.id,
            address=address,
            via=via,
            rehashed=rehashed,
        )
        db.commit()
        db.close()  # the user stays loaded, detached
        return user
    locked = limits.login_failed(address, username)
    audit.record(
        db,
        "anonymous",
        Action.LOGIN_FAILED,
        "user",
        user.id if user else None,
        username=username.encode("unicode_escape").decode()[:64],
        address=address,
        via=via,
        locked_s=round(locked),
    )
    db.commit()
    return None


@asynccontextmanager
async def database(request: Request) -> AsyncIterator[Session]:
    """A database session as :func:`service.deps.get_db` gives one (whatever it waits for),
    for a route that must not hold one across a slow step (the hash of a login)."""
    made = get_db(request)
    db = await anext(made)
    try:
        yield db
    finally:
        await made.aclose()


async def login(request: Request, username: str, password: str) -> User | None:
    """The user whose password this is (detached), else None; audited; 429 during a lock-out or
    when the hash pool's queue is full.

    No database session or connection is held while the hash runs in the hash pool: a flood of
    logins waits there, holding neither a thread of the shared pool nor a database slot.
    """
    address = request.client.host if request.client else None
    via = "api" if request.url.path.startswith("/api/") else "form"
    limits = limits_for(request.app.state.engine)
    limits.check_login(address, username)
    async with database(request) as db:
        user = await run_in_threadpool(_find_user, db, username)
    usable = user if user is not None and not user.disabled else None
    stored = usable.password_hash if usable is not None else None
    ok = await limits.hashing.run(verify_or_dummy, stored, password)
    rehashed = False
    if ok and usable is not None and needs_rehash(usable.password_hash):
        usable.password_hash = await limits.hashing.run(rehash, password)
        rehashed = True
    async with database(request) as db:
        return await run_in_threadpool(
            _outcome, db, limits, address, via, username, user, ok, rehashed
        )


# --- tokens and sessions -------------------------------------------------------------------------


def issue_token(
    db: Session, user: User, name: str, actor: str, days: int | None = None
) -> tuple[str, ApiToken]:
    """A new token of ``user`` (the secret once, and its row), audited in ``db``'s transaction."""
    token = new_token()
    lifetime = timedelta(days=min(days or 90, TOKEN_MAX_DAYS))
    row = ApiToken(
        user_id=stored_id(user),
        name=name,
        token_hash=token_digest(token),
        expires_at=utcnow() + lifetime,
    )
    db.add(row)
    db.flush()
    audit.record(
        db, actor, Action.TOKEN_ISSUED, "user", user.id, token=row.id, name=name, days=lifetime.days
    )
    return token, row


def revoke_token(db: Session, row: ApiToken, actor: str) -> bool:
    """Revoke ``row`` (audited); False when it was revoked already."""
    if row.revoked_at is not None:
        return False
    row.revoked_at = utcnow()
    db.add(row)
    audit.record(db, actor, Action.TOKEN_REVOKED, "user", row.user_id, token=row.id)
    return True


def prune_login_sessions(db: Session, now: datetime, limit: int = PRUNE_BATCH) -> int:
    """Delete at most ``limit`` login sessions that began before ``SESSION_MAX`` plus
    ``SESSION_RETENTION`` ago (none of them can log in any more, and the audit trail keeps who
    logged in when); how many were deleted. Bounded, so a login that prunes stays quick."""
    cutoff = now - SESSION_MAX - SESSION_RETENTION
    old = select(LoginSession.id).where(col(LoginSession.created_at) < cutoff)
    ids = list(db.exec(old.order_by(col(LoginSession.id)).limit(limit)))
    if ids:
        db.execute(delete(LoginSession).where(col(LoginSession.id).in_(ids)))
        audit.record(
            db,
            audit.SYSTEM,
            Action.SESSIONS_PRUNED,
            "user",
            None,
            sessions=len(ids),
            before=cutoff.isoformat(),
        )
    return len(ids)


def end_user_sessions(db: Session, user_id: int, reason: str) -> int:
    """End every live login session of a user; how many ended."""
    return rows_changed(
        db,
        update(LoginSession)
        .where(col(LoginSession.user_id) == user_id, col(LoginSession.ended_at).is_(None))
        .values(ended_at=utcnow(), end_reason=reason),
    )


def revoke_user_tokens(db: Session, user_id: int) -> int:
    """Revoke every live API token of a user; how many were revoked."""
    return rows_changed(
        db,
        update(ApiToken)
        .where(col(ApiToken.user_id) == user_id, col(ApiToken.revoked_at).is_(None))
        .values(revoked_at=utcnow()),
    )
