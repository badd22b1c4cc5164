"""The e-stop never waits for the shared worker threads; passwords hash on one core each, and
hashes made with older parameters are redone at the next login."""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import anyio
from argon2 import PasswordHasher
from fastapi.testclient import TestClient
from sqlmodel import Session, select

from service.app import create_app
from service.db.models import AuditEvent, User
from service.security import hash_password, needs_rehash
from service.settings import Settings
from testkit.api_client import PASSWORD, basic, create_accounts, token_of
from tests.service.estop_probes import FakeRobot

T = TypeVar("T")


def test_the_estop_answers_while_every_shared_worker_thread_is_taken(
    database_url: str, tmp_path: Path
) -> None:
    create_accounts(database_url)
    settings = Settings(data_dir=tmp_path / "data", database_url=database_url)
    with TestClient(create_app(settings)) as http:
        http.app.state.robot = FakeRobot()

        def take_all() -> list[object]:
            limiter = anyio.to_thread.current_default_thread_limiter()
            borrowers = [object() for _ in range(int(limiter.total_tokens))]
            for borrower in borrowers:
                limiter.acquire_on_behalf_of_nowait(borrower)
            return borrowers

        def give_back(borrowers: list[object]) -> None:
            limiter = anyio.to_thread.current_default_thread_limiter()
            for borrower in borrowers:
                limiter.release_on_behalf_of(borrower)

        borrowers = http.portal.call(_async_call, take_all)
        replies = []
        asking = threading.Thread(
            target=lambda: replies.append(
                http.post(
                    "/api/robots/jackal1/estop",
                    json={"engage": True},
                    headers={"Authorization": f"Bearer {token_of('exp')}"},
                )
            )
        )
        try:
            asking.start()
            asking.join(15)
            assert not asking.is_alive(), "the e-stop waited for the shared worker threads"
        finally:
            http.portal.call(_async_call, give_back, borrowers)
            asking.join(15)
        assert replies[0].status_code == 200, replies[0].text
        assert replies[0].json()["confirmed"] is True


async def _async_call(fn: Callable[..., T], *args: Any) -> T:
    """Call ``fn`` on the app's event loop (the thread limiter belongs to it)."""
    return fn(*args)


def test_new_hashes_take_one_lane_and_owasp_parameters() -> None:
    stored = hash_password("a long enough passphrase")
    assert stored.startswith("$argon2id$v=19$m=19456,t=2,p=1$")
    assert not needs_rehash(stored)
    assert needs_rehash(PasswordHasher().hash("made with the library's defaults"))


def test_a_hash_with_older_parameters_is_redone_at_login(database_url: str, tmp_path: Path) -> None:
    create_accounts(database_url)
    settings = Settings(data_dir=tmp_path / "data", database_url=database_url)
    with TestClient(create_app(settings)) as http:
        engine = http.app.state.engine
        with Session(engine) as db:
            user = db.exec(select(User).where(User.username == "exp")).one()
            user.password_hash = PasswordHasher().hash(PASSWORD)  # 64 MiB, 3 passes, 4 lanes
            db.add(user)
            db.commit()
        for _ in range(2):  # once rehashed, the new hash logs in as well
            reply = http.post("/api/auth/token", headers=basic("exp"), json={"name": "t"})
            assert reply.status_code == 201, reply.text
        with Session(engine) as db:
            user = db.exec(select(User).where(User.username == "exp")).one()
            assert user.password_hash.startswith("$argon2id$v=19$m=19456,t=2,p=1$")
            logins = db.exec(
                select(AuditEvent).where(AuditEvent.action == "login.ok").order_by(AuditEvent.id)
            ).all()
        assert [event.detail["rehashed"] for event in logins] == [True, False]
