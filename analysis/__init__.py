"""Tidy export in; summaries, statistics, figures, a report and exports out.

The one input is the tidy export (one row per item response, :data:`COLUMNS`), from the live
database or a CSV copied to a laptop. Everything here is plain pandas/scipy; matplotlib is only
imported when a figure is drawn.

Each public name is imported from its module on first use (:data:`PUBLIC`): ``import analysis``
costs nothing until a name is touched, so ``navstudy analyze`` can start its figure process
before pandas and scipy load, and the service pays for what it calls.

Typical use::

    data = analysis.load("export.csv")
    analysis.summarize(data)            # summary.csv as a DataFrame
    analysis.compare(data)              # tests.csv (wilcoxon="r-default", as R's wilcox.test)
    analysis.fit_models(data)           # models.csv
    analysis.run_analysis("export.csv", "results/")   # every file at once
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

PUBLIC: dict[str, tuple[str, ...]] = {
    "choices": ("DEFAULT_WILCOXON", "ERROR_BARS", "WILCOXON_VARIANTS"),
    "comparisons": ("compare", "holm", "kendalls_w", "rank_biserial"),
    "exports": ("codebook", "codebook_dict", "dataset_description", "write_parquet"),
    "internal_consistency": ("cronbach_alpha", "reliability"),
    "loading": ("TidyDataError", "load", "load_each"),
    "mixed_models": ("fit_models",),
    "pipeline": ("Options", "run_analysis", "run_each"),
    "plotting": ("FIGURES", "FORMATS", "plot", "render_figure"),
    "result": ("AnalysisResult", "EachResult"),
    "summary": ("summarize",),
    "synthetic": ("export_from_ratings", "synthetic_export"),
    "tidy": ("COLUMNS", "COMPOSITE", "TidyData"),
}
"""Each module of the package and the names it gives ``analysis``."""
_HOME = {name: module for module, names in PUBLIC.items() for name in names}
__all__ = sorted(_HOME)


def __getattr__(name: str) -> Any:
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module 'analysis' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"analysis.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


if TYPE_CHECKING:  # the same names, for type checkers and editors (a test keeps them equal)
    from analysis.choices import DEFAULT_WILCOXON, ERROR_BARS, WILCOXON_VARIANTS  # noqa: F401
    from analysis.comparisons import compare, holm, kendalls_w, rank_biserial  # noqa: F401
    from analysis.exports import codebook, codebook_dict, dataset_description, write_parquet  # noqa: F401
    from analysis.internal_consistency import cronbach_alpha, reliability  # noqa: F401
    from analysis.loading import TidyDataError, load, load_each  # noqa: F401
    from analysis.mixed_models import fit_models  # noqa: F401
    from analysis.pipeline import Options, run_analysis, run_each  # noqa: F401
    from analysis.plotting import FIGURES, FORMATS, plot, render_figure  # noqa: F401
    from analysis.result import AnalysisResult, EachResult  # noqa: F401
    from analysis.summary import summarize  # noqa: F401
    from analysis.synthetic import export_from_ratings, synthetic_export  # noqa: F401
    from analysis.tidy import COLUMNS, COMPOSITE, TidyData  # noqa: F401
