"""A participant's answers: each kind's rule naming the item, reverse-coding per subscale
against hand-computed scores, rankings of the study's labels, and free text never scored."""

from __future__ import annotations

from typing import Any

import pytest

from questionnaires import Instrument, InstrumentError, load_instrument, parse_instrument
from tests.questionnaires.every_kind import ANSWERS, CONDITIONS, EVERY_KIND, every_kind


@pytest.fixture(scope="module")
def instrument() -> Instrument:
    return parse_instrument(EVERY_KIND)


def test_every_kind_is_recorded_and_rated_ones_are_coded(instrument: Instrument) -> None:
    response = instrument.respond(ANSWERS, CONDITIONS)
    assert [(a.item, a.raw, a.coded) for a in response.answers.values()] == [
        ("lik", 4, 4),
        ("lik-r", 2, 4),  # 1 + 5 - 2
        ("sd", 1, 1),
        ("sd-r", 5, 1),  # 1 + 5 - 5
        ("vas", 30, 30),
        ("vas-r", 80, 20),  # 0 + 100 - 80
        ("one", "y", None),
        ("many", ("z", "x"), None),
        ("words", "fine", None),  # stripped
        ("order", ("B", "C", "A"), None),
    ]
    assert response.subscales == {"ratings": 4.0, "pairs": 1.0, "analogue": 25.0}
    assert response.composite is None


def test_a_composite_is_the_mean_over_the_subscales_items() -> None:
    data = every_kind()
    data["subscales"] = data["subscales"][:2]  # both on 1..5
    data["composite"] = {"scoring": "mean"}
    response = parse_instrument(data).respond({**ANSWERS, "lik": 5, "sd": 2}, CONDITIONS)
    assert response.subscales == {"ratings": 4.5, "pairs": 1.5}
    assert response.composite == pytest.approx((5 + 4 + 2 + 1) / 4)


def test_godspeed_reverse_codes_quiescent_surprised_only() -> None:
    godspeed = load_instrument("godspeed")
    answers = {item: 4 for item in godspeed.item_ids}
    answers.update({f"anthropomorphism-{n}": n for n in range(1, 6)})
    answers.update({"perceived-safety-1": 2, "perceived-safety-2": 3, "perceived-safety-3": 5})
    scores = godspeed.respond(answers).subscales
    assert scores == {
        "anthropomorphism": 3.0,  # (1 + 2 + 3 + 4 + 5) / 5
        "animacy": 4.0,
        "likeability": 4.0,
        "perceived-intelligence": 4.0,
        "perceived-safety": 2.0,  # (2 + 3 + (6 - 5)) / 3
    }
    assert [godspeed.reversed_items(s.id) for s in godspeed.subscales] == [
        [],
        [],
        [],
        [],
        ["perceived-safety-3"],
    ]
    assert godspeed.code("perceived-safety-3", 1) == 5


def test_rosas_discomfort_is_scored_in_its_own_direction() -> None:
    rosas = load_instrument("rosas")
    answers = {item: 9 for item in rosas.subscale("discomfort").items}
    answers.update({item: 1 for item in rosas.subscale("warmth").items})
    answers.update(dict(zip(rosas.subscale("competence").items, [1, 2, 3, 4, 5, 9], strict=True)))
    assert rosas.respond(answers).subscales == {
        "warmth": 1.0,
        "competence": 4.0,  # 24 / 6
        "discomfort": 9.0,  # not reversed
    }
    assert [s.item for s in rosas.score(answers)] == rosas.item_ids  # a per-trial rating sheet


@pytest.mark.parametrize(
    ("item", "value", "field", "rule"),
    [
        ("lik", 6, "lik", "must lie on the scale 1..5, got 6"),
        ("lik", True, "lik", "must be an integer, got True"),
        ("sd", 2.5, "sd", "must be an integer, got 2.5"),
        ("vas", 101, "vas", "must lie on the scale 0..100, got 101"),
        ("vas-r", -1, "vas-r", "must lie on the scale 0..100, got -1"),
        ("one", "q", "one", "must be one of ['x', 'y']"),
        ("one", 1, "one", "must be one of ['x', 'y']"),
        ("many", [], "many", "must be a list of 1 to 3 option codes"),
        ("many", "x", "many", "must be a list of 1 to 3 option codes"),
        ("many", ["x", "w"], "many[1]", "must be one of ['x', 'y', 'z']"),
        ("many", ["x", "x"], "many[1]", "duplicates option 'x'"),
        ("words", "x" * 11, "words", "must be at most 10 characters"),
        ("words", 7, "words", "must be text"),
        ("order", ["A", "B"], "order", "must list each of ['A', 'B', 'C'] exactly once"),
        ("order", ["A", "A", "B"], "order", "exactly once"),
        ("order", ["A", "B", "C", "D"], "order", "exactly once"),
        ("order", ["A", "B", "c"], "order", "exactly once"),
        ("order", "ABC", "order", "must be a list of the labels, most preferred first"),
        ("order", ["A", "B", 3], "order", "must be a list of the labels"),
        ("lik-r", None, "lik-r", "is required: every item must be answered"),
        ("order", None, "order", "is required"),
    ],
)
def test_a_misfitting_answer_is_refused_naming_the_item(
    instrument: Instrument, item: str, value: Any, field: str, rule: str
) -> None:
    with pytest.raises(InstrumentError) as error:
        instrument.respond({**ANSWERS, item: value}, CONDITIONS)
    assert error.value.field == field
    assert rule in error.value.rule


