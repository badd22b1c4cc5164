"""Accounts, tokens and sessions.

``POST /api/auth/token`` trades HTTP Basic credentials for an API token (login limits and the
hash pool of :mod:`service.login_limits` apply); tokens expire, their owner or an admin lists and
revokes them. Admins create, disable, enable users, set passwords and roles and end a user's
sessions. The changes and their audit events are :mod:`service.users`' and :mod:`service.auth`'s.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.security import HTTPBasic, HTTPBasicCredentials
from pydantic import BaseModel, ConfigDict, Field
from sqlmodel import Session, col, select

from service import auth, users
from service.api.params import RowId
from service.api.schemas import (
    CallerOut,
    SessionsEndedOut,
    TokenListed,
    TokenOut,
    UserCreate,
    UserOut,
)
from service.auth import Admin, Caller, Staff
from service.db.models import ApiToken, User
from service.db.rows import stored_id
from service.deps import get_db
from service.errors import FieldError, NotFound
from service.timestamps import utc_iso

router = APIRouter(prefix="/api", tags=["accounts"])
Db = Annotated[Session, Depends(get_db)]
_basic = HTTPBasic(auto_error=False, realm="navstudy")
BASIC_CHALLENGE = {"WWW-Authenticate": 'Basic realm="navstudy"'}


class TokenRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(default="api", min_length=1, max_length=64)
    expires_in_days: int = Field(default=90, ge=1, le=auth.TOKEN_MAX_DAYS)


class TokenIssued(TokenOut):
    id: int
    name: str
    expires_at: str


class PasswordChange(BaseModel):
    model_config = ConfigDict(extra="forbid")
    password: str


class RoleChange(BaseModel):
    model_config = ConfigDict(extra="forbid")
    role: str


def _token_listed(row: ApiToken, username: str) -> TokenListed:
    return TokenListed(
        id=stored_id(row),
        name=row.name,
        username=username,
        created_at=row.created_at,
        expires_at=row.expires_at,
        revoked_at=row.revoked_at,
    )


@router.post("/auth/token", response_model=TokenIssued, status_code=201)
async def create_token(
    request: Request,
    credentials: Annotated[HTTPBasicCredentials | None, Depends(_basic)],
    body: TokenRequest | None = None,
) -> TokenIssued:
    """Exchange HTTP Basic credentials for an API token (shown once, stored hashed)."""
    if credentials is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "send the username and password with HTTP Basic authentication",
            headers=BASIC_CHALLENGE,
        )
    body = body or TokenRequest()
    users.check_token_name(body.name)
    user = await auth.login(request, credentials.username, credentials.password)
    if user is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "unknown user or wrong password", headers=BASIC_CHALLENGE
        )

    def issue(db: Session) -> tuple[str, ApiToken]:
        token, row = auth.issue_token(db, user, body.name, user.username, body.expires_in_days)
        db.commit()
        return token, row

    async with auth.database(request) as db:
        token, row = await run_in_threadpool(issue, db)
    return TokenIssued(
        token=token,
        username=user.username,
        role=user.role,
        id=row.id,
        name=row.name,
        expires_at=utc_iso(row.expires_at),
    )


@router.delete("/auth/token", status_code=204)
def delete_token(actor: Staff, db: Db) -> None:
    """Revoke the bearer token this request was made with."""
    row = db.get(ApiToken, actor.token_id) if actor.token_id else None
    if row is not None and auth.revoke_token(db, row, actor.name):
        db.commit()


@router.get("/auth/tokens", response_model=list[TokenListed])
def list_tokens(actor: Staff, db: Db, username: str | None = None) -> list[TokenListed]:
    """The caller's tokens (an admin: anyone's, with ``?username=``); never the token itself."""
    query = select(ApiToken, User).join(User, col(User.id) == col(ApiToken.user_id))
    if username is not None and username != actor.name:
        if not actor.may("admin"):
            raise HTTPException(status.HTTP_403_FORBIDDEN, "only an admin lists others' tokens")
        query = query.where(col(User.id) == users.get_user(db, username).id)
    elif username is None and actor.may("admin"):
        pass
    else:
        query = query.where(col(ApiToken.user_id) == actor.user_id)
    rows = db.exec(query.order_by(col(ApiToken.id)))
    return [_token_listed(token, user.username) for token, user in rows]


@router.delete("/auth/tokens/{token_id}", status_code=204)
def revoke_token_by_id(token_id: RowId, actor: Staff, db: Db) -> None:
    """Revoke one token: its owner or an admin."""
    row = db.get(ApiToken, token_id)
    if row is None or (row.user_id != actor.user_id and not actor.may("admin")):
        raise NotFound(f"no token {token_id} of yours")
    if auth.revoke_token(db, row, actor.name):
        db.commit()


@router.get("/me", response_model=CallerOut)
def me(actor: Caller) -> CallerOut:
    """Who is asking: a user by token or cookie, or a paired tablet."""
    return CallerOut(name=actor.name, role=actor.role, via=actor.via)


@router.get("/users", response_model=list[UserOut])
def list_users(_: Admin, db: Db) -> list[User]:
    return users.list_users(db)


@router.post("/users", response_model=UserOut, status_code=201)
def add_user(body: UserCreate, actor: Admin, db: Db) -> User:
    user = users.create_user(db, body.username, body.password, body.role, actor.name)
    db.commit()
    db.refresh(user)
    return user


@router.post("/users/{username}/password", response_model=UserOut)
def change_password(username: str, body: PasswordChange, actor: Admin, db: Db) -> User:
    """Set a user's password (their login sessions end)."""
    user = users.set_password(db, users.get_user(db, username), body.password, actor.name)
    db.commit()
    return user


def _not_self(user: User, actor: auth.Actor, what: str) -> None:
    """An admin who locked themselves out might leave the lab with no admin at all."""
    if user.id == actor.user_id:
        raise FieldError(["username"], f"an admin may not {what} their own account")


def _set_disabled(username: str, disabled: bool, actor: auth.Actor, db: Session) -> User:
    user = users.get_user(db, username)
    if disabled:
        _not_self(user, actor, "disable")
    users.set_disabled(db, user, disabled, actor.name)
    db.commit()
    return user


@router.post("/users/{username}/disable", response_model=UserOut)
def disable_user(username: str, actor: Admin, db: Db) -> User:
    """Disable an account: its sessions end and its tokens are revoked."""
    return _set_disabled(username, True, actor, db)


@router.post("/users/{username}/enable", response_model=UserOut)
def enable_user(username: str, actor: Admin, db: Db) -> User:
    return _set_disabled(username, False, actor, db)


@router.post("/users/{username}/role", response_model=UserOut)
def change_role(username: str, body: RoleChange, actor: Admin, db: Db) -> User:
    """Give a user another role (from their next request on)."""
    user = users.get_user(db, username)
    if body.role != user.role:
        _not_self(user, actor, "change the role of")
    users.set_role(db, user, body.role, actor.name)
    db.commit()
    return user


@router.delete("/users/{username}/sessions", response_model=SessionsEndedOut)
def end_sessions(username: str, actor: Admin, db: Db) -> SessionsEndedOut:
    """End every browser session of a user (they log in again)."""
    user = users.get_user(db, username)
    ended = users.end_sessions(db, user, actor.name)
    db.commit()
    return SessionsEndedOut(username=user.username, sessions_ended=ended)
