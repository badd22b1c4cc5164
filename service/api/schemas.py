"""Request and response bodies of the JSON API.

Every text field of a request is a :data:`~service.text_rules.Line` or a
:data:`~service.text_rules.Text` (NUL and other control characters refused with a 422 naming the
field), or has a pattern that admits none. A password is the one exception: it is never shown or
stored, and :func:`service.security.hash_password` applies its own rules (its length, no NUL)
with a 422 naming ``password``.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import (
    AwareDatetime,
    BaseModel,
    ConfigDict,
    Field,
    PlainSerializer,
    field_validator,
    model_validator,
)

from service.api.params import MAX_ROW_ID
from service.db.models import AuditEvent, Role
from service.db.rows import stored_id
from service.phases import FormPhase, Phase
from service.robot_safety import SafetyState
from service.text_rules import Line, Text
from service.timestamps import utc_iso

Timestamp = Annotated[datetime, PlainSerializer(utc_iso, return_type=str)]
ParticipantCode = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{2,32}$")]
"""A participant's pseudonymous code: the generated ``P-7KQ2M`` or one the experimenter chose.
(pydantic's patterns are Rust regexes: ``$`` is the end of the text, so ``'P-1\\n'`` fails.)"""


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid")


class TokenOut(BaseModel):
    token: str
    username: str
    role: str


class UserCreate(_In):
    username: Line = Field(max_length=64)
    password: str
    role: Role


class UserOut(BaseModel):
    id: int
    username: str
    role: str
    disabled: bool
    created_at: Timestamp


class StudyCreate(_In):
    """One of: the protocol as YAML text, as an object, or the name of a shipped template."""

    protocol_yaml: str | None = Field(
        default=None, description="YAML text; the protocol's own rules apply to its values"
    )
    protocol: dict[str, Any] | None = None
    template: Line | None = Field(default=None, max_length=64)
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="fields replacing the protocol's, e.g. slug and title"
    )


class PlannerOut(BaseModel):
    id: int
    name: str
    kind: str
    runtime_planner: str
    checkpoint: str | None
    code: str


class ScenarioOut(BaseModel):
    id: int
    name: str
    persons: int
    approaches: list[str]
    instructions: dict[str, str]


class StudyOut(BaseModel):
    id: int
    slug: str
    title: str
    robot_id: str
    seed: int
    goal_distance_m: float
    trial_timeout_s: float
    repetitions: int
    counterbalancing: str
    blinded: bool
    instrument_id: str = Field(description="the first per-trial instrument: the analysed sheet")
    instrument_version: str
    phases: dict[Phase, list[str]] = Field(description="each phase's instrument ids, in order")
    languages: list[str] = Field(description="the languages offered, the default first")
    created_at: Timestamp
    planners: list[PlannerOut]
    scenarios: list[ScenarioOut]


class EnrolRequest(_In):
    consent_given: bool
    consent_form_version: Line = Field(min_length=1, max_length=32)
    code: ParticipantCode | None = None
    label: Line | None = Field(
        default=None,
        max_length=40,
        description="what the tablet calls the participant (a first name, 'Person in blue'), "
        "since nobody knows their pseudonymous code; spaces around it are dropped, and a label "
        "of spaces only is no label",
    )

    language: Line | None = Field(
        default=None,
        max_length=16,
        description="one of the study's languages, the one their forms are shown in "
        "(default: the study's first)",
    )

    @field_validator("label")
    @classmethod
    def _trim_label(cls, label: str | None) -> str | None:
        """A label is shown to participants: spaces around it mean nothing."""
        return (label or "").strip() or None


class WithdrawRequest(_In):
    reason: Text | None = Field(default=None, max_length=500)
    delete_data: bool = Field(
        default=False,
        description="also delete the participant's questionnaire answers (cannot be undone)",
    )


class ParticipantOut(BaseModel):
    id: int
    study_id: int
    code: str
    label: str | None
    enrolment_index: int
    order_row: int
    planner_order: list[str]
    scenario_order: list[str]
    consent_given_at: Timestamp
    consent_form_version: str
    language: str
    withdrawn_at: Timestamp | None


class SessionOut(BaseModel):
    id: int
    study_id: int
    participant_id: int
    started_at: Timestamp
    ended_at: Timestamp | None


class DeletedDataOut(BaseModel):
    """How many rows deleting a withdrawn participant's answers cleared."""

    responses: int
    item_responses: int
    item_answers: int = Field(description="answers that are not ratings (choices, texts, ranks)")
    audit_events: int = Field(description="audit events whose answer details were blanked")


# --- tablet pairing and the tablet's questionnaire (``service/web/static/tablet.js`` and
# ``runner.js`` read these shapes) ----------------------------------------------------------


