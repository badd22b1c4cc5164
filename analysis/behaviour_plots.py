"""The behaviour analysis's figures: the measures per planner, and ratings against behaviour.

``behaviour_metrics`` draws each objective measure as the composite figure draws the composite
(a bar per planner in every scenario, participant dots, the chosen interval), one panel per
measure, with :mod:`analysis.plotting`'s own drawing, colours and marks, so a planner looks the
same here as in the rating figures. Measures have units, not a scale: each panel's y axis is
its own. ``behaviour_scatter`` shows what rm-corr measures: each trial's headline score (the
composite, or an instrument's first subscale) against the measure, and per participant a line
of the common within-participant slope through that participant's means (Bakdash & Marusich
2017, Fig. 1).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from analysis.behaviour_trials import OBJECTIVE
from analysis.choices import ERROR_BARS
from analysis.plotting import (
    INK,
    PlotInput,
    draw_group,
    draw_legend,
    planner_colours,
    resolve_points,
    save_formats,
    style_axis,
)
from analysis.tidy import scenario_display_name

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

COLUMNS_OF_PANELS = 3
METRICS_LEAD = (
    "Bars and black dots: mean over participants of each participant's mean over their trials "
    "that ran to their end (a two-person trial counts for the participant it was scheduled for)."
)


def _grid(figure: Figure, panels: int) -> list[Axes]:
    """``panels`` axes in rows of :data:`COLUMNS_OF_PANELS`; the unused ones removed."""
    columns = min(COLUMNS_OF_PANELS, panels)
    axes = list(figure.subplots(math.ceil(panels / columns), columns, squeeze=False).flat)
    for ax in axes[panels:]:
        ax.remove()
    return axes[:panels]


def metrics_figure(
    summary: pd.DataFrame,
    means: pd.DataFrame,
    planners: list[str],
    scenarios: list[str],
    measures: list[str],
    error_bar: str,
    points: bool | None = None,
) -> Figure:
    """A panel per measure, a group of bars per scenario, a bar per planner."""
    from matplotlib.figure import Figure

    inp = PlotInput(
        summary=summary.rename(columns={"metric": "item"}),
        means=means,
        planners=planners,
        scenarios=scenarios,
        items=measures,
        labels=[scenario_display_name(s) for s in scenarios],
        scale=None,
    )
    draw_points = resolve_points(inp, points)
    colours = planner_colours(planners)
    columns = min(COLUMNS_OF_PANELS, len(measures))
    rows = math.ceil(len(measures) / columns)
    width = columns * (1.3 * len(scenarios) + 2.0)
    figure = Figure(figsize=(width, 3.3 * rows + 0.6), layout="constrained")
    for ax, measure in zip(_grid(figure, len(measures)), measures, strict=True):
        ns = draw_group(ax, inp, scenarios, [measure], error_bar, draw_points, colours)
        style_axis(ax, inp, inp.labels)
        draw_legend(ax, ns, OBJECTIVE[measure])
    dots = " Grey dots: participant means." if draw_points else ""
    caption = f"{METRICS_LEAD} Error bars: {ERROR_BARS[error_bar]}.{dots} n counts participants."
    figure.supxlabel(textwrap.fill(caption, width=int(width * 14)), fontsize=7.5)
    return figure


def scatter_figure(
    joined: pd.DataFrame,
    pooled: pd.DataFrame,
    planners: list[str],
    measures: list[str],
    score: tuple[str, str],
) -> Figure:
    """A panel per measure: every rated trial that ran to its end (colour: planner) at its
    ``score`` (the column and its label), and a grey line per participant with the common slope
    through their means; above it the score's rm-corr over all scenarios (``pooled``: those
    correlation rows, one per measure)."""
    from matplotlib.figure import Figure

    colours = planner_colours(planners)
    pooled = pooled.set_index("metric")
    column, label = score
    ran = joined[~joined["aborted"] & joined[column].notna()]
    columns = min(COLUMNS_OF_PANELS, len(measures))
    rows = math.ceil(len(measures) / columns)
    figure = Figure(figsize=(3.4 * columns, 3.0 * rows + 0.5), layout="constrained")
    for ax, measure in zip(_grid(figure, len(measures)), measures, strict=True):
        pairs = ran.dropna(subset=[measure])
        _participant_lines(ax, pairs, (measure, column), float(pooled.at[measure, "slope"]))
        for planner in planners:
            mine = pairs[pairs["planner"] == planner]
            ax.scatter(mine[measure], mine[column], s=9, color=colours[planner], alpha=0.7,
                       linewidths=0, label=planner, zorder=3)  # fmt: skip
        ax.set_xlabel(OBJECTIVE[measure], fontsize=8)
        ax.set_title(_r_text(pooled.loc[measure]), fontsize=8)
        ax.spines[["top", "right"]].set_visible(False)
        ax.grid(color="#dddddd", linewidth=0.6, zorder=0)
    figure.supylabel(f"{label.replace(chr(10), ' ')} (coded rating)", fontsize=9)
    handles, labels = figure.axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside upper center", ncol=len(planners), frameon=False)
    return figure


def _participant_lines(
    ax: Axes, pairs: pd.DataFrame, columns: tuple[str, str], slope: float
) -> None:
    """rm-corr's fit: per participant, y = mean_y + slope (x - mean_x) over their x range, for
    ``columns`` (the measure x and the score y)."""
    measure, score = columns
    if math.isnan(slope):
        return
    for _, own in pairs.groupby("participant", observed=True):
        x = own[measure].to_numpy(float)
        if len(own) < 2 or x.min() == x.max():
            continue
        xs = [x.min(), x.max()]
        ys = [own[score].mean() + slope * (v - x.mean()) for v in xs]
        ax.plot(xs, ys, color=INK, alpha=0.35, linewidth=0.8, zorder=2)


def _r_text(row: pd.Series) -> str:
    if math.isnan(row["r"]):
        return f"r_rm: none (n = {row['n_pairs']} pairs)"
    return (
        f"r_rm = {row['r']:.2f} [{row['ci95_low']:.2f}, {row['ci95_high']:.2f}], "
        f"p = {row['p']:.3g}, {row['n_participants']} participants"
    )


def write_figures(
    tables: tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame],
    measures: list[str],
    means: pd.DataFrame,
    conditions: tuple[list[str], list[str]],
    score: tuple[str, str],
    out: Path,
    error_bar: str,
    points: bool | None,
    formats: Sequence[str],
) -> list[Path]:
    """behaviour_metrics.* and behaviour_scatter.* in ``formats`` from the joined and summary
    tables and ``score``'s pooled correlations (``tables``), for the planners and scenarios of
    ``conditions``; none without a measure."""
    if not measures:
        return []
    joined, summary, pooled = tables
    planners, scenarios = conditions
    figures = {
        "behaviour_metrics": metrics_figure(
            summary, means, planners, scenarios, measures, error_bar, points
        ),
        "behaviour_scatter": scatter_figure(joined, pooled, planners, measures, score),
    }
    written = []
    for name, figure in figures.items():
        written += save_formats(figure, out / name, formats)
    return written
