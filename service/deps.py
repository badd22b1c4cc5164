"""FastAPI dependencies shared by the routers: the database session and app-wide objects."""

from __future__ import annotations

from collections.abc import AsyncGenerator

from fastapi import Request
from sqlmodel import Session

# routes whose database work takes the e-stop's lane, never queued behind other requests
PRIORITY_ROUTES = frozenset({"/api/robots/{robot_id}/estop"})


def on_priority_lane(request: Request) -> bool:
    """Whether the request is one of :data:`PRIORITY_ROUTES`: its database slots and its
    threads (``DatabaseGate.priority_threads``) are its own, never the shared pool's."""
    return getattr(request.scope.get("route"), "path", None) in PRIORITY_ROUTES


async def get_db(request: Request) -> AsyncGenerator[Session, None]:
    """One session per request; anything not committed is rolled back.

    The request first waits, on the event loop, for one of the database's slots
    (:class:`service.limits.DatabaseGate`): a request never holds a worker thread while it
    waits for a connection, so the pool and the threads cannot deadlock each other.
    :func:`release_db` gives the slot back before the response ends (a long stream).

    Objects stay loaded after a commit (no expiry), so a handler can answer with what it stored
    without a second round trip per attribute.
    """
    gate = request.app.state.db_gate
    async with gate.session(request.app.state.engine, priority=on_priority_lane(request)) as (
        db,
        lease,
    ):
        request.state.db_lease = lease
        yield db


async def release_db(request: Request) -> None:
    """Close the request's session and give its database slot back now."""
    lease = getattr(request.state, "db_lease", None)
    if lease is not None:
        await lease.close()
