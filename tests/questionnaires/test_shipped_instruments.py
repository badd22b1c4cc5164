"""The instruments navstudy ships: each loads from the registry, the published ones with their
published structure and citation, and every text in English and German."""

from __future__ import annotations

import copy
import hashlib
import json
import pickle
from importlib import resources
from typing import Any

import pytest

from questionnaires import (
    Instrument,
    RatedItem,
    available_instruments,
    load_instrument,
    parse_instrument,
)
from questionnaires.items import SingleChoiceItem

PAPER = "pirk2022-social-navigation"
PAPER_SHA256 = "2bba1d6aec55ec86b7df7d8e4838a9d853ad17c8a50b1d055b604fa77e6905a6"
"""The paper's instrument as first shipped: its file must never change (stored data cite it)."""
BILINGUAL = ["godspeed", "rosas", "navstudy-demographics", "navstudy-post-study"]
"""The instruments whose own files hold English and German (the paper's has a translation file)."""


def _texts(data: Any) -> list[dict[str, str]]:
    """Every multilingual text of a codebook: the mappings whose keys are language codes."""
    if isinstance(data, list):
        return [text for entry in data for text in _texts(entry)]
    if not isinstance(data, dict):
        return []
    if data and set(data) <= {"en", "de"}:
        return [data]
    return [text for value in data.values() for text in _texts(value)]


def test_the_registry_finds_every_shipped_file() -> None:
    assert available_instruments() == sorted([PAPER, *BILINGUAL])
    for instrument_id in available_instruments():
        assert load_instrument(instrument_id).id == instrument_id


def test_the_papers_file_is_unchanged_byte_for_byte() -> None:
    shipped = resources.files("questionnaires") / "instruments" / f"{PAPER}.yaml"
    assert hashlib.sha256(shipped.read_bytes()).hexdigest() == PAPER_SHA256
    assert load_instrument(PAPER).languages == ("en", "de")  # the German comes from beside it


@pytest.mark.parametrize("instrument_id", [PAPER, *BILINGUAL])
def test_every_text_is_in_english_and_german(instrument_id: str) -> None:
    instrument = load_instrument(instrument_id)
    assert instrument.languages == ("en", "de")
    assert instrument.translation and "navstudy's own translation" in instrument.translation
    texts = _texts(instrument.to_dict())
    assert len(texts) >= len(instrument.items)
    assert all(set(text) == {"en", "de"} for text in texts)
    translated = [text for text in texts if text["en"] != text["de"]]
    assert len(translated) >= 0.8 * len(texts)  # a copied-over English text would show here
    for language in instrument.languages:  # each participant's form is whole in one language
        assert not _texts(instrument.to_dict(language))


@pytest.mark.parametrize("instrument_id", available_instruments())
def test_a_shipped_instrument_is_its_own_codebook(instrument_id: str) -> None:
    """What the codebook records of the instrument validates as the same instrument (without
    the scale labels, which JSON keys by text)."""
    instrument = load_instrument(instrument_id)
    codebook = instrument.to_dict()
    if "scale" in codebook:
        codebook["scale"]["labels"] = {int(p): t for p, t in codebook["scale"]["labels"].items()}
    assert parse_instrument(codebook) == instrument


def _rated(instrument: Instrument) -> list[RatedItem]:
    return [item for item in instrument.items if isinstance(item, RatedItem)]


