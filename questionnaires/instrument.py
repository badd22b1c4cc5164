"""Loading, validating and scoring questionnaire instruments.

An instrument file names its scale and items; negatively worded items carry ``reversed: true`` and
are scored ``min + max - raw`` so that a higher coded value always means a better-rated robot. A
broken file is refused with the path of the field and the rule it breaks, because an experimenter
editing YAML by hand needs to know exactly what to fix.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

_ID_CHARS = set("abcdefghijklmnopqrstuvwxyz0123456789-_.")


class InstrumentError(ValueError):
    """A broken instrument file, or a response that does not fit the instrument.

    ``field`` is the dotted path of the offending field (``items[1].reversed``, ``q3``) so that
    API layers can report it without parsing the message.
    """

    def __init__(self, field: str, rule: str) -> None:
        super().__init__(f"{field}: {rule}")
        self.field = field
        self.rule = rule


@dataclass(frozen=True)
class Scale:
    """An integer rating scale ``min..max`` with optional labels for some or all points."""

    min: int
    max: int
    labels: Mapping[int, str]

    def contains(self, value: int) -> bool:
        return self.min <= value <= self.max

    @property
    def points(self) -> list[int]:
        return list(range(self.min, self.max + 1))


@dataclass(frozen=True)
class Item:
    """One questionnaire item; ``reversed`` marks a negatively worded one."""

    id: str
    text: str
    reversed: bool


@dataclass(frozen=True)
class ScoredItem:
    """An answer as stored: the value the participant chose and the reverse-coded value."""

    item: str
    raw: int
    reversed: bool
    coded: int


@dataclass(frozen=True)
class Instrument:
    """A validated instrument. ``score`` is the only place where reverse-coding happens."""

    id: str
    version: str
    title: str
    scale: Scale
    items: tuple[Item, ...]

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
        return self.scale.min + self.scale.max - raw if item.reversed else raw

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
        """The instrument as plain data (for codebooks and the tablet page)."""
        return {
            "id": self.id,
            "version": self.version,
            "title": self.title,
            "scale": {
                "min": self.scale.min,
                "max": self.scale.max,
                "labels": {str(k): v for k, v in self.scale.labels.items()},
            },
            "items": [
                {"id": item.id, "text": item.text, "reversed": item.reversed} for item in self.items
            ],
        }


def _require(data: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in data:
        raise InstrumentError(f"{where}{key}", "is required")
    return data[key]


def _identifier(value: Any, field: str) -> str:
    if not isinstance(value, str) or not value:
        raise InstrumentError(field, "must be a non-empty string")
    if not set(value) <= _ID_CHARS:
        raise InstrumentError(field, "may only hold lower-case letters, digits, '-', '_' and '.'")
    return value


def _integer(value: Any, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise InstrumentError(field, f"must be an integer, got {value!r}")
    return value


def _parse_scale(raw: Any) -> Scale:
    if not isinstance(raw, Mapping):
        raise InstrumentError("scale", "must be a mapping with min, max and labels")
    low = _integer(_require(raw, "min", "scale."), "scale.min")
    high = _integer(_require(raw, "max", "scale."), "scale.max")
    if high <= low:
        raise InstrumentError("scale.max", f"must be greater than scale.min ({low})")
    labels_raw = raw.get("labels") or {}
    if not isinstance(labels_raw, Mapping):
        raise InstrumentError("scale.labels", "must map scale points to label text")
    labels: dict[int, str] = {}
    for key, text in labels_raw.items():
        point = _integer(key, f"scale.labels.{key}")
        if not low <= point <= high:
            raise InstrumentError(f"scale.labels.{key}", f"must be a point of {low}..{high}")
        if not isinstance(text, str) or not text.strip():
            raise InstrumentError(f"scale.labels.{key}", "must be non-empty text")
        labels[point] = text
    return Scale(min=low, max=high, labels=dict(sorted(labels.items())))


def _parse_items(raw: Any) -> tuple[Item, ...]:
    if not isinstance(raw, list) or not raw:
        raise InstrumentError("items", "must be a non-empty list")
    items: list[Item] = []
    seen: set[str] = set()
    for index, entry in enumerate(raw):
        where = f"items[{index}]"
        if not isinstance(entry, Mapping):
            raise InstrumentError(where, "must be a mapping with id, text and reversed")
        item_id = _identifier(_require(entry, "id", f"{where}."), f"{where}.id")
        if item_id in seen:
            raise InstrumentError(f"{where}.id", f"duplicates item {item_id!r}")
        if item_id == "composite":
            raise InstrumentError(f"{where}.id", "'composite' is reserved for the mean score")
        seen.add(item_id)
        text = _require(entry, "text", f"{where}.")
        if not isinstance(text, str) or not text.strip():
            raise InstrumentError(f"{where}.text", "must be non-empty text")
        reversed_ = entry.get("reversed", False)
        if not isinstance(reversed_, bool):
            raise InstrumentError(f"{where}.reversed", "must be true or false")
        unknown = set(entry) - {"id", "text", "reversed"}
        if unknown:
            raise InstrumentError(f"{where}.{sorted(unknown)[0]}", "is not a known item field")
        items.append(Item(id=item_id, text=text.strip(), reversed=reversed_))
    return tuple(items)


def parse_instrument(data: Any) -> Instrument:
    """Validate instrument data already read from YAML or JSON."""
    if not isinstance(data, Mapping):
        raise InstrumentError("(file)", "must be a mapping with id, version, scale and items")
    unknown = set(data) - {"id", "version", "title", "scale", "items"}
    if unknown:
        raise InstrumentError(sorted(unknown)[0], "is not a known instrument field")
    instrument_id = _identifier(_require(data, "id", ""), "id")
    version = _require(data, "version", "")
    if not isinstance(version, str | int | float) or isinstance(version, bool):
        raise InstrumentError("version", "must be a string such as '1.0'")
    title = data.get("title", instrument_id)
    if not isinstance(title, str):
        raise InstrumentError("title", "must be text")
    return Instrument(
        id=instrument_id,
        version=str(version),
        title=title,
        scale=_parse_scale(_require(data, "scale", "")),
        items=_parse_items(_require(data, "items", "")),
    )


def load_instrument_file(path: str | Path) -> Instrument:
    """Load and validate an instrument from a YAML file."""
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise InstrumentError("(file)", f"is not valid YAML: {exc}") from exc
    return parse_instrument(data)


def available_instruments() -> list[str]:
    """Ids of the instruments shipped with navstudy."""
    folder = resources.files("questionnaires") / "instruments"
    return sorted(
        p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")
    )


def load_instrument(instrument_id: str) -> Instrument:
    """Load a shipped instrument by its id, the name of its file in ``instruments/``.

    Only ids of the registry (:func:`available_instruments`) are looked up, and an id is never
    taken as a path: a study protocol or a request names its instrument, so it must not make the
    service open a file of its choosing, nor learn from the answer whether one exists. The
    refusal is the same for every unknown id and lists the shipped ones. A YAML file of one's own
    (an analyst's draft) is loaded with :func:`load_instrument_file`.
    """
    known = available_instruments()
    if instrument_id not in known:
        raise InstrumentError(
            "instrument", f"{instrument_id!r} is not a shipped instrument (known: {known})"
        )
    resource = resources.files("questionnaires") / "instruments" / f"{instrument_id}.yaml"
    with resources.as_file(resource) as path:
        instrument = load_instrument_file(path)
    if instrument.id != instrument_id:
        raise InstrumentError("id", f"must match its file name {instrument_id!r}")
    return instrument
