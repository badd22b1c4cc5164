"""The audit trail for administrators: ``GET /api/audit``, newest first, filtered and paged.

Pages are keyset-paged on the event id: ``next_before_id`` of one answer is the ``before_id``
of the next (None when there are no older events). The filters and their rules are
:class:`service.audit.AuditFilter`'s, shared with the console's audit page.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query
from sqlmodel import Session

from service import audit
from service.audit import AuditFilter
from service.auth import Admin
from service.deps import get_db

router = APIRouter(prefix="/api", tags=["audit"])


@router.get("/audit")
def list_events(
    _: Admin,
    db: Annotated[Session, Depends(get_db)],
    filters: Annotated[AuditFilter, Query()],
) -> dict[str, Any]:
    """Audit events that match every filter given, at most ``limit`` of them."""
    page = audit.search(db, filters)
    return {"events": [audit.as_dict(e) for e in page.events], "next_before_id": page.older}
