"""Typed answers to two questions every module asks of the database: a stored row's id, and how
many rows an ``UPDATE`` or ``DELETE`` changed.

The tables declare ``id: int | None`` (a row has no id before its first flush), so code that
holds a stored row asks :func:`stored_id` rather than passing ``int | None`` along; SQLModel's
``Session.execute`` is typed as returning a plain ``Result``, while an ``UPDATE`` or ``DELETE``
gives a ``CursorResult``, whose ``rowcount`` :func:`rows_changed` reads.
"""

from __future__ import annotations

from typing import Any, Protocol, cast

from sqlalchemy import CursorResult, Delete, Update
from sqlmodel import Session


class _Keyed(Protocol):
    @property
    def id(self) -> int | None: ...


def stored_id(row: _Keyed) -> int:
    """``row.id`` of a row that was flushed or loaded; a row without one is a bug of the caller
    (it was never added and flushed), so it raises instead of passing ``None`` on."""
    if row.id is None:
        raise ValueError(f"this {type(row).__name__} has no id yet: add and flush it first")
    return row.id


def rows_changed(db: Session, statement: Update | Delete) -> int:
    """Execute ``statement`` in ``db``'s transaction; how many rows it changed."""
    # SQLAlchemy documents the result of an UPDATE or DELETE as a CursorResult.
    result = cast(CursorResult[Any], db.execute(statement))
    return result.rowcount or 0
