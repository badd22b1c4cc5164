"""Planner comparisons per scenario and item: Wilcoxon, Friedman, Holm, effect sizes.

Likert ratings are ordinal and the design is within-subject, so the tests are rank-based and
paired on participant means. With two planners one Wilcoxon signed-rank test answers the question;
with three or more a Friedman omnibus test comes first and every pair follows, Holm-adjusted
within its (scenario, item) family. A test that cannot run still gets its row, with the reason in
``note`` and NaN numbers, so that a reader sees it was attempted.
"""

from __future__ import annotations

import warnings
from itertools import combinations

import numpy as np
import pandas as pd
from scipy import stats

from analysis.tidy import TidyData

TESTS_COLUMNS = [
    "scenario",
    "item",
    "test",
    "planner_a",
    "planner_b",
    "n",
    "statistic",
    "p",
    "p_holm",
    "effect_size",
    "effect_size_name",
    "note",
]
MIN_PAIRS = 2
"""Fewer paired participants than this cannot give a signed-rank p-value below 1."""


def holm(p_values: np.ndarray | list[float]) -> np.ndarray:
    """Holm's step-down adjustment; NaN entries (tests that did not run) stay NaN, uncounted.

    Sorted ascending, the i-th of m p-values (1-based) becomes (m - i + 1) p, made monotone by a
    running maximum and capped at 1.
    """
    p = np.asarray(p_values, dtype=float)
    adjusted = np.full_like(p, np.nan)
    valid = np.flatnonzero(~np.isnan(p))
    m = len(valid)
    if m == 0:
        return adjusted
    order = valid[np.argsort(p[valid], kind="stable")]
    scaled = (m - np.arange(m)) * p[order]
    adjusted[order] = np.minimum(np.maximum.accumulate(scaled), 1.0)
    return adjusted


def rank_biserial(a: np.ndarray, b: np.ndarray) -> float:
    """Matched-pairs rank-biserial correlation of d = a - b, positive when ``a`` scores higher.

    Zero differences are dropped (as wilcoxon's default zero_method 'wilcox' does), the rest are
    ranked by |d| with average ranks for ties, and r = (R+ - R-) / (R+ + R-).
    """
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d = d[d != 0]
    if len(d) == 0:
        return float("nan")
    ranks = stats.rankdata(np.abs(d))
    positive, negative = ranks[d > 0].sum(), ranks[d < 0].sum()
    return float((positive - negative) / (positive + negative))


def kendalls_w(chi2: float, n: int, k: int) -> float:
    """Kendall's coefficient of concordance from Friedman's chi-square: chi2 / (N (k - 1))."""
    return chi2 / (n * (k - 1))


def _row(scenario: str, item: str, test: str, **values: object) -> dict[str, object]:
    row: dict[str, object] = dict.fromkeys(TESTS_COLUMNS, np.nan)
    row.update(scenario=scenario, item=item, test=test, planner_a="", planner_b="", note="")
    row.update(values)
    return row


def wilcoxon_row(scenario: str, item: str, a_name: str, b_name: str, wide: pd.DataFrame) -> dict:
    """One paired comparison on the participants who have both planners."""
    pairs = wide[[a_name, b_name]].dropna()
    a, b = pairs[a_name].to_numpy(), pairs[b_name].to_numpy()
    row = _row(
        scenario,
        item,
        "wilcoxon",
        planner_a=a_name,
        planner_b=b_name,
        n=len(pairs),
        effect_size_name="rank_biserial",
    )
    if len(pairs) < MIN_PAIRS:
        row["note"] = f"too few pairs: {len(pairs)} participant(s) have both planners"
        return row
    if np.all(a == b):
        row["note"] = "all differences are zero"
        return row
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        result = stats.wilcoxon(a, b)
    p = float(result.pvalue)
    row.update(statistic=float(result.statistic), p=p, effect_size=rank_biserial(a, b))
    if np.isnan(p):
        row["note"] = "scipy.stats.wilcoxon returned no p-value"
    return row


def friedman_row(scenario: str, item: str, wide: pd.DataFrame) -> dict:
    """The omnibus test on the participants who have every planner of the family."""
    complete = wide.dropna()
    k = wide.shape[1]
    row = _row(scenario, item, "friedman", n=len(complete), effect_size_name="kendalls_w")
    if len(complete) < MIN_PAIRS:
        row["note"] = f"too few participants with every planner: {len(complete)}"
        return row
    values = complete.to_numpy()
    if np.all(values == values[:, :1]):
        row["note"] = "every participant rated all planners the same"
        return row
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        result = stats.friedmanchisquare(*values.T)
    chi2 = float(result.statistic)
    row.update(
        statistic=chi2, p=float(result.pvalue), effect_size=kendalls_w(chi2, len(complete), k)
    )
    return row


def compare(data: TidyData) -> pd.DataFrame:
    """tests.csv: per scenario and item (and composite), the tests described in the module doc.

    Each family's rows are the Friedman test (3+ planners; its ``p_holm`` is empty because it is
    not part of the pairwise family) and then every pair in planner order, ``planner_a`` being the
    earlier planner; ``p_holm`` adjusts the pairwise tests that ran.
    """
    wide_all = data.means.set_index(["scenario", "item", "participant", "planner"])["value"]
    wide_all = wide_all.unstack("planner")
    rows: list[dict] = []
    for (scenario, item), block in wide_all.groupby(level=["scenario", "item"], observed=True):
        wide = block.dropna(axis=1, how="all")
        planners = [p for p in data.planners if p in wide.columns]
        wide = wide[planners]
        family: list[dict] = []
        if len(planners) < 2:
            note = f"only {len(planners)} planner has data: nothing to compare"
            rows.append(_row(str(scenario), str(item), "none", n=len(wide.dropna()), note=note))
        if len(planners) >= 3:
            rows.append(friedman_row(str(scenario), str(item), wide))
        for a_name, b_name in combinations(planners, 2):
            family.append(wilcoxon_row(str(scenario), str(item), a_name, b_name, wide))
        for row, adjusted in zip(family, holm([r["p"] for r in family]), strict=True):
            row["p_holm"] = adjusted
        rows.extend(family)
    table = pd.DataFrame(rows, columns=TESTS_COLUMNS)
    table["n"] = table["n"].astype(int)
    return table
