"""The whole analysis of one export into one folder: what the CLI and the service both run.

Keeping the stages in one function means an analyst's ``navstudy analyze`` on a laptop and the
service's download for a study produce the same files from the same code.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import pandas as pd
from tqdm import tqdm

from analysis.behaviour import joined_trials, write_behaviour
from analysis.choices import DEFAULT_WILCOXON, check_error_bar, check_wilcoxon
from analysis.comparisons import compare
from analysis.exports import codebook, write_parquet
from analysis.figure_process import FigureJob, FigureProcess
from analysis.index_report import write_index
from analysis.internal_consistency import reliability
from analysis.loading import load, load_each
from analysis.mixed_models import fit_models
from analysis.plotting import figure_warnings, plot_input
from analysis.report import write_report
from analysis.result import AnalysisResult, EachResult
from analysis.summary import summarize
from analysis.tidy import TidyData
from questionnaires import Instrument

T = TypeVar("T")
STAGES = (
    "read",
    "summary",
    "tests",
    "reliability",
    "models",
    "exports",
    "plots",
    "behaviour",
    "report",
)


@dataclass(frozen=True)
class Options:
    """How every instrument of a run is analysed (the CLI's and the service's choices)."""

    error_bar: str = "ci95"
    points: bool | None = None
    wilcoxon: str = DEFAULT_WILCOXON
    trials: str | Path | pd.DataFrame | None = None

    def check(self) -> None:
        """Refuse an unknown error bar or Wilcoxon variant before anything is read."""
        check_error_bar(self.error_bar)
        check_wilcoxon(self.wilcoxon)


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
    """Read, validate and analyze ``source`` (one instrument); write tables, figures, report
    and exports.

    Files: summary.csv, tests.csv, reliability.csv, models.csv, per_question.{png,svg,pdf},
    composite.{png,svg,pdf}, report.md, codebook.json, dataset_description.json and
    tidy.parquet. ``progress`` shows a tqdm bar of the stages on stderr;
    ``wilcoxon`` is the signed-rank variant (:data:`analysis.comparisons.WILCOXON_VARIANTS`).
    With ``trials`` (the service's trials.csv, or its frame) the robot's objective behaviour is
    joined with the ratings (:func:`analysis.behaviour.behaviour_analysis`: behaviour*.csv and
    behaviour_*.{png,svg,pdf}, and a section of the report).
    """
    options = Options(error_bar, points, wilcoxon, trials)
    options.check()
    with tqdm(total=len(STAGES), desc="analysis", unit="stage", disable=not progress) as bar:
        bar.set_postfix_str("read")
        data = load(source, instrument=instrument, planners=planners)
        return _analysed(data, Path(out_dir), options, bar)


def run_each(
    source: str | Path | pd.DataFrame | TidyData,
    out_dir: str | Path,
    options: Options,
    instrument: str | Instrument | None = None,
    planners: Sequence[str] | None = None,
    progress: bool = True,
    helper: FigureProcess | None = None,
) -> EachResult:
    """:func:`run_analysis` for each instrument of the export (:func:`load_each`), what
    ``navstudy analyze`` runs: one instrument's files go to ``out_dir`` as they always have;
    several each get a folder named after the instrument, and ``out_dir/report.md`` lists them.
    Every instrument is read and checked before any file is written.

    With a ``helper`` (:class:`analysis.figure_process.FigureProcess`, best started before
    anything is imported) the figures are drawn in that process: the same files, sooner where
    there is a second core.
    """
    options.check()
    datasets = load_each(source, instrument=instrument, planners=planners)
    out = Path(out_dir)
    total = len(STAGES) * len(datasets)
    with tqdm(total=total, desc="analysis", unit="stage", disable=not progress) as bar:
        if len(datasets) == 1:
            return EachResult([_analysed(datasets[0], out, options, bar, helper)])
        results = [
            _analysed(data, out / data.instrument.id, options, bar, helper) for data in datasets
        ]
    return EachResult(results, write_index(out, results))


def _analysed(
    data: TidyData, out: Path, options: Options, bar: tqdm, helper: FigureProcess | None = None
) -> AnalysisResult:
    """Every stage after reading, into ``out``; the trial export is joined (and refused)
    before a file is written. With a ``helper`` the figures are sent to it once the summary is
    known and collected after every stage that does not need them."""
    behaviour_input = None if options.trials is None else joined_trials(data, options.trials)
    out.mkdir(parents=True, exist_ok=True)
    bar.update()
    summary = _stage(bar, "summary", lambda: summarize(data))
    result = AnalysisResult(data, summary, wilcoxon=options.wilcoxon)
    result.files.append(_write_csv(summary, out / "summary.csv"))
    job = FigureJob(plot_input(data, summary=summary), out, options.error_bar, options.points)
    drawn = job.draw if helper is None else helper.draw(job)
    result.tests = _stage(bar, "tests", lambda: compare(data, options.wilcoxon))
    result.files.append(_write_csv(result.tests, out / "tests.csv"))
    result.reliability = _stage(bar, "reliability", lambda: reliability(data))
    result.files.append(_write_csv(result.reliability, out / "reliability.csv"))
    result.models = _stage(bar, "models", lambda: fit_models(data))
    result.files.append(_write_csv(result.models, out / "models.csv"))
    result.files += _stage(bar, "exports", lambda: _exports(data, out))
    figures = _stage(bar, "plots", drawn)
    result.files += figures
    result.figure_warnings = figure_warnings(job.inp, options.error_bar)
    if behaviour_input is not None:
        behaviour = _stage(
            bar,
            "behaviour",
            lambda: write_behaviour(data, behaviour_input, out, options.error_bar, options.points),
        )
        result.files += behaviour.files
        result.behaviour_warnings = behaviour.warnings
        result.behaviour_report = behaviour.report_lines
    else:
        bar.update()
    report = _stage(bar, "report", lambda: write_report(out, result, options.error_bar, figures))
    result.files.append(report)
    return result


def _stage(bar: tqdm, name: str, work: Callable[[], T]) -> T:
    """Run one stage under its name on the progress bar."""
    bar.set_postfix_str(name)
    done = work()
    bar.update()
    return done


def _exports(data: TidyData, out: Path) -> list[Path]:
    return [*codebook(data, out), write_parquet(data, out)]


def _write_csv(table: pd.DataFrame, path: Path) -> Path:
    table.to_csv(path, index=False)
    return path
