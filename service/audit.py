"""The audit trail: who changed what, when. Written in the same transaction as the change.

:func:`record` writes an event; :func:`search` reads them back for an administrator (the audit
API and page), newest first, a bounded page at a time. The account and session actions are named
once, in :class:`Action`; the other parts name theirs where they record them.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from enum import StrEnum
from typing import Any

from sqlmodel import Session, col, select

from service.db.models import AuditEvent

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


@dataclass(frozen=True)
class AuditPage:
    """Events newest first; ``older`` is the ``before_id`` of the next page (None: no more)."""

    events: list[AuditEvent]
    older: int | None


def search(
    db: Session,
    *,
    limit: int,
    action: str | None = None,
    actor: str | None = None,
    entity: str | None = None,
    study_id: int | None = None,
    since: datetime | None = None,
    until: datetime | None = None,
    before_id: int | None = None,
) -> AuditPage:
    """At most ``limit`` events that match every filter given, newest first, by keyset on the
    id (a page costs the same however deep it is, and new events do not shift the pages already
    seen). ``action`` ending in ``.`` is a prefix (``login.``); ``since`` (included) and
    ``until`` (excluded) are aware UTC times, as stored. The caller bounds the values
    (:class:`service.api.audit_log.AuditFilter`)."""
    query = select(AuditEvent)
    if action is not None:
        if action.endswith("."):
            query = query.where(col(AuditEvent.action).startswith(action, autoescape=True))
        else:
            query = query.where(col(AuditEvent.action) == action)
    if actor is not None:
        query = query.where(col(AuditEvent.actor) == actor)
    if entity is not None:
        query = query.where(col(AuditEvent.entity) == entity)
    if study_id is not None:
        query = query.where(col(AuditEvent.study_id) == study_id)
    if since is not None:
        query = query.where(col(AuditEvent.at) >= since)
    if until is not None:
        query = query.where(col(AuditEvent.at) < until)
    if before_id is not None:
        query = query.where(col(AuditEvent.id) < before_id)
    rows = list(db.exec(query.order_by(col(AuditEvent.id).desc()).limit(limit + 1)))
    events = rows[:limit]
    return AuditPage(events, events[-1].id if len(rows) > limit else None)
