"""Planner comparisons per scenario and item: Wilcoxon, Friedman, Holm, effect sizes.

Likert ratings are ordinal and the design is within-subject, so the tests are rank-based and
paired on participant means. With two planners one Wilcoxon signed-rank test answers the question;
with three or more a Friedman omnibus test comes first and every pair follows, Holm-adjusted
within its (scenario, item) family. A test that cannot run still gets its row, with the reason in
``note`` and NaN numbers, so that a reader sees it was attempted.

The signed-rank p-value depends on how its null distribution is taken (exact or normal, with or
without a continuity correction), and software disagrees on the default: scipy's changes with the
sample, R's ``wilcox.test`` has its own rule. Analysts check our numbers in R, so the variant is a
named choice (:data:`WILCOXON_VARIANTS`, R's rule by default), each row says which distribution
it used, and the statistic is R's V. The p-values are computed here from one set of ranks
(:class:`SignedRanks`) rather than by ``scipy.stats.wilcoxon``, whose ``method="exact"`` puts a
tied V onto the untied distribution and whose permutation test is exact only up to 13 pairs.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
import pandas as pd

from analysis.choices import DEFAULT_WILCOXON, check_wilcoxon
from analysis.distributions import average_ranks, friedman_chi2, normal_sf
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
    "statistic_name",
    "method",
    "note",
]
MIN_PAIRS = 2
"""Fewer paired participants than this cannot give a signed-rank p-value below 1."""

R_EXACT_BELOW = 50
"""R's ``wilcox.test`` is exact for fewer non-zero differences than this (and no ties, no zeros)."""
EXACT_MAX_PAIRS = 200
"""The exact distribution is a convolution over n ranks of n (n + 1) points: refused above this
n, where it costs seconds per test and the normal approximation is as good."""
FRIEDMAN_METHOD = "chi-squared"
"""Friedman's statistic (tie-corrected, as R's friedman.test) against chi-squared, k - 1 df."""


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


@dataclass(frozen=True)
class SignedRanks:
    """The signed-rank view of paired values: d = a - b with zeros dropped, |d| ranked.

    The Wilcoxon test and the rank-biserial r read the same ranks, so they are made once here.
    """

    ranks: np.ndarray
    """Average ranks of |d| over the non-zero differences."""
    positive: np.ndarray
    """Which of them have d > 0 (``a`` rated higher)."""
    zeros: int

    @classmethod
    def of(cls, a: np.ndarray, b: np.ndarray) -> SignedRanks:
        d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
        nonzero = d[d != 0]
        return cls(average_ranks(np.abs(nonzero)), nonzero > 0, len(d) - len(nonzero))

    @property
    def n(self) -> int:
        """The non-zero differences: the n of the test's distribution."""
        return len(self.ranks)

    @property
    def v(self) -> float:
        """R's V (Wilcoxon's W+): the sum of the ranks of the positive differences."""
        return float(self.ranks[self.positive].sum())

    @property
    def tied(self) -> bool:
        """Whether two |d| share a rank: R then leaves the exact distribution."""
        return len(np.unique(self.ranks)) < self.n


def rank_biserial(a: np.ndarray, b: np.ndarray) -> float:
    """Matched-pairs rank-biserial correlation of d = a - b, positive when ``a`` scores higher.

    Over :class:`SignedRanks` (zeros dropped, average ranks for ties): r = (R+ - R-) / (R+ + R-).
    """
    ranks = SignedRanks.of(a, b)
    if ranks.n == 0:
        return float("nan")
    positive, negative = ranks.ranks[ranks.positive].sum(), ranks.ranks[~ranks.positive].sum()
    return float((positive - negative) / (positive + negative))


def wilcoxon_method(ranks: SignedRanks, wilcoxon: str) -> str:
    """The distribution a variant takes for these ranks: ``r-default`` resolves to one of the
    others by R's rule, the other variants are themselves."""
    if wilcoxon != "r-default":
        return wilcoxon
    exact = ranks.n < R_EXACT_BELOW and not ranks.tied and ranks.zeros == 0
    return "exact" if exact else "normal-corrected"


def signed_rank_p(ranks: SignedRanks, method: str) -> float:
    """Two-sided p of V under ``method`` (``exact``, ``normal`` or ``normal-corrected``), as R
    computes it: 2 min(P(V' <= V), P(V' >= V)) capped at 1, or 2 P(Z >= |z|)."""
    if method == "exact":
        return _exact_p(ranks)
    n = ranks.n
    _, counts = np.unique(ranks.ranks, return_counts=True)
    variance = n * (n + 1) * (2 * n + 1) / 24 - float((counts**3 - counts).sum()) / 48
    shift = ranks.v - n * (n + 1) / 4
    if method == "normal-corrected":
        shift -= float(np.sign(shift)) * 0.5
    return float(2 * normal_sf(abs(shift) / np.sqrt(variance)))


