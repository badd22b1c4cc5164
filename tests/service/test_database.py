"""Migrations and connection settings on both databases."""

from __future__ import annotations

import sqlalchemy as sa
from sqlalchemy.exc import IntegrityError

from service.db.engine import make_engine, upgrade


def test_migrations_create_the_schema_and_are_idempotent(database_url: str) -> None:
    engine = make_engine(database_url)
    try:
        upgrade(engine)
        upgrade(engine)
        tables = set(sa.inspect(engine).get_table_names())
        assert {
            "study",
            "planner_condition",
            "scenario",
            "participant",
            "study_session",
            "trial",
            "questionnaire_response",
            "item_response",
            "audit_event",
            "user",
            "api_token",
        } <= tables
        with engine.connect() as connection:
            version = connection.execute(sa.text("select version_num from alembic_version"))
            assert version.scalar_one() == "0001"
    finally:
        engine.dispose()


def test_foreign_keys_are_enforced(database_url: str) -> None:
    engine = make_engine(database_url)
    try:
        upgrade(engine)
        insert = sa.text(
            "insert into item_response (response_id, position, item, raw, reversed, coded) "
            "values (999, 0, 'q1', 1, false, 1)"
        )
        with engine.connect() as connection:
            try:
                connection.execute(insert)
                connection.commit()
                raised = False
            except IntegrityError:
                raised = True
        assert raised, "an item response without its questionnaire response was stored"
    finally:
        engine.dispose()


def test_sqlite_runs_in_wal_mode(tmp_path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'sub' / 'x.db'}")
    try:
        with engine.connect() as connection:
            assert connection.execute(sa.text("pragma journal_mode")).scalar() == "wal"
            assert connection.execute(sa.text("pragma foreign_keys")).scalar() == 1
    finally:
        engine.dispose()
