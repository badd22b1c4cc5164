"""Subscales and the instrument's composite: which coded items are combined into a score, and
by which rule.

The rule is named in the file (``scoring: mean``) so that the service, the export's codebook and
the analysis read it rather than assume it; ``mean`` is the only rule so far: the mean of the
subscale's coded items, on their scale. Which items are reversed stays on the items, where
``min + max - raw`` is applied, and a subscale lists its reversed ones from there.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from statistics import fmean
from typing import Annotated, Literal

from pydantic import Field

from questionnaires.answers import Answer
from questionnaires.fields import MAX_ITEMS, Frozen, ScoreId
from questionnaires.texts import LongText, ShortText

MAX_SUBSCALES = 20
Scoring = Literal["mean"]
"""How coded items become a score: ``mean``, the mean of the coded answers."""


@dataclass(frozen=True)
class ScoringRule:
    """A value of :data:`Scoring`: what it computes, and the same in words for a codebook."""

    words: str
    """The rule in words, for codebooks and reports."""
    combine: Callable[[Sequence[int]], float]


SCORING_RULES: Mapping[str, ScoringRule] = {
    "mean": ScoringRule("the mean of the coded items (reversed ones coded min + max - raw)", fmean),
}
"""Each value of :data:`Scoring` with what it means."""


class Subscale(Frozen):
    """Items that measure one construct, scored together by ``scoring``."""

    id: ScoreId
    titles: ShortText = Field(alias="title")
    items: Annotated[tuple[ScoreId, ...], Field(min_length=1, max_length=MAX_ITEMS)]
    scoring: Scoring
    instructions: LongText | None = None
    """Shown before the subscale's items where the published form words them apart."""

    @property
    def title(self) -> str:
        return self.titles.default


class Composite(Frozen):
    """A score over every item of the instrument's subscales (or over every rated item where
    there are none), declared only where the published scoring defines one."""

    scoring: Scoring


@dataclass(frozen=True)
class Response:
    """A participant's validated answers, in the instrument's order, and their scores.

    ``subscales`` maps each subscale's id to its score; ``composite`` is the instrument's
    composite score, ``None`` where the instrument declares none.
    """

    answers: Mapping[str, Answer]
    subscales: Mapping[str, float]
    composite: float | None


def _coded(answers: Mapping[str, Answer], items: Sequence[str]) -> list[int]:
    coded = [answers[item].coded for item in items]
    assert all(c is not None for c in coded), "the instrument scores required rated items only"
    return [c for c in coded if c is not None]


def scored_response(
    answers: Mapping[str, Answer],
    subscales: Sequence[Subscale],
    composite: Composite | None,
    composite_items: Sequence[str],
) -> Response:
    """The answers with each subscale's score and the composite over ``composite_items``."""
    scores = {s.id: SCORING_RULES[s.scoring].combine(_coded(answers, s.items)) for s in subscales}
    overall = None
    if composite is not None:
        overall = SCORING_RULES[composite.scoring].combine(_coded(answers, composite_items))
    return Response(answers, scores, overall)
