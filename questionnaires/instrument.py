"""Questionnaire instruments as validated, immutable pydantic models, and their scoring.

An instrument file names its scale and items; negatively worded items carry ``reversed: true`` and
are scored ``min + max - raw`` so that a higher coded value always means a better-rated robot. The
models are frozen and refuse unknown fields, like the study protocols and the runtime's
configuration, and every size is bounded. A broken file is refused with the path of the field and
the rule it breaks (``items[1].reversed: must be true or false``), because an experimenter editing
YAML by hand needs to know exactly what to fix.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    StrictStr,
    StringConstraints,
    ValidationError,
    ValidationInfo,
    field_serializer,
    field_validator,
    model_validator,
)
from pydantic_core import ErrorDetails

if TYPE_CHECKING:
    import numpy as np

MAX_FILE_BYTES = 64 * 1024
"""An instrument file larger than this is refused before YAML parsing."""
MAX_SCALE_POINTS = 101
"""The tablet draws one button per scale point; a 0-100 slider-like scale is the widest."""
SCALE_BOUND = 1000
"""Scale ends lie within ±this: the coded values are stored as small integers."""
MAX_ITEMS = 100
RESERVED_ITEM_ID = "composite"
"""The analysis' item id of the mean score (``analysis.tidy.COMPOSITE``), so no item may use it."""
_ID_CHARS = frozenset("abcdefghijklmnopqrstuvwxyz0123456789-_.")
Points = TypeVar("Points", int, "np.ndarray")


class InstrumentError(ValueError):
    """A broken instrument file, or a response that does not fit the instrument.

    ``field`` is the dotted path of the offending field (``items[1].reversed``, ``q3``) so that
    API layers can report it without parsing the message.
    """

    def __init__(self, field: str, rule: str) -> None:
        super().__init__(f"{field}: {rule}")
        self.field = field
        self.rule = rule


class _Rule(ValueError):
    """A validator's refusal that names a field below the one being validated.

    ``below`` is appended to pydantic's location (``("labels", 9)`` under ``scale``), so that a
    check that needs several fields still names the one at fault.
    """

    def __init__(self, below: tuple[str | int, ...], rule: str) -> None:
        super().__init__(rule)
        self.below = below


def _identifier(value: str) -> str:
    if not set(value) <= _ID_CHARS:
        raise ValueError("may only hold lower-case letters, digits, '-', '_' and '.'")
    return value


def _non_blank(value: str) -> str:
    if not value.strip():
        raise ValueError("must be non-empty text")
    return value


def _version_text(value: Any) -> Any:
    """YAML reads ``version: 1.0`` as a float: a number becomes its text; a boolean is refused."""
    if isinstance(value, bool):
        raise ValueError("must be a string such as '1.0'")
    if isinstance(value, int | float):
        return str(value)
    return value


Identifier = Annotated[StrictStr, Field(min_length=1, max_length=64), AfterValidator(_identifier)]
Label = Annotated[StrictStr, Field(max_length=200), AfterValidator(_non_blank)]
ItemText = Annotated[
    StrictStr, StringConstraints(strip_whitespace=True, min_length=1, max_length=500)
]
Version = Annotated[StrictStr, BeforeValidator(_version_text), Field(min_length=1, max_length=32)]


