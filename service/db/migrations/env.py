"""Alembic environment: migrations run on the engine the service (or CLI) hands over.

SQLite changes a column or a constraint by rebuilding the table (create a copy, drop the old,
rename the copy), which its foreign keys forbid for a table that others refer to. So on SQLite
the foreign keys are switched off around the migrations (it cannot be done inside a
transaction), checked in full before the commit, and switched on again: SQLite's own procedure
for altering a table (https://sqlite.org/lang_altertable.html, "other kinds of table schema
changes").
"""

from __future__ import annotations

from alembic import context
from sqlalchemy import Connection
from sqlmodel import SQLModel

from service.db import models  # noqa: F401  (registers the tables on SQLModel.metadata)


def _pragma(connection: Connection, statement: str) -> None:
    """A PRAGMA outside any transaction (SQLite ignores foreign_keys inside one)."""
    connection.exec_driver_sql(statement)
    connection.commit()


def _check_foreign_keys(connection: Connection) -> None:
    broken = connection.exec_driver_sql("PRAGMA foreign_key_check").fetchall()
    if broken:
        raise RuntimeError(f"the migration left rows whose foreign keys are broken: {broken[:5]}")


engine = context.config.attributes["engine"]
with engine.connect() as connection:
    sqlite = connection.dialect.name == "sqlite"
    if sqlite:
        _pragma(connection, "PRAGMA foreign_keys=OFF")
    try:
        with connection.begin():
            context.configure(
                connection=connection,
                target_metadata=SQLModel.metadata,
                render_as_batch=sqlite,
                compare_type=True,
            )
            context.run_migrations()
            if sqlite:
                _check_foreign_keys(connection)
    finally:
        if sqlite:
            _pragma(connection, "PRAGMA foreign_keys=ON")
