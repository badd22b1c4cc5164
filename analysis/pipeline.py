"""The whole analysis of one export into one folder: what the CLI and the service both run.

Keeping the stages in one function means an analyst's ``navstudy analyze`` on a laptop and the
service's download for a study produce the same files from the same code.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from analysis.comparisons import compare
from analysis.exports import codebook, write_parquet
from analysis.loading import load
from analysis.plotting import ERROR_BARS, figure_warnings, plot
from analysis.reliability import reliability
from analysis.report import write_report
from analysis.result import AnalysisResult
from analysis.summary import summarize
from analysis.tidy import TidyData
from questionnaires import Instrument

STAGES = ("read", "summary", "tests", "reliability", "plots", "report", "exports")


def run_analysis(
    source: str | Path | pd.DataFrame | TidyData,
    out_dir: str | Path,
    error_bar: str = "ci95",
    points: bool | None = None,
    instrument: str | Instrument | None = None,
    planners: Sequence[str] | None = None,
    progress: bool = True,
) -> AnalysisResult:
    """Read, validate and analyze ``source``; write tables, figures, report and exports.

    Files: summary.csv, tests.csv, reliability.csv, per_question.{png,svg,pdf},
    composite.{png,svg,pdf}, report.md, codebook.json, dataset_description.json and, when
    pyarrow is installed, tidy.parquet. ``progress`` shows a tqdm bar of the stages on stderr.
    """
    if error_bar not in ERROR_BARS:
        raise ValueError(f"error_bar must be one of {', '.join(ERROR_BARS)}, got {error_bar!r}")
    out = Path(out_dir)
    with tqdm(total=len(STAGES), desc="analysis", unit="stage", disable=not progress) as bar:
        bar.set_postfix_str("read")
        data = load(source, instrument=instrument, planners=planners)
        out.mkdir(parents=True, exist_ok=True)
        bar.update()
        bar.set_postfix_str("summary")
        summary = summarize(data)
        result = AnalysisResult(data, summary, pd.DataFrame(), pd.DataFrame())
        result.files.append(_write_csv(summary, out / "summary.csv"))
        bar.update()
        bar.set_postfix_str("tests")
        result.tests = compare(data)
        result.files.append(_write_csv(result.tests, out / "tests.csv"))
        bar.update()
        bar.set_postfix_str("reliability")
        result.reliability = reliability(data)
        result.files.append(_write_csv(result.reliability, out / "reliability.csv"))
        bar.update()
        bar.set_postfix_str("plots")
        figures = plot(data, out, error_bar=error_bar, points=points, summary=summary)
        result.files += figures
        result.figure_warnings = figure_warnings(data, error_bar, summary=summary)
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
