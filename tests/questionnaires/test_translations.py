"""A translation file beside an instrument: the paper's five items in German without a byte of
their file changed, coded exactly as in English, and a translation that does not fit its
instrument refused naming its own field.

The study-level consequence is checked too: the issue's protocol (the paper's items and RoSAS
after each trial, demographics before, the post-study form after, in English and German) is
accepted, where it was refused while the paper's instrument spoke English only.
"""

from __future__ import annotations

from importlib import resources
from typing import Any

import pytest
import yaml

from questionnaires import InstrumentError, load_instrument, parse_instrument
from questionnaires.translations import with_translation
from service.study_protocol import parse_protocol

PAPER = "pirk2022-social-navigation"


def _raw(folder: str, name: str) -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(
        (resources.files("questionnaires") / folder / name).read_text(encoding="utf-8")
    )
    return data


@pytest.fixture
def base() -> dict[str, Any]:
    return _raw("instruments", f"{PAPER}.yaml")


@pytest.fixture
def german() -> dict[str, Any]:
    return _raw("translations", f"{PAPER}.de.yaml")


def test_the_papers_items_read_in_german_and_code_as_in_english() -> None:
    paper = load_instrument(PAPER)
    english, german = paper.to_dict("en"), paper.to_dict("de")
    assert [i["text"] for i in english["items"]][1] == "The robot obstructed my path."
    assert [i["text"] for i in german["items"]][1] == "Der Roboter hat mir den Weg versperrt."
    assert german["scale"]["labels"]["5"] == "Stimme voll und ganz zu"
    assert [i["reversed"] for i in german["items"]] == [False, True, False, True, False]
    assert paper.translation is not None and "not a validated" in paper.translation
    answers = {"q1": 5, "q2": 1, "q3": 4, "q4": 2, "q5": 3}
    assert [s.coded for s in paper.score(answers)] == [5, 5, 4, 4, 3]


@pytest.mark.parametrize(
    ("change", "field", "rule"),
    [
        (lambda t: t["items"].update(q9="Neu"), "items.q9", "is not an item"),
        (lambda t: t.update(instrument="rosas"), "instrument", "must name the instrument"),
        (lambda t: t["labels"].update({7: "Sieben"}), "labels.7", "is not a labelled point"),
        (lambda t: t["items"].update(q1="  "), "items.q1", "non-empty text"),
        (lambda t: t.update(language="EN"), "language", "language code"),
        (lambda t: t.update(language="en"), "language", "duplicates language"),
        (lambda t: t.update(notes="x"), "notes", "is not a translation field"),
    ],
)
def test_a_translation_that_does_not_fit_is_refused_naming_its_field(
    base: dict[str, Any], german: dict[str, Any], change: Any, field: str, rule: str
) -> None:
    change(german)
    with pytest.raises(InstrumentError) as refused:
        with_translation(base, german, PAPER)
    assert refused.value.field.endswith(field) and rule in refused.value.rule


def test_a_translation_that_leaves_a_text_out_is_refused_by_the_instrument(
    base: dict[str, Any], german: dict[str, Any]
) -> None:
    del german["items"]["q5"]
    with pytest.raises(InstrumentError) as refused:
        parse_instrument(with_translation(base, german, PAPER))
    assert refused.value.field == "items[4].text" and "'de'" in refused.value.rule


def test_an_instrument_in_two_languages_is_translated_in_its_own_file(
    german: dict[str, Any],
) -> None:
    rosas = _raw("instruments", "rosas.yaml")
    with pytest.raises(InstrumentError) as refused:
        with_translation(rosas, {**german, "instrument": "rosas", "items": {}}, "rosas")
    assert refused.value.field == "language" and "one language" in refused.value.rule


def test_the_issues_bilingual_protocol_is_accepted() -> None:
    protocol = parse_protocol(
        {
            "slug": "bilingual",
            "title": "Paper items and RoSAS in two languages",
            "robot_id": "jackal1",
            "seed": 1,
            "goal_distance_m": 8.0,
            "languages": ["en", "de"],
            "pre_study": ["navstudy-demographics"],
            "per_trial": [PAPER, "rosas"],
            "post_study": ["navstudy-post-study"],
            "planners": [{"name": "multimodal", "kind": "learned", "modality": "multimodal"}],
            "scenarios": [{"name": "one_person", "approaches": ["frontal"]}],
        }
    )
    assert protocol.phases["per_trial"] == [PAPER, "rosas"]
