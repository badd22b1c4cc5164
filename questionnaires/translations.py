"""Translations kept beside an instrument file rather than in it.

The paper's instrument must stay byte for byte as published (a test pins its digest), yet a lab
that runs the study in German needs its items in German. A translation file
(``translations/<instrument>.<language>.yaml``) gives, for one language, the texts the
instrument file has in its default language only: ``title``, ``instructions``, the scale's point
``labels`` and each item's ``text`` by item id, with a ``translation`` note saying who translated
and how far the texts are validated. :func:`with_translation` folds it into the instrument's
data before validation, so the merged instrument is checked as a file that declared both
languages would be: a missing text is refused naming it, and a translation of an item the
instrument does not have is refused naming the translation's field.

Only texts the file holds as plain strings (its default language) are translated; an instrument
that already declares several languages is translated in its own file.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from questionnaires.errors import InstrumentError, NestedRule
from questionnaires.texts import DEFAULT_LANGUAGES, check_languages

TRANSLATED = ("title", "instructions", "labels", "items", "translation")
"""The fields of a translation file besides ``instrument`` and ``language``."""


def _mapping(value: Any, field: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise InstrumentError(field, "must be a mapping")
    return value


def _text(value: Any, field: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise InstrumentError(field, "must be a non-empty text")
    return value


def _paired(base: Any, translated: str, language: str, default: str) -> Any:
    """``base`` (a default-language string) with ``translated`` beside it; anything else is
    left as it is, for the instrument's validation to judge."""
    return {default: base, language: translated} if isinstance(base, str) else base


def with_translation(data: Mapping[str, Any], translation: Any, instrument_id: str) -> dict:
    """The instrument data ``data`` with the texts of ``translation`` (a translation file's
    data) added as one more language; raises :class:`InstrumentError` naming the translation's
    field (``items.q9``) when it does not fit the instrument."""
    spec = _mapping(translation, "(translation)")
    unknown = sorted(set(spec) - {"instrument", "language", *TRANSLATED})
    if unknown:
        raise InstrumentError(unknown[0], f"is not a translation field (known: {TRANSLATED})")
    if spec.get("instrument") != instrument_id:
        raise InstrumentError("instrument", f"must name the instrument {instrument_id!r}")
    language = _text(spec.get("language"), "language")
    declared = list(data.get("languages", DEFAULT_LANGUAGES))
    if len(declared) != 1:
        raise InstrumentError(
            "language", "translates only an instrument in one language; add it to the file"
        )
    try:
        check_languages([*declared, language])
    except NestedRule as exc:
        raise InstrumentError("language", str(exc)) from exc
    (default,) = declared
    merged = dict(data)
    merged["languages"] = [default, language]
    for field in ("title", "instructions"):
        if field in spec:
            merged[field] = _paired(data.get(field), _text(spec[field], field), language, default)
    merged["scale"] = _scale(data, spec, language, default)
    merged["items"] = _items(data, spec, language, default)
    if "translation" in spec:
        merged["translation"] = _text(spec["translation"], "translation")
    return merged


def _scale(data: Mapping[str, Any], spec: Mapping[str, Any], language: str, default: str) -> Any:
    scale = data.get("scale")
    if "labels" not in spec or not isinstance(scale, Mapping):
        return scale
    labels = dict(scale.get("labels") or {})
    for point, text in _mapping(spec["labels"], "labels").items():
        if point not in labels:
            raise InstrumentError(f"labels.{point}", "is not a labelled point of the scale")
        labels[point] = _paired(labels[point], _text(text, f"labels.{point}"), language, default)
    return {**scale, "labels": labels}


def _items(data: Mapping[str, Any], spec: Mapping[str, Any], language: str, default: str) -> Any:
    items = data.get("items")
    texts = _mapping(spec.get("items", {}), "items")
    if not isinstance(items, list):
        return items
    known = {item.get("id") for item in items if isinstance(item, Mapping)}
    for item_id in texts:
        if item_id not in known:
            raise InstrumentError(f"items.{item_id}", "is not an item of the instrument")
    merged = []
    for item in items:
        if isinstance(item, Mapping) and item.get("id") in texts:
            field = f"items.{item['id']}"
            text = _text(texts[item["id"]], field)
            item = {**item, "text": _paired(item.get("text"), text, language, default)}
        merged.append(item)
    return merged