def _exact_p(ranks: SignedRanks) -> float:
    """The null distribution of 2V over the 2^n equally likely sign flips, by convolution.

    Doubled average ranks are integers, so ties are handled exactly. Both tails are summed
    directly, as R's psignrank does, never as 1 - (the other side).
    """
    doubled = np.rint(2 * ranks.ranks).astype(np.int64)
    distribution = np.zeros(int(doubled.sum()) + 1)
    distribution[0] = 1.0
    for step in doubled:
        shifted = np.zeros_like(distribution)
        shifted[step:] = distribution[:-step]
        distribution = 0.5 * (distribution + shifted)
    v2 = round(2 * ranks.v)
    lower, upper = distribution[: v2 + 1].sum(), distribution[v2:].sum()
    return float(min(1.0, 2 * min(lower, upper)))


def kendalls_w(chi2: float, n: int, k: int) -> float:
    """Kendall's coefficient of concordance from Friedman's chi-square: chi2 / (N (k - 1))."""
    return chi2 / (n * (k - 1))


def _row(scenario: str, item: str, test: str, **values: object) -> dict[str, object]:
    row: dict[str, object] = dict.fromkeys(TESTS_COLUMNS, np.nan)
    row.update(scenario=scenario, item=item, test=test, note="")
    row.update(dict.fromkeys(("planner_a", "planner_b", "statistic_name", "method"), ""))
    row.update(values)
    return row


def wilcoxon_row(
    scenario: str,
    item: str,
    a_name: str,
    b_name: str,
    wide: pd.DataFrame,
    wilcoxon: str = DEFAULT_WILCOXON,
) -> dict:
    """One paired comparison on the participants who have both planners.

    ``n`` counts those participants, zero differences included (the test's own n, R's, leaves
    them out); ``method`` is the distribution the p-value was taken from.
    """
    pairs = wide[[a_name, b_name]].dropna()
    row = _row(
        scenario,
        item,
        "wilcoxon",
        planner_a=a_name,
        planner_b=b_name,
        n=len(pairs),
        effect_size_name="rank_biserial",
        statistic_name="V",
    )
    if len(pairs) < MIN_PAIRS:
        row["note"] = f"too few pairs: {len(pairs)} participant(s) have both planners"
        return row
    a, b = pairs[a_name].to_numpy(), pairs[b_name].to_numpy()
    ranks = SignedRanks.of(a, b)
    if ranks.n == 0:
        row["note"] = "all differences are zero"
        return row
    method = wilcoxon_method(ranks, wilcoxon)
    row.update(statistic=ranks.v, method=method, effect_size=rank_biserial(a, b))
    if method == "exact" and ranks.n > EXACT_MAX_PAIRS:
        row["note"] = (
            f"exact p not computed for {ranks.n} non-zero differences (at most "
            f"{EXACT_MAX_PAIRS}): choose the normal approximation"
        )
        return row
    row["p"] = signed_rank_p(ranks, method)
    return row


def friedman_row(scenario: str, item: str, wide: pd.DataFrame) -> dict:
    """The omnibus test on the participants who have every planner of the family."""
    complete = wide.dropna()
    k = wide.shape[1]
    row = _row(
        scenario,
        item,
        "friedman",
        n=len(complete),
        effect_size_name="kendalls_w",
        statistic_name="chi2",
        method=FRIEDMAN_METHOD,
    )
    if len(complete) < MIN_PAIRS:
        row["note"] = f"too few participants with every planner: {len(complete)}"
        return row
    values = complete.to_numpy()
    if np.all(values == values[:, :1]):
        row["note"] = "every participant rated all planners the same"
        return row
    chi2, p = friedman_chi2(values)
    row.update(statistic=chi2, p=p, effect_size=kendalls_w(chi2, len(complete), k))
    return row


def compare(data: TidyData, wilcoxon: str = DEFAULT_WILCOXON) -> pd.DataFrame:
    """tests.csv: per scenario and item (and composite), the tests described in the module doc.

    Each family's rows are the Friedman test (3+ planners; its ``p_holm`` is empty because it is
    not part of the pairwise family) and then every pair in planner order, ``planner_a`` being the
    earlier planner; ``p_holm`` adjusts the pairwise tests that ran. ``wilcoxon`` names one of
    :data:`WILCOXON_VARIANTS`.
    """
    check_wilcoxon(wilcoxon)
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
            family.append(wilcoxon_row(str(scenario), str(item), a_name, b_name, wide, wilcoxon))
        for row, adjusted in zip(family, holm([r["p"] for r in family]), strict=True):
            row["p_holm"] = adjusted
        rows.extend(family)
    table = pd.DataFrame(rows, columns=TESTS_COLUMNS)
    table["n"] = table["n"].astype(int)
    return table
