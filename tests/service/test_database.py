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
            assert version.scalar_one() == "0009"
    finally:
        engine.dispose()


def test_the_schema_the_migrations_make_is_the_schema_the_models_describe(
    database_url: str,
) -> None:
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext
    from sqlmodel import SQLModel

    engine = make_engine(database_url)
    try:
        upgrade(engine)
        with engine.connect() as connection:
            differences = compare_metadata(
                MigrationContext.configure(connection), SQLModel.metadata
            )
        assert differences == []
    finally:
        engine.dispose()


def test_a_0001_database_upgrades_in_place_and_its_old_pairing_code_is_refused(
    database_url: str,
) -> None:
    engine = make_engine(database_url)
    try:
        upgrade(engine, "0001")
        with engine.begin() as connection:
            for statement in (
                "insert into study (slug, title, robot_id, seed, goal_distance_m,"
                " trial_timeout_s, repetitions, counterbalancing, blinded, instrument_id,"
                " instrument_version, protocol_yaml, created_at, created_by) values ('s', 's',"
                " 'jackal1', 1, 5.0, 60, 1, 'none', true, 'i', '1', '{}', CURRENT_TIMESTAMP,"
                " 'test')",
                "insert into participant (study_id, code, enrolment_index, order_row,"
                " planner_order, scenario_order, consent_given_at, consent_form_version,"
                " created_at) select id, 'P001', 0, 0, '[]', '[]', CURRENT_TIMESTAMP, '1',"
                " CURRENT_TIMESTAMP from study",
                "insert into study_session (study_id, participant_id, started_at, pairing_code,"
                " created_by) select study_id, id, CURRENT_TIMESTAMP, 'ABC234', 'test'"
                " from participant",
            ):
                connection.execute(sa.text(statement))
        upgrade(engine)
        with engine.connect() as connection:
            row = connection.execute(
                sa.text("select pairing_code, pairing_expires_at from study_session")
            ).one()
        assert tuple(row) == ("ABC234", None)  # kept, with no expiry: pairing refuses it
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


def test_the_audit_log_reads_a_page_by_action_or_actor_from_an_index(tmp_path) -> None:
    """What ``service.audit.search`` asks, as SQLite plans it: no scan of the trail, no sort."""
    from sqlmodel import Session, col, select

    from service.db.models import AuditEvent

    engine = make_engine(f"sqlite:///{tmp_path / 'audit.db'}")
    try:
        upgrade(engine)
        with Session(engine) as db:
            for column, value in ((AuditEvent.action, "login.failed"), (AuditEvent.actor, "exp")):
                query = (
                    select(AuditEvent)
                    .where(column == value, col(AuditEvent.id) < 1000)
                    .order_by(col(AuditEvent.id).desc())
                    .limit(101)
                )
                compiled = query.compile(engine, compile_kwargs={"literal_binds": True})
                plan = " ".join(
                    str(row[-1]) for row in db.exec(sa.text(f"EXPLAIN QUERY PLAN {compiled}"))
                )
                assert f"USING INDEX ix_audit_event_{column.key}_id" in plan, plan
                assert "TEMP B-TREE" not in plan, plan  # read in order, not sorted
    finally:
        engine.dispose()
