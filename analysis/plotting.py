"""The paper's figure (a panel per scenario, the items on the x axis, a bar per planner) and a
composite-score figure, as PNG (150 dpi), SVG and PDF files or as bytes for the service.

Figures are built on :class:`matplotlib.figure.Figure` without pyplot, so no global backend or
figure registry is touched: the service can render from several threads, and ``import analysis``
does not pay for matplotlib until a figure is drawn. Planner colours come from the colour-blind
safe petroff10 cycle (Okabe-Ito where matplotlib lacks it) and follow the planner order, so a
planner has the same colour in every panel and every figure.

The y axis is the instrument's scale and nothing else, at any n: with two participants a 95 %
t interval can span ±25 on a 1-5 scale, and an axis stretched to fit it hides the means. Such
intervals are drawn cut at the scale's ends with a triangle where cut, and the caption says so
(:func:`interval_warnings`); the tables keep the true limits.
"""

from __future__ import annotations

import io
import re
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from analysis.choices import ERROR_BARS, check_error_bar
from analysis.summary import SUMMARY_COLUMNS, summarize
from analysis.tidy import COMPOSITE, TidyData, display_order, scenario_display_name, score_ids
from questionnaires import Instrument

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FORMATS = ("png", "svg", "pdf")
FIGURES = ("per_question", "composite")
DPI = 150
AUTO_POINTS_MAX_N = 60
"""With ``points=None`` participant points are drawn only up to this n, where they stay legible."""
OKABE_ITO = ["#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442", "#000000"]
PER_QUESTION_LEAD = (
    "Bars and black dots: mean of participant means of the coded ratings (higher is better; "
    "* reverse-coded item)."
)
COMPOSITE_LEAD = (
    "Bars and black dots: mean of participants' composite scores (mean of the coded items)."
)
SCORES_LEAD = (
    "Bars and black dots: mean of participants' subscale scores (mean of each subscale's coded "
    "items)."
)
Y_LABEL = "Rating (coded)"
SAVE_METADATA = {"png": {"Software": None}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}
INK = "#111111"
MAX_Y_TICKS = 11
"""A scale with more points than this gets a tick every few points, so labels never overlap."""
Style = dict[str, Any]
"""Keyword arguments of a matplotlib call, shared by every call that draws the same mark."""
# Marks that sit on the scale's ends are drawn whole (clip_on=False): the axis ends there.
MEAN_MARKER: Style = {"linestyle": "none", "marker": "o", "markersize": 4.2, "color": INK,
                      "markeredgecolor": "white", "markeredgewidth": 0.6, "zorder": 5,
                      "clip_on": False}  # fmt: skip
CAP: Style = {"linestyle": "none", "marker": "_", "markersize": 5, "markeredgewidth": 0.9,
              "color": INK, "zorder": 4}  # fmt: skip
CLIPPED: Style = {"linestyle": "none", "markersize": 4.5, "color": INK, "zorder": 5,
                  "clip_on": False}  # fmt: skip
NO_DATA: Style = {"rotation": 90, "ha": "center", "va": "bottom", "fontsize": 6.5,
                  "color": "#555555"}  # fmt: skip


def planner_colours(planners: Sequence[str]) -> dict[str, str]:
    """A fixed colour per planner, by position in the planner order."""
    from matplotlib import style

    petroff = style.library.get("petroff10")
    cycle = petroff.get("axes.prop_cycle") if petroff is not None else None
    colours = cycle.by_key()["color"] if cycle is not None else OKABE_ITO
    return {p: colours[i % len(colours)] for i, p in enumerate(planners)}


@dataclass(frozen=True)
class PlotInput:
    """What a figure needs, from a TidyData (with participant points) or a summary table."""

    summary: pd.DataFrame
    means: pd.DataFrame | None
    planners: list[str]
    scenarios: list[str]
    items: list[str]
    labels: list[str]
    scale: tuple[int, int] | None
    scores: list[str] = field(default_factory=list)
    """The derived scores in the table (subscales, the composite: :func:`score_ids`)."""
    score_labels: list[str] = field(default_factory=list)


def short_label(item_id: str, text: str, reversed_: bool) -> str:
    """``q2*`` and the item's text, shortened and wrapped to fit under a group of bars."""
    short = textwrap.shorten(text.rstrip("."), width=40, placeholder="…")
    return f"{item_id}{'*' if reversed_ else ''}\n" + textwrap.fill(short, width=14)


