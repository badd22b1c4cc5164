"""Internal consistency of the instrument: Cronbach's alpha per scenario.

The unit is one participant x planner (repeated trials averaged first, like everything else), over
the instrument's coded items; rows lacking an item are left out and counted. These units are not
independent (each participant gives one per planner), so alpha here describes the scale in this
study rather than being a population estimate.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.tidy import TidyData

RELIABILITY_COLUMNS = ["scenario", "alpha", "n", "n_participants", "n_items", "unit", "note"]
UNIT = "participant x planner"


def cronbach_alpha(scores: np.ndarray) -> float:
    """alpha = k / (k - 1) * (1 - sum of item variances / variance of the row totals), ddof 1."""
    scores = np.asarray(scores, dtype=float)
    k = scores.shape[1]
    item_variance = scores.var(axis=0, ddof=1).sum()
    total_variance = scores.sum(axis=1).var(ddof=1)
    return float(k / (k - 1) * (1 - item_variance / total_variance))


def reliability(data: TidyData) -> pd.DataFrame:
    """reliability.csv: alpha, the number of rows (``n``) and of participants behind them."""
    items = data.items
    means = data.means[data.means["item"].isin(items)]
    wide = means.pivot_table(
        index=["scenario", "participant", "planner"],
        columns="item",
        values="value",
        observed=True,
    ).reindex(columns=items)
    rows = []
    for scenario in data.scenarios:
        block = wide.xs(scenario, level="scenario") if scenario in wide.index else wide.iloc[:0]
        complete = block.dropna()
        participants = complete.index.get_level_values("participant").nunique()
        row = {
            "scenario": scenario,
            "alpha": np.nan,
            "n": len(complete),
            "n_participants": participants,
            "n_items": len(items),
            "unit": UNIT,
            "note": "",
        }
        if len(items) < 2:
            row["note"] = "alpha needs at least two items"
        elif len(complete) < 2:
            row["note"] = f"too few complete rows: {len(complete)}"
        elif complete.sum(axis=1).var(ddof=1) == 0:
            row["note"] = "every row has the same total: alpha is undefined"
        else:
            row["alpha"] = cronbach_alpha(complete.to_numpy())
        rows.append(row)
    return pd.DataFrame(rows, columns=RELIABILITY_COLUMNS)
