"""models.csv: a linear mixed model per item and composite, planner x scenario, a random
intercept per participant.

The rank tests answer "does planner A beat B in this scenario"; a paper often also reports lme4's
``lmer(rating ~ planner * scenario + (1 | participant))`` with its estimates and intervals. The
model is fitted on the participant means (:attr:`TidyData.means`) like every other table, so n
counts people and the repeated trials of a condition, averaged first, need no nested random
effect; it also keeps a study of thousands of trials a fit of a few thousand rows.

With one random intercept the REML fit is a one-dimensional search: for a variance ratio
gamma = var(participant) / var(residual), each participant's covariance is I + gamma J, whose
inverse and determinant are closed forms, so the generalized least squares fit of the fixed
effects and the profiled REML likelihood are sums over participants, vectorized here. That is what
statsmodels' ``MixedLM`` and lme4 maximize too (the tests check the estimates against
statsmodels), at a fraction of the cost: statsmodels takes seconds per item for 1,667
participants, and is not a dependency of the service.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import product

import numpy as np
import pandas as pd
from scipy import optimize

from analysis.distributions import Z975, normal_sf
from analysis.tidy import TidyData

MODELS_COLUMNS = [
    "item",
    "term",
    "estimate",
    "ci_low",
    "ci_high",
    "se",
    "z",
    "p",
    "n_obs",
    "n_groups",
    "converged",
    "note",
]
INTERCEPT = "(Intercept)"
VARIANCES = ("var(participant)", "var(residual)")
"""The variance components' rows: REML estimates without intervals, since a Wald interval of a
variance is poor (lme4's confint profiles the likelihood for them instead)."""
LOG_RATIO_BOUNDS = (-30.0, 15.0)
"""The search range of log gamma; gamma = 0, the boundary, is compared with the search's best."""
Z95 = Z975


def design(block: pd.DataFrame, planners: Sequence[str], scenarios: Sequence[str]) -> pd.DataFrame:
    """Treatment coding of planner * scenario, the first planner and scenario present (display
    order) as reference, as R's default contrasts; a scenario or planner with one level adds no
    term."""
    columns = {INTERCEPT: np.ones(len(block))}
    dummies = {}
    for factor, levels in (("planner", planners), ("scenario", scenarios)):
        present = [level for level in levels if (block[factor] == level).any()]
        dummies[factor] = {
            f"{factor}[{level}]": (block[factor] == level).to_numpy(float) for level in present[1:]
        }
    columns |= dummies["planner"] | dummies["scenario"]
    for (p_name, p_col), (s_name, s_col) in product(
        dummies["planner"].items(), dummies["scenario"].items()
    ):
        columns[f"{p_name}:{s_name}"] = p_col * s_col
    return pd.DataFrame(columns, index=block.index)


@dataclass(frozen=True)
class Fit:
    """The REML estimates of one model."""

    estimates: np.ndarray
    covariance: np.ndarray
    participant_variance: float
    residual_variance: float
    converged: bool
    note: str


class RandomIntercept:
    """The sums over participants that the REML likelihood of y = X b + u_participant + e needs,
    computed once; :meth:`fit` then searches the variance ratio."""

    def __init__(self, y: np.ndarray, x: np.ndarray, groups: np.ndarray) -> None:
        codes, _ = pd.factorize(groups)
        self.n, self.p = x.shape
        self.sizes = np.bincount(codes).astype(float)
        self.x_sums = np.zeros((len(self.sizes), self.p))
        np.add.at(self.x_sums, codes, x)
        self.y_sums = np.bincount(codes, weights=y)
        self.xtx, self.xty, self.yty = x.T @ x, x.T @ y, float(y @ y)

    def _gls(self, ratio: float) -> tuple[np.ndarray, np.ndarray, float]:
        """X'V^-1 X, X'V^-1 y and y'V^-1 y for V = I + ratio J per participant, through
        V^-1 = I - c J with c = ratio / (1 + n_i ratio)."""
        c = ratio / (1 + self.sizes * ratio)
        xvx = self.xtx - (self.x_sums * c[:, None]).T @ self.x_sums
        xvy = self.xty - self.x_sums.T @ (c * self.y_sums)
        yvy = self.yty - float(c @ self.y_sums**2)
        return xvx, xvy, yvy

    def deviance(self, ratio: float) -> float:
        """-2 REML log-likelihood, up to a constant, with b and the residual variance profiled
        out."""
        return self._profile(ratio)[0]

    def _profile(self, ratio: float) -> tuple[float, np.ndarray, np.ndarray, float]:
        """:meth:`deviance`, the fixed effects, X'V^-1 X and the residual variance at ``ratio``."""
        xvx, xvy, yvy = self._gls(ratio)
        estimates = np.linalg.solve(xvx, xvy)
        residual = max(yvy - float(estimates @ xvy), 0.0)
        dof = self.n - self.p
        _, log_det = np.linalg.slogdet(xvx)
        log_det_v = float(np.log1p(self.sizes * ratio).sum())
        deviance = dof * np.log(residual / dof) + log_det_v + log_det
        return float(deviance), estimates, xvx, residual / dof

    def fit(self) -> Fit:
        """The REML fit. Where gamma = 0 fits at least as well as the search's best, that is
        the estimate: no participant variance, ordinary least squares (lme4's singular fit)."""
        search = optimize.minimize_scalar(
            lambda log_ratio: self.deviance(float(np.exp(log_ratio))),
            bounds=LOG_RATIO_BOUNDS,
            method="bounded",
            options={"xatol": 1e-10},
        )
        ratio = float(np.exp(search.x))
        note = "" if search.success else f"variance search did not converge: {search.message}"
        if self.deviance(0.0) <= search.fun:
            ratio = 0.0
            note = "participant variance estimated as 0 (boundary): a singular fit"
        _, estimates, xvx, residual_variance = self._profile(ratio)
        return Fit(
            estimates=estimates,
            covariance=residual_variance * np.linalg.inv(xvx),
            participant_variance=ratio * residual_variance,
            residual_variance=residual_variance,
            converged=bool(search.success),
            note=note,
        )


def unfit_reason(x: pd.DataFrame, y: np.ndarray, n_groups: int) -> str | None:
    """Why the model cannot be fitted to these data, or None."""
    n, p = x.shape
    if n_groups < 2:
        return f"a random intercept needs 2 or more participants, got {n_groups}"
    if n <= p + 1:
        return f"too few observations: {n} for {p} fixed effects and 2 variances"
    rank = np.linalg.matrix_rank(x.to_numpy())
    if rank < p:
        return (
            f"the planner x scenario design has rank {rank} < {p} terms: some planner has no "
            "data in some scenario"
        )
    if np.ptp(y) == 0:
        return "every value is the same: nothing to model"
    return None


def _rows(item: str, terms: Sequence[str], block: pd.DataFrame, n_groups: int) -> list[dict]:
    base: dict[str, object] = dict.fromkeys(MODELS_COLUMNS, np.nan)
    base.update(item=item, n_obs=len(block), n_groups=n_groups, converged=False, note="")
    return [{**base, "term": term} for term in [*terms, *VARIANCES]]


def fit_item(
    item: str, block: pd.DataFrame, planners: Sequence[str], scenarios: Sequence[str]
) -> list[dict]:
    """models.csv's rows for one item: the fixed effects in design order, then the variances.

    A model that cannot be fitted still gets its rows, NaN numbers and the reason in ``note``.
    """
    x = design(block, planners, scenarios)
    y = block["value"].to_numpy(float)
    n_groups = int(block["participant"].nunique())
    rows = _rows(item, list(x.columns), block, n_groups)
    reason = unfit_reason(x, y, n_groups)
    if reason is not None:
        for row in rows:
            row["note"] = reason
        return rows
    with np.errstate(all="ignore"):
        fit = RandomIntercept(y, x.to_numpy(), block["participant"].to_numpy()).fit()
    se = np.sqrt(np.diag(fit.covariance))
    z = fit.estimates / se
    fixed = rows[: -len(VARIANCES)]
    for row, estimate, error, score in zip(fixed, fit.estimates, se, z, strict=True):
        row.update(
            estimate=estimate,
            se=error,
            z=score,
            p=2 * normal_sf(abs(score)),
            ci_low=estimate - Z95 * error,
            ci_high=estimate + Z95 * error,
        )
    rows[-2]["estimate"], rows[-1]["estimate"] = fit.participant_variance, fit.residual_variance
    for row in rows:
        row.update(converged=fit.converged, note=fit.note)
    return rows


def fit_models(data: TidyData) -> pd.DataFrame:
    """models.csv: one model per item and the composite, in the instrument's order."""
    rows: list[dict] = []
    for item, block in data.means.groupby("item", observed=True):
        rows += fit_item(str(item), block, data.planners, data.scenarios)
    table = pd.DataFrame(rows, columns=MODELS_COLUMNS)
    return table.astype({"n_obs": int, "n_groups": int, "converged": bool})