def plot_input(
    source: TidyData | pd.DataFrame,
    instrument: Instrument | None = None,
    summary: pd.DataFrame | None = None,
) -> PlotInput:
    """Normalize the accepted sources; a bare summary table has no participant points."""
    if isinstance(source, TidyData):
        table = summarize(source) if summary is None else summary
        means, instrument = source.means, source.instrument
        planners, scenarios = list(source.planners), list(source.scenarios)
    else:
        missing = [c for c in SUMMARY_COLUMNS[:-1] if c not in source.columns]
        if missing:
            raise ValueError(f"not a summary table: column {missing[0]!r} is missing")
        table, means = source, None
        planners = list(pd.unique(source["planner"].astype(str)))
        scenarios = display_order(list(pd.unique(source["scenario"].astype(str))))
    present = list(pd.unique(table["item"].astype(str)))
    if instrument is not None:
        items = [i for i in instrument.item_ids if i in present]
        labels = [
            short_label(i.id, i.text, i.reversed) for i in instrument.items if i.id in present
        ]
        scale = (instrument.scale.min, instrument.scale.max)
        scores = [score for score in score_ids(instrument) if score in present]
        score_labels = [score_label(instrument, score) for score in scores]
    else:
        items = [i for i in present if i != COMPOSITE]
        labels, scale = items, None
        scores = score_labels = [COMPOSITE] if COMPOSITE in present else []
    return PlotInput(table, means, planners, scenarios, items, labels, scale, scores, score_labels)


def score_label(instrument: Instrument, score: str) -> str:
    """A score's name as a figure writes it (a subscale's title, wrapped for a panel)."""
    if score == COMPOSITE:
        return "Composite"
    return textwrap.fill(instrument.subscale(score).titles.default, width=14)


def interval(rows: pd.DataFrame, error_bar: str) -> tuple[np.ndarray, np.ndarray]:
    """The lower and upper end of the chosen error bar for summary rows."""
    mean = rows["mean"].to_numpy(dtype=float)
    if error_bar in ("sem", "sd"):
        spread = rows[error_bar].to_numpy(dtype=float)
        return mean - spread, mean + spread
    return (
        rows[f"{error_bar}_low"].to_numpy(dtype=float),
        rows[f"{error_bar}_high"].to_numpy(dtype=float),
    )


