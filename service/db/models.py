"""SQLModel tables of a study: who took part, what ran, what they answered, who changed what.

Study -> planner conditions and scenarios -> participants -> sessions -> trials -> questionnaire
responses -> item responses (ratings) and item answers (every other kind); a pre- or post-study
form is a questionnaire response of the participant without a trial. Every change also writes
an :class:`AuditEvent`. Uniqueness rules
that protect data (one response per trial and respondent, one use of an idempotency key) live in
the schema, so that they hold under concurrent requests on SQLite and PostgreSQL alike.
"""

from __future__ import annotations

from datetime import datetime, timedelta
from enum import StrEnum
from typing import Any

from sqlalchemy import JSON, Column, DateTime, Index, Text, UniqueConstraint, text
from sqlmodel import Field, SQLModel

from service.timestamps import utcnow

TOKEN_LIFETIME = timedelta(days=90)


def default_token_expiry() -> datetime:
    return utcnow() + TOKEN_LIFETIME


def _ts(nullable: bool = True, **kwargs: Any) -> Any:
    return Field(sa_type=DateTime(timezone=True), nullable=nullable, **kwargs)


class Role(StrEnum):
    admin = "admin"
    experimenter = "experimenter"
    analyst = "analyst"


class TrialState(StrEnum):
    scheduled = "scheduled"
    armed = "armed"
    running = "running"
    completed = "completed"
    aborted = "aborted"
    awaiting_response = "awaiting_response"
    responded = "responded"


class User(SQLModel, table=True):
    id: int | None = Field(default=None, primary_key=True)
    username: str = Field(index=True, unique=True, max_length=64)
    password_hash: str
    role: str = Field(max_length=16)
    disabled: bool = False
    created_at: datetime = _ts(nullable=False, default_factory=utcnow)


class ApiToken(SQLModel, table=True):
    __tablename__ = "api_token"
    id: int | None = Field(default=None, primary_key=True)
    user_id: int = Field(foreign_key="user.id", index=True)
    name: str = Field(max_length=64)
    token_hash: str = Field(unique=True, max_length=64)
    created_at: datetime = _ts(nullable=False, default_factory=utcnow)
    revoked_at: datetime | None = _ts(default=None)
    expires_at: datetime = _ts(nullable=False, default_factory=default_token_expiry)


class LoginSession(SQLModel, table=True):
    """A browser login: the cookie carries a random id whose SHA-256 is stored here, so a
    logout, an admin or a disabled account ends it on the server (not only in the browser)."""

    __tablename__ = "login_session"
    id: int | None = Field(default=None, primary_key=True)
    user_id: int = Field(foreign_key="user.id", index=True)
    token_hash: str = Field(unique=True, max_length=64)
    created_at: datetime = _ts(nullable=False, default_factory=utcnow)
    last_seen_at: datetime = _ts(nullable=False, default_factory=utcnow)
    ended_at: datetime | None = _ts(default=None)
    end_reason: str | None = Field(default=None, max_length=32)


class Study(SQLModel, table=True):
    id: int | None = Field(default=None, primary_key=True)
    slug: str = Field(unique=True, index=True, max_length=64)
    title: str = Field(max_length=200)
    robot_id: str = Field(max_length=64)
    seed: int
    goal_distance_m: float
    trial_timeout_s: float = 60.0
    repetitions: int
    counterbalancing: str = Field(max_length=16)
    blinded: bool = True
    instrument_id: str = Field(max_length=64, description="the first per-trial (analysed) sheet")
    instrument_version: str = Field(max_length=32)
    phases: dict[str, list[str]] = Field(
        sa_column=Column(JSON, nullable=False),
        description="each phase's instrument ids in order (service.phases)",
    )
    languages: list[str] = Field(
        sa_column=Column(JSON, nullable=False), description="offered, the default first"
    )
    tablet_one_item_at_a_time: bool = Field(
        default=False, description="the tablet shows one item at a time, with progress"
    )
    protocol_yaml: str = Field(sa_column=Column(Text, nullable=False))
    created_at: datetime = _ts(nullable=False, default_factory=utcnow)
    created_by: str = Field(max_length=64)


