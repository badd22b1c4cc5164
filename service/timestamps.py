"""The service's clock (:func:`utcnow`: aware UTC, as every time is stored), one spelling of time
stamps in every output (ISO 8601, UTC, with a ``Z``), and one way to read a stored one back as
an aware UTC datetime, whichever database stored it."""

from __future__ import annotations

from datetime import UTC, datetime


def utcnow() -> datetime:
    return datetime.now(UTC)


def as_utc(value: datetime) -> datetime:
    """SQLite hands back naive datetimes that were stored as UTC; PostgreSQL aware ones."""
    if value.tzinfo is None:
        value = value.replace(tzinfo=UTC)
    return value.astimezone(UTC)


def utc_iso(value: datetime) -> str:
    return as_utc(value).isoformat().replace("+00:00", "Z")
