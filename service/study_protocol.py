"""Study protocol files: the YAML an experimenter writes to define a study.

A protocol names the planners (conditions), scenarios and approaches, repetitions, the
questionnaire instruments of each phase (:mod:`service.phases`) and the languages offered, the
counterbalancing scheme, the seed that makes every schedule
reproducible, the robot and the trial's goal. It is validated in full before anything is written,
and an error names the field (``planners[2].kind``) and the rule, so a typo never becomes a
half-created study.

Every string in it is a :data:`~service.text_rules.Line` (one line, no control characters), has
a pattern that admits none or is a word of the control plane's vocabulary (the scenarios,
approaches and modalities of :mod:`policy_runtime.protocol`), except the scenarios' instructions
to participants, which are :data:`~service.text_rules.Text` and may run over lines. The
instrument is named by its id in the questionnaires' registry, never by a path: a protocol
cannot make the service read a file.

``instrument: X`` (one per-trial sheet) is how protocols named their questionnaire before
phases; it still means ``per_trial: [X]``. The first per-trial instrument is the study's
analysed rating sheet (``Study.instrument_id``), so it must rate every item; the others, and
the pre- and post-study forms, may hold items of any kind. Every instrument must have its texts
in every offered language, since a participant must never meet a form in another language.
``tablet: {one_item_at_a_time: true}`` has the tablet show one item per screen, with progress.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from policy_runtime.protocol import (
    ROBOT_ID_PATTERN,
    SCENARIO_APPROACHES,
    Approach,
    Modality,
    Scenario,
)
from questionnaires import Instrument, InstrumentError, load_instrument
from service.phases import PER_TRIAL, PHASES, Phase
from service.text_rules import Line, Text

DEFAULT_INSTRUCTIONS: dict[Approach, str] = {
    "frontal": "Walk towards the robot along a natural path, at your usual pace.",
    "direct": "Both of you: walk directly towards the robot.",
    "diverge": "Both of you: walk forward, then move apart from each other as you near the robot.",
    "one_side": "Both of you: walk towards the same side of the robot.",
}
NAME_PATTERN = r"^[a-z0-9][a-z0-9_-]{0,63}$"  # a Rust regex in pydantic: no newline before $
MAX_PROTOCOL_BYTES = 256 * 1024  # the paper's protocol is 2 KiB
MAX_PROTOCOL_DEPTH = 16  # mappings and lists inside each other; a protocol needs 4
MAX_PROTOCOL_ALIASES = 64
MAX_PHASE_INSTRUMENTS = 8
InstrumentId = Annotated[Line, Field(min_length=1, max_length=64)]
Language = Annotated[Line, Field(min_length=1, max_length=16)]


class ProtocolFileError(ValueError):
    """A protocol that cannot be used; ``field`` is its dotted path."""

    def __init__(self, field: str, rule: str) -> None:
        super().__init__(f"{field}: {rule}")
        self.field = field
        self.rule = rule


class NestedFieldError(ValueError):
    """A model validator's refusal naming a field below the model (``per_trial[1]``)."""

    def __init__(self, below: tuple[str | int, ...], rule: str) -> None:
        super().__init__(rule)
        self.below = below


def _shipped(instrument_id: str) -> Instrument:
    """The registry's instrument; the refusal lists the shipped ids (never a path)."""
    try:
        return load_instrument(instrument_id)
    except InstrumentError as exc:
        raise ValueError(exc.rule) from exc


def _rating_sheet(instrument_id: str) -> Instrument:
    """The analysed per-trial sheet holds ratings on one scale, so a form of other kinds
    (demographics, a ranking) is refused here rather than when the first tablet opens it."""
    found = _shipped(instrument_id)
    if not found.rates_every_item:
        raise ValueError(
            f"{instrument_id!r} is not a per-trial rating instrument: the per-trial sheet needs "
            "every item rated on one scale"
        )
    return found


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PlannerSpec(_Strict):
    name: str = Field(pattern=NAME_PATTERN)
    kind: Literal["learned", "classical", "external"]
    modality: Modality | None = None
    checkpoint: Line | None = Field(default=None, min_length=1, max_length=500)
    runtime_planner: Line | None = Field(
        default=None,
        min_length=1,
        max_length=64,
        description="the runtime's name for it, when it differs from name",
    )

    @model_validator(mode="after")
    def _learned_needs_modality(self) -> PlannerSpec:
        if self.kind == "learned" and self.modality is None:
            raise ValueError("a learned planner needs a modality (multimodal, lidar or rgb)")
        if self.kind != "learned" and (self.modality or self.checkpoint):
            raise ValueError("only learned planners take a modality or checkpoint")
        return self

    @property
    def runtime_name(self) -> str:
        return self.runtime_planner or self.name


