"""The typed row helpers: a stored row's id, and how many rows a statement changed."""

from __future__ import annotations

import pytest
from sqlalchemy import update
from sqlmodel import Session, col

from service.db.engine import make_engine, upgrade
from service.db.models import User
from service.db.rows import rows_changed, stored_id


def test_a_flushed_row_has_its_id_and_an_unflushed_one_is_refused(database_url: str) -> None:
    engine = make_engine(database_url)
    upgrade(engine)
    try:
        with Session(engine) as db:
            user = User(username="rows-helper", password_hash="x", role="analyst")
            with pytest.raises(ValueError, match="User has no id yet"):
                stored_id(user)
            db.add(user)
            db.flush()
            assert stored_id(user) == user.id
            assert isinstance(stored_id(user), int)
    finally:
        engine.dispose()


def test_rows_changed_counts_the_rows_an_update_changed(database_url: str) -> None:
    engine = make_engine(database_url)
    upgrade(engine)
    try:
        with Session(engine) as db:
            for name in ("rows-a", "rows-b"):
                db.add(User(username=name, password_hash="x", role="analyst"))
            db.flush()
            disable = update(User).where(col(User.username).startswith("rows-"))
            assert rows_changed(db, disable.values(disabled=True)) == 2
            nobody = update(User).where(col(User.username) == "nobody")
            assert rows_changed(db, nobody.values(disabled=True)) == 0
    finally:
        engine.dispose()
