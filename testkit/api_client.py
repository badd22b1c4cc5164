"""A thin client for the JSON API used by the service tests (and the end-to-end tests)."""

from __future__ import annotations

import base64
from dataclasses import dataclass
from functools import cache
from typing import Any

import httpx
from sqlmodel import Session

from service.db.engine import make_engine, upgrade
from service.db.models import ApiToken, User
from service.db.rows import stored_id
from service.security import hash_password, token_digest

PASSWORD = "correct-horse-battery"
ACCOUNTS = (("admin", "admin"), ("exp", "experimenter"), ("ana", "analyst"))


@cache
def _password_hash() -> str:
    """Hashed once per run: argon2 is slow on purpose, and every test needs three accounts."""
    return hash_password(PASSWORD)


def token_of(username: str) -> str:
    return f"nst_test-token-of-{username}"


def create_accounts(database_url: str, accounts: tuple[tuple[str, str], ...] = ACCOUNTS) -> None:
    """The admin, experimenter and analyst every test study needs (or ``accounts``, pairs of
    username and role), each with an API token (:func:`token_of`) and the password PASSWORD."""
    engine = make_engine(database_url)
    upgrade(engine)
    with Session(engine) as db:
        for name, role in accounts:
            user = User(username=name, password_hash=_password_hash(), role=role)
            db.add(user)
            db.flush()
            db.add(
                ApiToken(
                    user_id=stored_id(user), name="tests", token_hash=token_digest(token_of(name))
                )
            )
        db.commit()
    engine.dispose()


def basic(username: str, password: str = PASSWORD) -> dict[str, str]:
    raw = base64.b64encode(f"{username}:{password}".encode()).decode()
    return {"Authorization": f"Basic {raw}"}


@dataclass
class Api:
    """Calls as one user; ``check`` asserts the expected status and returns the JSON body."""

    http: httpx.Client
    token: str

    @classmethod
    def login(cls, http: httpx.Client, username: str) -> Api:
        """Log in through the API (what scripts do)."""
        reply = http.post("/api/auth/token", headers=basic(username), json={"name": "tests"})
        assert reply.status_code == 201, reply.text
        return cls(http, reply.json()["token"])

    @classmethod
    def as_user(cls, http: httpx.Client, username: str) -> Api:
        """Use the token :func:`create_accounts` stored, without an argon2 round per test."""
        return cls(http, token_of(username))

    def call(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        headers = {"Authorization": f"Bearer {self.token}", **kwargs.pop("headers", {})}
        return self.http.request(method, path, headers=headers, **kwargs)

    def check(self, method: str, path: str, status: int = 200, **kwargs: Any) -> Any:
        reply = self.call(method, path, **kwargs)
        assert reply.status_code == status, f"{method} {path}: {reply.status_code} {reply.text}"
        if reply.content and reply.headers.get("content-type", "").startswith("application/json"):
            return reply.json()
        return reply.text


def add_members(admin: Api, study_id: int, *usernames: str) -> None:
    """Make users members of a study (only members, and admins, see a study)."""
    for username in usernames:
        admin.check("POST", f"/api/studies/{study_id}/members", 201, json={"username": username})
