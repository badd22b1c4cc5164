"""``report.md`` of an export that holds several instruments: one line and the figures of each.

Each instrument is analysed in a folder of its own (its items, scale and scores are its own, so
no table mixes them); the reader who opens the top-level report still has to see at once what
was asked, of how many people, and where each instrument's full report is.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from analysis.result import AnalysisResult


def _row(result: AnalysisResult) -> str:
    data = result.data
    folder = data.instrument.id
    scores = ", ".join(data.scores)
    return (
        f"| `{folder}` | {data.instrument.title} | {data.n_participants} | {len(data.frame)} | "
        f"{scores} | {len(result.warnings)} | [{folder}/report.md]({folder}/report.md) |"
    )


def _figures(result: AnalysisResult) -> list[str]:
    folder = result.data.instrument.id
    shown = [p.name for p in result.files if p.suffix == ".png"]
    return [
        f"### {result.data.instrument.title} (`{folder}`)",
        "",
        *(f"![{name}]({folder}/{name})" for name in shown),
        "",
    ]


def write_index(out_dir: Path, results: Sequence[AnalysisResult]) -> Path:
    """Write ``out_dir/report.md`` over the instruments' folders; its path."""
    first = results[0].data
    lines = [
        "# Study analysis",
        "",
        f"Source: `{first.source}`; study `{first.frame['study'].iloc[0]}`; "
        f"{len(results)} instruments, each analysed on its own scale in its own folder.",
        "",
        "| instrument | title | participants | item responses | scores | warnings | report |",
        "|---|---|---|---|---|---|---|",
        *(_row(result) for result in results),
        "",
        "## Figures",
        "",
        *(line for result in results for line in _figures(result)),
    ]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
