"""The audit trail: who changed what, when. Written in the same transaction as the change.

:func:`record` writes an event; :func:`search` reads them back for an administrator (the audit
API and page), newest first, a bounded page at a time. The account and session actions are named
once, in :class:`Action`; the other parts name theirs where they record them.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from enum import StrEnum
from typing import Any

from pydantic import AwareDatetime, BaseModel, ConfigDict, Field, field_validator, model_validator
from sqlmodel import Session, col, select

from service.api.params import MAX_ROW_ID
from service.db.models import AuditEvent
from service.timestamps import utc_iso

SYSTEM = "system"
"""The actor of what the service does by itself (pruning old login sessions)."""


class Action(StrEnum):
    """What happens to accounts, tokens and login sessions (entity ``user``, no study)."""

    LOGIN_OK = "login.ok"
    LOGIN_FAILED = "login.failed"
    SESSION_STARTED = "session.started"
    LOGOUT = "logout"
    SESSIONS_PRUNED = "session.pruned"
    TOKEN_ISSUED = "token.issued"
    TOKEN_REVOKED = "token.revoked"
    USER_CREATED = "user.created"
    USER_PASSWORD_CHANGED = "user.password_changed"
    USER_DISABLED = "user.disabled"
    USER_ENABLED = "user.enabled"
    USER_ROLE_CHANGED = "user.role_changed"
    USER_SESSIONS_ENDED = "user.sessions_ended"


def record(
    db: Session,
    actor: str,
    action: str,
    entity: str,
    entity_id: int | None,
    *,
    study_id: int | None = None,
    **detail: Any,
) -> None:
    """Add an audit event to ``db``'s transaction; it commits (or rolls back) with the change."""
    db.add(
        AuditEvent(
            actor=actor,
            action=action,
            entity=entity,
            entity_id=entity_id,
            study_id=study_id,
            detail=detail,
        )
    )


# --- reading the trail ---------------------------------------------------------------------------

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
    actor: str | None = Field(
        default=None, pattern=r"^[^\x00-\x1f\x7f]{1,64}$", description="who did it (exact)"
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


@dataclass(frozen=True)
class AuditPage:
    """Events newest first; ``older`` is the ``before_id`` of the next page (None: no more)."""

    events: list[AuditEvent]
    older: int | None


def search(db: Session, filters: AuditFilter) -> AuditPage:
    """At most ``filters.limit`` events that match, newest first, by keyset on the id (a page
    costs the same however deep it is, and new events do not shift the pages already seen)."""
    query = select(AuditEvent)
    if filters.action is not None:
        if filters.action.endswith("."):
            query = query.where(col(AuditEvent.action).startswith(filters.action, autoescape=True))
        else:
            query = query.where(AuditEvent.action == filters.action)
    if filters.actor is not None:
        query = query.where(AuditEvent.actor == filters.actor)
    if filters.entity is not None:
        query = query.where(AuditEvent.entity == filters.entity)
    if filters.study_id is not None:
        query = query.where(AuditEvent.study_id == filters.study_id)
    if filters.since is not None:
        query = query.where(AuditEvent.at >= filters.since)
    if filters.until is not None:
        query = query.where(AuditEvent.at < filters.until)
    if filters.before_id is not None:
        query = query.where(col(AuditEvent.id) < filters.before_id)
    rows = list(db.exec(query.order_by(col(AuditEvent.id).desc()).limit(filters.limit + 1)))
    events = rows[: filters.limit]
    return AuditPage(events, events[-1].id if len(rows) > filters.limit else None)


def as_dict(event: AuditEvent) -> dict[str, Any]:
    return {
        "id": event.id,
        "at": utc_iso(event.at),
        "actor": event.actor,
        "action": event.action,
        "entity": event.entity,
        "entity_id": event.entity_id,
        "study_id": event.study_id,
        "detail": event.detail,
    }
