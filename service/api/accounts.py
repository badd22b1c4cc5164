"""Tokens and users: ``POST /api/auth/token`` trades a username and password for a token."""

from __future__ import annotations

import base64
import binascii

from fastapi import APIRouter, Depends, HTTPException, Request, status
from sqlmodel import Session, select

from service import audit
from service.api.schemas import TokenOut, TokenRequest, UserCreate, UserOut
from service.auth import Actor, check_credentials, issue_token, require, revoke_token
from service.db.models import User
from service.deps import get_db
from service.users import create_user

router = APIRouter(prefix="/api", tags=["accounts"])


def _basic_credentials(request: Request) -> tuple[str, str]:
    header = request.headers.get("authorization", "")
    scheme, _, encoded = header.partition(" ")
    try:
        if scheme.lower() != "basic":
            raise ValueError
        username, _, password = base64.b64decode(encoded).decode().partition(":")
    except (ValueError, binascii.Error, UnicodeDecodeError):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "send the username and password with HTTP Basic authentication",
            headers={"WWW-Authenticate": 'Basic realm="navstudy"'},
        ) from None
    return username, password


@router.post("/auth/token", response_model=TokenOut, status_code=201)
def create_token(
    request: Request, body: TokenRequest | None = None, db: Session = Depends(get_db)
) -> TokenOut:
    """Exchange HTTP Basic credentials for an API token (shown once, stored hashed)."""
    username, password = _basic_credentials(request)
    user = check_credentials(db, username, password)
    if user is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "unknown user or wrong password",
            headers={"WWW-Authenticate": 'Basic realm="navstudy"'},
        )
    name = body.name if body else "api"
    token = issue_token(db, user, name)
    audit.record(db, user.username, "token.issued", "user", user.id, name=name)
    db.commit()
    return TokenOut(token=token, username=user.username, role=user.role)


@router.delete("/auth/token", status_code=204)
def delete_token(
    request: Request,
    actor: Actor = Depends(require("admin", "experimenter", "analyst")),
    db: Session = Depends(get_db),
) -> None:
    """Revoke the bearer token this request was made with."""
    token = request.headers.get("authorization", "").partition(" ")[2].strip()
    if revoke_token(db, token):
        audit.record(db, actor.name, "token.revoked", "user", actor.user_id)
        db.commit()


@router.get("/me")
def me(actor: Actor = Depends(require("admin", "experimenter", "analyst", "tablet"))) -> dict:
    return {"name": actor.name, "role": actor.role, "via": actor.via}


@router.get("/users", response_model=list[UserOut])
def list_users(_: Actor = Depends(require("admin")), db: Session = Depends(get_db)) -> list[User]:
    return list(db.exec(select(User).order_by(User.id)))


@router.post("/users", response_model=UserOut, status_code=201)
def add_user(
    body: UserCreate, actor: Actor = Depends(require("admin")), db: Session = Depends(get_db)
) -> User:
    user = create_user(db, body.username, body.password, body.role, actor.name)
    db.commit()
    db.refresh(user)
    return user
