"""McDonald's omega against R's ``factanal`` and statsmodels' ``Factor``: the same one-factor
maximum-likelihood loadings and uniquenesses (to R's convergence), so the same omega, on seeded
data with unequal loadings (where omega and alpha part), on a subscale of a synthetic RoSAS study
as reliability.csv computes it; three items against the closed form; and the cases where omega
cannot be had say why."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from statsmodels.multivariate.factor import Factor

from analysis import cronbach_alpha, load, reliability, synthetic_export
from analysis.omega import omega_problem, one_factor
from tests.analysis.rscript import rscript

FACTANAL = """
x <- read.csv(commandArgs(TRUE)[1])
fit <- factanal(x, factors = 1)
l <- as.numeric(fit$loadings[, 1])
write.csv(data.frame(loading = sprintf("%a", l), uniqueness = sprintf("%a", fit$uniquenesses)),
          commandArgs(TRUE)[2], row.names = FALSE)
"""


def _items(seed: int, loadings: list[float], n: int = 200) -> np.ndarray:
    """Items x_i = l_i f + e_i, unit variance: a one-factor population with these loadings."""
    rng = np.random.default_rng(seed)
    factor = rng.standard_normal(n)
    weights = np.asarray(loadings)
    noise = rng.standard_normal((n, len(weights))) * np.sqrt(1 - weights**2)
    return factor[:, None] * weights[None, :] + noise


def _factanal(scores: np.ndarray, folder: Path) -> tuple[np.ndarray, np.ndarray]:
    script, data, out = folder / "fa.R", folder / "x.csv", folder / "fa.csv"
    script.write_text(FACTANAL)
    pd.DataFrame(scores).to_csv(data, index=False, float_format="%.17g")
    done = subprocess.run(
        [rscript(), "--vanilla", str(script), str(data), str(out)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(out)
    loadings, uniquenesses = (table[c].map(float.fromhex).to_numpy() for c in table.columns)
    return np.abs(loadings), uniquenesses


CASES = {
    "unequal": (1, [0.9, 0.8, 0.6, 0.4, 0.3]),
    "rosas-like": (2, [0.7, 0.7, 0.6, 0.5, 0.5, 0.4]),
    "three items": (3, [0.8, 0.5, 0.3]),
}


@pytest.mark.parametrize("case", CASES)
def test_the_fit_is_factanals_and_statsmodels(case: str, tmp_path: Path) -> None:
    seed, loadings = CASES[case]
    scores = _items(seed, loadings)
    ours = one_factor(scores)
    assert ours.converged and not ours.heywood
    r_loadings, r_uniquenesses = _factanal(scores, tmp_path)
    # optim's default stopping rule leaves R's fit up to ~1e-5 from the optimum
    assert ours.loadings == pytest.approx(r_loadings, abs=5e-5)
    assert ours.uniquenesses == pytest.approx(r_uniquenesses, abs=5e-5)
    standardised = (scores - scores.mean(axis=0)) / scores.std(axis=0, ddof=1)
    theirs = Factor(standardised, n_factor=1, method="ml").fit()
    assert ours.loadings == pytest.approx(np.abs(theirs.loadings[:, 0]), abs=1e-4)
    r_common = r_loadings.sum() ** 2
    assert ours.omega == pytest.approx(r_common / (r_common + r_uniquenesses.sum()), abs=5e-5)


def test_three_items_fit_exactly_as_the_closed_form_says() -> None:
    """One factor on three items is just identified: l1^2 = r12 r13 / r23, and so on."""
    scores = _items(3, [0.8, 0.5, 0.3])
    r = np.corrcoef(scores, rowvar=False)
    exact = [r[0, 1] * r[0, 2] / r[1, 2], r[0, 1] * r[1, 2] / r[0, 2], r[0, 2] * r[1, 2] / r[0, 1]]
    fit = one_factor(scores)
    assert fit.loadings**2 == pytest.approx(exact, abs=1e-8)
    assert fit.uniquenesses == pytest.approx(1 - np.asarray(exact), abs=1e-8)


def test_omega_exceeds_alpha_when_loadings_differ() -> None:
    scores = _items(1, [0.9, 0.8, 0.6, 0.4, 0.3], n=2000)
    assert one_factor(scores).omega > cronbach_alpha(scores) + 0.005


def test_reliability_csv_gives_omega_per_subscale(tmp_path: Path) -> None:
    data = load(synthetic_export(participants=30, repetitions=1, instrument="rosas"))
    table = reliability(data)
    row = table[(table["scenario"] == "two_person") & (table["score"] == "warmth")].iloc[0]
    wide = data.means[data.means["item"].isin(data.items)].pivot_table(
        index=["scenario", "participant", "planner"], columns="item", values="value", observed=True
    )
    block = wide.xs("two_person", level="scenario")[list(data.instrument.subscale("warmth").items)]
    assert row["omega"] == pytest.approx(_omega_from_r(block.to_numpy(), tmp_path), abs=5e-5)


def _omega_from_r(scores: np.ndarray, folder: Path) -> float:
    loadings, uniquenesses = _factanal(scores, folder)
    common = loadings.sum() ** 2
    return float(common / (common + uniquenesses.sum()))


@pytest.mark.parametrize(
    ("scores", "reason"),
    [
        (_items(4, [0.8, 0.7]), "at least three items"),
        (_items(4, [0.8, 0.7, 0.6], n=3), "more complete rows"),
        (np.column_stack([_items(4, [0.8, 0.7]), np.ones(200)]), "no variance"),
    ],
)
def test_omega_says_why_it_is_missing(scores: np.ndarray, reason: str) -> None:
    problem = omega_problem(scores)
    assert problem is not None and reason in problem
