"""What the e-stop tests hold the service to: a robot that only records when it was asked, the
database's write lock held by another connection, and the audit events the e-stop left."""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa
from sqlmodel import Session, select

from service.db.engine import make_engine
from service.db.models import AuditEvent


class FakeRobot:
    """Records when the e-stop was asked for."""

    def __init__(self) -> None:
        self.asked: list[datetime] = []

    def estop(self, robot_id: str, engage: bool) -> dict[str, Any]:
        self.asked.append(datetime.now(UTC))
        return {"robot_id": robot_id, "engage": engage, "confirmed": True}

    def snapshot(self, robot_id: str) -> dict[str, Any]:
        return {"robot_id": robot_id, "link": "up", "alive": True, "status": None}

    def close(self) -> None:
        pass


@contextmanager
def write_lock_held(database_url: str) -> Iterator[None]:
    """Another connection holds the write lock (SQLite) / locks the audit table (PostgreSQL)."""
    if database_url.startswith("sqlite"):
        holder = sqlite3.connect(database_url.removeprefix("sqlite:///"), isolation_level=None)
        holder.execute("BEGIN IMMEDIATE")
        try:
            yield
        finally:
            holder.execute("ROLLBACK")
            holder.close()
        return
    engine = make_engine(database_url)
    try:
        with engine.connect() as holder:
            holder.execute(sa.text("LOCK TABLE audit_event IN ACCESS EXCLUSIVE MODE"))
            yield
            holder.rollback()
    finally:
        engine.dispose()


def estop_audits(database_url: str) -> list[AuditEvent]:
    """The e-stop audit events stored so far, read on a connection of their own."""
    engine = make_engine(database_url)
    try:
        with Session(engine) as db:
            return list(db.exec(select(AuditEvent).where(AuditEvent.action == "robot.estop")))
    finally:
        engine.dispose()
