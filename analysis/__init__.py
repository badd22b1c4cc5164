"""Tidy export in; summaries, statistics, figures, a report and exports out.

The one input is the tidy export (one row per item response, :data:`COLUMNS`), from the live
database or a CSV copied to a laptop. Everything here is plain pandas/scipy; matplotlib is only
imported when a figure is drawn, so the service can import this package cheaply.

Typical use::

    data = analysis.load("export.csv")
    analysis.summarize(data)            # summary.csv as a DataFrame
    analysis.compare(data)              # tests.csv (wilcoxon="r-default", as R's wilcox.test)
    analysis.fit_models(data)           # models.csv
    analysis.run_analysis("export.csv", "results/")   # every file at once
"""

from analysis.comparisons import (
    DEFAULT_WILCOXON,
    WILCOXON_VARIANTS,
    compare,
    holm,
    kendalls_w,
    rank_biserial,
)
from analysis.exports import codebook, codebook_dict, dataset_description, write_parquet
from analysis.loading import TidyDataError, load, load_each
from analysis.mixed_models import fit_models
from analysis.pipeline import Options, run_analysis, run_each
from analysis.plotting import ERROR_BARS, FIGURES, FORMATS, plot, render_figure
from analysis.reliability import cronbach_alpha, reliability
from analysis.result import AnalysisResult, EachResult
from analysis.summary import summarize
from analysis.synthetic import export_from_ratings, synthetic_export
from analysis.tidy import COLUMNS, COMPOSITE, TidyData

__all__ = [
    "COLUMNS",
    "COMPOSITE",
    "DEFAULT_WILCOXON",
    "ERROR_BARS",
    "FIGURES",
    "FORMATS",
    "WILCOXON_VARIANTS",
    "AnalysisResult",
    "EachResult",
    "Options",
    "TidyData",
    "TidyDataError",
    "codebook",
    "codebook_dict",
    "compare",
    "cronbach_alpha",
    "dataset_description",
    "export_from_ratings",
    "fit_models",
    "holm",
    "kendalls_w",
    "load",
    "load_each",
    "plot",
    "rank_biserial",
    "reliability",
    "render_figure",
    "run_analysis",
    "run_each",
    "summarize",
    "synthetic_export",
    "write_parquet",
]