class Labels(Mapping[int, str]):
    """A scale's point labels, read-only and in point order.

    A plain mapping class rather than ``types.MappingProxyType``, so that an instrument can be
    pickled and deep-copied like any other value.
    """

    __slots__ = ("_labels",)

    def __init__(self, labels: Mapping[int, str] | None = None) -> None:
        self._labels = dict(sorted((labels or {}).items()))

    def __getitem__(self, point: int) -> str:
        return self._labels[point]

    def __iter__(self) -> Iterator[int]:
        return iter(self._labels)

    def __len__(self) -> int:
        return len(self._labels)

    def __repr__(self) -> str:
        return f"Labels({self._labels!r})"


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Scale(_Frozen):
    """An integer rating scale ``min..max`` with optional labels for some or all points.

    ``labels`` is read-only and sorted by point.
    """

    min: StrictInt = Field(ge=-SCALE_BOUND, le=SCALE_BOUND)
    max: StrictInt = Field(ge=-SCALE_BOUND, le=SCALE_BOUND)
    labels: Annotated[
        Mapping[StrictInt, Label],
        BeforeValidator(lambda value: {} if value is None else value),
        Field(max_length=MAX_SCALE_POINTS),
    ] = Labels()

    @field_validator("max")
    @classmethod
    def _above_min(cls, high: int, info: ValidationInfo) -> int:
        low = info.data.get("min")
        if low is None:
            return high
        if high <= low:
            raise ValueError(f"must be greater than scale.min ({low})")
        if high - low + 1 > MAX_SCALE_POINTS:
            widest = low + MAX_SCALE_POINTS - 1
            raise ValueError(
                f"must be at most {widest}: a scale has at most {MAX_SCALE_POINTS} points"
            )
        return high

    @field_validator("labels")
    @classmethod
    def _on_the_scale(cls, labels: Mapping[int, str], info: ValidationInfo) -> Mapping[int, str]:
        low, high = info.data.get("min"), info.data.get("max")
        if low is not None and high is not None:
            for point in labels:
                if not low <= point <= high:
                    raise _Rule((point,), f"must be a point of {low}..{high}")
        return Labels(labels)

    @field_serializer("labels")
    def _plain_labels(self, labels: Mapping[int, str]) -> dict[int, str]:
        return dict(labels)

    def reverse(self, points: Points) -> Points:
        """``min + max - points``: the one formula of reverse-coding, for a point or an array."""
        return self.min + self.max - points

    def contains(self, value: int) -> bool:
        return self.min <= value <= self.max

    @property
    def points(self) -> list[int]:
        return list(range(self.min, self.max + 1))


class Item(_Frozen):
    """One questionnaire item; ``reversed`` marks a negatively worded one."""

    id: Identifier
    text: ItemText
    reversed: StrictBool = False

    @field_validator("id")
    @classmethod
    def _not_reserved(cls, item_id: str) -> str:
        if item_id == RESERVED_ITEM_ID:
            raise ValueError(f"{RESERVED_ITEM_ID!r} is reserved for the mean score")
        return item_id


@dataclass(frozen=True)
class ScoredItem:
    """An answer as stored: the value the participant chose and the reverse-coded value."""

    item: str
    raw: int
    reversed: bool
    coded: int


class Instrument(_Frozen):
    """A validated instrument. ``score`` is the only place where reverse-coding happens.

    ``title`` defaults to the id.
    """

    id: Identifier
    version: Version
    title: Annotated[StrictStr, Field(max_length=200)]
    scale: Scale
    items: tuple[Item, ...] = Field(min_length=1, max_length=MAX_ITEMS)

    @model_validator(mode="before")
    @classmethod
    def _title_defaults_to_id(cls, data: Any) -> Any:
        if isinstance(data, Mapping) and "title" not in data and "id" in data:
            return {**data, "title": data["id"]}
        return data

    @field_validator("items")
    @classmethod
    def _unique_ids(cls, items: tuple[Item, ...]) -> tuple[Item, ...]:
        seen: set[str] = set()
        for index, item in enumerate(items):
            if item.id in seen:
                raise _Rule((index, "id"), f"duplicates item {item.id!r}")
            seen.add(item.id)
        return items

    @property
    def item_ids(self) -> list[str]:
        return [item.id for item in self.items]

    def item(self, item_id: str) -> Item:
        for item in self.items:
            if item.id == item_id:
                return item
        raise InstrumentError(item_id, f"is not an item of instrument {self.id!r}")

    def code(self, item_id: str, raw: int) -> int:
        """Reverse-code ``raw`` when the item is negatively worded (``min + max - raw``)."""
        item = self.item(item_id)
        return self.scale.reverse(raw) if item.reversed else raw

    def score(self, answers: Mapping[str, Any]) -> list[ScoredItem]:
        """Validate a complete set of answers and return them scored, in the instrument's order.

        Every item is required and every value must be an integer on the scale (booleans and
        floats such as 3.5 are refused, not rounded); unknown items are refused rather than
        dropped, so that a tablet bug cannot lose data silently.
        """
        known = set(self.item_ids)
        for key in answers:
            if key not in known:
                raise InstrumentError(str(key), f"is not an item of instrument {self.id!r}")
        scored = []
        for item in self.items:
            if item.id not in answers:
                raise InstrumentError(item.id, "is required: every item must be answered")
            raw = answers[item.id]
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise InstrumentError(item.id, f"must be an integer, got {raw!r}")
            if not self.scale.contains(raw):
                raise InstrumentError(
                    item.id, f"must lie on the scale {self.scale.min}..{self.scale.max}, got {raw}"
                )
            scored.append(
                ScoredItem(
                    item=item.id, raw=raw, reversed=item.reversed, coded=self.code(item.id, raw)
                )
            )
        return scored

    def to_dict(self) -> dict[str, Any]:
        """The instrument as plain JSON data (for codebooks): scale labels keyed by text."""
        return self.model_dump(mode="json")


