"""Figures of a two-participant study: the y axis stays the instrument's scale, intervals that
reach beyond it are drawn cut with a mark, a mean at the scale's minimum is still visible, and
the report, the captions and the summary say what the figure cannot show.

With n = 2 the t interval's half-width is 12.7 sd / sqrt(2): ratings of 1 and 5 give 3 ± 25.4.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text
from scipy import stats

from analysis import ERROR_BARS, export_from_ratings, load, run_analysis
from analysis.plotting import (
    PlotInput,
    composite_figure,
    interval,
    per_question_figure,
    plot_input,
)
from analysis.tidy import COMPOSITE, TidyData
from tests.analysis.figure_artists import artist, artists

ITEMS = ["q1", "q2", "q3", "q4", "q5"]
SCENARIOS = ["one_person", "two_person"]
RATINGS = {  # planner -> the two participants' coded value on every item
    "multimodal": (4, 5),  # 4.5 ± 6.4 with the t interval: cut at both ends
    "lidar": (1, 5),  # 3 ± 25.4
    "move_base": (1, 1),  # a mean at the scale's minimum, sd 0
}
FIGURES = {
    "per_question": (per_question_figure, ITEMS),
    "composite": (composite_figure, [COMPOSITE]),
}


def two_participants(participants: tuple[str, ...] = ("A", "B")) -> pd.DataFrame:
    return export_from_ratings(
        {"participant": p, "scenario": s, "planner": planner, "coded": dict.fromkeys(ITEMS, v)}
        for s in SCENARIOS
        for planner, values in RATINGS.items()
        for p, v in zip(participants, values, strict=False)
    )


@pytest.fixture(scope="module")
def data() -> TidyData:
    return load(two_participants())


def slot_rows(inp: PlotInput, scenarios: list[str], items: list[str], planner: str) -> pd.DataFrame:
    """The summary rows of one planner in the figure's slot order."""
    table = inp.summary.set_index(["scenario", "item", "planner"])
    return table.loc[[(s, i, planner) for s in scenarios for i in items]]


def overlapping(labels: Sequence[Text]) -> bool:
    """Whether two neighbouring tick labels overlap as drawn."""
    boxes = [label.get_window_extent() for label in labels if label.get_text()]
    return any(a.overlaps(b) for a, b in itertools.pairwise(boxes))


@pytest.mark.parametrize("error_bar", list(ERROR_BARS))
@pytest.mark.parametrize("name", list(FIGURES))
def test_the_axis_is_the_scale_and_cut_intervals_are_marked(data, name, error_bar):
    build, items = FIGURES[name]
    inp = plot_input(data)
    figure = build(inp, error_bar=error_bar, points=True)
    FigureCanvasAgg(figure).draw()
    panels = [[s] for s in SCENARIOS] if name == "per_question" else [SCENARIOS]
    cut_anywhere = 0
    for ax, scenarios in zip(figure.axes, panels, strict=True):
        assert ax.get_ylim() == (1, 5)
        assert list(ax.get_yticks()) == [1, 2, 3, 4, 5]
        assert not overlapping(ax.get_yticklabels())
        for planner in RATINGS:
            rows = slot_rows(inp, scenarios, items, planner)
            low, high = interval(rows, error_bar)
            segments = artist(ax, f"interval-{planner}").get_segments()
            x = np.array([segment[0][0] for segment in segments])
            drawn = np.array([(segment[0][1], segment[1][1]) for segment in segments])
            assert drawn == pytest.approx(np.column_stack([low, high]).clip(1, 5))
            for end, cut, edge in (("low", low < 1, 1), ("high", high > 5, 5)):
                marks = artists(ax, f"clipped-{end}-{planner}")
                if not cut.any():
                    assert marks == []
                    continue
                (mark,) = marks
                assert list(mark.get_xdata()) == pytest.approx(x[cut])
                assert set(mark.get_ydata()) == {edge}
                assert mark.get_marker() == ("v" if end == "low" else "^")
                assert not mark.get_clip_on()  # whole, though it sits on the axis' end
                cut_anywhere += int(cut.sum())
        floor = artist(ax, "mean-move_base")
        assert list(floor.get_ydata()) == [1.0] * len(x)
        assert floor.get_visible() and floor.get_markersize() > 0 and not floor.get_clip_on()
    caption = " ".join(figure.get_supxlabel().split())
    spans = f"n = 2: {ERROR_BARS[error_bar]} spans beyond the scale 1..5"
    if error_bar == "within_ci95":
        spans = spans.replace("n = 2", "within_n = 2")
    assert (spans in caption) == bool(cut_anywhere)
    if error_bar in ("ci95", "within_ci95"):
        assert cut_anywhere  # the case that matters: a 95 % interval of two people


def test_report_and_summary_say_what_the_figure_cuts(tmp_path):
    result = run_analysis(two_participants(), tmp_path, error_bar="ci95", progress=False)
    report = (tmp_path / "report.md").read_text()
    warnings = report.split("## Data warnings")[1].split("## Figures")[0]
    per_question = (
        "n = 2: 95% CI (t) spans beyond the scale 1..5 in 20 of 30 per-question cells; drawn cut "
        "at the scale's end (▲/▼ marks the cut); summary.csv keeps the true limits."
    )
    assert f"- {per_question}" in warnings and "None" not in warnings
    assert "in 4 of 6 composite cells" in warnings
    figures = report.split("## Figures")[1].split("## Summary")[0]
    assert f"Warning: {per_question}" in figures
    assert per_question in result.warnings

    summary = pd.read_csv(tmp_path / "summary.csv").set_index(["scenario", "planner", "item"])
    row = summary.loc[("one_person", "lidar", "q1")]
    sd = np.std([1, 5], ddof=1)
    expected = stats.t.interval(0.95, 1, loc=3, scale=sd / np.sqrt(2))
    assert (row["ci95_low"], row["ci95_high"]) == pytest.approx(expected)
    assert row["ci95_high"] > 28  # the true limit, not the drawn one


def test_one_participant_has_no_interval_and_the_caption_says_so(tmp_path):
    result = run_analysis(two_participants(("A",)), tmp_path, error_bar="sem", progress=False)
    said = (
        "n = 1: no ±1 SEM can be computed in 30 of 30 per-question cells; only the mean is drawn."
    )
    assert said in result.warnings
    assert said in (tmp_path / "report.md").read_text()
    figure = per_question_figure(plot_input(load(two_participants(("A",)))), error_bar="sem")
    assert said in " ".join(figure.get_supxlabel().split())
    ax = figure.axes[0]
    assert artist(ax, "interval-lidar").get_segments() == []
    assert list(artist(ax, "mean-lidar").get_ydata()) == [1.0] * len(ITEMS)


def test_a_slot_without_data_says_so_and_is_not_a_mean_at_the_minimum():
    ratings = two_participants()
    gone = (ratings["scenario"] == "two_person") & (ratings["planner"] == "lidar")
    data = load(ratings[~gone])
    figure = per_question_figure(plot_input(data), error_bar="ci95")
    one_person, two_person = figure.axes
    assert artists(one_person, "no-data-lidar") == []
    marks = artists(two_person, "no-data-lidar")
    assert [m.get_text().strip() for m in marks] == ["no data"] * len(ITEMS)
    assert np.isnan(artist(two_person, "mean-lidar").get_ydata()).all()
    assert list(artist(two_person, "mean-move_base").get_ydata()) == [1.0] * len(ITEMS)
