"""The building blocks every instrument model shares: frozen models and identifiers.

Ids become column values in exports and keys of answers, so they are short and limited to
characters that need no quoting in a CSV file, a URL or a YAML key.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, StrictStr

MAX_ITEMS = 100
_ID_CHARS = frozenset("abcdefghijklmnopqrstuvwxyz0123456789-_.")
RESERVED_ID = "composite"
"""The analysis' item id of the mean score (``analysis.tidy.COMPOSITE``), so no item or
subscale may use it."""


class Frozen(BaseModel):
    """Every model of an instrument: immutable, and refusing fields it does not know."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def _identifier(value: str) -> str:
    if not set(value) <= _ID_CHARS:
        raise ValueError("may only hold lower-case letters, digits, '-', '_' and '.'")
    return value


def _not_reserved(value: str) -> str:
    if value == RESERVED_ID:
        raise ValueError(f"{RESERVED_ID!r} is reserved for the mean score")
    return value


Identifier = Annotated[StrictStr, Field(min_length=1, max_length=64), AfterValidator(_identifier)]
"""An instrument's id or an option's stable code."""
ScoreId = Annotated[Identifier, AfterValidator(_not_reserved)]
"""The id of an item or a subscale: a column of the analysis, where the mean is ``composite``."""
