"""The rules of item kinds, languages and subscales in an instrument file: each broken file is
refused naming the field and the rule; a YAML file is bounded before it is built."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from questionnaires import ITEM_KINDS, Instrument, InstrumentError, parse_instrument
from questionnaires.instrument import load_instrument_file
from questionnaires.yaml_files import MAX_DEPTH
from tests.questionnaires.every_kind import EVERY_KIND, both, every_kind


def _set(path: tuple[Any, ...], value: Any):
    def change(data: dict[str, Any]) -> None:
        for key in path[:-1]:
            data = data[key]
        data[path[-1]] = value

    return change


def _drop(*path: Any):
    def change(data: dict[str, Any]) -> None:
        for key in path[:-1]:
            data = data[key]
        del data[path[-1]]

    return change


def _subscale(index: int, **fields: Any):
    return lambda d: d["subscales"][index].update(fields)


BROKEN = [
    # item kinds
    (_set(("items", 0, "kind"), "slider"), "items[0].kind", "must be one of 'likert'"),
    (_drop("items", 2, "anchors"), "items[2].anchors", "is required"),
    (_set(("items", 4, "scale"), {"min": 0, "max": 10}), "items[4].scale", "not a known field"),
    (_set(("items", 6, "reversed"), True), "items[6].reversed", "is not a known field"),
    (_set(("items", 6, "options"), []), "items[6].options", "must hold at least 2 entries"),
    (_set(("items", 7, "options", 2, "code"), "x"), "items[7].options[2].code", "duplicates"),
    (_set(("items", 6, "options", 0, "code"), "X Y"), "items[6].options[0].code", "may only"),
    (_drop("items", 6, "options", 0, "code"), "items[6].options[0].code", "is required"),
    (_set(("items", 8, "max_length"), 0), "items[8].max_length", "must be at least 1"),
    (_set(("items", 8, "max_length"), 5000), "items[8].max_length", "must be at most 4000"),
    (_set(("items", 9, "rank"), "planners"), "items[9].rank", "must be one of 'conditions'"),
    (_drop("items", 9, "rank"), "items[9].rank", "is required"),
    (_drop("scale"), "scale", "is required: item 'lik' is rated on it"),
    # languages
    (_set(("languages",), []), "languages", "must hold at least 1 entries"),
    (_set(("languages",), ["en", "de", "en"]), "languages[2]", "duplicates language 'en'"),
    (_set(("languages",), ["en", "German"]), "languages[1]", "must be a language code"),
    (_set(("languages",), [f"l{c}" for c in "abcdefghi"]), "languages", "at most 8 entries"),
    (_set(("title",), {"en": "Every kind"}), "title", "has no text in 'de'"),
    (_set(("items", 0, "text"), "Likert"), "items[0].text", "has no text in 'de'"),
    (_set(("items", 0, "text", "fr"), "x"), "items[0].text.fr", "is not a declared language"),
    (_set(("items", 0, "text", "de"), " "), "items[0].text.de", "must be non-empty text"),
    (_set(("items", 0, "text", "de"), 3), "items[0].text.de", "must be text"),
    (_set(("items", 3, "anchors", "high"), {"en": "hi"}), "items[3].anchors.high", "in 'de'"),
    (_set(("scale", "labels", 5), {"en": "yes"}), "scale.labels.5", "has no text in 'de'"),
    (_set(("items", 7, "options", 1, "label"), "Y"), "items[7].options[1].label", "in 'de'"),
    (_set(("subscales", 1, "title"), {"de": "P"}), "subscales[1].title", "has no text in 'en'"),
    (_set(("instructions",), {"en": "Rate."}), "instructions", "has no text in 'de'"),
    # subscales and their scoring
    (_subscale(0, items=[]), "subscales[0].items", "must hold at least 1 entries"),
    (_subscale(0, items=["lik", "nope"]), "subscales[0].items[1]", "'nope' is not an item"),
    (_subscale(0, items=["one"]), "subscales[0].items[0]", "a single_choice item: only rated"),
    (_subscale(0, items=["words"]), "subscales[0].items[0]", "a free_text item: only rated"),
    (_subscale(0, items=["order"]), "subscales[0].items[0]", "a ranking item: only rated"),
    (_subscale(1, items=["sd", "lik"]), "subscales[1].items[1]", "already in subscale 'ratings'"),
    (_subscale(0, items=["lik", "vas"]), "subscales[0].items", "rated on the same scale"),
    (_subscale(1, id="ratings"), "subscales[1].id", "duplicates id 'ratings'"),
    (_subscale(1, id="sd"), "subscales[1].id", "duplicates id 'sd'"),
    (_subscale(1, id="composite"), "subscales[1].id", "reserved for the mean score"),
    (_subscale(0, scoring="median"), "subscales[0].scoring", "must be one of 'mean'"),
    (_drop("subscales", 0, "scoring"), "subscales[0].scoring", "is required"),
    (_set(("composite",), {"scoring": "mean"}), "composite", "rated on one scale"),
    (_set(("composite",), {"scoring": "sum"}), "composite.scoring", "must be one of 'mean'"),
]


@pytest.mark.parametrize(("change", "field", "rule"), BROKEN)
def test_a_broken_file_is_refused_naming_the_field_and_the_rule(change, field, rule) -> None:
    data = every_kind()
    change(data)
    with pytest.raises(InstrumentError) as error:
        parse_instrument(data)
    assert error.value.field == field
    assert rule in error.value.rule


def test_an_optional_rated_item_cannot_be_scored() -> None:
    data = every_kind()
    data["items"][1]["required"] = False
    with pytest.raises(InstrumentError) as error:
        parse_instrument(data)
    assert (error.value.field, error.value.rule) == (
        "subscales[0].items[1]",
        "'lik-r' is optional: a scored item must be required",
    )


def test_the_file_reads_with_every_kind_and_both_languages() -> None:
    instrument = parse_instrument(EVERY_KIND)
    assert [item.kind for item in instrument.items] == [
        "likert",
        "likert",
        "semantic_differential",
        "semantic_differential",
        "visual_analogue",
        "visual_analogue",
        "single_choice",
        "multiple_choice",
        "free_text",
        "ranking",
    ]
    assert instrument.languages == ("en", "de")
    assert (instrument.title, instrument.titles["de"]) == ("Every kind", "Jede Art")
    assert instrument.items[2].text == "low – high"  # a differential's text: its anchors
    assert instrument.items[2].text_in("de") == "low (de) – high (de)"
    assert [i.reversed for i in instrument.items] == [False, True] * 3 + [False] * 4
    assert instrument.reversed_items("pairs") == ["sd-r"]
    assert dict(instrument.scale.labels_in("de")) == {1: "no (de)", 5: "yes (de)"}


def test_a_single_language_other_than_english_takes_plain_strings() -> None:
    instrument = parse_instrument(
        {"id": "nur-deutsch", "version": "1", "languages": ["de"], "title": "Nur Deutsch",
         "scale": {"min": 1, "max": 3}, "items": [{"id": "a", "text": "Frage"}]}
    )  # fmt: skip
    assert instrument.items[0].texts == {"de": "Frage"}
    assert instrument.to_dict()["items"][0]["text"] == "Frage"


def test_a_missing_title_is_the_id_in_every_language() -> None:
    data = every_kind()
    del data["title"]
    assert parse_instrument(data).titles == {"en": "every-kind", "de": "every-kind"}


def test_the_form_of_one_language_and_the_codebook_of_all() -> None:
    instrument = parse_instrument(EVERY_KIND)
    form = instrument.to_dict("de")
    assert form["title"] == "Jede Art"
    assert form["items"][0]["text"] == "Likert (de)"
    assert form["items"][6]["options"][0] == {"code": "x", "label": "X (de)"}
    assert form["scale"]["labels"] == {"1": "no (de)", "5": "yes (de)"}
    codebook = instrument.to_dict()
    assert codebook["items"][0]["text"] == both("Likert")
    assert codebook["subscales"][0] == {
        "id": "ratings",
        "title": both("Ratings"),
        "items": ["lik", "lik-r"],
        "scoring": "mean",
    }
    with pytest.raises(InstrumentError) as error:
        instrument.to_dict("fr")
    assert (error.value.field, error.value.rule) == ("language", "must be one of ['en', 'de']")


@pytest.mark.parametrize(
    ("text", "rule"),
    [
        ("id: x\nitems: " + "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1), "nests deeper than"),
        ("id: &a x\nversion: *a\n", "must not use YAML aliases"),
    ],
)
def test_a_yaml_file_is_bounded_before_it_is_built(tmp_path: Path, text: str, rule: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InstrumentError) as error:
        load_instrument_file(path)
    assert error.value.field == "(file)"
    assert rule in error.value.rule


def test_a_file_nested_as_deep_as_allowed_still_loads(tmp_path: Path) -> None:
    path = tmp_path / "every-kind.yaml"
    path.write_text(yaml.safe_dump(EVERY_KIND, allow_unicode=True))
    assert load_instrument_file(path) == parse_instrument(EVERY_KIND)


def test_visual_analogue_items_need_no_instrument_scale() -> None:
    """A visual analogue scale is always 0..100, so a form of them alone declares no scale,
    and is not a per-trial rating sheet on one (``score`` refuses it)."""
    data = every_kind()
    data["items"] = data["items"][4:6]
    data["subscales"] = data["subscales"][2:]
    del data["scale"]
    instrument = parse_instrument(data)
    assert instrument.respond({"vas": 100, "vas-r": 100}).subscales == {"analogue": 50.0}
    assert not instrument.rates_every_item
    with pytest.raises(InstrumentError, match="has no rating scale"):
        instrument.scale  # noqa: B018  # the point: the property refuses


def test_the_file_format_has_a_json_schema_for_editors() -> None:
    """Every kind, with texts written either way, so an editor can check a draft as it is
    typed; it is the schema of the file (``text``, ``scale``), not of the model's names."""
    schema = Instrument.model_json_schema(by_alias=True)
    assert {"languages", "title", "scale", "items", "subscales"} <= set(schema["properties"])
    kinds = {
        d["properties"]["kind"]["const"]
        for d in schema["$defs"].values()
        if "kind" in d.get("properties", {})
    }
    assert kinds == set(ITEM_KINDS)
    assert schema["$defs"]["LikertItem"]["properties"]["text"]["anyOf"][0] == {"type": "string"}
