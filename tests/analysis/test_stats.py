"""Every number of summary.csv, tests.csv and reliability.csv against an independent computation.

The participant means are computed here with plain Python loops on a small hand-built study
(unequal repetitions, one participant lacking a planner in one scenario), never through the
package's pandas code paths; the statistics on them come from scipy, statsmodels (Holm) and
pingouin (rank-biserial r, Cronbach's alpha). test_against_references.py compares the
hand-written statistics with those libraries on more data sets.
"""

from __future__ import annotations

from collections import defaultdict
from itertools import combinations

import numpy as np
import pandas as pd
import pingouin
import pytest
from scipy import stats
from statsmodels.stats.multitest import multipletests

from analysis import (
    DEFAULT_WILCOXON,
    compare,
    cronbach_alpha,
    export_from_ratings,
    holm,
    load,
    rank_biserial,
    reliability,
    summarize,
)
from analysis.comparisons import wilcoxon_row
from tests.analysis.scipy_wilcoxon import r_default_method, scipy_wilcoxon

ITEMS = ["q1", "q2", "q3", "q4", "q5"]
PLANNERS = ["multimodal", "lidar", "move_base"]
SCENARIOS = ["one_person", "two_person"]
PARTICIPANTS = [f"P{i}" for i in range(1, 8)]


def _records() -> list[dict]:
    """7 participants x 2 scenarios x 3 planners x 2 repetitions, with deliberate gaps.

    P1 has a third lidar repetition in one_person (averaging must weigh trials within a
    participant, n must stay 7); P7 never met move_base in two_person.
    """
    rng = np.random.default_rng(42)
    shift = {"multimodal": 1, "lidar": 0, "move_base": -1}
    records = []
    for participant in PARTICIPANTS:
        for scenario in SCENARIOS:
            for planner in PLANNERS:
                if participant == "P7" and scenario == "two_person" and planner == "move_base":
                    continue
                repetitions = (
                    3 if (participant, scenario, planner) == ("P1", "one_person", "lidar") else 2
                )
                for repetition in range(1, repetitions + 1):
                    coded = {
                        item: int(np.clip(3 + shift[planner] + rng.integers(-2, 3), 1, 5))
                        for item in ITEMS
                    }
                    records.append(
                        {
                            "participant": participant,
                            "scenario": scenario,
                            "planner": planner,
                            "repetition": repetition,
                            "coded": coded,
                        }
                    )
    return records


@pytest.fixture(scope="module")
def records() -> list[dict]:
    return _records()


@pytest.fixture(scope="module")
def data(records):
    return load(export_from_ratings(records))


def participant_means(records: list[dict]) -> dict[tuple[str, str, str], dict[str, float]]:
    """(scenario, planner, item) -> {participant: mean over that participant's trials}."""
    trials: dict[tuple, list[int]] = defaultdict(list)
    for record in records:
        for item, value in record["coded"].items():
            key = (record["scenario"], record["planner"], item, record["participant"])
            trials[key].append(value)
    out: dict[tuple[str, str, str], dict[str, float]] = defaultdict(dict)
    for (scenario, planner, item, participant), values in trials.items():
        out[(scenario, planner, item)][participant] = sum(values) / len(values)
    for scenario in SCENARIOS:
        for planner in PLANNERS:
            people = out[(scenario, planner, "q1")]
            out[(scenario, planner, "composite")] = {
                p: sum(out[(scenario, planner, i)][p] for i in ITEMS) / len(ITEMS) for p in people
            }
    return out


