"""Accounts: creating users (CLI and admin API) with audited, validated input."""

from __future__ import annotations

import re

from sqlmodel import Session, select

from service import audit
from service.db.models import Role, User
from service.errors import FieldError
from service.security import hash_password

USERNAME = re.compile(r"^[a-z0-9][a-z0-9._-]{1,63}$")


def create_user(db: Session, username: str, password: str, role: str, actor: str) -> User:
    if not USERNAME.match(username):
        raise FieldError(["username"], "must be 2-64 characters of a-z, 0-9, '.', '_' or '-'")
    if role not in {r.value for r in Role}:
        raise FieldError(["role"], f"must be one of {[r.value for r in Role]}")
    if db.exec(select(User).where(User.username == username)).first() is not None:
        raise FieldError(["username"], f"{username!r} exists already")
    try:
        password_hash = hash_password(password)
    except ValueError as exc:
        raise FieldError(["password"], str(exc).split(": ", 1)[1]) from exc
    user = User(username=username, password_hash=password_hash, role=role)
    db.add(user)
    db.flush()
    audit.record(db, actor, "user.created", "user", user.id, username=username, role=role)
    return user
