"""``report.md``: the figure, the tables and every data warning, readable as plain text.

Markdown is what an analyst can read in a terminal, diff in git and paste into a paper draft; the
tables are aligned pipe tables so they stay legible without rendering.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from analysis.choices import ERROR_BARS, WILCOXON_VARIANTS
from analysis.internal_consistency import UNIT
from analysis.result import AnalysisResult
from analysis.tidy import TidyData, scenario_display_name, score_descriptions


def _cell(value: object, digits: int) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "–"
        if digits and abs(value) < 10 ** (-digits) and value != 0:
            return f"{value:.1e}"
        return f"{value:.{digits}f}"
    return str(value)


def markdown_table(table: pd.DataFrame, digits: int = 2) -> str:
    """An aligned pipe table; NaN shows as an en dash, tiny p-values in scientific notation."""
    header = [str(c) for c in table.columns]
    body = [[_cell(v, digits) for v in row] for row in table.itertuples(index=False)]
    widths = [
        max(len(h), *(len(r[i]) for r in body)) if body else len(h) for i, h in enumerate(header)
    ]
    lines = [
        "| " + " | ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)) + " |",
        "|" + "|".join("-" * (w + 2) for w in widths) + "|",
    ]
    lines += [
        "| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |"
        for row in body
    ]
    return "\n".join(lines)


def _items_section(data: TidyData) -> list[str]:
    scale = data.instrument.scale
    lines = [
        f"Instrument `{data.instrument.id}` v{data.instrument.version}, scale "
        f"{scale.min}..{scale.max}; * marks a reverse-coded item (coded = "
        f"{scale.min} + {scale.max} - raw). Scores (analyzed like items):",
        "",
    ]
    lines += [f"- `{score}`: {text}" for score, text in score_descriptions(data.instrument).items()]
    lines += [""]
    lines += [
        f"- {item.id}{'*' if item.reversed else ''}: {item.text}" for item in data.instrument.items
    ]
    return lines


def write_report(
    out_dir: str | Path, result: AnalysisResult, error_bar: str, figures: Sequence[Path] = ()
) -> Path:
    """Write ``report.md`` next to the figures and tables it describes.

    Every warning (the data's and the figures') is listed under "Data warnings", and a figure's
    own warnings are repeated under it, as in its caption: a reader of the report alone must
    learn that an interval was drawn cut at the scale.
    """
    lines = [
        *_overview(result.data),
        *_warnings_section(result),
        *_figures_section(result, error_bar, {path.name for path in figures}),
        *_tables_section(result),
        *result.behaviour_report,
    ]
    path = Path(out_dir) / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _overview(data: TidyData) -> list[str]:
    """The title, where the data come from, and how values and items are to be read."""
    return [
        "# Study analysis",
        "",
        f"Source: `{data.source}`; study `{data.frame['study'].iloc[0]}`; "
        f"{data.n_participants} participants; {len(data.frame)} item responses.",
        f"Planners: {', '.join(data.planners)}. "
        f"Scenarios: {', '.join(scenario_display_name(s) for s in data.scenarios)}.",
        "",
        "Values are the reverse-coded ratings. Repeated trials (repetitions, and the approaches "
        "of a scenario) are averaged to one value per participant x scenario x planner x item "
        "before anything else, so n counts participants.",
        "",
        *_items_section(data),
        "",
    ]


def _warnings_section(result: AnalysisResult) -> list[str]:
    lines = ["## Data warnings", ""]
    lines += [f"- {w}" for w in result.warnings] or [
        "None: every participant has every cell, and every interval lies within the scale."
    ]
    return [*lines, ""]


def _figures_section(result: AnalysisResult, error_bar: str, names: set[str]) -> list[str]:
    """The figures that were written, each with its error bars, then their captions' warnings."""
    label = ERROR_BARS[error_bar]
    lines = ["## Figures", ""]
    if "per_question.png" in names:
        lines += [
            f"![Per-question ratings, error bars {label}](per_question.png)",
            "",
            f"Error bars: {label}. Vector versions: per_question.svg, per_question.pdf.",
            "",
        ]
    if "composite.png" in names:
        lines += [f"![Composite score, error bars {label}](composite.png)", ""]
    if names and result.figure_warnings:
        lines += [f"- Warning: {w}" for w in result.figure_warnings] + [""]
    return lines


def _tables_section(result: AnalysisResult) -> list[str]:
    """summary.csv, tests.csv, reliability.csv and models.csv as pipe tables, each with its
    method."""
    return [
        "## Summary (summary.csv)",
        "",
        "sd with ddof 1; ci95: t interval; within_ci95: Cousineau-Morey interval over the "
        "within_n participants who have every planner in that scenario and item.",
        "",
        markdown_table(result.summary),
        "",
        "## Tests (tests.csv)",
        "",
        f"Wilcoxon signed-rank on paired participant means, variant `{result.wilcoxon}`: "
        f"{WILCOXON_VARIANTS[result.wilcoxon]}; `method` names the distribution each row used. "
        "statistic: R's V, the sum of the ranks of |planner_a - planner_b| over the positive "
        "differences (zero differences dropped, average ranks for ties). Effect size the "
        "matched-pairs rank-biserial r (positive when planner_a is rated higher); with three or "
        "more planners a Friedman test first (chi2, tie-corrected; Kendall's W). p_holm: "
        "Holm-adjusted over the pairwise tests of one scenario and item.",
        "",
        markdown_table(result.tests, digits=3),
        "",
        "## Reliability (reliability.csv)",
        "",
        f"Cronbach's alpha and McDonald's omega (total, from a one-factor maximum-likelihood "
        f"fit as R's factanal makes it) over the coded items of each score (`score`: a "
        f"subscale, or the composite); one row per {UNIT} (trials averaged first).",
        "",
        markdown_table(result.reliability),
        "",
        *_models_section(result),
    ]


def _models_section(result: AnalysisResult) -> list[str]:
    """models.csv, with the model, its coding and what its intervals are."""
    data = result.data
    return [
        "## Mixed models (models.csv)",
        "",
        "Per item and score, REML fit of lme4's `lmer(value ~ planner * scenario + "
        "(1 | participant))` on the participant means; treatment coding with reference planner "
        f"{data.planners[0]} and scenario {data.scenarios[0]} (a scenario term only with two "
        "or more scenarios). ci: Wald 95% (estimate ± 1.96 se), z and p from the normal "
        "distribution; var(participant) and var(residual) are the variance components.",
        "",
        markdown_table(result.models, digits=3),
        "",
    ]
