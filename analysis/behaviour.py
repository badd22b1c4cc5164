"""What people said joined with what the robot did: the tables of the behaviour analysis.

The trial export (:mod:`analysis.behaviour_trials`) holds each trial's objective measures; the
tidy export holds each participant's ratings of it. Joined on trial and participant they give:

- ``behaviour.csv``: one row per trial x participant, the trial's measures beside that person's
  item ratings and scores (each subscale, the composite where the instrument has one);
- ``behaviour_summary.csv``: each measure per scenario x planner with the ratings' intervals
  (:mod:`analysis.summary`), on participant means as the ratings are, so n counts people;
- ``behaviour_correlations.csv``: the repeated-measures correlation of every measure with every
  item and score (:mod:`analysis.behaviour_stats`), over all trials and per scenario.

Measures come from trials that ran to their end: an aborted trial's metrics describe part of a
walk (its re-run stands for it), so it stays in ``behaviour.csv`` (``aborted``) and is left out of
the summaries and correlations, with a warning. A two-person trial's measures count once, for the
participant whose schedule holds it, in the summaries (the trial is one observation of the
planner); in the correlations each walker pairs them with their own rating.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.behaviour_plots import write_figures
from analysis.behaviour_stats import rm_corr
from analysis.behaviour_trials import COLUMNS, OBJECTIVE, load_trials
from analysis.choices import ERROR_BARS, check_error_bar
from analysis.comparisons import holm
from analysis.loading import TidyDataError
from analysis.plotting import FORMATS, score_label
from analysis.report import markdown_table
from analysis.summary import CELL, t_half_width, within_subject_intervals
from analysis.summary import SUMMARY_COLUMNS as RATING_SUMMARY_COLUMNS
from analysis.tidy import TidyData, display_order, score_items

KEY = ["trial", "participant"]
ALL_SCENARIOS = "all"
"""The ``scenario`` of the correlations pooled over every scenario."""
SUMMARY_COLUMNS = ["metric" if c == "item" else c for c in RATING_SUMMARY_COLUMNS]
"""summary.csv's columns, a measure (``metric``) in place of the item."""
CORRELATION_COLUMNS = [
    "scenario",
    "metric",
    "rating",
    "n_pairs",
    "n_participants",
    "r",
    "ci95_low",
    "ci95_high",
    "dof",
    "p",
    "p_holm",
    "slope",
]


@dataclass
class BehaviourResult:
    """The behaviour analysis's tables, the files it wrote, its warnings and its report section.

    ``report_lines`` is Markdown for ``report.md``: the figures, the summary, each score's
    pooled correlations and the warnings (the full tables are the CSV files).
    """

    joined: pd.DataFrame
    summary: pd.DataFrame
    correlations: pd.DataFrame
    measures: list[str]
    scores: list[str]
    """The instrument's scores, the figure's (the first: the composite, or the first subscale)
    first."""
    files: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    report_lines: list[str] = field(default_factory=list)


def ratings_per_trial(data: TidyData) -> pd.DataFrame:
    """One row per rated trial x participant: its scenario, planner, coded items and scores
    (:attr:`TidyData.scores`: each subscale's, the composite where there is one; the mean of
    their items, none where one is missing, as in :attr:`TidyData.means`)."""
    frame = data.frame
    keys = [frame[c].astype(str) for c in (*KEY, "scenario", "planner")]
    items = (
        frame.groupby([*keys, frame["item"].astype(str)])["coded"]
        .first()
        .unstack("item")
        .reindex(columns=data.items)
        .astype(float)
    )
    for score in data.scores:
        items[score] = items[score_items(data.instrument, score)].mean(axis=1, skipna=False)
    items.columns.name = None
    return items.reset_index()


