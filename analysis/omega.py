"""McDonald's omega (total) from a one-factor maximum-likelihood factor analysis.

Cronbach's alpha assumes every item measures the construct equally well (tau-equivalence); omega
weighs each item by its loading, so reviewers in the field increasingly ask for it beside alpha.
For one factor with standardised loadings ``l`` and uniquenesses ``u``,
``omega = sum(l)^2 / (sum(l)^2 + sum(u))``.

The fit is the one R's ``factanal`` makes (Joreskog's concentrated likelihood over the
uniquenesses on the items' correlation matrix, bounded to [0.005, 1], from the same start), so an
analyst who checks it in R finds the same loadings; ``tests/analysis/test_omega.py`` compares
with ``factanal`` itself and with statsmodels' ``Factor``. A fit whose uniqueness reaches the
lower bound (a Heywood case: an item the factor explains entirely) is reported, not hidden.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

LOWER = 0.005
"""factanal's lower bound on a uniqueness."""


@dataclass(frozen=True)
class OneFactor:
    """A one-factor fit: standardised loadings, uniquenesses, and whether one hit the bound."""

    loadings: np.ndarray
    uniquenesses: np.ndarray
    converged: bool

    @property
    def heywood(self) -> bool:
        return bool(np.any(self.uniquenesses <= LOWER * (1 + 1e-6)))

    @property
    def omega(self) -> float:
        common = float(np.sum(self.loadings)) ** 2
        return common / (common + float(np.sum(self.uniquenesses)))


def _scaled(psi: np.ndarray, corr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (descending) and vectors of Psi^-1/2 R Psi^-1/2."""
    scale = 1 / np.sqrt(psi)
    values, vectors = np.linalg.eigh(corr * scale[:, None] * scale[None, :])
    return values[::-1], vectors[:, ::-1]


def _discrepancy(psi: np.ndarray, corr: np.ndarray) -> float:
    values, _ = _scaled(psi, corr)
    rest = values[1:]
    return float(-(np.sum(np.log(rest) - rest) - 1 + len(psi)))


def _loadings(psi: np.ndarray, corr: np.ndarray) -> np.ndarray:
    values, vectors = _scaled(psi, corr)
    loading = vectors[:, 0] * np.sqrt(max(values[0] - 1, 0.0)) * np.sqrt(psi)
    return loading if loading.sum() >= 0 else -loading


def _gradient(psi: np.ndarray, corr: np.ndarray) -> np.ndarray:
    loading = _loadings(psi, corr)
    implied = np.outer(loading, loading) + np.diag(psi) - corr
    return np.asarray(np.diag(implied) / psi**2)


def one_factor(scores: np.ndarray) -> OneFactor:
    """The one-factor ML fit of ``scores`` (rows: units, columns: at least three items, each of
    some variance; the correlation matrix must be invertible)."""
    corr = np.corrcoef(np.asarray(scores, dtype=float), rowvar=False)
    start = (1 - 0.5 / corr.shape[0]) / np.diag(np.linalg.inv(corr))
    fit = minimize(
        _discrepancy,
        np.clip(start, LOWER, 1),
        args=(corr,),
        jac=_gradient,
        method="L-BFGS-B",
        bounds=[(LOWER, 1.0)] * corr.shape[0],
        options={"ftol": 1e-14, "gtol": 1e-10, "maxiter": 1000},
    )
    psi = np.asarray(fit.x)
    loading = _loadings(psi, corr)
    return OneFactor(loading, psi, bool(fit.success))


def omega_problem(scores: np.ndarray) -> str | None:
    """Why omega cannot be estimated from ``scores``, or None."""
    n, k = scores.shape
    if k < 3:
        return "omega needs at least three items (a one-factor model of two is not identified)"
    if n <= k:
        return f"omega needs more complete rows ({n}) than items ({k})"
    if np.any(np.var(scores, axis=0) == 0):
        return "an item has no variance: omega is undefined"
    corr = np.corrcoef(scores, rowvar=False)
    if np.linalg.cond(corr) > 1e12:
        return "the items' correlation matrix is singular: omega is undefined"
    return None
