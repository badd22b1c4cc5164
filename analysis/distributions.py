"""The distribution functions and ranks the statistics need, from scipy.special and numpy.

``import scipy.stats`` builds every distribution object scipy has and costs more CPU than all of
the statistics an analysis computes; ``navstudy analyze`` is timed end to end, interpreter start
included. These are the very routines scipy.stats evaluates (``norm.sf(x)`` is ``ndtr(-x)``,
``t.ppf`` is ``stdtrit``, ``chi2.sf`` is ``chdtrc``), so every value is the one scipy.stats
gives, bit for bit; the R and pingouin comparisons in the tests check them still.
"""

from __future__ import annotations

import numpy as np
from scipy import special

Z975 = float(special.ndtri(0.975))
"""The standard normal's 97.5 % quantile: the half-width of a Wald 95 % interval in se."""


def normal_sf(x: np.ndarray | float) -> np.ndarray | float:
    """P(Z > x) for a standard normal Z."""
    return special.ndtr(-np.asarray(x, dtype=float))


def t_sf(x: np.ndarray | float, dof: np.ndarray | float) -> np.ndarray | float:
    """P(T > x) for Student's t with ``dof`` degrees of freedom."""
    return special.stdtr(dof, -np.asarray(x, dtype=float))


def t_ppf(q: float, dof: np.ndarray | float) -> np.ndarray:
    """The ``q`` quantile of Student's t (NaN where ``dof`` is NaN)."""
    return np.asarray(special.stdtrit(dof, q))


def chi2_sf(x: float, dof: float) -> float:
    """P(X > x) for a chi-squared X with ``dof`` degrees of freedom."""
    return float(special.chdtrc(dof, x))


def average_ranks(values: np.ndarray) -> np.ndarray:
    """Ranks 1..n, tied values sharing the mean of their ranks (scipy's ``rankdata``)."""
    values = np.asarray(values)
    order = np.argsort(values, kind="mergesort")
    ordered = values[order]
    starts = np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]])
    ends = np.r_[starts[1:], len(values)]
    group = np.repeat(np.arange(len(starts)), ends - starts)
    ranks = np.empty(len(values), dtype=float)
    ranks[order] = (0.5 * (starts + ends + 1))[group]
    return ranks


def _row_ranks(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Average ranks within each row, and how many values of its row each value ties with
    (itself included): by comparing every pair of a row's k values, which for the handful of
    planners a study compares is far quicker than sorting row by row."""
    less = (values[:, :, None] > values[:, None, :]).sum(axis=2)
    equal = (values[:, :, None] == values[:, None, :]).sum(axis=2)
    return less + 0.5 * (equal + 1), equal


def friedman_chi2(values: np.ndarray) -> tuple[float, float]:
    """Friedman's tie-corrected chi-squared over the columns (treatments) of ``values`` (rows:
    blocks) and its p-value, computed as scipy's ``friedmanchisquare`` does."""
    n, k = values.shape
    ranks, equal = _row_ranks(values)
    ties = float(np.sum(equal * equal - 1))  # each tie group of t adds t (t^2 - 1)
    correction = 1 - ties / (k * (k * k - 1) * n)
    rank_sums = np.sum(ranks.sum(axis=0) ** 2)
    chi2 = (12.0 / (k * n * (k + 1)) * rank_sums - 3 * n * (k + 1)) / correction
    return float(chi2), chi2_sf(chi2, k - 1)
