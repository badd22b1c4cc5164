"""Engine creation for SQLite (WAL, foreign keys on) and PostgreSQL (psycopg 3), and migrations.

SQLite is the laptop default and must behave like the lab's PostgreSQL where data safety is
concerned: foreign keys enforced, concurrent readers while a write is in progress (WAL), and a
busy timeout instead of "database is locked" errors under a tablet's retries. An acknowledged
response survives a power loss: ``synchronous=FULL`` syncs the WAL on every commit (the cost is
measured in ``bench/bench_abuse.py``), and the file is created readable by its owner only.

The pool holds ``pool_size`` connections and never more: the service sizes it to its database
slots (``service.limits.DatabaseGate``), so a checkout never waits for another request's.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.engine.interfaces import DBAPIConnection
from sqlalchemy.pool import ConnectionPoolEntry

MIGRATIONS = Path(__file__).with_name("migrations")


def _sqlite_pragmas(dbapi_connection: DBAPIConnection, _record: ConnectionPoolEntry) -> None:
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute("PRAGMA synchronous=FULL")
    cursor.execute("PRAGMA busy_timeout=10000")
    cursor.close()


def _create_private(path: Path) -> None:
    """Create the database file 0600 (SQLite gives its -wal and -shm files the same mode)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    os.close(os.open(path, os.O_CREAT | os.O_RDWR, 0o600))
    os.chmod(path, 0o600)


def make_engine(url: str, pool_size: int | None = None) -> Engine:
    """An engine for ``url``; creates the SQLite file (0600) and its folder when needed.

    ``pool_size`` fixes the pool at that many connections, no overflow, and a checkout that
    still finds none waits 30 s at most.
    """
    parsed = make_url(url)
    pool: dict[str, Any] = {}
    if pool_size is not None:
        pool = {"pool_size": pool_size, "max_overflow": 0, "pool_timeout": 30}
    if parsed.get_backend_name() == "sqlite":
        if parsed.database and parsed.database != ":memory:" and "mode=memory" not in url:
            _create_private(Path(parsed.database))
        else:
            pool = {}
        engine = create_engine(
            url, connect_args={"check_same_thread": False, "timeout": 10}, **pool
        )
        event.listen(engine, "connect", _sqlite_pragmas)
        return engine
    if parsed.get_backend_name() == "postgresql" and parsed.drivername == "postgresql":
        url = parsed.set(drivername="postgresql+psycopg").render_as_string(hide_password=False)
    return create_engine(url, pool_pre_ping=True, **pool)


def alembic_config(engine: Engine) -> Config:
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    config.attributes["engine"] = engine
    return config


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Apply migrations up to ``revision`` (idempotent; run on every start)."""
    command.upgrade(alembic_config(engine), revision)
