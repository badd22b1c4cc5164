"""The distribution functions and ranks of analysis.distributions give scipy.stats' values bit
for bit, and an analysis run never imports scipy.stats (the CLI's end-to-end time includes every
import)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from analysis import synthetic_export
from analysis.distributions import (
    Z975,
    average_ranks,
    chi2_sf,
    friedman_chi2,
    normal_sf,
    t_ppf,
    t_sf,
)


def test_the_distributions_are_scipy_stats_bit_for_bit() -> None:
    x = np.linspace(-8, 8, 321)
    assert np.array_equal(normal_sf(x), stats.norm.sf(x))
    for dof in (1, 2.5, 7, 39, 400):
        assert np.array_equal(t_sf(x, dof), stats.t.sf(x, dof))
        assert np.array_equal(t_ppf(0.975, dof), stats.t.ppf(0.975, dof))
        assert chi2_sf(3.7, dof) == stats.chi2.sf(3.7, dof)
    assert stats.norm.ppf(0.975) == Z975
    assert np.isnan(t_ppf(0.975, np.nan))


def test_ranks_and_friedman_are_scipys_with_ties() -> None:
    rng = np.random.default_rng(11)
    for _ in range(300):
        values = rng.integers(0, 5, size=rng.integers(1, 40)).astype(float)
        assert np.array_equal(average_ranks(values), stats.rankdata(values))
        block = rng.integers(1, 6, size=(rng.integers(3, 25), rng.integers(3, 6))) / 2
        if np.all(block == block[:, :1]):
            continue
        chi2, p = friedman_chi2(block)
        theirs = stats.friedmanchisquare(*block.T)
        assert (chi2, p) == (theirs.statistic, theirs.pvalue)


def test_an_analysis_run_never_imports_scipy_stats(tmp_path: Path) -> None:
    export = tmp_path / "export.csv"
    synthetic_export(participants=4, repetitions=1).to_csv(export, index=False)
    program = (
        "import sys\n"
        "from analysis.cli import main\n"
        f"assert main([{str(export)!r}, '--out', {str(tmp_path / 'out')!r}, '--quiet']) == 0\n"
        "print(sorted(m for m in sys.modules if m.startswith('scipy.stats')))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "[]"


@pytest.mark.parametrize("values", [[3.0], [2.0, 2.0, 2.0], [1.0, 3.0, 2.0, 3.0]])
def test_small_and_tied_rankings(values: list[float]) -> None:
    assert np.array_equal(average_ranks(np.asarray(values)), stats.rankdata(values))
