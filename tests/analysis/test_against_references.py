"""The hand-written statistics against independent implementations: statsmodels and pingouin.

Both are dev dependencies (installed in CI), so they are imported directly: a missing reference
must fail the run, not skip it. Each comparison states where the libraries' conventions differ
from ours and how the comparison accounts for it:

- Holm: ``statsmodels.stats.multitest.multipletests(method="holm")`` adjusts every entry it is
  given; ours leaves NaN entries (tests that did not run) NaN and uncounted, so the reference
  gets the finite entries only.
- Wilcoxon signed-rank: each ``--wilcoxon`` variant against scipy set up as that variant
  (scipy_wilcoxon.py; scipy's own default is none of them); ``r-default`` picks its distribution
  by R's rule, checked here from the data. Our statistic is R's V (W+); pingouin's W_val is
  scipy's two-sided min(W+, W-) = min(V, n (n + 1) / 2 - V) over the n non-zero differences.
  test_r_reference.py checks the same numbers against R itself.
- Rank-biserial correlation: pingouin's two-sided RBC is (R+ - R-) / (R+ + R-) over the ranks of
  |x - y| with zero differences dropped, positive when x scores higher: our convention exactly
  (pingouin flips the sign for ``alternative="less"``, which is not used).
- Kendall's W: pingouin's W is corrected for ties, as scipy's Friedman chi-square (whose
  chi2 / (N (k - 1)) ours is) is; pingouin's Q is that chi-square.
- Cronbach's alpha: ours uses the complete rows only, so pingouin is called with
  ``nan_policy="listwise"`` (its default, "pairwise", uses every pair of items observed).
- Intervals: statsmodels' ``DescrStatsW`` computes the sd with ddof 0 unless told; ours is ddof 1,
  its ``std_mean`` (sd / sqrt(n - 1) with ddof 0) is our sd (ddof 1) / sqrt(n), and
  ``tconfint_mean`` is the two-sided t interval.

The data sets cover ties and zero differences (integer ratings), small n (two and three
participants), fractional participant means, and the shipped synthetic export.
"""

from __future__ import annotations

import warnings
from itertools import combinations

import numpy as np
import pandas as pd
import pingouin
import pytest
from scipy import stats
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.weightstats import DescrStatsW

from analysis import (
    COMPOSITE,
    compare,
    cronbach_alpha,
    holm,
    kendalls_w,
    load,
    rank_biserial,
    reliability,
    summarize,
    synthetic_export,
)
from analysis.choices import WILCOXON_VARIANTS
from analysis.comparisons import friedman_row, wilcoxon_row
from analysis.plotting import interval
from tests.analysis.scipy_wilcoxon import r_default_method, scipy_wilcoxon

RNG = np.random.default_rng(2026)

P_VALUES = {
    "textbook": [0.01, 0.04, 0.03, 0.005],
    "tied": [0.02, 0.02, 0.02, 0.5],
    "single": [0.3],
    "capped": [0.6, 0.7, 0.9],
    "tiny": [1e-12, 3e-9, 0.049, 0.051],
    "uniform": list(RNG.uniform(0, 1, 40)),
    "small": list(RNG.uniform(0, 0.05, 12)),
}

PAIRS = {  # (a, b): paired ratings of two planners by the same participants
    "ties and zeros": ([4, 5, 3, 3, 2, 4, 5, 1, 3, 4], [3, 3, 3, 4, 1, 2, 5, 2, 1, 4]),
    "two participants": ([5, 4], [3, 1]),
    "three, one sign": ([2, 3, 1], [4, 5, 4]),
    "one zero of three": ([3, 4, 2], [3, 2, 3]),
    "means of two trials": (
        list(RNG.integers(2, 11, 15) / 2),
        list(RNG.integers(2, 11, 15) / 2),
    ),
    "sixty likert": (list(RNG.integers(1, 6, 60)), list(RNG.integers(1, 6, 60))),
}