def test_summary_every_number(data, records):
    summary = summarize(data)
    reference = participant_means(records)
    assert list(summary.columns[:11]) == [
        "scenario", "planner", "item", "n", "mean", "sd", "sem",
        "ci95_low", "ci95_high", "within_ci95_low", "within_ci95_high",
    ]  # fmt: skip
    assert len(summary) == len(SCENARIOS) * len(PLANNERS) * (len(ITEMS) + 1)
    for row in summary.itertuples():
        values = np.array(list(reference[(row.scenario, row.planner, row.item)].values()))
        n = len(values)
        mean, sd = values.mean(), values.std(ddof=1)
        sem = sd / np.sqrt(n)
        low, high = stats.t.interval(0.95, n - 1, loc=mean, scale=sem)
        assert row.n == n
        assert row.mean == pytest.approx(mean)
        assert row.sd == pytest.approx(sd)
        assert row.sem == pytest.approx(sem)
        assert (row.ci95_low, row.ci95_high) == pytest.approx((low, high))


def test_n_counts_participants_and_trials_are_averaged_first(data, records):
    summary = summarize(data).set_index(["scenario", "planner", "item"])
    cell = summary.loc[("one_person", "lidar", "q1")]
    assert cell["n"] == len(PARTICIPANTS)
    p1_trials = [
        r["coded"]["q1"]
        for r in records
        if (r["participant"], r["scenario"], r["planner"]) == ("P1", "one_person", "lidar")
    ]
    others = [
        np.mean(
            [
                r["coded"]["q1"]
                for r in records
                if (r["participant"], r["scenario"], r["planner"]) == (p, "one_person", "lidar")
            ]
        )
        for p in PARTICIPANTS[1:]
    ]
    expected = np.mean([np.mean(p1_trials), *others])
    assert cell["mean"] == pytest.approx(expected)
    pooled = np.mean(
        [
            r["coded"]["q1"]
            for r in records
            if (r["scenario"], r["planner"]) == ("one_person", "lidar")
        ]
    )
    assert cell["mean"] != pytest.approx(pooled)
    assert summary.loc[("two_person", "move_base", "q3"), "n"] == len(PARTICIPANTS) - 1


def test_within_subject_interval_is_cousineau_morey(data, records):
    summary = summarize(data).set_index(["scenario", "planner", "item"])
    reference = participant_means(records)
    for scenario in SCENARIOS:
        for item in [*ITEMS, "composite"]:
            complete = [
                p for p in PARTICIPANTS
                if all(p in reference[(scenario, planner, item)] for planner in PLANNERS)
            ]  # fmt: skip
            y = np.array(
                [[reference[(scenario, planner, item)][p] for planner in PLANNERS]
                 for p in complete]
            )  # fmt: skip
            n, c = y.shape
            normalized = y - y.mean(axis=1, keepdims=True) + y.mean()
            for j, planner in enumerate(PLANNERS):
                sd = normalized[:, j].std(ddof=1) * np.sqrt(c / (c - 1))
                half = stats.t.ppf(0.975, n - 1) * sd / np.sqrt(n)
                centre = y[:, j].mean()
                row = summary.loc[(scenario, planner, item)]
                assert row["within_n"] == n
                assert (row["within_ci95_low"], row["within_ci95_high"]) == pytest.approx(
                    (centre - half, centre + half)
                )
    assert summary.loc[("two_person", "lidar", "q1"), "within_n"] == len(PARTICIPANTS) - 1
    assert summary.loc[("one_person", "lidar", "q1"), "within_n"] == len(PARTICIPANTS)


