"""FastAPI dependencies shared by the routers: the database session and app-wide objects."""

from __future__ import annotations

from collections.abc import Iterator

from fastapi import Request
from sqlmodel import Session


def get_db(request: Request) -> Iterator[Session]:
    """One session per request; the domain functions commit, anything left is rolled back."""
    with Session(request.app.state.engine) as db:
        yield db