BLOCKS = {  # participants x planners
    "two participants": [[1, 3, 2], [2, 3, 1]],
    "ties in rows": [[3, 3, 5], [2, 4, 4], [1, 1, 1], [5, 4, 3], [4, 4, 2], [2, 5, 5]],
    "four planners": RNG.integers(1, 6, (12, 4)).tolist(),
    "means of two trials": (RNG.integers(2, 11, (9, 3)) / 2).tolist(),
}

ITEM_SCORES = {  # rows x items
    "likert": RNG.integers(1, 6, (30, 5)).tolist(),
    "three rows, two items": [[1, 2], [2, 2], [4, 3]],
    "correlated": (
        np.clip(np.rint(RNG.normal(3, 1, (20, 1)) + RNG.normal(0, 0.6, (20, 4))), 1, 5).tolist()
    ),
}


def _pingouin_wilcoxon(a: np.ndarray, b: np.ndarray) -> pd.Series:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's small-sample and ties warnings
        return pingouin.wilcoxon(a, b).iloc[0]


def _nonzero(a: np.ndarray, b: np.ndarray) -> int:
    return int(np.count_nonzero(np.asarray(a) != np.asarray(b)))


def _pingouin_friedman(wide: pd.DataFrame) -> pd.Series:
    """Friedman on long data: pingouin's wide form wants three participants or more."""
    long = wide.rename_axis(index="participant", columns="planner").stack().rename("value")
    return pingouin.friedman(
        long.reset_index(), dv="value", within="planner", subject="participant"
    ).iloc[0]


@pytest.mark.parametrize("name", list(P_VALUES))
def test_holm_is_statsmodels_holm(name):
    p = np.array(P_VALUES[name])
    _, expected, _, _ = multipletests(p, method="holm")
    assert holm(p) == pytest.approx(expected, rel=1e-12, abs=0)


def test_holm_counts_only_the_tests_that_ran():
    """Convention: NaN (a test that did not run) stays NaN and is not part of m."""
    p = np.array([0.01, np.nan, 0.04, 0.03, np.nan])
    finite = ~np.isnan(p)
    _, expected, _, _ = multipletests(p[finite], method="holm")
    adjusted = holm(p)
    assert adjusted[finite] == pytest.approx(expected)
    assert np.isnan(adjusted[~finite]).all()


@pytest.mark.parametrize("name", list(PAIRS))
def test_rank_biserial_is_pingouins_rbc(name):
    a, b = (np.asarray(v, dtype=float) for v in PAIRS[name])
    assert rank_biserial(a, b) == pytest.approx(_pingouin_wilcoxon(a, b)["RBC"])
    assert rank_biserial(b, a) == pytest.approx(_pingouin_wilcoxon(b, a)["RBC"])


@pytest.mark.parametrize("wilcoxon", list(WILCOXON_VARIANTS))
@pytest.mark.parametrize("name", list(PAIRS))
def test_the_wilcoxon_row_is_scipys_variant_and_pingouins_statistic(name, wilcoxon):
    a, b = (np.asarray(v, dtype=float) for v in PAIRS[name])
    wide = pd.DataFrame({"x": a, "y": b})
    row = wilcoxon_row("one_person", "q1", "x", "y", wide, wilcoxon)
    method = r_default_method(a, b) if wilcoxon == "r-default" else wilcoxon
    assert row["method"] == method
    assert row["statistic_name"] == "V"
    reference = scipy_wilcoxon(a, b, method)
    if reference is None:  # the exact distribution with ties beyond what scipy enumerates
        assert method == "exact" and len(a) > 13
        assert 0 < row["p"] <= 1
    else:
        assert (row["statistic"], row["p"]) == pytest.approx(reference, rel=1e-9)
    pingouins = _pingouin_wilcoxon(a, b)
    n = _nonzero(a, b)
    assert min(row["statistic"], n * (n + 1) / 2 - row["statistic"]) == pingouins["W_val"]
    assert row["n"] == len(a)
    assert row["effect_size"] == pytest.approx(pingouins["RBC"])


