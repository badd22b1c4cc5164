"""Questionnaire instruments as validated, immutable pydantic models, and their scoring.

An instrument file names its languages, its rating scale and its items, each of a kind
(:mod:`questionnaires.items`), and may group rated items into subscales scored by a named rule
(:mod:`questionnaires.subscales`). Negatively worded items carry ``reversed: true`` and are
coded ``min + max - raw`` so that a higher coded value always means a better-rated robot. The
models are frozen and refuse unknown fields, like the study protocols and the runtime's
configuration, and every size is bounded. A broken file is refused with the path of the field and
the rule it breaks (``items[1].reversed: must be true or false``), because an experimenter editing
YAML by hand needs to know exactly what to fix.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
    StrictStr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from questionnaires.answers import REQUIRED, Answer, check_conditions
from questionnaires.errors import InstrumentError, NestedRule, instrument_error
from questionnaires.fields import MAX_ITEMS, Frozen, Identifier
from questionnaires.items import (
    ITEM_KINDS,
    AnswerContext,
    Item,
    RatedItem,
    with_default_kind,
)
from questionnaires.scales import Scale
from questionnaires.subscales import MAX_SUBSCALES, Composite, Response, Subscale, scored_response
from questionnaires.texts import (
    DEFAULT_LANGUAGES,
    MAX_LANGUAGES,
    LongText,
    ShortText,
    check_languages,
    context_languages,
    declared_languages,
    validation_context,
)
from questionnaires.yaml_files import read_yaml_file


def _version_text(value: Any) -> Any:
    """YAML reads ``version: 1.0`` as a float: a number becomes its text; a boolean is refused."""
    if isinstance(value, bool):
        raise ValueError("must be a string such as '1.0'")
    if isinstance(value, int | float):
        return str(value)
    return value


Version = Annotated[StrictStr, BeforeValidator(_version_text), Field(min_length=1, max_length=32)]
Note = Annotated[StrictStr, Field(min_length=1, max_length=1000)]
Languages = Annotated[
    tuple[StrictStr, ...],
    Field(min_length=1, max_length=MAX_LANGUAGES),
    AfterValidator(check_languages),
]


@dataclass(frozen=True)
class ScoredItem:
    """An answer as stored: the value the participant chose and the reverse-coded value."""

    item: str
    raw: int
    reversed: bool
    coded: int


class Instrument(Frozen):
    """A validated instrument: build it with :func:`parse_instrument`, which knows its
    languages. ``respond`` validates, codes and scores a participant's answers of every kind;
    ``score`` is today's per-trial rating sheet (every item rated on ``scale``).

    ``title`` defaults to the id. ``source`` cites the published instrument and
    ``translation`` says who translated its texts and how far they are validated.
    """

    id: Identifier
    version: Version
    languages: Languages = DEFAULT_LANGUAGES
    """The languages of every text, the default first."""
    titles: ShortText = Field(alias="title")
    source: Note | None = None
    translation: Note | None = None
    instructions: LongText | None = None
    rating_scale: Scale | None = Field(default=None, alias="scale")
    items: Annotated[
        tuple[Item, ...],
        BeforeValidator(with_default_kind),
        Field(min_length=1, max_length=MAX_ITEMS),
    ]
    subscales: tuple[Subscale, ...] = Field(default=(), max_length=MAX_SUBSCALES)
    composite: Composite | None = None

    @model_validator(mode="before")
    @classmethod
    def _title_defaults_to_id(cls, data: Any, info: ValidationInfo) -> Any:
        if isinstance(data, Mapping) and "title" not in data and isinstance(data.get("id"), str):
            languages = context_languages(info) or DEFAULT_LANGUAGES
            return {**data, "title": {language: data["id"] for language in languages}}
        return data

    @field_validator("items")
    @classmethod
    def _unique_ids(cls, items: tuple[Item, ...]) -> tuple[Item, ...]:
        seen: set[str] = set()
        for index, item in enumerate(items):
            if item.id in seen:
                raise NestedRule((index, "id"), f"duplicates item {item.id!r}")
            seen.add(item.id)
        return items

    @model_validator(mode="after")
    def _rated_items_have_a_scale(self) -> Instrument:
        if self.rating_scale is None:
            for item in self.items:
                if isinstance(item, RatedItem) and item.own_scale is None:
                    raise NestedRule(("scale",), f"is required: item {item.id!r} is rated on it")
        return self

    @model_validator(mode="after")
    def _subscales_score_rated_items(self) -> Instrument:
        items = {item.id: item for item in self.items}
        owner: dict[str, str] = {}
        for index, subscale in enumerate(self.subscales):
            if subscale.id in items or subscale.id in [s.id for s in self.subscales[:index]]:
                raise NestedRule(("subscales", index, "id"), f"duplicates id {subscale.id!r}")
            scales = set()
            for position, item_id in enumerate(subscale.items):
                where = ("subscales", index, "items", position)
                item = items.get(item_id)
                if item is None:
                    raise NestedRule(where, f"{item_id!r} is not an item of the instrument")
                if item_id in owner:
                    raise NestedRule(
                        where, f"{item_id!r} is already in subscale {owner[item_id]!r}"
                    )
                owner[item_id] = subscale.id
                scales.add(self._scored_scale(item, where))
            if len(scales) > 1:
                raise NestedRule(
                    ("subscales", index, "items"), "must all be rated on the same scale"
                )
        return self

    def _scored_scale(self, item: Item, where: tuple[str | int, ...]) -> tuple[int, int]:
        """The range of an item that enters a score: only rated, required items may."""
        if not isinstance(item, RatedItem):
            raise NestedRule(where, f"{item.id!r} is a {item.kind} item: only rated items score")
        if not item.required:
            raise NestedRule(where, f"{item.id!r} is optional: a scored item must be required")
        scale = item.scale_of(AnswerContext(self.rating_scale))
        return scale.min, scale.max

    @model_validator(mode="after")
    def _composite_on_one_scale(self) -> Instrument:
        if self.composite is not None:
            items = {item.id: item for item in self.items}
            scales = {self._scored_scale(items[i], ("composite",)) for i in self.composite_items}
            if len(scales) != 1:
                raise NestedRule(("composite",), "needs its items rated on one scale")
        return self

    @property
    def title(self) -> str:
        """The title in the default language."""
        return self.titles.default

    @property
    def scale(self) -> Scale:
        """The rating scale of the Likert and semantic-differential items; refused for an
        instrument without one (a demographics form), whose answers are not ratings."""
        if self.rating_scale is None:
            raise InstrumentError("scale", f"instrument {self.id!r} has no rating scale")
        return self.rating_scale

    @property
    def rates_every_item(self) -> bool:
        """Whether every item is a required rating on ``scale``: the per-trial answer sheet
        that :meth:`score`, the service's item rows and the analysis' tidy data hold."""
        return all(
            isinstance(item, RatedItem) and item.own_scale is None and item.required
            for item in self.items
        )

    @property
    def item_ids(self) -> list[str]:
        return [item.id for item in self.items]

    @property
    def composite_items(self) -> list[str]:
        """The items of the composite: those of the subscales, or every rated item."""
        if self.subscales:
            return [item for subscale in self.subscales for item in subscale.items]
        return [item.id for item in self.items if isinstance(item, RatedItem)]

    def item(self, item_id: str) -> Item:
        for item in self.items:
            if item.id == item_id:
                return item
        raise InstrumentError(item_id, f"is not an item of instrument {self.id!r}")

    def subscale(self, subscale_id: str) -> Subscale:
        for subscale in self.subscales:
            if subscale.id == subscale_id:
                return subscale
        raise InstrumentError(subscale_id, f"is not a subscale of instrument {self.id!r}")

    def reversed_items(self, subscale_id: str) -> list[str]:
        """The subscale's items that are reverse-coded."""
        return [i for i in self.subscale(subscale_id).items if self.item(i).reversed]

    def code(self, item_id: str, raw: int) -> int:
        """Reverse-code ``raw`` when the item is negatively worded (``min + max - raw``)."""
        item = self.item(item_id)
        if not isinstance(item, RatedItem):
            raise InstrumentError(item_id, f"is a {item.kind} item: only rated items are coded")
        return item.code(raw, item.scale_of(AnswerContext(self.rating_scale)))

    def respond(self, answers: Mapping[str, Any], conditions: Sequence[str] = ()) -> Response:
        """Validate and code a participant's answers to every item, and score the subscales.

        ``conditions`` are the labels a ranking item orders (the study's blinded condition
        labels, given at run time). A required item must be answered; an optional one may be
        missing or ``None``. Unknown items are refused rather than dropped, so that a tablet
        bug cannot lose data silently.
        """
        known = set(self.item_ids)
        for key in answers:
            if key not in known:
                raise InstrumentError(str(key), f"is not an item of instrument {self.id!r}")
        context = AnswerContext(self.rating_scale, check_conditions(conditions))
        given: dict[str, Answer] = {}
        for item in self.items:
            value = answers.get(item.id)
            if value is None and item.required:
                raise InstrumentError(item.id, REQUIRED)
            given[item.id] = (
                Answer(item.id, item.kind, None) if value is None else item.answer(value, context)
            )
        return scored_response(given, self.subscales, self.composite, self.composite_items)

    def score(self, answers: Mapping[str, Any]) -> list[ScoredItem]:
        """Validate a complete rating sheet and return it scored, in the instrument's order.

        Every item is required and every value must be an integer on the scale (booleans and
        floats such as 3.5 are refused, not rounded). Only for an instrument that
        :attr:`rates_every_item`, since a stored item row holds one integer.
        """
        if not self.rates_every_item:
            raise InstrumentError(
                "instrument", f"{self.id!r} has items that are not ratings on its scale"
            )
        scored = []
        for answer in self.respond(answers).answers.values():
            assert isinstance(answer.raw, int) and answer.coded is not None, "rated, required"
            scored.append(ScoredItem(answer.item, answer.raw, answer.reversed, answer.coded))
        return scored

    def to_dict(self, language: str | None = None) -> dict[str, Any]:
        """The instrument as plain JSON data: for codebooks every text in every language (a
        plain string where there is one), for a participant's form (``language``) each text in
        that language. Scale labels are keyed by text, as JSON requires."""
        if language is not None and language not in self.languages:
            raise InstrumentError("language", f"must be one of {list(self.languages)}")
        return self.model_dump(
            mode="json", by_alias=True, exclude_none=True, context={"language": language}
        )


def parse_instrument(data: Any) -> Instrument:
    """Validate instrument data already read from YAML or JSON; raises :class:`InstrumentError`."""
    if not isinstance(data, Mapping):
        raise InstrumentError("(file)", "must be a mapping with id, version, scale and items")
    try:
        return Instrument.model_validate(data, context=validation_context(declared_languages(data)))
    except ValidationError as exc:
        raise instrument_error(exc, frozenset(ITEM_KINDS)) from exc


def load_instrument_file(path: str | Path) -> Instrument:
    """Load and validate an instrument from a YAML file (an analyst's draft; never cached, so
    an edited draft is read afresh)."""
    return parse_instrument(read_yaml_file(path))
