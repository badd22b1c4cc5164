"""The kinds of item an instrument may hold, each with the answers it accepts.

``kind`` names the item's kind in the file; ``likert`` is the default, so today's files, which
name none, hold Likert items. Rated items (Likert, semantic differential, visual analogue) give
an integer that is reverse-coded where ``reversed`` and may enter a subscale's score; every
other kind is recorded as given and never enters a score. Each kind checks its own answers, so
the rules for a kind stand next to the fields they read.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal, get_args

from pydantic import AfterValidator, Field, StrictBool, StrictInt

from questionnaires.answers import CONDITIONS, REQUIRED, Answer, RunTimeList
from questionnaires.errors import InstrumentError, NestedRule
from questionnaires.fields import Frozen, Identifier, ScoreId
from questionnaires.scales import Scale
from questionnaires.texts import LongText, ShortText

MAX_OPTIONS = 30
MAX_FREE_TEXT = 4000
"""A free-text answer is at most this long: a comment, never a document."""
DEFAULT_FREE_TEXT = 1000
VISUAL_ANALOGUE = Scale(min=0, max=100)
"""A visual analogue scale's fixed range: the tablet's slider reports whole points of 0..100."""


@dataclass(frozen=True)
class AnswerContext:
    """What an answer is checked against beyond its item: the instrument's rating scale
    (``None`` where it has none) and the labels a ranking orders, given at run time."""

    rating: Scale | None = None
    conditions: tuple[str, ...] = ()


class _Item(Frozen):
    id: ScoreId
    kind: str
    required: StrictBool = True
    """An optional item may be left blank; a scored item is always required."""


class _Worded(_Item):
    texts: LongText = Field(alias="text")

    @property
    def text(self) -> str:
        """The item's wording in the default language."""
        return self.texts.default

    def text_in(self, language: str | None) -> str:
        return self.texts.in_language(language)


class Anchors(Frozen):
    """The words at the two ends of a bipolar or analogue scale: ``low`` at its minimum."""

    low: ShortText
    high: ShortText


class RatedItem(_Item):
    """An item answered with an integer on a scale, coded ``min + max - raw`` if reversed."""

    reversed: StrictBool = False
    own_scale: ClassVar[Scale | None] = None
    """The scale a kind fixes for itself; ``None``: the item is rated on the instrument's."""

    def scale_of(self, context: AnswerContext) -> Scale:
        """The scale the item is rated on: the instrument's, unless the kind fixes its own."""
        if self.own_scale is not None:
            return self.own_scale
        assert context.rating is not None, "the instrument refuses rated items without a scale"
        return context.rating

    def code(self, raw: int, scale: Scale) -> int:
        return scale.reverse(raw) if self.reversed else raw

    def answer(self, value: Any, context: AnswerContext) -> Answer:
        scale = self.scale_of(context)
        if isinstance(value, bool) or not isinstance(value, int):
            raise InstrumentError(self.id, f"must be an integer, got {value!r}")
        if not scale.contains(value):
            raise InstrumentError(
                self.id, f"must lie on the scale {scale.min}..{scale.max}, got {value}"
            )
        return Answer(self.id, self.kind, value, self.reversed, self.code(value, scale))


class LikertItem(RatedItem, _Worded):
    """A statement rated on the instrument's scale (agreement, frequency, association)."""

    kind: Literal["likert"] = "likert"


DEFAULT_KIND = LikertItem.model_fields["kind"].default
"""The kind of an item that names none: every item of the files written before kinds."""


class SemanticDifferentialItem(RatedItem):
    """A pair of opposite words with the instrument's scale between them (Godspeed).

    The item's text defaults to its anchors (``Fake – Natural``), the pair being its wording.
    """

    kind: Literal["semantic_differential"]
    anchors: Anchors
    texts: LongText | None = Field(default=None, alias="text")

    @property
    def text(self) -> str:
        return self.text_in(None)

    def text_in(self, language: str | None) -> str:
        if self.texts is not None:
            return self.texts.in_language(language)
        return (
            f"{self.anchors.low.in_language(language)} – {self.anchors.high.in_language(language)}"
        )


class VisualAnalogueItem(RatedItem, _Worded):
    """A line between two anchors on which the participant marks a whole point of 0..100."""

    kind: Literal["visual_analogue"]
    anchors: Anchors
    own_scale: ClassVar[Scale | None] = VISUAL_ANALOGUE


class _Unscored(_Worded):
    """An item that is never coded or scored; ``reversed`` is false so that code reading every
    item's flag (the analysis, today's service) needs no case for it."""

    @property
    def reversed(self) -> bool:
        return False