def test_r_default_takes_the_exact_distribution_only_below_50_distinct_non_zero_differences():
    rng = np.random.default_rng(5)
    for n, zeros, expected in (
        (49, 0, "exact"),
        (50, 0, "normal-corrected"),
        (20, 1, "normal-corrected"),
    ):
        a, b = rng.normal(size=n), rng.normal(size=n)
        b[:zeros] = a[:zeros]
        row = wilcoxon_row("one_person", "q1", "x", "y", pd.DataFrame({"x": a, "y": b}))
        assert (row["method"], row["n"]) == (expected, n)
        assert row["p"] == pytest.approx(scipy_wilcoxon(a, b, expected)[1], rel=1e-9)


def test_the_exact_variant_with_ties_is_the_enumeration_of_every_sign_flip():
    """16 pairs with ties and a zero, beyond scipy's exact permutation test: all 2^15 sign
    flips of the non-zero differences' ranks, counted."""
    rng = np.random.default_rng(8)
    a, b = rng.integers(1, 6, 16).astype(float), rng.integers(1, 6, 16).astype(float)
    a[0] = b[0]
    row = wilcoxon_row("one_person", "q1", "x", "y", pd.DataFrame({"x": a, "y": b}), "exact")
    d = (a - b)[a != b]
    ranks = stats.rankdata(np.abs(d))
    signs = (np.arange(2 ** len(d))[:, None] >> np.arange(len(d))) & 1
    flipped = signs @ ranks
    v = ranks[d > 0].sum()
    expected = min(1.0, 2 * min(np.mean(flipped <= v), np.mean(flipped >= v)))
    assert row["statistic"] == v
    assert row["p"] == pytest.approx(expected, rel=1e-12)


def test_the_exact_variant_refuses_above_its_size_and_says_why():
    rng = np.random.default_rng(6)
    a, b = rng.normal(size=201), rng.normal(size=201)
    wide = pd.DataFrame({"x": a, "y": b})
    row = wilcoxon_row("one_person", "q1", "x", "y", wide, "exact")
    assert np.isnan(row["p"]) and row["statistic"] > 0
    assert row["note"].startswith("exact p not computed for 201 non-zero differences")
    assert wilcoxon_row("one_person", "q1", "x", "y", wide, "normal")["note"] == ""


def test_an_unknown_variant_is_refused_with_the_allowed_ones():
    data = load(synthetic_export(participants=3, repetitions=1))
    with pytest.raises(ValueError, match="wilcoxon must be one of r-default, exact, normal"):
        compare(data, wilcoxon="asymptotic")


@pytest.mark.parametrize("name", list(BLOCKS))
def test_the_friedman_row_and_kendalls_w_are_pingouins(name):
    values = np.asarray(BLOCKS[name], dtype=float)
    wide = pd.DataFrame(values, columns=[f"planner{j}" for j in range(values.shape[1])])
    row = friedman_row("one_person", "q1", wide)
    reference = _pingouin_friedman(wide)
    assert row["n"] == len(values)
    assert row["statistic"] == pytest.approx(reference["Q"])
    assert row["p"] == pytest.approx(reference["p_unc"])
    assert row["effect_size"] == pytest.approx(reference["W"])
    assert kendalls_w(row["statistic"], *values.shape) == pytest.approx(reference["W"])


@pytest.mark.parametrize("name", list(ITEM_SCORES))
def test_cronbach_alpha_is_pingouins(name):
    scores = pd.DataFrame(ITEM_SCORES[name], dtype=float)
    expected, _ = pingouin.cronbach_alpha(scores, nan_policy="listwise")
    assert cronbach_alpha(scores.to_numpy()) == pytest.approx(expected)


# The shipped synthetic export, recomputed from its raw rows with pandas and the references.


@pytest.fixture(scope="module")
def export() -> pd.DataFrame:
    return synthetic_export()  # its defaults: 8 participants, 2 repetitions, 3 planners


