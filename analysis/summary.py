"""Per scenario x planner x item descriptive statistics, with three kinds of interval.

Everything is computed on participant means (:attr:`TidyData.means`), so ``n`` counts people. The
between-subject t interval answers "where is this planner's mean"; the Cousineau-Morey interval
removes the participant-to-participant offset that a within-subject comparison does not suffer
from, which is why the paper-style figure can show it instead.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.distributions import t_ppf
from analysis.tidy import TidyData

SUMMARY_COLUMNS = [
    "scenario",
    "planner",
    "item",
    "n",
    "mean",
    "sd",
    "sem",
    "ci95_low",
    "ci95_high",
    "within_ci95_low",
    "within_ci95_high",
    "within_n",
]
"""The columns of summary.csv; ``within_n`` counts the participants the within interval uses."""

CELL = ["scenario", "planner", "item"]


def t_half_width(sd: pd.Series, n: pd.Series) -> pd.Series:
    """Half-width of the two-sided 95% t interval of a mean; NaN where n < 2."""
    n = n.astype(float)
    critical = t_ppf(0.975, n.where(n >= 2) - 1)
    return pd.Series(critical, index=sd.index) * sd / np.sqrt(n)


def within_subject_intervals(means: pd.DataFrame) -> pd.DataFrame:
    """The Cousineau-Morey 95% interval per scenario x planner x item.

    Within each (scenario, item), only participants with a value for every one of the C planners
    seen there take part: each is centred on their own mean across planners and moved to the
    grand mean of those participants; the spread of the normalized values is scaled by
    sqrt(C / (C - 1)) (Morey's correction) and turned into a t interval with n - 1 degrees of
    freedom around the planner's mean over the same participants.
    """
    family = ["scenario", "item"]
    person = [*family, "participant"]
    planners_here = means.groupby(family, observed=True)["planner"].transform("nunique")
    taken = means.groupby(person, observed=True)["value"].transform("count")
    complete = means[taken == planners_here].copy()
    c = planners_here[taken == planners_here].astype(float)
    own = complete.groupby(person, observed=True)["value"].transform("mean")
    grand = complete.groupby(family, observed=True)["value"].transform("mean")
    complete["normalized"] = complete["value"] - own + grand
    complete["c"] = c
    grouped = complete.groupby(CELL, observed=True)
    cells = grouped["normalized"].agg(within_n="count", centre="mean", spread="std")
    c_cell = grouped["c"].first()
    spread = (cells["spread"] * np.sqrt(c_cell / (c_cell - 1))).where(c_cell >= 2)
    half = t_half_width(spread, cells["within_n"])
    return pd.DataFrame(
        {
            "within_ci95_low": cells["centre"] - half,
            "within_ci95_high": cells["centre"] + half,
            "within_n": cells["within_n"],
        }
    )


def summarize(data: TidyData) -> pd.DataFrame:
    """summary.csv: one row per scenario x planner x item (the composite last), in display order."""
    means = data.means
    cells = means.groupby(CELL, observed=True)["value"].agg(n="count", mean="mean", sd="std")
    cells["sem"] = cells["sd"] / np.sqrt(cells["n"])
    half = t_half_width(cells["sd"], cells["n"])
    cells["ci95_low"] = cells["mean"] - half
    cells["ci95_high"] = cells["mean"] + half
    table = cells.join(within_subject_intervals(means))
    table["within_n"] = table["within_n"].fillna(0).astype(int)
    table = table.reset_index()
    order = ["scenario", "item", "planner"]
    table = table.sort_values(order, ignore_index=True)
    for column in CELL:
        table[column] = table[column].astype(str)
    return table[SUMMARY_COLUMNS]