class PairingOut(BaseModel):
    """Whether a tablet is paired with a session; the runner polls it while showing a code."""

    session_id: int
    participant: str = Field(description="the session participant's pseudonymous code")
    paired: bool
    code: str | None = Field(description="the outstanding pairing code, if any")
    code_expires_at: Timestamp | None
    ended: bool = Field(description="the session has ended: no tablet can pair with it")


class PairingCodeOut(PairingOut):
    """A new pairing code, with the tablet link carrying it and that link as a QR code."""

    url: str = Field(description="``/tablet#code=...``: the code in the fragment, never sent")
    qr_svg: str = Field(description="the link as an inline SVG QR code")


class PairRequest(_In):
    code: str | None = None


class TabletTokenOut(BaseModel):
    """The tablet token (shown once; the tablet sends it as ``X-Tablet-Token``)."""

    token: str
    session_id: int


class TabletIdleOut(BaseModel):
    """Nothing to answer now (``waiting``: a trial is to be walked) or ever again (``done``)."""

    state: Literal["waiting", "done"]
    session_id: int
    language: str = Field(description="the session's participant's: the tablet's own words")


class TabletFormOut(BaseModel):
    """The next form of any phase, in the respondent's language; it never names a planner."""

    state: Literal["form"]
    session_id: int
    phase: Phase
    respondent: str = Field(description="the respondent's code, sent back with the answers")
    respondent_label: str = Field(
        description="what the tablet calls the respondent: their label, else their place"
    )
    language: str = Field(description="the respondent's language: every text is in it")
    trial_id: int | None = Field(description="the trial a per-trial sheet follows")
    two_person: bool
    prompt: str | None = Field(description="per-trial: the sentence naming the walk")
    conditions: list[str] = Field(description="the blinded condition labels a ranking orders")
    submit_path: str = Field(description="where the answers are POSTed")
    one_item_at_a_time: bool = Field(
        description="the study's protocol has the tablet show one item at a time"
    )
    instrument: dict[str, Any] = Field(
        description="the instrument as questionnaires' Instrument.to_dict(language) without "
        "its scoring (no subscales, no reversed flags): id, version, title, instructions, "
        "scale, items (each with its kind)"
    )


TabletFormNextOut = Annotated[TabletIdleOut | TabletFormOut, Field(discriminator="state")]
"""What ``GET /api/tablet/forms/next`` answers: ``waiting``, ``done`` or the form to show."""


class TrialOut(BaseModel):
    id: int
    study_id: int
    participant: str
    partner: str | None
    session_id: int | None
    position: int
    scenario: str
    approach: str
    planner: str
    planner_code: str
    repetition: int
    state: str
    abort_reason: str | None
    end_reason: str | None
    armed_at: Timestamp | None
    started_at: Timestamp | None
    ended_at: Timestamp | None
    ack: dict[str, Any] | None
    telemetry: dict[str, Any] | None
    metrics: dict[str, Any] | None
    instruction: str
    replaces_trial_id: int | None = Field(
        default=None, description="the aborted trial this one runs again, if it is a re-run"
    )


class ArmRequest(_In):
    session_id: int | None = Field(default=None, ge=1, le=MAX_ROW_ID)
    partner: ParticipantCode | None = None


class AbortRequest(_In):
    reason: Text = Field(min_length=1, max_length=500)


IdempotencyKey = Annotated[str, Field(min_length=8, max_length=128, pattern=r"^[A-Za-z0-9_.:-]+$")]
"""The key a tablet picks per answer sheet, so that a retry is stored once."""
Answers = Annotated[
    dict[Annotated[str, Field(max_length=64)], Any],
    Field(max_length=200, description="item id -> answer (of the item's kind)"),
]


class ResponseCreate(_In):
    idempotency_key: IdempotencyKey
    participant: ParticipantCode | None = Field(
        default=None, description="respondent code; default: owner"
    )
    instrument: Line = Field(max_length=64)
    answers: Answers


class FormCreate(_In):
    """A pre- or post-study form, answered by the session's participant."""

    phase: FormPhase
    idempotency_key: IdempotencyKey
    instrument: Line = Field(max_length=64)
    answers: Answers


class ItemOut(BaseModel):
    item: str
    raw: int
    reversed: bool
    coded: int


class AnswerOut(BaseModel):
    """An answer that is not a rating: an option's code, the codes chosen, a free text, or a
    ranking (the labels, most preferred first)."""

    item: str
    kind: str
    value: str | list[str]


