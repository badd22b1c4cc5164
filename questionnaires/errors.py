"""How a broken instrument file or a misfitting answer is refused: the field's dotted path and
the rule it breaks, in the words of the experimenter who edits the YAML by hand.

Pydantic reports a location tuple and an error type; this module turns them into
``items[1].reversed: must be true or false`` once, for every model of the package.
"""

from __future__ import annotations

from pydantic import ValidationError
from pydantic_core import ErrorDetails

KEYED_BY_NUMBER = "labels"
"""The one mapping keyed by integers (a scale's point labels): its keys are not list positions."""


class InstrumentError(ValueError):
    """A broken instrument file, or a response that does not fit the instrument.

    ``field`` is the dotted path of the offending field (``items[1].reversed``, ``q3``) so that
    API layers can report it without parsing the message.
    """

    def __init__(self, field: str, rule: str) -> None:
        super().__init__(f"{field}: {rule}")
        self.field = field
        self.rule = rule


class NestedRule(ValueError):
    """A validator's refusal that names a field below the one being validated.

    ``below`` is appended to pydantic's location (``("labels", 9)`` under ``scale``), so that a
    check that needs several fields still names the one at fault.
    """

    def __init__(self, below: tuple[str | int, ...], rule: str) -> None:
        super().__init__(rule)
        self.below = below


def field_path(loc: tuple[str | int, ...], tags: frozenset[str] = frozenset()) -> str:
    """``("items", 1, "reversed")`` -> ``items[1].reversed``, ``("scale", "labels", 9)`` ->
    ``scale.labels.9``: a list position is bracketed, a mapping's key is not. ``tags`` are the
    names pydantic puts into the location of a tagged union's member (an item's kind); the
    author never wrote them, so they are left out."""
    path = ""
    for previous, part in zip((None, *loc), loc, strict=False):
        if part == "[key]" or (part in tags and isinstance(previous, int)):
            continue
        if isinstance(part, int) and previous != KEYED_BY_NUMBER:
            path += f"[{part}]"
        else:
            path += f".{part}" if path else str(part)
    return path or "(file)"


def _rule(error: ErrorDetails) -> str:
    """The rule an error breaks, in the words of an instrument file's author."""
    kind, given, context = error["type"], error.get("input"), error.get("ctx") or {}
    simple = {
        "missing": "is required",
        "extra_forbidden": "is not a known field",
        "string_type": "must be text",
        "string_too_short": "must be non-empty text",
        "bool_type": "must be true or false",
        "bool_parsing": "must be true or false",
        "tuple_type": "must be a list",
        "list_type": "must be a list",
    }
    if kind in simple:
        return simple[kind]
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"must be an integer, got {given!r}"
    if kind in ("model_type", "model_attributes_type", "dict_type", "mapping_type"):
        return "must be a mapping"
    if kind == "greater_than_equal":
        return f"must be at least {context.get('ge')}, got {given!r}"
    if kind == "less_than_equal":
        return f"must be at most {context.get('le')}, got {given!r}"
    if kind == "too_short":
        return f"must hold at least {context.get('min_length')} entries"
    if kind == "too_long":
        return f"must hold at most {context.get('max_length')} entries"
    if kind == "string_too_long":
        return f"must be at most {context.get('max_length')} characters"
    if kind == "literal_error":
        return f"must be one of {context.get('expected')}, got {given!r}"
    if kind == "union_tag_invalid":
        return f"must be one of {context.get('expected_tags')}, got {context.get('tag')!r}"
    return error["msg"].removeprefix("Value error, ")


def instrument_error(exc: ValidationError, tags: frozenset[str] = frozenset()) -> InstrumentError:
    """The first of pydantic's errors as an :class:`InstrumentError` naming field and rule."""
    error = exc.errors()[0]
    context = error.get("ctx") or {}
    cause = context.get("error")
    below = cause.below if isinstance(cause, NestedRule) else ()
    if error["type"] == "union_tag_invalid":  # the tag names the field that picks the member
        below = (str(context.get("discriminator", "")).strip("'"),)
    return InstrumentError(field_path((*error["loc"], *below), tags), _rule(error))
