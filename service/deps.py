"""FastAPI dependencies shared by the routers: the database session and app-wide objects."""

from __future__ import annotations

from collections.abc import Iterator

from fastapi import Request
from sqlmodel import Session


def get_db(request: Request) -> Iterator[Session]:
    """One session per request; anything not committed is rolled back.

    Objects stay loaded after a commit (no expiry), so a handler can answer with what it stored
    without a second round trip per attribute.
    """
    with Session(request.app.state.engine, expire_on_commit=False) as db:
        yield db
