"""tests.csv against R: ``wilcox.test(paired = TRUE)``, ``friedman.test`` and ``p.adjust(method =
"holm")`` on the same participant means, every statistic and p-value, every Wilcoxon variant.

R is what analysts check our numbers with, so agreement is tested with R itself rather than a
Python port of it. The means go to one Rscript call (r_reference.R) as C99 hex floats: whether two
averaged ratings tie, which decides R's distribution, can hang on their last bit, so R must read
the very doubles the package compared. Where R's exact answer is a closed form (the exact
distribution, a rank sum) the tolerance is a few ulps; elsewhere both sides evaluate the same
formula in floating point and agree to 1e-12 relative.

The studies: seeded synthetic ones with 2 and 3 planners and integer ratings (ties and zero
differences; n below and above 50) and hand-made one-item ones with distinct differences (R's
exact branch at n = 20 and 49, the normal one at n = 50, one zero among 20 differences, and 40
positive differences, whose exact p is 2^-39).

Skipped when Rscript is missing (scripts/ensure-r installs it), unless NAVSTUDY_REQUIRE_R=1 (CI),
which fails the run instead.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis import WILCOXON_VARIANTS, TidyData, compare, load, synthetic_export
from tests.analysis.rscript import rscript
from tests.analysis.tidy_values import tidy_from_values

SCRIPT = Path(__file__).with_name("r_reference.R")
R_METHODS = {
    "Wilcoxon signed rank exact test": "exact",
    "Wilcoxon signed rank test with continuity correction": "normal-corrected",
    "Wilcoxon signed rank test": "normal",
    "Friedman rank sum test": "chi-squared",
}
"""R's ``method`` strings, in our ``method`` column's words."""
RTOL = 1e-12


def one_item_study(differences: np.ndarray, planners: int = 2, seed: int = 0) -> TidyData:
    """q1 only (so no composite), one scenario: the first planner rates 3 + noise, the second
    that minus ``differences``, any third planner its own noise; fractional values, as in no
    real export, to reach R's exact branch at any n."""
    rng = np.random.default_rng(seed)
    n = len(differences)
    first = 3 + rng.normal(0, 1, n)
    values = [first, first - differences, *(3 + rng.normal(0, 1, (planners - 2, n)))]
    names = ("multimodal", "lidar", "move_base")[:planners]
    frame = pd.DataFrame(
        [
            {"scenario": "one_person", "planner": planner, "participant": f"P{i:02d}",
             "item": "q1", "coded": float(value)}
            for planner, column in zip(names, values, strict=True)
            for i, value in enumerate(column)
        ]
    )  # fmt: skip
    return tidy_from_values(frame, names, ("one_person",))


def _distinct(n: int, seed: int) -> np.ndarray:
    """n differences with distinct |d| and mixed signs."""
    rng = np.random.default_rng(seed)
    return rng.permutation(np.arange(1, n + 1)) / 8 * rng.choice([-1, 1], n)


def _cases() -> dict[str, TidyData]:
    one_zero = _distinct(20, 4)
    one_zero[7] = 0
    return {
        "3 planners, 12 participants": load(synthetic_export(12, 2, seed=11)),
        "3 planners, 6 participants": load(synthetic_export(6, 1, seed=13)),
        "2 planners, 60 participants": load(
            synthetic_export(60, 1, planners=("multimodal", "move_base"), seed=12)
        ),
        "distinct, n = 20, 3 planners": one_item_study(_distinct(20, 1), planners=3, seed=1),
        "distinct, n = 49": one_item_study(_distinct(49, 2), seed=2),
        "distinct, n = 50": one_item_study(_distinct(50, 3), seed=3),
        "one zero of 20": one_item_study(one_zero, seed=4),
        "all 40 positive": one_item_study(np.arange(1, 41) / 8, seed=5),
    }


def _hex(value: object) -> str:
    return "NA" if pd.isna(value) else float(value).hex()  # type: ignore[arg-type]


def _unhex(text: str) -> float:
    return float("nan") if text == "NA" else float.fromhex(text)


@pytest.fixture(scope="module")
def cases() -> dict[str, TidyData]:
    return _cases()


@pytest.fixture(scope="module")
def r_results(cases, tmp_path_factory) -> pd.DataFrame:
    """R's rows for every case, from one Rscript call."""
    r = rscript()
    folder = tmp_path_factory.mktemp("r")
    frames = []
    for name, data in cases.items():
        means = data.means.astype({"scenario": str, "item": str, "planner": str})
        means["planner_rank"] = means["planner"].map({p: i for i, p in enumerate(data.planners)})
        frames.append(means.assign(case=name, value=means["value"].map(_hex)))
    pd.concat(frames).to_csv(folder / "means.csv", index=False)
    done = subprocess.run(
        [r, "--vanilla", str(SCRIPT), str(folder / "means.csv"), str(folder / "r.csv")],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    converters = {column: _unhex for column in ("statistic", "p", "p_holm")}
    return pd.read_csv(folder / "r.csv", converters=converters, keep_default_na=False)


@pytest.fixture(scope="module")
def ours(cases) -> pd.DataFrame:
    """tests.csv under every variant, keyed like R's rows."""
    tables = []
    for name, data in cases.items():
        for variant in WILCOXON_VARIANTS:
            table = compare(data, wilcoxon=variant).assign(case=name)
            table["variant"] = np.where(table["test"] == "wilcoxon", variant, "")
            tables.append(table)
    keys = ["case", "scenario", "item", "test", "planner_a", "planner_b", "variant"]
    return pd.concat(tables).drop_duplicates(keys).set_index(keys)


def test_every_statistic_and_p_value_is_rs(r_results, ours):
    keys = ["case", "scenario", "item", "test", "planner_a", "planner_b", "variant"]
    compared = 0
    for r in r_results.itertuples(index=False):
        row = ours.loc[tuple(getattr(r, k) for k in keys)]
        where = f"{r.case}, {r.scenario}, {r.item}, {r.test} {r.planner_a}-{r.planner_b}"
        assert row["statistic"] == pytest.approx(r.statistic, rel=RTOL, abs=0), where
        assert row["p"] == pytest.approx(r.p, rel=RTOL, abs=0), where
        if r.test == "wilcoxon":
            assert row["p_holm"] == pytest.approx(r.p_holm, rel=RTOL, abs=0), where
        assert row["method"] == R_METHODS[r.r_method], where
        compared += 1
    # R ran every test we ran, except the exact variant where R cannot be exact (ties, zeros)
    in_r = set(map(tuple, r_results[keys].to_numpy()))
    ran = {key for key in ours.index[ours["p"].notna()] if key[-1] != "exact"}
    assert ran <= in_r
    assert compared > 100


def test_the_cases_reach_both_of_rs_branches_and_friedman(r_results):
    default = r_results[r_results["variant"] == "r-default"]
    methods = set(default["r_method"].map(R_METHODS))
    assert methods == {"exact", "normal-corrected"}
    assert (r_results["test"] == "friedman").sum() >= 13
    smallest = r_results.loc[r_results["case"] == "all 40 positive", "p"]
    assert smallest.min() == pytest.approx(2.0**-39, rel=RTOL)


def test_the_tests_r_does_not_run_are_the_ones_we_refuse(r_results, ours):
    refused = ours[ours["p"].isna()]
    assert (refused["note"] != "").all()
    keys = set(map(tuple, r_results[list(ours.index.names)].to_numpy()))
    assert not keys & set(refused.index)