def test_tests_every_number(data, records):
    tests = compare(data)
    reference = participant_means(records)
    assert list(tests.columns[:11]) == [
        "scenario", "item", "test", "planner_a", "planner_b", "n",
        "statistic", "p", "p_holm", "effect_size", "effect_size_name",
    ]  # fmt: skip
    assert len(tests) == len(SCENARIOS) * (len(ITEMS) + 1) * 4
    for scenario in SCENARIOS:
        for item in [*ITEMS, "composite"]:
            family = tests[(tests["scenario"] == scenario) & (tests["item"] == item)]
            cells = {pl: reference[(scenario, pl, item)] for pl in PLANNERS}
            complete = [p for p in PARTICIPANTS if all(p in cells[pl] for pl in PLANNERS)]
            friedman = family[family["test"] == "friedman"].iloc[0]
            chi2, p = stats.friedmanchisquare(
                *[[cells[pl][q] for q in complete] for pl in PLANNERS]
            )
            assert friedman["n"] == len(complete)
            assert friedman["statistic"] == pytest.approx(chi2)
            assert friedman["p"] == pytest.approx(p)
            assert friedman["effect_size"] == pytest.approx(chi2 / (len(complete) * 2))
            assert friedman["effect_size_name"] == "kendalls_w"
            assert np.isnan(friedman["p_holm"])
            pairwise = family[family["test"] == "wilcoxon"]
            assert list(zip(pairwise["planner_a"], pairwise["planner_b"], strict=True)) == list(
                combinations(PLANNERS, 2)
            )
            p_values = []
            for row in pairwise.itertuples():
                both = [q for q in PARTICIPANTS if q in cells[row.planner_a]
                        and q in cells[row.planner_b]]  # fmt: skip
                a = np.array([cells[row.planner_a][q] for q in both])
                b = np.array([cells[row.planner_b][q] for q in both])
                assert row.method == r_default_method(a, b)  # the default: R's rule
                v, p = scipy_wilcoxon(a, b, row.method)
                assert row.n == len(both)
                assert (row.statistic, row.p) == pytest.approx((v, p))
                assert row.effect_size == pytest.approx(pingouin.wilcoxon(a, b)["RBC"].iloc[0])
                assert (row.effect_size_name, row.statistic_name) == ("rank_biserial", "V")
                p_values.append(p)
            _, adjusted, _, _ = multipletests(p_values, method="holm")
            assert list(pairwise["p_holm"]) == pytest.approx(adjusted)


def test_holm_known_values_nan_and_cap():
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    adjusted = holm([0.01, float("nan"), 0.04])
    assert adjusted[[0, 2]] == pytest.approx([0.02, 0.04])
    assert np.isnan(adjusted[1])
    assert list(holm([0.6, 0.7])) == [1.0, 1.0]


def test_rank_biserial_sign_and_zero_differences():
    high, low = np.array([5, 4, 4, 3, 5]), np.array([3, 4, 2, 2, 1])
    assert rank_biserial(high, low) == pytest.approx(1.0)
    assert rank_biserial(low, high) == pytest.approx(-1.0)
    # d = 1, 0, -1, 3, 3: the zero is dropped, ranks of |d| are 1.5, 1.5, 3.5, 3.5
    a, b = np.array([3.0, 4.0, 2.0, 5.0, 4.0]), np.array([2.0, 4.0, 3.0, 2.0, 1.0])
    assert rank_biserial(a, b) == pytest.approx((1.5 + 3.5 + 3.5 - 1.5) / 10)


def _two_planner_data(values: dict[str, tuple[int, int]]) -> pd.DataFrame:
    """One item per trial is enough here; the other items copy q1."""
    records = []
    for participant, pair in values.items():
        for planner, value in zip(("multimodal", "move_base"), pair, strict=True):
            records.append(
                {
                    "participant": participant,
                    "scenario": "one_person",
                    "planner": planner,
                    "coded": dict.fromkeys(ITEMS, value),
                }
            )
    return export_from_ratings(records)


def test_two_planners_give_one_wilcoxon_per_family_with_its_own_p():
    values = {"A": (5, 2), "B": (4, 3), "C": (5, 3), "D": (3, 3), "E": (4, 1), "F": (2, 3)}
    tests = compare(load(_two_planner_data(values)))
    assert set(tests["test"]) == {"wilcoxon"}
    assert len(tests) == len(ITEMS) + 1
    # d = 3, 1, 2, 0, 3, -1: the zero is dropped, |d| ranks 4.5, 1.5, 3, 4.5, 1.5, so
    # V = 13.5; the zero and the two ties (of 2, each adding 2^3 - 2 to the correction) send R
    # to the normal approximation with continuity correction
    z = (13.5 - 5 * 6 / 4 - 0.5) / np.sqrt(5 * 6 * 11 / 24 - (6 + 6) / 48)
    for row in tests.itertuples():
        assert (row.statistic, row.method) == (13.5, "normal-corrected")
        assert row.p == pytest.approx(2 * stats.norm.sf(z), rel=1e-12)
        assert row.p_holm == row.p
        assert row.effect_size > 0