def test_every_permutation_of_the_labels_is_a_ranking(instrument: Instrument) -> None:
    for order in (["A", "B", "C"], ["C", "A", "B"], ("B", "A", "C")):
        answer = instrument.respond({**ANSWERS, "order": order}, CONDITIONS).answers["order"]
        assert answer.raw == tuple(order)


@pytest.mark.parametrize(
    ("conditions", "field", "rule"),
    [
        ((), "order", "needs the study's conditions to rank, none given"),
        (("A", "B", "A"), "conditions[2]", "duplicates label 'A'"),
        (("A", " "), "conditions[1]", "must be text of 1 to 64 characters"),
        (("A", "x" * 65), "conditions[1]", "must be text of 1 to 64 characters"),
        (tuple(f"c{n}" for n in range(21)), "conditions", "at most 20 labels"),
        ("ABC", "conditions", "must be a list"),
    ],
)
def test_the_labels_to_rank_are_checked(
    instrument: Instrument, conditions: Any, field: str, rule: str
) -> None:
    with pytest.raises(InstrumentError) as error:
        instrument.respond(ANSWERS, conditions)
    assert error.value.field == field
    assert rule in error.value.rule


def test_optional_items_may_be_left_blank(instrument: Instrument) -> None:
    for blank in ({}, {"words": None}, {"words": "   "}):
        answers = {k: v for k, v in ANSWERS.items() if k != "words"} | blank
        answer = instrument.respond(answers, CONDITIONS).answers["words"]
        assert (answer.raw, answer.coded) == (None, None)


def test_unknown_items_are_refused_not_dropped(instrument: Instrument) -> None:
    with pytest.raises(InstrumentError) as error:
        instrument.respond({**ANSWERS, "extra": 1}, CONDITIONS)
    assert (error.value.field, error.value.rule) == (
        "extra",
        "is not an item of instrument 'every-kind'",
    )


def test_free_text_never_enters_a_score(instrument: Instrument) -> None:
    """Whatever the text, every score stays the same and the answer carries no coded value;
    it cannot be coded, nor put into a subscale (the file is refused, see the file rules)."""
    scores = {
        text: instrument.respond({**ANSWERS, "words": text}, CONDITIONS)
        for text in ("1", "5", "999", "fine")
    }
    assert {str(r.subscales) for r in scores.values()} == {
        str({"ratings": 4.0, "pairs": 1.0, "analogue": 25.0})
    }
    assert all(r.answers["words"].coded is None for r in scores.values())
    with pytest.raises(InstrumentError, match="is a free_text item: only rated items are coded"):
        instrument.code("words", 3)


def test_a_rating_sheet_scores_as_before_and_other_forms_are_not_rating_sheets(
    instrument: Instrument,
) -> None:
    pirk = load_instrument("pirk2022-social-navigation")
    scored = pirk.score({"q1": 5, "q2": 1, "q3": 4, "q4": 2, "q5": 3})
    assert [(s.item, s.raw, s.coded, s.reversed) for s in scored][:2] == [
        ("q1", 5, 5, False),
        ("q2", 1, 5, True),
    ]
    assert pirk.respond({"q1": 5, "q2": 1, "q3": 4, "q4": 2, "q5": 3}).subscales == {}
    assert not instrument.rates_every_item
    with pytest.raises(InstrumentError) as error:
        instrument.score(ANSWERS)
    assert error.value.field == "instrument"
    demographics = load_instrument("navstudy-demographics")
    with pytest.raises(InstrumentError) as error:
        demographics.scale  # noqa: B018  # the point: the property refuses
    assert (error.value.field, error.value.rule) == (
        "scale",
        "instrument 'navstudy-demographics' has no rating scale",
    )