def join_ratings(data: TidyData, trials: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """behaviour.csv: every trial-export row with that participant's ratings (NaN: none), and
    warnings for ratings that have no trial row (an older trial export, or another study's).

    Files of two different studies, or a trial export whose conditions contradict the ratings',
    are refused: a join across them would pair ratings with another trial's behaviour.
    """
    study, their_study = str(data.frame["study"].iloc[0]), str(trials["study"].iloc[0])
    if study != their_study:
        raise TidyDataError(
            f"the trial export is of study {their_study!r}, the ratings of {study!r}",
            column="study",
        )
    ratings = ratings_per_trial(data)
    joined = trials.merge(ratings, on=KEY, how="outer", suffixes=("", "_rated"), indicator=True)
    for column in ("scenario", "planner"):
        both = joined[joined["_merge"] == "both"]
        differ = both[both[column] != both[f"{column}_rated"]]
        if not differ.empty:
            row = differ.iloc[0]
            raise TidyDataError(
                f"trial {row['trial']} is {column} {row[column]!r} in the trial export but "
                f"{row[f'{column}_rated']!r} in the tidy export: are they of one database?",
                column=column,
            )
    unmatched = joined[joined["_merge"] == "right_only"]
    warnings = []
    if not unmatched.empty:
        shown = ", ".join(f"{t} ({p})" for t, p in unmatched[KEY].head(8).itertuples(index=False))
        warnings.append(
            f"{len(unmatched)} rated trial x participant pair(s) have no row in the trial export "
            f"({shown}); they are left out of the behaviour analysis: export both files together."
        )
    rating_columns = [*data.items, *data.scores]
    kept = joined[joined["_merge"] != "right_only"]
    return kept[[*COLUMNS, *rating_columns]].reset_index(drop=True), warnings


def measured(joined: pd.DataFrame) -> tuple[list[str], list[str]]:
    """The measures some trial that ran to its end has, and a warning naming those none has."""
    ran = joined[~joined["aborted"]]
    present = [m for m in OBJECTIVE if ran[m].notna().any()]
    absent = [m for m in OBJECTIVE if m not in present]
    if not absent:
        return present, []
    return present, [
        f"no completed trial has {', '.join(absent)} (not measured: e.g. a real robot has no "
        "simulator metrics); left out of the behaviour summary, correlations and figures."
    ]


def measure_means(
    joined: pd.DataFrame, measures: Sequence[str], scenarios: Sequence[str], planners: Sequence[str]
) -> pd.DataFrame:
    """One row per scenario x planner x measure (``item``) x scheduled participant: the mean of
    the measure over their trials that ran to their end (repetitions and approaches averaged, as
    the ratings are), with the columns :mod:`analysis.summary`'s intervals read."""
    rows = joined[(joined["role"] == "scheduled") & ~joined["aborted"]]
    long = rows.melt(
        id_vars=["scenario", "planner", "participant"],
        value_vars=list(measures),
        var_name="item",
        value_name="value",
    ).dropna(subset=["value"])
    means = long.groupby([*CELL, "participant"], sort=False)["value"].mean().reset_index()
    means["scenario"] = pd.Categorical(means["scenario"], categories=list(scenarios))
    means["planner"] = pd.Categorical(means["planner"], categories=list(planners))
    means["item"] = pd.Categorical(means["item"], categories=list(measures))
    return means.sort_values([*CELL, "participant"], ignore_index=True)


def summarize_measures(means: pd.DataFrame) -> pd.DataFrame:
    """behaviour_summary.csv: n, mean, sd, sem and the t and Cousineau-Morey intervals of each
    measure per scenario x planner, as summary.csv gives them for the ratings."""
    cells = means.groupby(CELL, observed=True)["value"].agg(n="count", mean="mean", sd="std")
    cells["sem"] = cells["sd"] / np.sqrt(cells["n"])
    half = t_half_width(cells["sd"], cells["n"])
    cells["ci95_low"], cells["ci95_high"] = cells["mean"] - half, cells["mean"] + half
    table = cells.join(within_subject_intervals(means)).reset_index()
    table["within_n"] = table["within_n"].fillna(0).astype(int)
    table = table.sort_values(["scenario", "item", "planner"], ignore_index=True)
    for column in CELL:
        table[column] = table[column].astype(str)
    return table.rename(columns={"item": "metric"})[SUMMARY_COLUMNS]


def correlate(
    joined: pd.DataFrame, measures: Sequence[str], ratings: Sequence[str], scenarios: Sequence[str]
) -> pd.DataFrame:
    """behaviour_correlations.csv: rm-corr of every measure with every rating, over all scenarios
    and per scenario; ``p_holm`` adjusts over the measure x rating pairs of one scenario row set.
    """
    ran = joined[~joined["aborted"]]
    rows = []
    for scope in [ALL_SCENARIOS, *scenarios]:
        subset = ran if scope == ALL_SCENARIOS else ran[ran["scenario"] == scope]
        family = []
        for measure in measures:
            for rating in ratings:
                result = rm_corr(subset[measure], subset[rating], subset["participant"])
                family.append(
                    {"scenario": scope, "metric": measure, "rating": rating, **vars(result)}
                )
        adjusted = holm([row["p"] for row in family])
        rows += [{**row, "p_holm": p} for row, p in zip(family, adjusted, strict=True)]
    table = pd.DataFrame(rows, columns=[*CORRELATION_COLUMNS])
    return table.astype({"n_pairs": int, "n_participants": int, "dof": int})


def _order(first: Sequence[str], seen: pd.Series) -> list[str]:
    """The ratings' order, then anything only the trial export has, as it first appears."""
    return [*first, *(str(v) for v in pd.unique(seen) if str(v) not in first)]


def _interval_warnings(summary: pd.DataFrame, error_bar: str) -> list[str]:
    """Cells whose chosen interval cannot be computed (one participant, or no complete set)."""
    count = "within_n" if error_bar == "within_ci95" else "n"
    if error_bar in ("sem", "sd"):
        missing = summary[error_bar].isna()
    else:
        missing = summary[f"{error_bar}_low"].isna()
    missing &= summary["mean"].notna()
    if not missing.any():
        return []
    ns = ", ".join(str(n) for n in sorted(set(summary.loc[missing, count])))
    return [
        f"{count} = {ns}: no {ERROR_BARS[error_bar]} in {int(missing.sum())} of {len(summary)} "
        "behaviour summary cells; only the mean is drawn."
    ]


def behaviour_analysis(
    data: TidyData,
    trials: str | Path | pd.DataFrame,
    out: str | Path,
    error_bar: str = "ci95",
    points: bool | None = None,
    formats: Sequence[str] = FORMATS,
) -> BehaviourResult:
    """Validate ``trials`` (a trial export CSV or frame), join it with ``data``'s ratings and
    write behaviour.csv, behaviour_summary.csv, behaviour_correlations.csv and the figures
    behaviour_metrics.* and behaviour_scatter.* into ``out``."""
    return write_behaviour(data, joined_trials(data, trials), out, error_bar, points, formats)


def joined_trials(
    data: TidyData, trials: str | Path | pd.DataFrame
) -> tuple[pd.DataFrame, list[str]]:
    """The validated trial export joined with ``data``'s ratings, and the join's warnings: the
    part that can refuse the input, which a pipeline runs before it writes anything."""
    return join_ratings(data, load_trials(trials))


def write_behaviour(
    data: TidyData,
    joined_trials: tuple[pd.DataFrame, list[str]],
    out: str | Path,
    error_bar: str = "ci95",
    points: bool | None = None,
    formats: Sequence[str] = FORMATS,
) -> BehaviourResult:
    """The tables and figures of :func:`behaviour_analysis` from a :func:`joined_trials`."""
    check_error_bar(error_bar)
    joined, warnings = joined_trials
    measures, absent = measured(joined)
    scenarios = display_order(_order(data.scenarios, joined["scenario"]))
    planners = _order(data.planners, joined["planner"])
    means = measure_means(joined, measures, scenarios, planners)
    result = BehaviourResult(
        joined=joined,
        summary=summarize_measures(means),
        correlations=correlate(joined, measures, [*data.items, *data.scores], scenarios),
        scores=data.scores,
        measures=measures,
        warnings=[*warnings, *absent, *_aborted_warning(joined)],
    )
    result.warnings += _interval_warnings(result.summary, error_bar)
    directory = Path(out)
    result.files += _write_tables(result, directory)
    correlations = result.correlations
    headline = result.scores[0]
    pooled = correlations[
        (correlations["scenario"] == ALL_SCENARIOS) & (correlations["rating"] == headline)
    ]
    tables = (result.joined, result.summary, pooled)
    figures = write_figures(
        tables,
        measures,
        means,
        (planners, scenarios),
        (headline, score_label(data.instrument, headline)),
        directory,
        error_bar,
        points,
        formats,
    )
    result.files += figures
    result.report_lines = report_lines(result, error_bar, {path.name for path in figures})
    return result


def _write_tables(result: BehaviourResult, directory: Path) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    tables = {
        "behaviour.csv": result.joined,
        "behaviour_summary.csv": result.summary,
        "behaviour_correlations.csv": result.correlations,
    }
    for name, table in tables.items():
        table.to_csv(directory / name, index=False)
    return [directory / name for name in tables]


def _aborted_warning(joined: pd.DataFrame) -> list[str]:
    aborted = joined[joined["aborted"] & (joined["role"] == "scheduled")]
    with_measures = aborted[list(OBJECTIVE)].notna().any(axis=1)
    if not with_measures.any():
        return []
    return [
        f"{int(with_measures.sum())} aborted trial(s) have measures; they cover part of a walk "
        "and are left out of the behaviour summary and correlations (kept in behaviour.csv)."
    ]


def report_lines(result: BehaviourResult, error_bar: str, figures: set[str]) -> list[str]:
    """The behaviour section of report.md: method, figures, summary, each score's rm-corr."""
    label = ERROR_BARS[error_bar]
    lines = [
        "## Behaviour and ratings (behaviour.csv)",
        "",
        "Objective measures of each trial (the simulator's metrics, the runtime's safety stops "
        "and duration) joined with the ratings of the same trial. Aborted trials are left out of "
        "the summary and correlations. Summary: per scheduled participant, the mean over their "
        "trials, so n counts people.",
        "",
    ]
    if "behaviour_metrics.png" in figures:
        lines += [f"![Objective measures, error bars {label}](behaviour_metrics.png)", ""]
    if "behaviour_scatter.png" in figures:
        lines += [
            f"![The {result.scores[0]} score against each measure](behaviour_scatter.png)",
            "",
        ]
    lines += [f"- Warning: {w}" for w in result.warnings]
    correlations = result.correlations
    pooled = correlations[
        correlations["rating"].isin(result.scores) & (correlations["scenario"] == ALL_SCENARIOS)
    ]
    return [
        *lines,
        "",
        "### Summary (behaviour_summary.csv)",
        "",
        markdown_table(result.summary),
        "",
        "### Repeated-measures correlation with each score (behaviour_correlations.csv)",
        "",
        "rm-corr (Bakdash & Marusich 2017): the within-participant correlation over trials, "
        "dof = pairs - participants - 1, Fisher-z 95% interval; p_holm over the measure x "
        "rating pairs of one scenario. Pooled over the scenarios here; the CSV also has each "
        "scenario and every item.",
        "",
        markdown_table(pooled.drop(columns="scenario"), digits=3),
        "",
    ]
