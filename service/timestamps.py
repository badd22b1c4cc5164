"""One spelling of time stamps in every output: ISO 8601, UTC, with a ``Z``."""

from __future__ import annotations

from datetime import UTC, datetime


def utc_iso(value: datetime) -> str:
    """SQLite hands back naive datetimes that were stored as UTC; PostgreSQL aware ones."""
    if value.tzinfo is None:
        value = value.replace(tzinfo=UTC)
    return value.astimezone(UTC).isoformat().replace("+00:00", "Z")
