"""The audit trail: who changed what, when. Written in the same transaction as the change."""

from __future__ import annotations

from typing import Any

from sqlmodel import Session

from service.db.models import AuditEvent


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
