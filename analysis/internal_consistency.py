"""Internal consistency: Cronbach's alpha and McDonald's omega (:mod:`analysis.omega`) per
scenario and score (each subscale, the composite).

The unit is one participant x planner (repeated trials averaged first, like everything else), over
the coded items of the score (:func:`analysis.tidy.score_items`: a subscale's own items, since
alpha over the items of separate dimensions would understate each); rows lacking an item are
left out and counted. These units are not
independent (each participant gives one per planner), so alpha here describes the scale in this
study rather than being a population estimate.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.omega import omega_problem, one_factor
from analysis.tidy import TidyData, score_items

RELIABILITY_COLUMNS = [
    "scenario",
    "score",
    "alpha",
    "omega",
    "n",
    "n_participants",
    "n_items",
    "unit",
    "note",
]
UNIT = "participant x planner"


def cronbach_alpha(scores: np.ndarray) -> float:
    """alpha = k / (k - 1) * (1 - sum of item variances / variance of the row totals), ddof 1."""
    scores = np.asarray(scores, dtype=float)
    k = scores.shape[1]
    item_variance = scores.var(axis=0, ddof=1).sum()
    total_variance = scores.sum(axis=1).var(ddof=1)
    return float(k / (k - 1) * (1 - item_variance / total_variance))


def reliability(data: TidyData) -> pd.DataFrame:
    """reliability.csv: per scenario and score, alpha, omega, the number of rows (``n``) and
    of participants behind them."""
    means = data.means[data.means["item"].isin(data.items)]
    wide = means.pivot_table(
        index=["scenario", "participant", "planner"],
        columns="item",
        values="value",
        observed=True,
    ).reindex(columns=data.items)
    rows = []
    for scenario in data.scenarios:
        block = wide.xs(scenario, level="scenario") if scenario in wide.index else wide.iloc[:0]
        for score in data.scores:
            rows.append(_alpha_row(scenario, score, block[score_items(data.instrument, score)]))
    return pd.DataFrame(rows, columns=RELIABILITY_COLUMNS)


def _alpha_row(scenario: str, score: str, block: pd.DataFrame) -> dict[str, object]:
    complete = block.dropna()
    row: dict[str, object] = {
        "scenario": scenario,
        "score": score,
        "alpha": np.nan,
        "omega": np.nan,
        "n": len(complete),
        "n_participants": complete.index.get_level_values("participant").nunique(),
        "n_items": block.shape[1],
        "unit": UNIT,
        "note": "",
    }
    if block.shape[1] < 2:
        row["note"] = "alpha needs at least two items"
    elif len(complete) < 2:
        row["note"] = f"too few complete rows: {len(complete)}"
    elif complete.sum(axis=1).var(ddof=1) == 0:
        row["note"] = "every row has the same total: alpha is undefined"
    else:
        row["alpha"] = cronbach_alpha(complete.to_numpy())
        row["omega"], row["note"] = _omega(complete.to_numpy())
    return row


def _omega(scores: np.ndarray) -> tuple[float, str]:
    """Omega and a note: why it is missing, or that its fit is a Heywood case or unconverged."""
    problem = omega_problem(scores)
    if problem is not None:
        return np.nan, problem
    fit = one_factor(scores)
    notes = [
        *(["omega: a uniqueness is at its bound (Heywood case)"] if fit.heywood else []),
        *(["omega: the factor fit did not converge"] if not fit.converged else []),
    ]
    return fit.omega, "; ".join(notes)
