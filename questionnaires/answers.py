"""A participant's validated answer to one item, and the run-time lists an answer may rank.

What an answer may be depends on the item's kind (an integer on a scale, an option's code, a
list of codes, a bounded text, an order of the study's condition labels); the item checks it
(:mod:`questionnaires.items`) and returns an :class:`Answer`, so the service, the export and the
analysis read one shape whatever the kind.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, get_args

from questionnaires.errors import InstrumentError

AnswerValue = int | str | tuple[str, ...]
"""A rating (an integer), an option's code or a free text (text), codes or a ranking (a list)."""
MAX_RANKED = 20
"""A ranking orders at most this many labels: more would not fit a tablet's screen."""
MAX_RANKED_LABEL = 64
RunTimeList = Literal["conditions"]
"""What a ranking item may rank, given at run time: ``conditions``, the study's blinded labels."""
CONDITIONS: str = get_args(RunTimeList)[0]
REQUIRED = "is required: every item must be answered"
"""The refusal of a required item left blank, whatever its kind."""


@dataclass(frozen=True)
class Answer:
    """One answer as stored: what the participant gave and, for a rated item, its coded value.

    ``raw`` is ``None`` for an optional item left blank; a ranking's is the labels in rank
    order, the most preferred first. ``coded`` is the reverse-coded rating
    (``min + max - raw`` where ``reversed``) and ``None`` for every item that is not rated, so
    that a choice, a free text or a ranking can never enter a numeric score.
    """

    item: str
    kind: str
    raw: AnswerValue | None
    reversed: bool = False
    coded: int | None = None


def check_conditions(conditions: Sequence[Any]) -> tuple[str, ...]:
    """The study's condition labels a ranking orders: distinct, non-empty and bounded, since
    they come from a protocol rather than from the instrument file."""
    if isinstance(conditions, str) or len(conditions) > MAX_RANKED:
        raise InstrumentError(CONDITIONS, f"must be a list of at most {MAX_RANKED} labels")
    for index, label in enumerate(conditions):
        if not isinstance(label, str) or not label.strip() or len(label) > MAX_RANKED_LABEL:
            raise InstrumentError(
                f"{CONDITIONS}[{index}]", f"must be text of 1 to {MAX_RANKED_LABEL} characters"
            )
        if label in conditions[:index]:
            raise InstrumentError(f"{CONDITIONS}[{index}]", f"duplicates label {label!r}")
    return tuple(conditions)
