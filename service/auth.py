"""Who is asking: API tokens for scripts (``Authorization: Bearer nst_...``) and roles.

Every endpoint but the health check depends on :func:`require`; an admin may do everything an
experimenter or analyst may. The browser pages add a cookie-based identity on top of the same
:class:`Actor` (see ``service.web``), so the API and the pages share one permission check.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime

from fastapi import Depends, HTTPException, Request, status
from sqlmodel import Session, select

from service.db.models import ApiToken, Role, User
from service.deps import get_db
from service.security import new_token, token_digest, verify_password

GRANTS: dict[str, frozenset[str]] = {
    Role.admin: frozenset({"admin", "experimenter", "analyst"}),
    Role.experimenter: frozenset({"experimenter"}),
    Role.analyst: frozenset({"analyst"}),
    "tablet": frozenset({"tablet"}),
}


@dataclass(frozen=True)
class Actor:
    """An authenticated caller: a user (by token or cookie) or a paired tablet."""

    name: str
    role: str
    user_id: int | None = None
    via: str = "token"
    session_id: int | None = None

    def may(self, *roles: str) -> bool:
        return bool(GRANTS.get(self.role, frozenset()) & set(roles))


ActorResolver = Callable[[Request, Session], "Actor | None"]
_resolvers: list[ActorResolver] = []


def add_resolver(resolver: ActorResolver) -> None:
    """Register another way to authenticate (the pages' cookies, the tablet's token)."""
    if resolver not in _resolvers:
        _resolvers.append(resolver)


def bearer_actor(request: Request, db: Session) -> Actor | None:
    header = request.headers.get("authorization", "")
    scheme, _, token = header.partition(" ")
    if scheme.lower() != "bearer" or not token:
        return None
    row = db.exec(
        select(ApiToken, User)
        .join(User, User.id == ApiToken.user_id)
        .where(ApiToken.token_hash == token_digest(token.strip()))
    ).first()
    if row is None:
        return None
    api_token, user = row
    if api_token.revoked_at is not None or user.disabled:
        return None
    return Actor(name=user.username, role=user.role, user_id=user.id, via="token")


add_resolver(bearer_actor)


def authenticate(request: Request, db: Session) -> Actor | None:
    for resolver in _resolvers:
        actor = resolver(request, db)
        if actor is not None:
            return actor
    return None


def require(*roles: str) -> Callable[..., Actor]:
    """A dependency that admits an actor holding any of ``roles`` (401 anonymous, 403 other)."""

    def dependency(request: Request, db: Session = Depends(get_db)) -> Actor:
        actor = authenticate(request, db)
        if actor is None:
            raise HTTPException(
                status.HTTP_401_UNAUTHORIZED,
                "authentication required: send 'Authorization: Bearer <token>' or log in",
                headers={"WWW-Authenticate": "Bearer"},
            )
        if not actor.may(*roles):
            raise HTTPException(
                status.HTTP_403_FORBIDDEN,
                f"role {actor.role!r} may not do this (needs one of: {', '.join(roles)})",
            )
        return actor

    return dependency


def check_credentials(db: Session, username: str, password: str) -> User | None:
    user = db.exec(select(User).where(User.username == username)).first()
    if user is None or user.disabled or not verify_password(user.password_hash, password):
        return None
    return user


def issue_token(db: Session, user: User, name: str) -> str:
    token = new_token()
    db.add(ApiToken(user_id=user.id, name=name, token_hash=token_digest(token)))
    return token


def revoke_token(db: Session, token: str) -> bool:
    row = db.exec(select(ApiToken).where(ApiToken.token_hash == token_digest(token))).first()
    if row is None or row.revoked_at is not None:
        return False
    row.revoked_at = datetime.now(UTC)
    db.add(row)
    return True
