"""The repeated-measures correlation (Bakdash & Marusich 2017, Front. Psychol. 8:456).

Each participant rates several trials, so trial-level pairs of (behaviour, rating) are not
independent: a plain Pearson r would mix the within-person relation (does this person rate a
trial higher when the robot kept more distance?) with differences between people (some rate
everything high). rm-corr removes each participant's own mean from both variables, which is the
ANCOVA with participant as a factor and one common slope, and tests that slope's r with
N - k - 1 degrees of freedom (N pairs, k participants).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.distributions import Z975, t_sf


@dataclass(frozen=True)
class RmCorr:
    """r_rm with its degrees of freedom, two-sided p and Fisher-z 95% interval; ``slope`` is the
    common within-participant slope of y on x (the lines of the scatter figure)."""

    r: float
    dof: int
    p: float
    ci95_low: float
    ci95_high: float
    slope: float
    n_pairs: int
    n_participants: int


def rm_corr(x: pd.Series, y: pd.Series, subject: pd.Series) -> RmCorr:
    """The repeated-measures correlation of ``x`` and ``y`` (pairs with a NaN are dropped).

    r_rm = sign(b) sqrt(SS_x / (SS_x + SS_error)) of the ANCOVA, which equals the Pearson r of
    the participant-centred values; p from the t test of r with dof = N - k - 1 (the ANCOVA's F
    test of the slope); the interval as Bakdash & Marusich and pingouin give it, Fisher's z with
    standard error 1 / sqrt(dof - 1). A participant with one pair adds nothing to the slope but
    still costs a degree of freedom, as in the ANCOVA. NaN where there is no within-participant
    variation, p NaN with no residual degree of freedom, the interval NaN with fewer than two.
    """
    frame = pd.DataFrame({"x": x.to_numpy(float), "y": y.to_numpy(float), "s": subject.to_numpy()})
    frame = frame.dropna()
    n, k = len(frame), int(frame["s"].nunique())
    groups = frame.groupby("s", observed=True)
    xc = (frame["x"] - groups["x"].transform("mean")).to_numpy()
    yc = (frame["y"] - groups["y"].transform("mean")).to_numpy()
    sxx, syy, sxy = float(xc @ xc), float(yc @ yc), float(xc @ yc)
    dof = n - k - 1
    nan = float("nan")
    if sxx <= 0 or syy <= 0 or dof < 1:
        return RmCorr(nan, max(dof, 0), nan, nan, nan, nan, n, k)
    r = float(np.clip(sxy / np.sqrt(sxx * syy), -1.0, 1.0))
    low = high = nan
    with np.errstate(divide="ignore"):  # |r| = 1: t and z are infinite, p 0, the interval r
        t = r * np.sqrt(dof / (1.0 - r * r)) if abs(r) < 1 else np.copysign(np.inf, r)
        if dof >= 2:
            z, half = np.arctanh(r), Z975 / np.sqrt(dof - 1)
            low, high = float(np.tanh(z - half)), float(np.tanh(z + half))
    p = float(2 * t_sf(abs(t), dof))
    return RmCorr(r, dof, p, low, high, sxy / sxx, n, k)