class ResponseOut(BaseModel):
    id: int
    trial_id: int | None = Field(description="the trial it rates; none for a pre/post form")
    phase: Phase
    participant: str
    instrument: str
    instrument_version: str
    language: str
    idempotency_key: str
    submitted_at: Timestamp
    items: list[ItemOut] = Field(description="the ratings, coded")
    other_answers: list[AnswerOut] = Field(description="every answer that is not a rating")
    created: bool


class AuditOut(BaseModel):
    id: int
    at: Timestamp
    actor: str
    action: str
    entity: str
    entity_id: int | None
    detail: dict[str, Any]


# --- analysis, robots and the caller: response models ------------------------------------------


class ResponseCountOut(BaseModel):
    """Stored answer sheets of one scenario and planner (zero where none is stored yet)."""

    scenario: str
    planner: str
    responses: int


class AnalysisOut(BaseModel):
    """A study's analysis so far: the tables are the rows of the run's CSV files, as objects
    keyed by their columns (null where a test could not run)."""

    study: str
    error_bar: str
    instrument: str = Field(description="the instrument analysed")
    instruments: list[str] = Field(description="the study's per-trial rating instruments")
    include_withdrawn: bool
    withdrawn_left_out: int = Field(description="withdrawn participants whose answers are out")
    responses: int = Field(description="answer sheets analyzed")
    counts: list[ResponseCountOut]
    export_sha256: str | None = Field(description="the analyzed export's digest; null if empty")
    warnings: list[str]
    summary: list[dict[str, Any]] = Field(description="rows of summary.csv")
    tests: list[dict[str, Any]] = Field(description="rows of tests.csv")
    reliability: list[dict[str, Any]] = Field(description="rows of reliability.csv")
    files: dict[str, str] = Field(description="file name -> its download URL; empty if no run")


class SafetyOut(BaseModel):
    """The safety state every console page shows (``service.robot_safety.safety_of``)."""

    state: SafetyState
    headline: str
    action: str


class RobotStatusOut(BaseModel):
    robot_id: str
    link: str = Field(description="disabled (no zenoh config), connecting or connected")
    alive: bool = Field(description="the runtime's liveliness token is up")
    status: dict[str, Any] | None = Field(
        description="the runtime's latest status message, as published"
    )
    status_age_s: float | None
    last_event: dict[str, Any] | None
    safety: SafetyOut


class EstopOut(BaseModel):
    """The e-stop's answer: ``error`` when it was not confirmed, else the runtime's ``reply``."""

    robot_id: str
    engage: bool
    confirmed: bool
    error: str | None = None
    reply: dict[str, Any] | None = None


class CallerOut(BaseModel):
    """Who the request was made by, and how it authenticated (token, cookie or tablet)."""

    name: str
    role: str
    via: str


class TokenListed(BaseModel):
    """An API token as listed: never the token itself."""

    id: int
    name: str
    username: str
    created_at: Timestamp
    expires_at: Timestamp
    revoked_at: Timestamp | None


class SessionsEndedOut(BaseModel):
    username: str
    sessions_ended: int


# --- the audit trail ---------------------------------------------------------------------------

MAX_AUDIT_PAGE = 1000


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
    limit: int = Field(default=100, ge=1, le=MAX_AUDIT_PAGE)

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


# --- the codebook (``GET /api/studies/{id}/codebook``) -------------------------------------


class CodebookScaleOut(BaseModel):
    min: int
    max: int


class CodebookItemOut(BaseModel):
    id: str
    kind: str
    required: bool
    reversed: bool = Field(description="coded min + max - raw")
    scale: CodebookScaleOut | None = Field(description="what a rating lies on; none otherwise")
    subscale: str | None
    options: list[str] = Field(description="the codes a choice stores")
    stored_in: list[str] = Field(description="the downloads that hold its answers")


class CodebookScoreOut(BaseModel):
    items: list[str]
    scoring: str
    rule: str = Field(description="the scoring rule in words")


class CodebookSubscaleOut(CodebookScoreOut):
    id: str
    reversed_items: list[str]


class CodebookInstrumentOut(BaseModel):
    id: str
    version: str
    phases: list[Phase]
    items: list[CodebookItemOut]
    subscales: list[CodebookSubscaleOut]
    composite: CodebookScoreOut | None
    definition: dict[str, Any] = Field(
        description="the instrument as its file defines it, every text in every language"
    )


class CodebookConditionOut(BaseModel):
    label: str = Field(description="the blinded label participants saw (and ranked)")
    planner: str


class CodebookOut(BaseModel):
    """Every item, subscale and scoring rule of the study's instruments."""

    study: str
    languages: list[str]
    phases: dict[Phase, list[str]]
    conditions: list[CodebookConditionOut]
    instruments: list[CodebookInstrumentOut]
