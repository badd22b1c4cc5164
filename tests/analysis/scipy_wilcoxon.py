"""scipy's signed-rank test set up as each ``--wilcoxon`` variant, for the reference tests.

scipy's own default (``method="auto"``) is none of the variants: below 51 pairs with ties or zeros
it runs a permutation test, and its two-sided statistic is min(W+, W-). Each variant is spelled
out here instead, and R's V is scipy's one-sided (``alternative="greater"``) statistic, W+.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import stats

EXACT_ENUMERATED_UP_TO = 13
"""scipy's permutation test enumerates all 2^n sign flips (so is exact) while 2^n <= 9999."""


def r_default_method(a: np.ndarray, b: np.ndarray) -> str:
    """R's rule, from the data: exact below 50 non-zero differences, none tied, none zero."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    nonzero = np.abs(d[d != 0])
    distinct = len(np.unique(nonzero)) == len(nonzero)
    exact = len(nonzero) < 50 and distinct and len(nonzero) == len(d)
    return "exact" if exact else "normal-corrected"


def scipy_settings(a: np.ndarray, b: np.ndarray, method: str) -> dict[str, object] | None:
    """The ``scipy.stats.wilcoxon`` keywords of one distribution, or None where scipy has no
    exact counterpart (the exact distribution with ties beyond what it enumerates)."""
    if method == "normal":
        return {"method": "asymptotic", "correction": False}
    if method == "normal-corrected":
        return {"method": "asymptotic", "correction": True}
    if r_default_method(a, b) == "exact":  # no ties, no zeros: the classical distribution
        return {"method": "exact"}
    if len(a) <= EXACT_ENUMERATED_UP_TO:
        return {"method": stats.PermutationMethod()}
    return None


def scipy_wilcoxon(a: np.ndarray, b: np.ndarray, method: str) -> tuple[float, float] | None:
    """(W+, two-sided p) from scipy for one distribution, or None (see :func:`scipy_settings`)."""
    settings = scipy_settings(a, b, method)
    if settings is None:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's small-sample and ties warnings
        v = stats.wilcoxon(a, b, alternative="greater").statistic
        p = stats.wilcoxon(a, b, **settings).pvalue
    return float(v), float(p)
