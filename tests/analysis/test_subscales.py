"""An instrument with subscales (RoSAS): each subscale is scored and analyzed like an item, and
there is no composite across separate dimensions.

Subscale scores are checked against the means of their items worked out from the export itself,
and their alpha against pingouin's, so that a wrong item list or a mean over the wrong items shows.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pingouin
import pytest

from analysis import COMPOSITE, load, run_analysis, synthetic_export
from analysis.tidy import TidyData, score_items
from questionnaires import load_instrument

SUBSCALES = ["warmth", "competence", "discomfort"]


@pytest.fixture(scope="module")
def data() -> TidyData:
    return load(synthetic_export(participants=6, repetitions=1, instrument="rosas"))


def test_the_scores_are_the_subscales_and_no_composite(data: TidyData) -> None:
    assert data.scores == SUBSCALES
    assert load(synthetic_export(participants=3, repetitions=1)).scores == [COMPOSITE]
    rosas = load_instrument("rosas")
    assert score_items(rosas, "warmth") == list(rosas.subscale("warmth").items)
    assert len({i for s in SUBSCALES for i in score_items(rosas, s)}) == 18
    assert COMPOSITE not in set(data.means["item"].astype(str))


def test_a_subscale_score_is_the_mean_of_its_own_items(data: TidyData) -> None:
    frame = data.frame
    cell = frame.groupby(["scenario", "planner", "participant", "item"], observed=True)["coded"]
    item_means = cell.mean().unstack("item")
    means = data.means.set_index(["scenario", "planner", "participant", "item"])["value"]
    for subscale in SUBSCALES:
        items = list(data.instrument.subscale(subscale).items)
        expected = _by_text(item_means[items].mean(axis=1))
        assert _by_text(means.xs(subscale, level="item")) == pytest.approx(expected)
        assert len(expected) == 2 * 3 * 6  # scenarios x planners x participants


def test_reliability_is_per_subscale(data: TidyData, tmp_path: Path) -> None:
    result = run_analysis(data, tmp_path, progress=False)
    table = result.reliability.set_index(["scenario", "score"])
    assert sorted(set(table.index.get_level_values("score"))) == sorted(SUBSCALES)
    items = data.means[data.means["item"].isin(data.items)]
    wide = items.pivot_table(
        index=["scenario", "participant", "planner"], columns="item", values="value", observed=True
    )
    for scenario in data.scenarios:
        for subscale in SUBSCALES:
            columns = list(data.instrument.subscale(subscale).items)
            block = wide.xs(scenario, level="scenario")[columns]
            expected, _ = pingouin.cronbach_alpha(block)
            assert table.loc[(scenario, subscale), "alpha"] == pytest.approx(expected)
            assert table.loc[(scenario, subscale), "n_items"] == 6
    # every downstream table carries the subscales as it carries items
    assert set(SUBSCALES) <= set(result.summary["item"]) and COMPOSITE not in set(
        result.summary["item"]
    )
    assert set(SUBSCALES) <= set(result.tests["item"]) and set(SUBSCALES) <= set(
        result.models["item"]
    )
    report = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "`discomfort`: mean of the coded items scary, strange" in report
    codebook = json.loads((tmp_path / "codebook.json").read_text(encoding="utf-8"))
    assert set(codebook["instrument"]["scores"]) == set(SUBSCALES)
    svg = (tmp_path / "composite.svg").read_text(encoding="utf-8")
    assert "subscale scores" in svg and "Warmth" in svg


def _by_text(series: pd.Series) -> dict[tuple[str, ...], float]:
    """A series keyed by its index labels as text (categorical orders differ between frames)."""
    return {tuple(map(str, key)): float(value) for key, value in series.items()}