def _field_path(loc: tuple[str | int, ...]) -> str:
    """``("items", 1, "reversed")`` -> ``items[1].reversed``, ``("scale", "labels", 9)`` ->
    ``scale.labels.9``: a position in a list is bracketed, a mapping's key is not."""
    path = ""
    for previous, part in zip((None, *loc), loc, strict=False):
        if part == "[key]":
            continue
        if previous == "items":
            path += f"[{part}]"
        else:
            path += f".{part}" if path else str(part)
    return path or "(file)"


def _rule(error: ErrorDetails) -> str:
    """The rule an error breaks, in the words of an instrument file's author."""
    kind, given, context = error["type"], error.get("input"), error.get("ctx") or {}
    if kind == "missing":
        return "is required"
    if kind == "extra_forbidden":
        return "is not a known field"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"must be an integer, got {given!r}"
    if kind in ("bool_type", "bool_parsing"):
        return "must be true or false"
    if kind == "string_type":
        return "must be text"
    if kind in ("model_type", "model_attributes_type", "dict_type", "mapping_type"):
        return "must be a mapping"
    if kind in ("tuple_type", "list_type"):
        return "must be a list"
    if kind == "too_short":
        return f"must hold at least {context.get('min_length')} entries"
    if kind == "too_long":
        return f"must hold at most {context.get('max_length')} entries"
    if kind == "string_too_short":
        return "must be non-empty text"
    if kind == "string_too_long":
        return f"must be at most {context.get('max_length')} characters"
    return error["msg"].removeprefix("Value error, ")


def parse_instrument(data: Any) -> Instrument:
    """Validate instrument data already read from YAML or JSON; raises :class:`InstrumentError`."""
    if not isinstance(data, Mapping):
        raise InstrumentError("(file)", "must be a mapping with id, version, scale and items")
    try:
        return Instrument.model_validate(data)
    except ValidationError as exc:
        error = exc.errors()[0]
        cause = (error.get("ctx") or {}).get("error")
        below = cause.below if isinstance(cause, _Rule) else ()
        raise InstrumentError(_field_path((*error["loc"], *below)), _rule(error)) from exc


def load_instrument_file(path: str | Path) -> Instrument:
    """Load and validate an instrument from a YAML file (an analyst's draft; never cached, so
    an edited draft is read afresh)."""
    with Path(path).open("rb") as file:
        raw = file.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:
        raise InstrumentError("(file)", f"is larger than {MAX_FILE_BYTES // 1024} KiB")
    try:
        data = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        raise InstrumentError("(file)", f"is not valid YAML: {exc}") from exc
    return parse_instrument(data)
