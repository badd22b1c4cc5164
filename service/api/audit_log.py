"""The audit trail for administrators: ``GET /api/audit``, newest first, filtered and paged.

Pages are keyset-paged on the event id: ``next_before_id`` of one answer is the ``before_id``
of the next (None when there are no older events). :class:`service.api.schemas.AuditFilter`
holds the filters and their rules, for this route and the console's audit page alike; the query
is :func:`service.audit.search`.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Query
from sqlmodel import Session

from service import audit
from service.api.schemas import AuditEventOut, AuditFilter, AuditPageOut
from service.auth import Admin
from service.deps import get_db

router = APIRouter(prefix="/api", tags=["audit"])


@router.get("/audit", response_model=AuditPageOut)
def list_events(
    _: Admin,
    db: Annotated[Session, Depends(get_db)],
    filters: Annotated[AuditFilter, Query()],
) -> AuditPageOut:
    """Audit events that match every filter given, at most ``limit`` of them."""
    page = audit.search(db, **filters.model_dump())
    return AuditPageOut(
        events=[AuditEventOut.of(e) for e in page.events], next_before_id=page.older
    )