class StudyMember(SQLModel, table=True):
    """A user who may see and work on a study (admins see every study without a row here).

    Membership is what keeps one lab group's participants and answers out of another's
    console and exports; the study's creator is its first member."""

    __tablename__ = "study_member"
    __table_args__ = (UniqueConstraint("study_id", "user_id"),)
    id: int | None = Field(default=None, primary_key=True)
    study_id: int = Field(foreign_key="study.id", index=True)
    user_id: int = Field(foreign_key="user.id", index=True)
    added_by: str = Field(max_length=64)
    added_at: datetime = _ts(nullable=False, default_factory=utcnow)


class PlannerCondition(SQLModel, table=True):
    __tablename__ = "planner_condition"
    __table_args__ = (UniqueConstraint("study_id", "name"), UniqueConstraint("study_id", "code"))
    id: int | None = Field(default=None, primary_key=True)
    study_id: int = Field(foreign_key="study.id", index=True)
    position: int
    name: str = Field(max_length=64)
    kind: str = Field(max_length=16)
    runtime_planner: str = Field(max_length=64)
    checkpoint: str | None = Field(default=None, max_length=500)
    code: str = Field(max_length=8, description="blinded label: A, B, C, ...")


class Scenario(SQLModel, table=True):
    __table_args__ = (UniqueConstraint("study_id", "name"),)
    id: int | None = Field(default=None, primary_key=True)
    study_id: int = Field(foreign_key="study.id", index=True)
    position: int
    name: str = Field(max_length=64)
    persons: int
    approaches: list[str] = Field(sa_column=Column(JSON, nullable=False))
    instructions: dict[str, str] = Field(sa_column=Column(JSON, nullable=False))


class Participant(SQLModel, table=True):
    __table_args__ = (
        UniqueConstraint("study_id", "code"),
        UniqueConstraint("study_id", "enrolment_index"),
    )
    id: int | None = Field(default=None, primary_key=True)
    study_id: int = Field(foreign_key="study.id", index=True)
    code: str = Field(max_length=32)
    label: str | None = Field(
        default=None,
        max_length=40,
        description="what the tablet calls them (a first name, 'Person in blue'), never the code",
    )
    enrolment_index: int
    order_row: int = Field(description="row of the counterbalancing design")
    planner_order: list[str] = Field(sa_column=Column(JSON, nullable=False))
    scenario_order: list[str] = Field(sa_column=Column(JSON, nullable=False))
    consent_given_at: datetime = _ts(nullable=False)
    consent_form_version: str = Field(max_length=32)
    language: str = Field(
        default="en", max_length=16, description="one of the study's languages: the forms' texts"
    )
    withdrawn_at: datetime | None = _ts(default=None)
    withdrawal_reason: str | None = Field(default=None, max_length=500)
    created_at: datetime = _ts(nullable=False, default_factory=utcnow)


class StudySession(SQLModel, table=True):
    __tablename__ = "study_session"
    id: int | None = Field(default=None, primary_key=True)
    study_id: int = Field(foreign_key="study.id", index=True)
    participant_id: int = Field(foreign_key="participant.id", index=True)
    started_at: datetime = _ts(nullable=False, default_factory=utcnow)
    ended_at: datetime | None = _ts(default=None)
    pairing_code: str | None = Field(default=None, max_length=16, unique=True)
    pairing_expires_at: datetime | None = _ts(default=None)
    tablet_token_hash: str | None = Field(default=None, max_length=64, unique=True)
    created_by: str = Field(max_length=64)


class Trial(SQLModel, table=True):
    __table_args__ = (UniqueConstraint("participant_id", "position"),)
    id: int | None = Field(default=None, primary_key=True)
    study_id: int = Field(foreign_key="study.id", index=True)
    participant_id: int = Field(foreign_key="participant.id", index=True)
    partner_participant_id: int | None = Field(default=None, foreign_key="participant.id")
    session_id: int | None = Field(default=None, foreign_key="study_session.id", index=True)
    position: int
    scenario_id: int = Field(foreign_key="scenario.id")
    approach: str = Field(max_length=32)
    planner_id: int = Field(foreign_key="planner_condition.id")
    repetition: int
    # The aborted trial this one runs again (same conditions); unique, so a trial is replaced
    # at most once even when two runners ask at the same moment.
    replaces_trial_id: int | None = Field(default=None, foreign_key="trial.id", unique=True)
    state: str = Field(default=TrialState.scheduled, max_length=24, index=True)
    abort_reason: str | None = Field(default=None, max_length=500)
    end_reason: str | None = Field(default=None, max_length=64)
    armed_at: datetime | None = _ts(default=None)
    started_at: datetime | None = _ts(default=None)
    ended_at: datetime | None = _ts(default=None)
    ack: dict[str, Any] | None = Field(default=None, sa_column=Column(JSON))
    telemetry: dict[str, Any] | None = Field(default=None, sa_column=Column(JSON))
    metrics: dict[str, Any] | None = Field(default=None, sa_column=Column(JSON))
    updated_at: datetime = _ts(nullable=False, default_factory=utcnow)