def test_godspeed_has_the_published_subscales_and_anchors() -> None:
    godspeed = load_instrument("godspeed")
    assert "Bartneck" in (godspeed.source or "") and "10.1007/s12369-008-0001-3" in (
        godspeed.source or ""
    )
    assert {s.id: len(s.items) for s in godspeed.subscales} == {
        "anthropomorphism": 5,
        "animacy": 6,
        "likeability": 5,
        "perceived-intelligence": 5,
        "perceived-safety": 3,
    }
    assert (godspeed.scale.min, godspeed.scale.max) == (1, 5)
    assert {item.kind for item in godspeed.items} == {"semantic_differential"}
    assert godspeed.rates_every_item and godspeed.composite is None
    assert [item.text for item in godspeed.items if item.id.startswith("perceived-safety")] == [
        "Anxious – Relaxed",
        "Agitated – Calm",
        "Quiescent – Surprised",
    ]
    assert [item.id for item in _rated(godspeed) if item.reversed] == ["perceived-safety-3"]
    safety = godspeed.subscale("perceived-safety")
    assert safety.instructions is not None
    assert safety.instructions["en"] == "Please rate your emotional state on these scales."


def test_rosas_has_three_subscales_of_six_on_nine_points() -> None:
    rosas = load_instrument("rosas")
    assert "Carpinella" in (rosas.source or "")
    assert [(s.id, len(s.items), s.scoring) for s in rosas.subscales] == [
        ("warmth", 6, "mean"),
        ("competence", 6, "mean"),
        ("discomfort", 6, "mean"),
    ]
    assert (rosas.scale.min, rosas.scale.max) == (1, 9)
    assert dict(rosas.scale.labels) == {
        1: "Definitely not associated",
        9: "Definitely associated",
    }
    assert not any(item.reversed for item in rosas.items)
    assert rosas.item("scary").text_in("de") == "Beängstigend"


def test_the_demographics_form_is_short_declinable_and_unscored() -> None:
    form = load_instrument("navstudy-demographics")
    assert len(form.items) <= 6 and not form.subscales and not _rated(form)
    choices = [item for item in form.items if isinstance(item, SingleChoiceItem)]
    assert [item.id for item in choices] == ["age", "gender", "handedness", "robot-experience"]
    for item in choices:  # every question may be declined
        assert "not-said" in [option.code for option in item.options]
    describe = form.item("gender-self-description")
    assert (describe.kind, describe.required) == ("free_text", False)
    answer = form.respond(
        {"age": "25-34", "gender": "self-described", "gender-self-description": " agender ",
         "handedness": "left", "robot-experience": "never"}
    ).answers  # fmt: skip
    assert answer["gender-self-description"].raw == "agender"
    assert form.respond({i.id: "not-said" for i in choices}).answers["age"].raw == "not-said"


def test_the_post_study_form_ranks_the_studys_conditions() -> None:
    form = load_instrument("navstudy-post-study")
    assert [(item.id, item.kind, item.required) for item in form.items] == [
        ("condition-ranking", "ranking", True),
        ("ranking-reasons", "multiple_choice", False),
        ("overall-comfort", "visual_analogue", True),
        ("comment", "free_text", False),
    ]
    response = form.respond(
        {"condition-ranking": ["Robot B", "Robot A"], "overall-comfort": 0},
        ["Robot A", "Robot B"],
    )
    assert response.answers["condition-ranking"].raw == ("Robot B", "Robot A")
    assert response.answers["overall-comfort"].coded == 0  # the line's end is an answer
    assert response.answers["ranking-reasons"].raw is None
    assert response.answers["comment"].raw is None and response.subscales == {}


@pytest.mark.parametrize("instrument_id", BILINGUAL)
def test_a_bilingual_instrument_is_still_a_plain_frozen_value(instrument_id: str) -> None:
    """Pickled (another process) and deep-copied (a caller's copy), it stays equal, German
    included; its texts cannot be changed by a caller of the cached object."""
    instrument = load_instrument(instrument_id)
    for copied in (pickle.loads(pickle.dumps(instrument)), copy.deepcopy(instrument)):
        assert copied == instrument and copied is not instrument
        assert copied.items[0].text_in("de") == instrument.items[0].text_in("de")
    with pytest.raises(TypeError):
        instrument.titles["de"] = "changed"  # the point: a read-only mapping
    assert json.loads(json.dumps(instrument.to_dict())) == instrument.to_dict()