@pytest.fixture(scope="module")
def participant_means(export) -> pd.Series:
    """(scenario, item, participant, planner) -> value, the composite included.

    The composite is the row mean of the item means in the instrument's order, the package's
    floating-point sum: a mean of six trials is inexact, and whether two averaged ratings tie
    (which picks R's Wilcoxon distribution) can hang on the last bit.
    """
    items = export.groupby(["scenario", "planner", "participant", "item"])["coded"].mean()
    composite = items.unstack("item").mean(axis=1)
    composite = pd.concat({COMPOSITE: composite}, names=["item"])
    composite = composite.reorder_levels(["scenario", "planner", "participant", "item"])
    means = pd.concat([items, composite])
    return means.reorder_levels(["scenario", "item", "participant", "planner"]).sort_index()


def test_the_synthetic_summary_is_statsmodels(export, participant_means):
    summary = summarize(load(export))
    assert len(summary) == participant_means.groupby(["scenario", "item", "planner"]).ngroups
    for row in summary.itertuples():
        values = participant_means.xs(
            (row.scenario, row.item, row.planner), level=["scenario", "item", "planner"]
        ).to_numpy()
        described = DescrStatsW(values, ddof=1)
        assert row.n == described.nobs
        assert row.mean == pytest.approx(described.mean)
        assert row.sd == pytest.approx(described.std)
        assert row.sem == pytest.approx(DescrStatsW(values).std_mean)  # ddof 0 there: see doc
        assert (row.ci95_low, row.ci95_high) == pytest.approx(described.tconfint_mean(0.05))
    low, high = interval(summary, "sem")
    assert low == pytest.approx(summary["mean"] - summary["sem"])
    assert high == pytest.approx(summary["mean"] + summary["sem"])
    low, high = interval(summary, "ci95")
    assert (list(low), list(high)) == (list(summary["ci95_low"]), list(summary["ci95_high"]))


def test_the_synthetic_tests_are_pingouin_and_statsmodels(export, participant_means):
    tests = compare(load(export))
    planners = list(pd.unique(export["planner"]))
    for (scenario, item), block in participant_means.groupby(["scenario", "item"]):
        wide = block.droplevel(["scenario", "item"]).unstack("planner")[planners]
        family = tests[(tests["scenario"] == scenario) & (tests["item"] == item)]
        friedman = family[family["test"] == "friedman"].iloc[0]
        reference = _pingouin_friedman(wide)
        assert friedman["statistic"] == pytest.approx(reference["Q"])
        assert friedman["p"] == pytest.approx(reference["p_unc"])
        assert friedman["effect_size"] == pytest.approx(reference["W"])
        pairwise = family[family["test"] == "wilcoxon"]
        assert list(zip(pairwise["planner_a"], pairwise["planner_b"], strict=True)) == list(
            combinations(planners, 2)
        )
        p_values = []
        for row in pairwise.itertuples():
            a, b = wide[row.planner_a].to_numpy(), wide[row.planner_b].to_numpy()
            assert row.method == r_default_method(a, b)
            v, p = scipy_wilcoxon(a, b, row.method)
            assert (row.statistic, row.p) == pytest.approx((v, p))
            assert row.effect_size == pytest.approx(_pingouin_wilcoxon(a, b)["RBC"])
            p_values.append(p)
        _, adjusted, _, _ = multipletests(p_values, method="holm")
        assert list(pairwise["p_holm"]) == pytest.approx(adjusted)


def test_the_synthetic_reliability_is_pingouins_alpha(export, participant_means):
    table = reliability(load(export)).set_index("scenario")
    items = participant_means.drop(COMPOSITE, level="item")
    for scenario, block in items.groupby("scenario"):
        wide = block.droplevel("scenario").unstack("item")  # rows: participant x planner
        expected, _ = pingouin.cronbach_alpha(wide, nan_policy="listwise")
        assert table.loc[scenario, "alpha"] == pytest.approx(expected)
        assert table.loc[scenario, "n"] == len(wide)
