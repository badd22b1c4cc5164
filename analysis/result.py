"""What one analysis run gives back: its tables in memory and the files it wrote.

A module of its own because both the pipeline that fills it and the report that reads it need it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from analysis.tidy import TidyData


@dataclass
class AnalysisResult:
    """The tables in memory and every file written, in the order they were written.

    ``files`` is the one list of what a run produces: the CLI prints it and the service offers
    exactly these files for download.
    """

    data: TidyData
    summary: pd.DataFrame
    tests: pd.DataFrame
    reliability: pd.DataFrame
    files: list[Path] = field(default_factory=list)
    figure_warnings: list[str] = field(default_factory=list)

    @property
    def warnings(self) -> list[str]:
        """The data's problems, then what the figures cannot show (their captions' warnings)."""
        return [*self.data.warnings, *self.figure_warnings]