class ScenarioSpec(_Strict):
    name: Scenario
    approaches: list[Approach] = Field(min_length=1)
    instructions: dict[Approach, Annotated[Text, Field(min_length=1, max_length=2000)]] = Field(
        default_factory=dict
    )

    @model_validator(mode="after")
    def _approaches_fit(self) -> ScenarioSpec:
        allowed = SCENARIO_APPROACHES[self.name]
        for approach in self.approaches:
            if approach not in allowed:
                raise ValueError(
                    f"approach {approach!r} does not belong to {self.name} (allowed: {allowed})"
                )
        if len(set(self.approaches)) != len(self.approaches):
            raise ValueError("approaches must not repeat")
        for approach in self.instructions:
            if approach not in self.approaches:
                raise ValueError(f"instructions name {approach!r}, which is not an approach here")
        return self

    @property
    def persons(self) -> int:
        return 1 if self.name == "one_person" else 2

    def instruction(self, approach: Approach) -> str:
        return self.instructions.get(approach, DEFAULT_INSTRUCTIONS[approach])


class TabletSpec(_Strict):
    """How the participant tablet shows a form."""

    one_item_at_a_time: bool = Field(
        default=False,
        description="one item per screen with its progress (3 of 18) and back/next, instead "
        "of the whole form on one scrolling page",
    )


class StudyProtocol(_Strict):
    slug: str = Field(pattern=NAME_PATTERN)
    title: Line = Field(min_length=1, max_length=200)
    robot_id: str = Field(pattern=ROBOT_ID_PATTERN)
    seed: int = Field(ge=0, le=2**31 - 1)
    goal_distance_m: float = Field(gt=0, le=50)
    trial_timeout_s: float = Field(default=60.0, gt=0, le=600)
    repetitions: int = Field(default=1, ge=1, le=20)
    counterbalancing: Literal["williams", "none"] = "williams"
    blinded: bool = True
    instrument: Line | None = Field(
        default=None, min_length=1, description="before phases: means per_trial: [instrument]"
    )
    pre_study: list[InstrumentId] = Field(default_factory=list, max_length=MAX_PHASE_INSTRUMENTS)
    per_trial: list[InstrumentId] = Field(default_factory=list, max_length=MAX_PHASE_INSTRUMENTS)
    post_study: list[InstrumentId] = Field(default_factory=list, max_length=MAX_PHASE_INSTRUMENTS)
    languages: list[Language] = Field(default_factory=lambda: ["en"], min_length=1, max_length=8)
    consent_form_version: Line = Field(default="1.0", min_length=1, max_length=32)
    tablet: TabletSpec = Field(default_factory=TabletSpec)
    planners: list[PlannerSpec] = Field(min_length=1, max_length=26)
    scenarios: list[ScenarioSpec] = Field(min_length=1)

    @field_validator("planners")
    @classmethod
    def _unique_planners(cls, planners: list[PlannerSpec]) -> list[PlannerSpec]:
        names = [p.name for p in planners]
        duplicated = sorted({n for n in names if names.count(n) > 1})
        if duplicated:
            raise ValueError(f"planner names must be unique; repeated: {duplicated}")
        return planners

    @field_validator("scenarios")
    @classmethod
    def _unique_scenarios(cls, scenarios: list[ScenarioSpec]) -> list[ScenarioSpec]:
        names = [s.name for s in scenarios]
        if len(set(names)) != len(names):
            raise ValueError("each scenario may appear once")
        return scenarios

    @field_validator("instrument")
    @classmethod
    def _instrument_exists(cls, instrument: str | None) -> str | None:
        if instrument is not None:
            _rating_sheet(instrument)
        return instrument

    @field_validator("pre_study", "per_trial", "post_study")
    @classmethod
    def _phase_instruments(cls, instruments: list[str]) -> list[str]:
        """Each a shipped instrument, once per phase (a form is answered once per phase)."""
        for index, instrument in enumerate(instruments):
            try:
                _shipped(instrument)
            except ValueError as exc:
                raise NestedFieldError((index,), str(exc)) from exc
            if instrument in instruments[:index]:
                raise NestedFieldError((index,), f"repeats instrument {instrument!r}")
        return instruments

    @field_validator("languages")
    @classmethod
    def _distinct_languages(cls, languages: list[str]) -> list[str]:
        for index, language in enumerate(languages):
            if language in languages[:index]:
                raise NestedFieldError((index,), f"repeats language {language!r}")
        return languages

    @model_validator(mode="after")
    def _one_per_trial_list(self) -> StudyProtocol:
        if self.instrument is not None and self.per_trial:
            raise NestedFieldError(
                ("per_trial",), "give either instrument (the older form) or per_trial, not both"
            )
        if self.instrument is None and not self.per_trial:
            raise NestedFieldError(
                ("per_trial",), "is required: the instruments answered after each trial"
            )
        if self.instrument is None:
            try:
                _rating_sheet(self.per_trial[0])
            except ValueError as exc:
                raise NestedFieldError(("per_trial", 0), str(exc)) from exc
        return self

    @model_validator(mode="after")
    def _instruments_speak_every_language(self) -> StudyProtocol:
        for phase, instruments in self.phases.items():
            for index, instrument_id in enumerate(instruments):
                missing = [x for x in self.languages if x not in _shipped(instrument_id).languages]
                if missing:
                    field = ("instrument",) if self.instrument else (phase, index)
                    raise NestedFieldError(
                        field,
                        f"{instrument_id!r} has no texts in {missing} (offered in languages): "
                        "every instrument must provide every offered language",
                    )
        return self

    @property
    def phases(self) -> dict[Phase, list[str]]:
        """The instruments of each phase, in order (``instrument`` as ``per_trial``)."""
        per_trial = [self.instrument] if self.instrument is not None else self.per_trial
        named = {"pre_study": self.pre_study, PER_TRIAL: per_trial, "post_study": self.post_study}
        return {phase: list(named[phase]) for phase in PHASES}


