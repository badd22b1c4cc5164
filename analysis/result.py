"""What one analysis run gives back: its tables in memory and the files it wrote.

A module of its own because both the pipeline that fills it and the report that reads it need it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from analysis.choices import DEFAULT_WILCOXON
from analysis.tidy import TidyData


@dataclass
class AnalysisResult:
    """The tables in memory and every file written, in the order they were written.

    ``files`` is the one list of what a run produces: the CLI prints it and the service offers
    exactly these files for download.
    """

    data: TidyData
    summary: pd.DataFrame
    tests: pd.DataFrame = field(default_factory=pd.DataFrame)
    reliability: pd.DataFrame = field(default_factory=pd.DataFrame)
    models: pd.DataFrame = field(default_factory=pd.DataFrame)
    wilcoxon: str = DEFAULT_WILCOXON
    """The signed-rank variant the tests used, for the report to state."""
    files: list[Path] = field(default_factory=list)
    figure_warnings: list[str] = field(default_factory=list)
    behaviour_warnings: list[str] = field(default_factory=list)
    """What the join with the trial export left out or could not show (none without one)."""
    behaviour_report: list[str] = field(default_factory=list)
    """report.md's section on the robot's behaviour (Markdown; empty without a trial export)."""

    @property
    def warnings(self) -> list[str]:
        """The data's problems, what the figures cannot show (their captions' warnings), then
        the behaviour join's."""
        return [*self.data.warnings, *self.figure_warnings, *self.behaviour_warnings]


@dataclass
class EachResult:
    """The runs of every instrument of an export (one, or one per instrument folder), and the
    index report that lists them when there are several."""

    results: list[AnalysisResult]
    index: Path | None = None

    @property
    def files(self) -> list[Path]:
        """Every file written: each instrument's in turn, then the index."""
        files = [path for result in self.results for path in result.files]
        return files if self.index is None else [*files, self.index]

    @property
    def warnings(self) -> list[str]:
        """Every run's warnings, each prefixed with its instrument where there are several."""
        if len(self.results) == 1:
            return self.results[0].warnings
        return [f"{r.data.instrument.id}: {w}" for r in self.results for w in r.warnings]