FORM_ONCE = text("trial_id IS NULL")
"""Where a response is a pre- or post-study form, answered once per participant and phase."""


class QuestionnaireResponse(SQLModel, table=True):
    """One answer sheet: a per-trial sheet (``trial_id``), unique per trial, respondent and
    instrument, or a pre- or post-study form (no trial), unique per participant, phase and
    instrument; both kinds of uniqueness live in the schema, so that they hold under races."""

    __tablename__ = "questionnaire_response"
    __table_args__ = (
        UniqueConstraint(
            "trial_id", "participant_id", "instrument_id", name="uq_questionnaire_response_sheet"
        ),
        Index(
            "ux_questionnaire_response_form",
            "participant_id",
            "phase",
            "instrument_id",
            unique=True,
            sqlite_where=FORM_ONCE,
            postgresql_where=FORM_ONCE,
        ),
    )
    id: int | None = Field(default=None, primary_key=True)
    trial_id: int | None = Field(default=None, foreign_key="trial.id", index=True)
    participant_id: int = Field(foreign_key="participant.id")
    phase: str = Field(default="per_trial", max_length=16)
    language: str = Field(default="en", max_length=16)
    instrument_id: str = Field(max_length=64)
    instrument_version: str = Field(max_length=32)
    idempotency_key: str = Field(unique=True, max_length=128)
    payload_sha256: str = Field(max_length=64)
    submitted_at: datetime = _ts(nullable=False, default_factory=utcnow)
    submitted_by: str = Field(max_length=64)


class ItemResponse(SQLModel, table=True):
    __tablename__ = "item_response"
    __table_args__ = (UniqueConstraint("response_id", "item"),)
    id: int | None = Field(default=None, primary_key=True)
    response_id: int = Field(foreign_key="questionnaire_response.id", index=True)
    position: int
    item: str = Field(max_length=64)
    raw: int
    reversed: bool
    coded: int


class ItemAnswer(SQLModel, table=True):
    """An answer that is not a rating: an option's code, the codes chosen, a free text, or a
    ranking (the labels, most preferred first). Kept apart from :class:`ItemResponse`, whose
    integers are all that the tidy export and every score read, so that a text can never enter
    a numeric result. An optional item left blank has no row."""

    __tablename__ = "item_answer"
    __table_args__ = (UniqueConstraint("response_id", "item"),)
    id: int | None = Field(default=None, primary_key=True)
    response_id: int = Field(foreign_key="questionnaire_response.id", index=True)
    position: int
    item: str = Field(max_length=64)
    kind: str = Field(max_length=32)
    value: str | list[str] = Field(sa_column=Column(JSON, nullable=False))


class AuditEvent(SQLModel, table=True):
    """One change or access. The admin's audit log filters by action or actor and reads newest
    first by id, so each of those has an index ending in the id: a page costs the same however
    large the trail grows."""

    __tablename__ = "audit_event"
    __table_args__ = (
        Index("ix_audit_event_action_id", "action", "id"),
        Index("ix_audit_event_actor_id", "actor", "id"),
    )
    id: int | None = Field(default=None, primary_key=True)
    at: datetime = _ts(nullable=False, default_factory=utcnow, index=True)
    actor: str = Field(max_length=64)
    action: str = Field(max_length=64)
    entity: str = Field(max_length=32)
    entity_id: int | None = None
    study_id: int | None = Field(default=None, index=True)
    detail: dict[str, Any] = Field(default_factory=dict, sa_column=Column(JSON, nullable=False))