class Option(Frozen):
    """A choice with a stable ``code`` (what is stored and exported) and its label."""

    code: Identifier
    texts: ShortText = Field(alias="label")

    @property
    def label(self) -> str:
        return self.texts.default


def _distinct_codes(options: tuple[Option, ...]) -> tuple[Option, ...]:
    codes = [option.code for option in options]
    for index, code in enumerate(codes):
        if code in codes[:index]:
            raise NestedRule((index, "code"), f"duplicates option {code!r}")
    return options


Options = Annotated[
    tuple[Option, ...], Field(min_length=2, max_length=MAX_OPTIONS), AfterValidator(_distinct_codes)
]


class SingleChoiceItem(_Unscored):
    """One option of a list (an age range, handedness); answered with the option's code."""

    kind: Literal["single_choice"]
    options: Options

    def answer(self, value: Any, context: AnswerContext) -> Answer:
        codes = [option.code for option in self.options]
        if not isinstance(value, str) or value not in codes:
            raise InstrumentError(self.id, f"must be one of {codes}")
        return Answer(self.id, self.kind, value)


class MultipleChoiceItem(_Unscored):
    """Any non-empty set of options; answered with a list of distinct codes."""

    kind: Literal["multiple_choice"]
    options: Options

    def answer(self, value: Any, context: AnswerContext) -> Answer:
        codes = [option.code for option in self.options]
        if not isinstance(value, list | tuple) or not 1 <= len(value) <= len(codes):
            raise InstrumentError(self.id, f"must be a list of 1 to {len(codes)} option codes")
        for index, code in enumerate(value):
            if not isinstance(code, str) or code not in codes:
                raise InstrumentError(f"{self.id}[{index}]", f"must be one of {codes}")
            if code in value[:index]:
                raise InstrumentError(f"{self.id}[{index}]", f"duplicates option {code!r}")
        return Answer(self.id, self.kind, tuple(value))


class FreeTextItem(_Unscored):
    """A bounded comment; stored as written (stripped), never part of a numeric score."""

    kind: Literal["free_text"]
    max_length: StrictInt = Field(default=DEFAULT_FREE_TEXT, ge=1, le=MAX_FREE_TEXT)

    def answer(self, value: Any, context: AnswerContext) -> Answer:
        if not isinstance(value, str):
            raise InstrumentError(self.id, "must be text")
        if len(value) > self.max_length:
            raise InstrumentError(self.id, f"must be at most {self.max_length} characters")
        text = value.strip()
        if not text and self.required:
            raise InstrumentError(self.id, REQUIRED)
        return Answer(self.id, self.kind, text or None)


class RankingItem(_Unscored):
    """An order of labels the study gives at run time (``rank: conditions``: its blinded
    condition labels), since the instrument cannot know them; answered with every label
    exactly once, the most preferred first."""

    kind: Literal["ranking"]
    rank: RunTimeList

    def answer(self, value: Any, context: AnswerContext) -> Answer:
        labels = context.conditions
        if not labels:
            raise InstrumentError(self.id, f"needs the study's {CONDITIONS} to rank, none given")
        once = f"must list each of {list(labels)} exactly once"
        if not isinstance(value, list | tuple):
            raise InstrumentError(self.id, "must be a list of the labels, most preferred first")
        if len(value) != len(labels):  # before reading the entries: a long list is refused
            raise InstrumentError(self.id, once)
        if not all(isinstance(label, str) for label in value):
            raise InstrumentError(self.id, "must be a list of the labels, most preferred first")
        if set(value) != set(labels):
            raise InstrumentError(self.id, once)
        return Answer(self.id, self.kind, tuple(value))


Item = Annotated[
    LikertItem
    | SemanticDifferentialItem
    | VisualAnalogueItem
    | SingleChoiceItem
    | MultipleChoiceItem
    | FreeTextItem
    | RankingItem,
    Field(discriminator="kind"),
]
"""Any item; its ``kind`` picks the model (``likert`` where the file names none)."""
ITEM_KINDS = tuple(
    get_args(model.model_fields["kind"].annotation)[0] for model in get_args(get_args(Item)[0])
)
"""Every kind an item may name, read from the models' ``kind`` literals."""


def with_default_kind(items: Any) -> Any:
    """Raw items with ``kind: likert`` where they name none: every file before kinds existed."""
    if not isinstance(items, list | tuple):
        return items
    return [
        {"kind": DEFAULT_KIND, **item} if isinstance(item, Mapping) and "kind" not in item else item
        for item in items
    ]
