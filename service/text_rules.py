"""The one rule for text that people send: no control characters, no lone surrogates.

Why a rule at all: PostgreSQL refuses NUL in text (a query or an insert with one fails, a 500,
while SQLite stores it, so the two databases would disagree), the other control characters
(escape sequences, backspace, bell, U+0080-U+009F) garble the console, the tidy CSV and the logs
an experimenter reads, and a lone surrogate (JSON may carry ``"\\ud800"``) has no UTF-8 form, so
neither database nor any JSON answer can hold it. Refusing them where the request is parsed
gives a 422 that names the field, before anything is written.

Two kinds of text, decided by what the field is for:

- :data:`Line`: one line (titles, slugs, names, codes, versions, ids): no control character at
  all, so no newline and no tab either;
- :data:`Text`: prose that may run over lines (a scenario's instructions to participants, the
  reason a trial was aborted or a participant withdrew): tab, newline and carriage return are
  allowed (a browser's text area sends CR LF), every other control character is refused.
"""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import AfterValidator
from pydantic_core import PydanticCustomError

ERROR_TYPE = "control_character"
LINE_RULE = (
    "must be one line of text: no control characters (U+0000-U+001F such as NUL, tab and "
    "newline; U+007F-U+009F) and no lone surrogates"
)
TEXT_RULE = (
    "must be text without control characters other than tab and newline (no NUL, no "
    "U+0001-U+001F otherwise, no U+007F-U+009F) and without lone surrogates"
)
_LINE_REFUSED = re.compile("[\x00-\x1f\x7f-\x9f\ud800-\udfff]")
_TEXT_REFUSED = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f\ud800-\udfff]")


def control_problem(value: str, *, multiline: bool = False) -> str | None:
    """What breaks the rule in ``value`` (the rule, the character and where), or None.

    For code that checks text outside a request model and raises its own error with it.
    """
    found = (_TEXT_REFUSED if multiline else _LINE_REFUSED).search(value)
    if found is None:
        return None
    rule = TEXT_RULE if multiline else LINE_RULE
    return f"{rule}; found U+{ord(found.group()):04X} at position {found.start()}"


def _line(value: str) -> str:
    problem = control_problem(value)
    if problem is not None:
        raise PydanticCustomError(ERROR_TYPE, problem)
    return value


def _text(value: str) -> str:
    problem = control_problem(value, multiline=True)
    if problem is not None:
        raise PydanticCustomError(ERROR_TYPE, problem)
    return value


Line = Annotated[str, AfterValidator(_line)]
"""One line of text: no control character at all (see the module's docstring)."""

Text = Annotated[str, AfterValidator(_text)]
"""Text that may run over lines: tab, newline and carriage return, no other control character."""
