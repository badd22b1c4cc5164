"""The whole analysis of one export into one folder: what the CLI and the service both run.

Keeping the stages in one function means an analyst's ``navstudy analyze`` on a laptop and the
service's download for a study produce the same files from the same code.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from analysis.behaviour import joined_trials, write_behaviour
from analysis.comparisons import DEFAULT_WILCOXON, check_wilcoxon, compare
from analysis.exports import codebook, write_parquet
from analysis.loading import load
from analysis.mixed_models import fit_models
from analysis.plotting import ERROR_BARS, figure_warnings, plot
from analysis.reliability import reliability
from analysis.report import write_report
from analysis.result import AnalysisResult
from analysis.summary import summarize
from analysis.tidy import TidyData
from questionnaires import Instrument

STAGES = (
    "read",
    "summary",
    "tests",
    "reliability",
    "models",
    "plots",
    "behaviour",
    "report",
    "exports",
)


def run_analysis(
    source: str | Path | pd.DataFrame | TidyData,
    out_dir: str | Path,
    error_bar: str = "ci95",
    points: bool | None = None,
    instrument: str | Instrument | None = None,
    planners: Sequence[str] | None = None,
    progress: bool = True,
    wilcoxon: str = DEFAULT_WILCOXON,
    trials: str | Path | pd.DataFrame | None = None,
) -> AnalysisResult:
    """Read, validate and analyze ``source``; write tables, figures, report and exports.

    Files: summary.csv, tests.csv, reliability.csv, models.csv, per_question.{png,svg,pdf},
    composite.{png,svg,pdf}, report.md, codebook.json, dataset_description.json and, when
    pyarrow is installed, tidy.parquet. ``progress`` shows a tqdm bar of the stages on stderr;
    ``wilcoxon`` is the signed-rank variant (:data:`analysis.comparisons.WILCOXON_VARIANTS`).
    With ``trials`` (the service's trials.csv, or its frame) the robot's objective behaviour is
    joined with the ratings (:func:`analysis.behaviour.behaviour_analysis`: behaviour*.csv and
    behaviour_*.{png,svg,pdf}, and a section of the report).
    """
    if error_bar not in ERROR_BARS:
        raise ValueError(f"error_bar must be one of {', '.join(ERROR_BARS)}, got {error_bar!r}")
    check_wilcoxon(wilcoxon)
    out = Path(out_dir)
    with tqdm(total=len(STAGES), desc="analysis", unit="stage", disable=not progress) as bar:
        bar.set_postfix_str("read")
        data = load(source, instrument=instrument, planners=planners)
        behaviour_input = None if trials is None else joined_trials(data, trials)
        out.mkdir(parents=True, exist_ok=True)
        bar.update()
        bar.set_postfix_str("summary")
        summary = summarize(data)
        result = AnalysisResult(data, summary, wilcoxon=wilcoxon)
        result.files.append(_write_csv(summary, out / "summary.csv"))
        bar.update()
        bar.set_postfix_str("tests")
        result.tests = compare(data, wilcoxon)
        result.files.append(_write_csv(result.tests, out / "tests.csv"))
        bar.update()
        bar.set_postfix_str("reliability")
        result.reliability = reliability(data)
        result.files.append(_write_csv(result.reliability, out / "reliability.csv"))
        bar.update()
        bar.set_postfix_str("models")
        result.models = fit_models(data)
        result.files.append(_write_csv(result.models, out / "models.csv"))
        bar.update()
        bar.set_postfix_str("plots")
        figures = plot(data, out, error_bar=error_bar, points=points, summary=summary)
        result.files += figures
        result.figure_warnings = figure_warnings(data, error_bar, summary=summary)
        bar.update()
        bar.set_postfix_str("behaviour")
        if behaviour_input is not None:
            behaviour = write_behaviour(data, behaviour_input, out, error_bar, points)
            result.files += behaviour.files
            result.behaviour_warnings = behaviour.warnings
            result.behaviour_report = behaviour.report_lines
        bar.update()
        bar.set_postfix_str("report")
        report = write_report(out, result, error_bar, figures)
        result.files.append(report)
        bar.update()
        bar.set_postfix_str("exports")
        result.files += codebook(data, out)
        parquet = write_parquet(data, out)
        if parquet is not None:
            result.files.append(parquet)
        bar.update()
    return result


def _write_csv(table: pd.DataFrame, path: Path) -> Path:
    table.to_csv(path, index=False)
    return path
