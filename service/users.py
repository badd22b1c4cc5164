"""Accounts: creating, changing, disabling and listing users (CLI and admin API), audited.

Each change is one function here, which the API and ``navstudy user ...`` both call, so either
way leaves the same audit event (``actor`` is the admin's name, or ``cli``).

Usernames and token names are matched whole (``re.fullmatch``: no trailing newline), and text
with NUL or other control characters is refused naming the field (it would break PostgreSQL).
Disabling a user, or changing their password, ends their login sessions; disabling also revokes
their API tokens. A new role takes effect at the user's next request (sessions and tokens name
the user, not the role).
"""

from __future__ import annotations

import re

from sqlmodel import Session, col, select

from service import audit
from service.audit import Action
from service.auth import end_user_sessions, revoke_user_tokens
from service.db.models import Role, User
from service.db.rows import stored_id
from service.errors import FieldError, NotFound
from service.security import hash_password
from service.text_rules import control_problem

USERNAME = re.compile(r"[a-z0-9][a-z0-9._-]{1,63}")
TOKEN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9 ._:@-]{0,63}")


def valid_username(username: str) -> bool:
    return USERNAME.fullmatch(username) is not None


def check_text(field: str, value: str) -> str:
    """The one text rule (:mod:`service.text_rules`) for values checked outside a request
    model: 422 naming ``field``."""
    problem = control_problem(value)
    if problem is not None:
        raise FieldError([field], problem)
    return value


def check_username(username: str, field: str = "username") -> str:
    check_text(field, username)
    if not valid_username(username):
        raise FieldError([field], "must be 2-64 characters of a-z, 0-9, '.', '_' or '-'")
    return username


def check_token_name(name: str) -> str:
    check_text("name", name)
    if TOKEN_NAME.fullmatch(name) is None:
        raise FieldError(
            ["name"], "must be 1-64 characters of letters, digits, space, '.', '_', ':', '@', '-'"
        )
    return name


def _hash(password: str, username: str) -> str:
    try:
        return hash_password(password, username)
    except ValueError as exc:
        raise FieldError(["password"], str(exc).split(": ", 1)[1]) from exc


def get_user(db: Session, username: str) -> User:
    user = None
    if valid_username(username):
        user = db.exec(select(User).where(col(User.username) == username)).first()
    if user is None:
        raise NotFound(f"no user {username.encode('unicode_escape').decode()!r}")
    return user


def check_role(role: str) -> str:
    if role not in {r.value for r in Role}:
        raise FieldError(["role"], f"must be one of {[r.value for r in Role]}")
    return role


def create_user(db: Session, username: str, password: str, role: str, actor: str) -> User:
    check_username(username)
    check_role(role)
    if db.exec(select(User).where(col(User.username) == username)).first() is not None:
        raise FieldError(["username"], f"{username!r} exists already")
    user = User(username=username, password_hash=_hash(password, username), role=role)
    db.add(user)
    db.flush()
    audit.record(db, actor, Action.USER_CREATED, "user", user.id, username=username, role=role)
    return user


def set_password(db: Session, user: User, password: str, actor: str) -> User:
    """A new password; the user's login sessions end (their tokens stay, revoke them apart)."""
    user.password_hash = _hash(password, user.username)
    db.add(user)
    ended = end_user_sessions(db, stored_id(user), "password_changed")
    audit.record(db, actor, Action.USER_PASSWORD_CHANGED, "user", user.id, sessions_ended=ended)
    return user


def set_disabled(db: Session, user: User, disabled: bool, actor: str) -> User:
    """Disable (sessions end, tokens are revoked) or enable an account."""
    user.disabled = disabled
    db.add(user)
    if disabled:
        sessions = end_user_sessions(db, stored_id(user), "disabled")
        tokens = revoke_user_tokens(db, stored_id(user))
        audit.record(
            db, actor, Action.USER_DISABLED, "user", user.id, sessions_ended=sessions, tokens=tokens
        )
    else:
        audit.record(db, actor, Action.USER_ENABLED, "user", user.id)
    return user


def set_role(db: Session, user: User, role: str, actor: str) -> User:
    """Give ``user`` another role (audited with the old one)."""
    check_role(role)
    if role != user.role:
        old, user.role = user.role, role
        db.add(user)
        audit.record(db, actor, Action.USER_ROLE_CHANGED, "user", user.id, role=role, was=old)
    return user


def end_sessions(db: Session, user: User, actor: str) -> int:
    """End every browser session of ``user`` (they log in again); how many ended."""
    ended = end_user_sessions(db, stored_id(user), "ended_by_admin")
    audit.record(db, actor, Action.USER_SESSIONS_ENDED, "user", user.id, sessions=ended)
    return ended


def list_users(db: Session) -> list[User]:
    return list(db.exec(select(User).order_by(col(User.id))))
