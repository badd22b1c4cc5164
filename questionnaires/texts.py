"""Texts in the instrument's languages: an item's wording, anchors, labels and titles.

An instrument declares its languages (``languages: [en, de]``; the first is its default, and
today's files, which declare none, are English). Each text is written either as a mapping
``{en: ..., de: ...}`` or as a plain string, which means the default language. Every text must
exist in every declared language, because a participant who reads German must never meet an
English item halfway through the form; a missing one is refused naming the field and the
language. The declared languages reach every nested text through pydantic's validation context
(:func:`validation_context`), so a text is checked where it stands and its error names its path.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping, Sequence
from typing import Annotated, Any

from pydantic import (
    BeforeValidator,
    GetCoreSchemaHandler,
    GetJsonSchemaHandler,
    SerializationInfo,
    ValidationInfo,
)
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import CoreSchema, core_schema

from questionnaires.errors import NestedRule

DEFAULT_LANGUAGES = ("en",)
"""What a file that declares no languages is written in: every file before languages existed."""
MAX_LANGUAGES = 8
_LANGUAGE = re.compile(r"[a-z]{2,3}(-[a-z0-9]{2,8})?")
_LANGUAGES_KEY = "languages"


class Text(Mapping[str, str]):
    """One text in each declared language, read-only, in the declared order (default first).

    Equal to another text with the same wording in the same languages; a plain mapping class,
    like :class:`~questionnaires.scales.Labels`, so that an instrument pickles and deep-copies.
    """

    __slots__ = ("_texts",)

    def __init__(self, texts: Mapping[str, str]) -> None:
        self._texts = dict(texts)

    def __getitem__(self, language: str) -> str:
        return self._texts[language]

    def __iter__(self) -> Iterator[str]:
        return iter(self._texts)

    def __len__(self) -> int:
        return len(self._texts)

    def __repr__(self) -> str:
        return f"Text({self._texts!r})"

    @property
    def default(self) -> str:
        """The text in the instrument's default language (what today's callers show)."""
        return next(iter(self._texts.values()))

    def in_language(self, language: str | None) -> str:
        """The text in ``language`` (``None``: the default language)."""
        return self.default if language is None else self._texts[language]

    @classmethod
    def __get_pydantic_core_schema__(cls, source: Any, handler: GetCoreSchemaHandler) -> CoreSchema:
        """Validated by the field's :func:`local_text` validator; dumped by :func:`_dump`."""
        return core_schema.is_instance_schema(
            cls,
            serialization=core_schema.plain_serializer_function_ser_schema(_dump, info_arg=True),
        )

    @classmethod
    def __get_pydantic_json_schema__(
        cls, schema: CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        """As written in a file: a plain string, or a mapping from language to text."""
        return {
            "anyOf": [
                {"type": "string"},
                {"type": "object", "additionalProperties": {"type": "string"}},
            ]
        }


def _dump(text: Text, info: SerializationInfo) -> str | dict[str, str]:
    """As in a file: a plain string when the instrument has one language, else the mapping;
    with ``context={"language": ...}`` (a participant's form) the text in that language."""
    language = (info.context or {}).get("language")
    if language is not None:
        return text.in_language(language)
    return text.default if len(text) == 1 else dict(text)


def check_languages(languages: Sequence[str]) -> tuple[str, ...]:
    """A declared list of languages: distinct lower-case codes such as ``de`` or ``de-ch``."""
    for index, language in enumerate(languages):
        if not _LANGUAGE.fullmatch(language):
            raise NestedRule((index,), "must be a language code such as 'en', 'de' or 'de-ch'")
        if language in languages[:index]:
            raise NestedRule((index,), f"duplicates language {language!r}")
    return tuple(languages)


def declared_languages(data: Any) -> tuple[str, ...] | None:
    """The languages a raw instrument declares, or ``None`` where the declaration is malformed
    (the ``languages`` field then refuses it, and that error is reported first)."""
    declared = data.get(_LANGUAGES_KEY, DEFAULT_LANGUAGES) if isinstance(data, Mapping) else None
    if (
        isinstance(declared, list | tuple)
        and declared
        and all(isinstance(x, str) for x in declared)
    ):
        return tuple(declared)
    return None


def validation_context(languages: tuple[str, ...] | None) -> dict[str, Any]:
    """The context in which an instrument's texts are validated against its languages."""
    return {_LANGUAGES_KEY: languages}


def context_languages(info: ValidationInfo) -> tuple[str, ...] | None:
    """The declared languages; refuses a validation that was started without them, since a
    plain string could then not be assigned a language (use ``parse_instrument``)."""
    context = info.context or {}
    if _LANGUAGES_KEY not in context:
        raise ValueError(
            "an instrument is validated with parse_instrument, which knows its languages"
        )
    languages: tuple[str, ...] | None = context[_LANGUAGES_KEY]
    return languages


def _entry(value: Any, max_length: int, below: tuple[str, ...]) -> str:
    if not isinstance(value, str):
        raise NestedRule(below, "must be text")
    stripped = value.strip()
    if not stripped:
        raise NestedRule(below, "must be non-empty text")
    if len(stripped) > max_length:
        raise NestedRule(below, f"must be at most {max_length} characters")
    return stripped


def _read_text(value: Any, info: ValidationInfo, max_length: int) -> Text:
    """A plain string (the default language) or a mapping with a text in every language."""
    if isinstance(value, Text):
        return value
    languages = context_languages(info)
    if isinstance(value, str):
        if languages is not None and len(languages) > 1:
            raise ValueError(
                f"has no text in {languages[1]!r}: write {{{', '.join(languages)}}}, "
                "one text per declared language"
            )
        return Text({(languages or DEFAULT_LANGUAGES)[0]: _entry(value, max_length, ())})
    if not isinstance(value, Mapping):
        raise ValueError("must be text, or a mapping from language to text")
    if languages is None:  # the malformed declaration is what gets reported
        return Text({str(k): _entry(v, max_length, (str(k),)) for k, v in value.items()})
    for language in value:
        if language not in languages:
            raise NestedRule((str(language),), f"is not a declared language {list(languages)}")
    for language in languages:
        if language not in value:
            raise ValueError(f"has no text in {language!r}")
    return Text(
        {language: _entry(value[language], max_length, (language,)) for language in languages}
    )


def local_text(max_length: int) -> BeforeValidator:
    """The validator of a text of at most ``max_length`` characters in every language."""

    def validate(value: Any, info: ValidationInfo) -> Text:
        return _read_text(value, info, max_length)

    return BeforeValidator(validate)


ShortText = Annotated[Text, local_text(200)]
"""A title, a scale label, an anchor or an option's label."""
LongText = Annotated[Text, local_text(500)]
"""An item's wording or an instruction."""