def _field_path(loc: tuple[Any, ...]) -> str:
    path = ""
    for part in loc:
        if isinstance(part, int):
            path += f"[{part}]"
        else:
            path += f".{part}" if path else str(part)
    return path or "(protocol)"


def parse_protocol(data: Any) -> StudyProtocol:
    """Validate protocol data (already parsed YAML); raises :class:`ProtocolFileError`."""
    if not isinstance(data, dict):
        raise ProtocolFileError("(protocol)", "must be a mapping of protocol fields")
    try:
        return StudyProtocol.model_validate(data)
    except ValidationError as exc:
        error = exc.errors()[0]
        message = error["msg"].removeprefix("Value error, ")
        cause = (error.get("ctx") or {}).get("error")
        below = cause.below if isinstance(cause, NestedFieldError) else ()
        raise ProtocolFileError(_field_path((*error["loc"], *below)), message) from exc


def load_yaml_bounded(text: str, field: str = "(protocol)") -> Any:
    """``yaml.safe_load`` for untrusted protocol text, with its size, nesting and aliases bounded
    first: the parser's events are counted (it keeps no recursion; the composer that builds the
    objects recurses, so 900 levels of nesting would end in a RecursionError)."""
    # surrogatepass: a lone surrogate (JSON's "\ud800") is counted here and refused by the parser
    size = len(text.encode("utf-8", "surrogatepass"))
    if len(text) > MAX_PROTOCOL_BYTES or size > MAX_PROTOCOL_BYTES:
        raise ProtocolFileError(field, f"is larger than {MAX_PROTOCOL_BYTES // 1024} KiB")
    depth = aliases = 0
    try:
        for parsed in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(parsed, yaml.CollectionStartEvent):
                depth += 1
                if depth > MAX_PROTOCOL_DEPTH:
                    raise ProtocolFileError(
                        field, f"nests deeper than {MAX_PROTOCOL_DEPTH} levels of mappings or lists"
                    )
            elif isinstance(parsed, yaml.CollectionEndEvent):
                depth -= 1
            elif isinstance(parsed, yaml.AliasEvent):
                aliases += 1
                if aliases > MAX_PROTOCOL_ALIASES:
                    raise ProtocolFileError(
                        field, f"uses more than {MAX_PROTOCOL_ALIASES} aliases (*name)"
                    )
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ProtocolFileError(field, f"is not valid YAML: {exc}") from exc


def parse_protocol_text(text: str) -> StudyProtocol:
    return parse_protocol(load_yaml_bounded(text))


def load_protocol(path: str | Path) -> StudyProtocol:
    return parse_protocol_text(Path(path).read_text(encoding="utf-8"))
