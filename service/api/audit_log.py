"""The audit trail for administrators: ``GET /api/audit``, newest first, filtered and paged.

Pages are keyset-paged on the event id: ``next_before_id`` of one answer is the ``before_id``
of the next (None when there are no older events). :class:`AuditFilter` holds the filters and
their rules, for this route and the console's audit page alike; the query is
:func:`service.audit.search`.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query
from pydantic import AwareDatetime, BaseModel, ConfigDict, Field, field_validator, model_validator
from sqlmodel import Session

from service import audit
from service.api.params import MAX_ROW_ID
from service.auth import Admin
from service.db.models import AuditEvent
from service.db.rows import stored_id
from service.deps import get_db
from service.text_rules import Line
from service.timestamps import utc_iso

router = APIRouter(prefix="/api", tags=["audit"])
MAX_PAGE = 1000


class AuditFilter(BaseModel):
    """Which events an administrator asks for; the same rules for the API and the page.

    Every text is bounded and free of control characters before it reaches the database (NUL
    breaks a PostgreSQL query), and times must say their time zone, so that a page of events
    never depends on the server's clock settings. An empty value (a blank form field) means
    "any".
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    action: str | None = Field(
        default=None,
        pattern=r"^[a-z0-9_.:-]{1,64}$",
        description="an action (login.failed), or a prefix ending in '.' (login.)",
    )
    actor: Line | None = Field(
        default=None, min_length=1, max_length=64, description="who did it (exact)"
    )
    entity: str | None = Field(
        default=None, pattern=r"^[a-z_]{1,32}$", description="what it was done to: user, trial..."
    )
    study_id: int | None = Field(default=None, ge=1, le=MAX_ROW_ID)
    since: AwareDatetime | None = Field(default=None, description="from this time on (ISO 8601)")
    until: AwareDatetime | None = Field(default=None, description="before this time (ISO 8601)")
    before_id: int | None = Field(
        default=None, ge=1, le=MAX_ROW_ID, description="the next page: events older than this id"
    )
    limit: int = Field(default=100, ge=1, le=MAX_PAGE)

    @model_validator(mode="before")
    @classmethod
    def _blank_is_any(cls, data: Any) -> Any:
        if isinstance(data, dict):
            return {key: value for key, value in data.items() if value != ""}
        return data

    @field_validator("since", "until")
    @classmethod
    def _in_utc(cls, value: datetime | None) -> datetime | None:
        """Stored times are UTC (SQLite compares them as text), so compare in UTC."""
        if value is None:
            return None
        try:
            return value.astimezone(UTC)
        except OverflowError:
            raise ValueError("is out of range once converted to UTC") from None

    def query(self) -> dict[str, str]:
        """The filters as query parameters (the next page's link repeats them)."""
        values = self.model_dump(exclude_none=True)
        return {
            key: value.isoformat() if isinstance(value, datetime) else str(value)
            for key, value in values.items()
        }


class AuditEventOut(BaseModel):
    id: int
    at: str = Field(description="ISO 8601, UTC")
    actor: str
    action: str
    entity: str
    entity_id: int | None
    study_id: int | None
    detail: dict[str, Any]

    @classmethod
    def of(cls, event: AuditEvent) -> AuditEventOut:
        return cls(
            id=stored_id(event),
            at=utc_iso(event.at),
            actor=event.actor,
            action=event.action,
            entity=event.entity,
            entity_id=event.entity_id,
            study_id=event.study_id,
            detail=event.detail,
        )


class AuditPageOut(BaseModel):
    events: list[AuditEventOut] = Field(description="newest first")
    next_before_id: int | None = Field(description="before_id of the next page; None: no more")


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