@pytest.mark.parametrize(
    ("wilcoxon", "expected_p"),
    [
        ("exact", 2 * 3 / 32),  # P(V >= 13) = P(V <= 2): the sign flips {}, {1}, {2} of 32
        ("r-default", 2 * 3 / 32),  # five distinct non-zero differences: exact, as in R
        ("normal", 2 * stats.norm.sf((13 - 7.5) / np.sqrt(13.75))),
        ("normal-corrected", 2 * stats.norm.sf((13 - 7.5 - 0.5) / np.sqrt(13.75))),
    ],
)
def test_each_wilcoxon_variant_by_hand(wilcoxon, expected_p):
    """d = 3, 1, 2, 4, -1.5: |d| ranks 4, 1, 3, 5, 2, so V = 13 (min(W+, W-) would be 2);
    under the null V has mean 5 * 6 / 4 = 7.5 and variance 5 * 6 * 11 / 24 = 13.75."""
    wide = pd.DataFrame({"a": [5.0, 4.0, 5.0, 5.0, 1.5], "b": [2.0, 3.0, 3.0, 1.0, 3.0]})
    row = wilcoxon_row("one_person", "q1", "a", "b", wide, wilcoxon)
    assert row["statistic"] == 13
    assert row["p"] == pytest.approx(expected_p, rel=1e-12)
    assert row["method"] == ("exact" if wilcoxon == "r-default" else wilcoxon)


def test_the_default_variant_is_rs():
    assert DEFAULT_WILCOXON == "r-default"


def test_refusals_say_why_with_nan_numbers():
    equal = compare(load(_two_planner_data({"A": (3, 3), "B": (4, 4), "C": (2, 2)})))
    assert set(equal["note"]) == {"all differences are zero"}
    assert set(equal["method"]) == {""}
    assert equal[["statistic", "p", "p_holm", "effect_size"]].isna().all().all()
    assert (equal["n"] == 3).all()
    lonely = compare(load(_two_planner_data({"A": (5, 1)})))
    assert lonely["note"].str.startswith("too few pairs").all()
    assert lonely["p"].isna().all()


def test_friedman_refuses_when_everyone_rates_all_planners_alike():
    records = [
        {"participant": p, "scenario": "one_person", "planner": planner,
         "coded": dict.fromkeys(ITEMS, value)}
        for p, value in (("A", 2), ("B", 4), ("C", 3))
        for planner in PLANNERS
    ]  # fmt: skip
    tests = compare(load(export_from_ratings(records)))
    friedman = tests[tests["test"] == "friedman"]
    assert set(friedman["note"]) == {"every participant rated all planners the same"}
    assert friedman["statistic"].isna().all()
    assert set(tests.loc[tests["test"] == "wilcoxon", "note"]) == {"all differences are zero"}


def test_reliability_is_cronbach_alpha_over_participant_by_planner_means(data, records):
    table = reliability(data).set_index("scenario")
    reference = participant_means(records)
    for scenario in SCENARIOS:
        rows = [
            [reference[(scenario, planner, item)][p] for item in ITEMS]
            for planner in PLANNERS
            for p in PARTICIPANTS
            if p in reference[(scenario, planner, "q1")]
        ]
        alpha, _ = pingouin.cronbach_alpha(pd.DataFrame(rows))
        assert table.loc[scenario, "alpha"] == pytest.approx(alpha)
        assert table.loc[scenario, "n"] == len(rows)
        assert table.loc[scenario, "n_participants"] == len(PARTICIPANTS)
        assert table.loc[scenario, "unit"] == "participant x planner"
    assert cronbach_alpha(np.array([[1, 2], [2, 3], [3, 4]])) == pytest.approx(1.0)