def _gid(*parts: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", "-".join(parts))


def draw_group(
    ax: Axes,
    inp: PlotInput,
    scenarios: list[str],
    items: list[str],
    error_bar: str,
    points: bool,
    colours: dict[str, str],
) -> dict[str, list[int]]:
    """Bars for every (scenario, item) slot along the x axis; returns each planner's n values.

    Every mean also gets a point on top of its bar (a mean at the scale's minimum has a bar of
    height zero), a slot without data says so, and intervals are drawn within the scale.
    """
    table = inp.summary.assign(
        scenario=inp.summary["scenario"].astype(str),
        item=inp.summary["item"].astype(str),
        planner=inp.summary["planner"].astype(str),
    ).set_index(["scenario", "item", "planner"])
    slots = [(s, i) for s in scenarios for i in items]
    width = 0.8 / len(inp.planners)
    rng = np.random.default_rng(0)
    values = _participant_values(inp.means, scenarios, items) if points else {}
    bottom = inp.scale[0] if inp.scale else 0
    ns: dict[str, list[int]] = {}
    for j, planner in enumerate(inp.planners):
        rows = table.reindex([(s, i, planner) for s, i in slots])
        x = np.arange(len(slots)) + (j - (len(inp.planners) - 1) / 2) * width
        mean = rows["mean"].to_numpy(dtype=float)
        _draw_bars(ax, x, mean, bottom, width * 0.92, colours[planner], planner, slots)
        _draw_intervals(ax, x, *interval(rows, error_bar), inp.scale, planner)
        ax.plot(x, mean, **MEAN_MARKER, gid=_gid("mean", planner))
        for position in x[np.isnan(mean)]:
            ax.text(position, bottom, " no data", **NO_DATA, gid=_gid("no-data", planner))
        dots = [values.get((scenario, planner, item)) for scenario, item in slots]
        _draw_points(ax, x, dots, width, rng)
        ns[planner] = [int(n) for n in rows["n"].fillna(0)]
    return ns


def _participant_values(
    means: pd.DataFrame | None, scenarios: list[str], items: list[str]
) -> dict[tuple[str, ...], np.ndarray]:
    """(scenario, planner, item) -> the participant means drawn as dots; none without means."""
    if means is None:
        return {}
    chosen = means[means["scenario"].isin(scenarios) & means["item"].isin(items)]
    groups = chosen.groupby(["scenario", "planner", "item"], observed=True)["value"]
    return {tuple(map(str, key)): group.to_numpy() for key, group in groups}


def _draw_bars(
    ax: Axes,
    x: np.ndarray,
    mean: np.ndarray,
    bottom: float,
    width: float,
    colour: str,
    planner: str,
    slots: list[tuple[str, str]],
) -> None:
    """One planner's bars, rising from the scale's minimum; each bar's id names its slot."""
    bars = ax.bar(
        x,
        mean - bottom,
        bottom=bottom,
        width=width,
        color=colour,
        edgecolor="#333333",
        linewidth=0.5,
        label=planner,
        zorder=2,
    )
    for patch, (scenario, item) in zip(bars.patches, slots, strict=True):
        patch.set_gid(_gid("bar", scenario, planner, item))


def _draw_points(
    ax: Axes,
    x: np.ndarray,
    dots: list[np.ndarray | None],
    width: float,
    rng: np.random.Generator,
) -> None:
    """Participant means as jittered dots over their bars (``None``: none in that slot)."""
    for position, values in zip(x, dots, strict=True):
        if values is None:
            continue
        jitter = rng.uniform(-0.28, 0.28, len(values)) * width
        ax.scatter(
            position + jitter,
            values,
            s=7,
            color="#222222",
            alpha=0.55,
            linewidths=0,
            zorder=3,
            clip_on=False,  # a participant at the scale's end stays a whole dot
        )


def _draw_intervals(
    ax: Axes,
    x: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    scale: tuple[int, int] | None,
    planner: str,
) -> None:
    """Whiskers from ``low`` to ``high``, cut at the scale's ends with a triangle pointing
    beyond where they are cut (the true limits are in summary.csv), a cap where they are not."""
    shown = np.isfinite(low) & np.isfinite(high)
    x, low, high = x[shown], low[shown], high[shown]
    floor, ceiling = scale if scale else (-np.inf, np.inf)
    cut_low, cut_high = low < floor, high > ceiling
    low_drawn, high_drawn = np.clip(low, floor, ceiling), np.clip(high, floor, ceiling)
    ax.vlines(
        x, low_drawn, high_drawn, colors=INK, linewidth=0.9, zorder=4, gid=_gid("interval", planner)
    )
    ax.plot(
        np.concatenate([x[~cut_low], x[~cut_high]]),
        np.concatenate([low_drawn[~cut_low], high_drawn[~cut_high]]),
        **CAP,
        gid=_gid("caps", planner),
    )
    for end, cut, marker in (("low", cut_low, "v"), ("high", cut_high, "^")):
        if cut.any():
            y = low_drawn[cut] if end == "low" else high_drawn[cut]
            ax.plot(x[cut], y, **CLIPPED, marker=marker, gid=_gid("clipped", end, planner))


def style_axis(ax: Axes, inp: PlotInput, tick_labels: list[str]) -> None:
    """X labels under the groups; the y axis is exactly the instrument's scale, with a tick at
    every point (every few points on a long scale): intervals are cut to it, never stretch it."""
    ax.set_xticks(np.arange(len(tick_labels)), tick_labels, fontsize=7)
    ax.tick_params(axis="x", length=0)
    ax.spines[["top", "right"]].set_visible(False)
    ax.grid(axis="y", color="#dddddd", linewidth=0.6, zorder=0)
    ax.set_axisbelow(True)
    if inp.scale:
        low, high = inp.scale
        ax.set_ylim(low, high)
        ax.set_yticks(range(low, high + 1, -(-(high - low) // (MAX_Y_TICKS - 1))))


def draw_legend(ax: Axes, ns: dict[str, list[int]], title: str) -> None:
    handles, planners = ax.get_legend_handles_labels()
    labels = []
    for planner in planners:
        distinct = sorted(set(ns[planner]) - {0}, reverse=True) or [0]
        labels.append(f"{planner} (n={'/'.join(map(str, distinct))})")
    ax.legend(
        handles,
        labels,
        title=title,
        loc="lower center",
        bbox_to_anchor=(0.5, 1.0),
        ncol=len(labels),
        frameon=False,
        fontsize=7.5,
        title_fontproperties={"weight": "bold", "size": 9},
        handlelength=1.2,
        columnspacing=1.0,
    )


def _caption(
    lead: str, error_bar: str, points: bool, inp: PlotInput, items: Sequence[str], scope: str
) -> str:
    dots = " Grey dots: participant means." if points else ""
    text = f"{lead} Error bars: {ERROR_BARS[error_bar]}.{dots} n counts participants."
    warnings = interval_warnings(inp.summary, error_bar, inp.scale, items, scope)
    return " ".join([text, *(f"Warning: {w}" for w in warnings)])


def interval_warnings(
    summary: pd.DataFrame,
    error_bar: str,
    scale: tuple[int, int] | None,
    items: Sequence[str],
    scope: str = "per-question",
) -> list[str]:
    """What a figure of these ``items`` cannot show as computed: intervals that reach beyond the
    scale (drawn cut at its ends) and cells with too few participants for any interval.

    Both come from small samples (with n = 2 the t interval's half-width is 12.7 sd / sqrt(2)),
    and both must be said where the figure is read, since the figure alone hides them.
    """
    rows = summary[summary["item"].astype(str).isin(items)]
    if rows.empty:
        return []
    label = ERROR_BARS[error_bar]
    count = "within_n" if error_bar == "within_ci95" and "within_n" in rows else "n"
    low, high = interval(rows, error_bar)
    has_mean = rows["mean"].notna().to_numpy()
    missing = has_mean & ~(np.isfinite(low) & np.isfinite(high))
    warnings = []
    if scale is not None:
        beyond = (low < scale[0]) | (high > scale[1])
        if beyond.any():
            warnings.append(
                f"{_ns(rows, count, beyond)}: {label} spans beyond the scale "
                f"{scale[0]}..{scale[1]} in {beyond.sum()} of {len(rows)} {scope} cells; drawn "
                "cut at the scale's end (▲/▼ marks the cut); summary.csv keeps the true limits."
            )
    if missing.any():
        warnings.append(
            f"{_ns(rows, count, missing)}: no {label} can be computed in {missing.sum()} of "
            f"{len(rows)} {scope} cells; only the mean is drawn."
        )
    return warnings


def figure_warnings(inp: PlotInput, error_bar: str) -> list[str]:
    """The warnings in the captions of both figures: what the report and the page repeat."""
    return [
        *interval_warnings(inp.summary, error_bar, inp.scale, inp.items),
        *interval_warnings(inp.summary, error_bar, inp.scale, inp.scores, _score_scope(inp)),
    ]


def _ns(rows: pd.DataFrame, count: str, chosen: np.ndarray) -> str:
    """``n = 2`` or ``n = 1, 2``: the sample sizes of the chosen cells."""
    values = sorted({int(n) for n in rows[count].to_numpy()[chosen]})
    return f"{count} = {', '.join(map(str, values))}"


def resolve_points(inp: PlotInput, points: bool | None) -> bool:
    if inp.means is None:
        return False
    if points is None:
        return int(inp.summary["n"].max()) <= AUTO_POINTS_MAX_N
    return points


def per_question_figure(
    inp: PlotInput, error_bar: str = "ci95", points: bool | None = None
) -> Figure:
    """A panel per scenario (paper order), the items on the x axis, a bar per planner."""
    return _panels_figure(inp, inp.items, inp.labels, PER_QUESTION_LEAD, error_bar, points)


def composite_figure(inp: PlotInput, error_bar: str = "ci95", points: bool | None = None) -> Figure:
    """The instrument's scores: the composite (mean of the coded items) per scenario, a bar per
    planner; or, for an instrument with subscales, a panel per scenario with the subscales on
    the x axis, like the per-question figure."""
    if inp.scores != [COMPOSITE]:
        return _panels_figure(inp, inp.scores, inp.score_labels, SCORES_LEAD, error_bar, points)
    from matplotlib.figure import Figure

    check_error_bar(error_bar)
    draw_points = resolve_points(inp, points)
    colours = planner_colours(inp.planners)
    figure = Figure(figsize=(1.6 * len(inp.scenarios) + 2.4, 4.0), layout="constrained")
    ax = figure.subplots()
    ns = draw_group(ax, inp, inp.scenarios, [COMPOSITE], error_bar, draw_points, colours)
    style_axis(ax, inp, [scenario_display_name(s) for s in inp.scenarios])
    ax.tick_params(axis="x", labelsize=9)
    draw_legend(ax, ns, "Composite score")
    ax.set_ylabel(Y_LABEL)
    caption = _caption(COMPOSITE_LEAD, error_bar, draw_points, inp, [COMPOSITE], "composite")
    figure.supxlabel(textwrap.fill(caption, width=70, break_on_hyphens=False), fontsize=7)
    return figure


def _score_scope(inp: PlotInput) -> str:
    """How a warning names the cells of :func:`composite_figure`."""
    return "composite" if inp.scores == [COMPOSITE] else "subscale"


def _panels_figure(
    inp: PlotInput,
    items: list[str],
    labels: list[str],
    lead: str,
    error_bar: str,
    points: bool | None,
) -> Figure:
    """A panel per scenario (paper order), ``items`` on the x axis, a bar per planner."""
    from matplotlib.figure import Figure

    check_error_bar(error_bar)
    draw_points = resolve_points(inp, points)
    colours = planner_colours(inp.planners)
    width = 4.3 * len(inp.scenarios) + 0.6
    figure = Figure(figsize=(width, 4.4), layout="constrained")
    axes = list(figure.subplots(1, len(inp.scenarios), sharey=True, squeeze=False)[0])
    for ax, scenario in zip(axes, inp.scenarios, strict=True):
        ns = draw_group(ax, inp, [scenario], items, error_bar, draw_points, colours)
        style_axis(ax, inp, labels)
        draw_legend(ax, ns, scenario_display_name(scenario))
    axes[0].set_ylabel(Y_LABEL)
    scope = "per-question" if items == inp.items else _score_scope(inp)
    caption = _caption(lead, error_bar, draw_points, inp, items, scope)
    figure.supxlabel(
        textwrap.fill(caption, width=int(width * 14), break_on_hyphens=False), fontsize=7.5
    )
    return figure


def _build(inp: PlotInput, figure: str, error_bar: str, points: bool | None) -> Figure:
    if figure == "per_question":
        return per_question_figure(inp, error_bar, points)
    if figure == "composite":
        return composite_figure(inp, error_bar, points)
    raise ValueError(f"figure must be one of {', '.join(FIGURES)}, got {figure!r}")


def render_figure(
    source: TidyData | pd.DataFrame,
    figure: str = "per_question",
    fmt: str = "png",
    error_bar: str = "ci95",
    points: bool | None = None,
    instrument: Instrument | None = None,
) -> bytes:
    """One figure as PNG, SVG or PDF bytes: what the service sends for a study's download."""
    if fmt not in FORMATS:
        raise ValueError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
    drawn = _build(plot_input(source, instrument), figure, error_bar, points)
    buffer = io.BytesIO()
    drawn.savefig(buffer, format=fmt, dpi=DPI, metadata=SAVE_METADATA[fmt])
    return buffer.getvalue()


def plot(
    source: TidyData | pd.DataFrame,
    out_dir: str | Path,
    error_bar: str = "ci95",
    points: bool | None = None,
    formats: Sequence[str] = FORMATS,
    instrument: Instrument | None = None,
    summary: pd.DataFrame | None = None,
) -> list[Path]:
    """Write ``per_question.*`` and ``composite.*`` into ``out_dir``; returns the files written.

    ``source`` is a TidyData (participant points available) or a summary table (give
    ``instrument`` for item texts and the scale). ``points=None`` draws points up to n = 60.
    """
    return plot_files(plot_input(source, instrument, summary), out_dir, error_bar, points, formats)


def plot_files(
    inp: PlotInput,
    out_dir: str | Path,
    error_bar: str = "ci95",
    points: bool | None = None,
    formats: Sequence[str] = FORMATS,
) -> list[Path]:
    """:func:`plot` from a :class:`PlotInput`: what a figure process is sent."""
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        raise ValueError(f"formats must be among {', '.join(FORMATS)}, got {bad[0]!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in FIGURES:
        written += save_formats(_build(inp, name, error_bar, points), out / name, formats)
    return written


def save_formats(figure: Figure, stem: Path, formats: Sequence[str]) -> list[Path]:
    """``figure`` as ``stem.<fmt>`` for each format; returns the files written.

    The constrained layout is fixed by the first save. Dropping the engine afterwards (None, not
    "none": a placeholder engine still costs savefig a layout draw before each real one) keeps
    the positions and spares every further format that work.
    """
    written = []
    for fmt in formats:
        path = stem.with_name(f"{stem.name}.{fmt}")
        figure.savefig(path, format=fmt, dpi=DPI, metadata=SAVE_METADATA[fmt])
        written.append(path)
        figure.set_layout_engine(None)
    return written
