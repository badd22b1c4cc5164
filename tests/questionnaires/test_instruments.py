"""Instrument files: validation that names the field, and reverse-coding."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

import questionnaires
from questionnaires import InstrumentError, available_instruments, load_instrument
from questionnaires.instrument import load_instrument_file, parse_instrument

GOOD = {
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


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda d: d.pop("id"), "id"),
        (lambda d: d.update(id="Bad Id"), "id"),
        (lambda d: d["scale"].update(max=1), "scale.max"),
        (lambda d: d["scale"].update(min="1"), "scale.min"),
        (lambda d: d["scale"]["labels"].update({9: "x"}), "scale.labels.9"),
        (lambda d: d.update(items=[]), "items"),
        (lambda d: d["items"][1].update(reversed="yes"), "items[1].reversed"),
        (lambda d: d["items"][1].update(id="a"), "items[1].id"),
        (lambda d: d["items"][0].pop("text"), "items[0].text"),
        (lambda d: d["items"][0].update(colour="red"), "items[0].colour"),
        (lambda d: d.update(extra=1), "extra"),
    ],
)
def test_broken_files_name_the_field(change, field: str) -> None:
    import copy

    data = copy.deepcopy(GOOD)
    change(data)
    with pytest.raises(InstrumentError) as error:
        parse_instrument(data)
    assert error.value.field == field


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
