"""Instrument files: pydantic validation that names the field and the rule, and reverse-coding."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import questionnaires
from questionnaires import InstrumentError, available_instruments, load_instrument
from questionnaires.instrument import load_instrument_file, parse_instrument
from questionnaires.yaml_files import MAX_FILE_BYTES

GOOD: dict[str, Any] = {
    "id": "mini",
    "version": "1",
    "scale": {"min": 1, "max": 7, "labels": {1: "no", 7: "yes"}},
    "items": [{"id": "a", "text": "A?"}, {"id": "b", "text": "B?", "reversed": True}],
}


def test_the_papers_instrument_is_shipped_with_items_2_and_4_reversed() -> None:
    assert "pirk2022-social-navigation" in available_instruments()
    instrument = load_instrument("pirk2022-social-navigation")
    assert instrument.item_ids == ["q1", "q2", "q3", "q4", "q5"]
    assert [i.reversed for i in instrument.items] == [False, True, False, True, False]
    assert (instrument.scale.min, instrument.scale.max) == (1, 5)
    assert instrument.items[1].text == "The robot obstructed my path."


def test_scoring_reverse_codes_on_the_scale() -> None:
    instrument = parse_instrument(GOOD)
    scored = instrument.score({"a": 2, "b": 2})
    assert [(s.item, s.raw, s.coded, s.reversed) for s in scored] == [
        ("a", 2, 2, False),
        ("b", 2, 6, True),
    ]
    assert [instrument.code("b", raw) for raw in range(1, 8)] == [7, 6, 5, 4, 3, 2, 1]
    assert list(instrument.scale.reverse(np.arange(1, 8))) == [7, 6, 5, 4, 3, 2, 1]  # a column


@pytest.mark.parametrize(
    ("change", "field", "rule"),
    [
        (lambda d: d.pop("id"), "id", "is required"),
        (lambda d: d.update(id="Bad Id"), "id", "may only hold lower-case letters"),
        (lambda d: d.update(id="x" * 65), "id", "must be at most 64 characters"),
        (lambda d: d.update(version=True), "version", "must be a string such as '1.0'"),
        (lambda d: d.update(title=["a"]), "title", "must be text"),
        (lambda d: d.update(scale=[1, 5]), "scale", "must be a mapping"),
        (lambda d: d["scale"].update(max=1), "scale.max", "must be greater than scale.min (1)"),
        (lambda d: d["scale"].update(max=500), "scale.max", "a scale has at most 101 points"),
        (lambda d: d["scale"].update(min="1"), "scale.min", "must be an integer, got '1'"),
        (lambda d: d["scale"]["labels"].update({9: "x"}), "scale.labels.9", "must be a point of"),
        (lambda d: d["scale"]["labels"].update({2: " "}), "scale.labels.2", "non-empty text"),
        (lambda d: d.update(items=[]), "items", "must hold at least 1 entries"),
        (lambda d: d.update(items=[{"id": "a", "text": "A"}] * 101), "items", "at most 100"),
        (lambda d: d["items"][1].update(reversed="yes"), "items[1].reversed", "true or false"),
        (lambda d: d["items"][1].update(id="a"), "items[1].id", "duplicates item 'a'"),
        (lambda d: d["items"][1].update(id="composite"), "items[1].id", "reserved"),
        (lambda d: d["items"][0].pop("text"), "items[0].text", "is required"),
        (lambda d: d["items"][0].update(text="  "), "items[0].text", "must be non-empty text"),
        (lambda d: d["items"][0].update(colour="red"), "items[0].colour", "not a known field"),
        (lambda d: d.update(extra=1), "extra", "is not a known field"),
    ],
)
def test_broken_files_name_the_field_and_the_rule(change, field: str, rule: str) -> None:
    data = copy.deepcopy(GOOD)
    change(data)
    with pytest.raises(InstrumentError) as error:
        parse_instrument(data)
    assert error.value.field == field
    assert rule in error.value.rule


def test_a_valid_file_reads_as_before() -> None:
    """Numbers as versions become text, the title defaults to the id, item texts are stripped,
    labels are optional and sorted, and the plain form keys the labels by text (JSON); an
    English-only file's texts stay plain strings, and its items are required Likert items."""
    data = {**copy.deepcopy(GOOD), "version": 1.0}
    data["scale"]["labels"] = {7: "yes", 1: "no"}
    data["items"][0]["text"] = "  A?  "
    instrument = parse_instrument(data)
    assert (instrument.version, instrument.title) == ("1.0", "mini")
    assert list(instrument.scale.labels) == [1, 7]
    assert instrument.to_dict() == {
        "id": "mini",
        "version": "1.0",
        "languages": ["en"],
        "title": "mini",
        "scale": {"min": 1, "max": 7, "labels": {"1": "no", "7": "yes"}},
        "items": [
            {"id": "a", "kind": "likert", "required": True, "text": "A?", "reversed": False},
            {"id": "b", "kind": "likert", "required": True, "text": "B?", "reversed": True},
        ],
        "subscales": [],
    }
    unlabelled = parse_instrument({**GOOD, "scale": {"min": 0, "max": 3, "labels": None}})
    assert dict(unlabelled.scale.labels) == {}
    assert unlabelled.scale.points == [0, 1, 2, 3]


def test_an_oversized_file_is_refused_before_parsing(tmp_path: Path) -> None:
    huge = tmp_path / "huge.yaml"
    huge.write_text(yaml.safe_dump(GOOD) + "#" * MAX_FILE_BYTES)
    with pytest.raises(InstrumentError, match="is larger than 64 KiB") as error:
        load_instrument_file(huge)
    assert error.value.field == "(file)"


def test_invalid_yaml_and_unknown_ids(tmp_path: Path) -> None:
    broken = tmp_path / "broken.yaml"
    broken.write_text("id: [unclosed\n")
    with pytest.raises(InstrumentError, match="not valid YAML"):
        load_instrument_file(broken)
    with pytest.raises(InstrumentError, match="not a shipped instrument"):
        load_instrument("no-such-instrument")


def test_an_instrument_is_loaded_by_registry_id_never_by_path(tmp_path: Path) -> None:
    """A path, even to a valid instrument file, is an unknown id: nothing is opened, and the
    refusal is the same whether the file exists or not (it lists the shipped ids)."""
    own = tmp_path / "mini.yaml"
    own.write_text(yaml.safe_dump(GOOD))
    assert load_instrument_file(own).id == "mini"  # a file of one's own: by its path, on purpose
    shipped = Path(questionnaires.__file__).parent / "instruments"
    for candidate in (
        str(own),
        str(tmp_path / "absent.yaml"),
        str(shipped / "pirk2022-social-navigation.yaml"),
        "../../etc/passwd",
        "instruments/../pirk2022-social-navigation",
        "pirk2022-social-navigation.yaml",
    ):
        with pytest.raises(InstrumentError) as error:
            load_instrument(candidate)
        assert error.value.field == "instrument"
        assert error.value.rule == (
            f"{candidate!r} is not a shipped instrument (known: {available_instruments()})"
        )
