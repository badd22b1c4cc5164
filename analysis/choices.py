"""The analyst's choices, named once: the error bars and the signed-rank variants.

The CLI's options, the service's forms, the figures, the tests and the report all take their
names and descriptions from here. The module imports nothing, so that ``navstudy analyze`` can
build its parser and start its figure process before the analysis (pandas, scipy) is imported.
"""

from __future__ import annotations

ERROR_BARS: dict[str, str] = {
    "sem": "±1 SEM",
    "ci95": "95% CI (t)",
    "within_ci95": "95% within-subject CI (Cousineau-Morey)",
    "sd": "±1 SD",
}
"""``--error-bar``: what the error bars of every figure show, and how their captions say it."""

WILCOXON_VARIANTS: dict[str, str] = {
    "r-default": (
        "R's wilcox.test(paired = TRUE) default: exact below 50 non-zero differences when no "
        "|difference| is tied and none is zero, else normal-corrected"
    ),
    "exact": (
        "the exact distribution of V over all sign flips of the observed ranks (conditional on "
        "ties; R's psignrank when there are none)"
    ),
    "normal": "the normal approximation with tie-corrected variance, no continuity correction",
    "normal-corrected": "the normal approximation with a continuity correction of 1/2",
}
"""``--wilcoxon``: how the signed-rank p-value is taken. Every variant drops zero differences
(Wilcoxon's rule, R's and scipy's default) and ranks |d| with average ranks for ties."""
DEFAULT_WILCOXON = "r-default"


def check_error_bar(error_bar: str) -> None:
    """Refuse an unknown error bar with the parameter's name and the allowed values."""
    if error_bar not in ERROR_BARS:
        raise ValueError(f"error_bar must be one of {', '.join(ERROR_BARS)}, got {error_bar!r}")


def check_wilcoxon(wilcoxon: str) -> None:
    """Refuse an unknown variant with the parameter's name and the allowed values."""
    if wilcoxon not in WILCOXON_VARIANTS:
        allowed = ", ".join(WILCOXON_VARIANTS)
        raise ValueError(f"wilcoxon must be one of {allowed}, got {wilcoxon!r}")
