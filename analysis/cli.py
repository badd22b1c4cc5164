"""``navstudy analyze EXPORT.csv --out DIR``: the analysis from a shell.

``configure`` and ``run`` let the ``navstudy`` console script mount this as a sub-command;
``main`` makes ``python -m analysis`` the same command on a laptop without the service. Bad input
ends with one line on stderr and exit status 2, never a traceback.

The module imports only the analysis's vocabulary and its figure process at load: ``run`` starts
that process first, so that its imports (pandas, matplotlib) run beside this one's.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING

from analysis.choices import DEFAULT_WILCOXON, ERROR_BARS, WILCOXON_VARIANTS
from analysis.figure_process import FigureProcess, cores

if TYPE_CHECKING:
    from questionnaires import Instrument

EXIT_BAD_INPUT = 2


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``analyze`` to ``parser``."""
    parser.add_argument("export", type=Path, help="tidy export CSV (one row per item response)")
    parser.add_argument("--out", type=Path, required=True, help="folder for the results")
    parser.add_argument(
        "--error-bar",
        choices=list(ERROR_BARS),
        default="ci95",
        help="error bars in the figures (default: ci95, the t-based 95%% interval)",
    )
    parser.add_argument(
        "--points",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="overlay participant points (default: only while n <= 60)",
    )
    parser.add_argument(
        "--planners",
        type=lambda text: [p.strip() for p in text.split(",") if p.strip()],
        default=None,
        help="comma-separated planners: the allowed ones, in display order",
    )
    parser.add_argument(
        "--instrument",
        default=None,
        help="instrument id or YAML file: analyze its rows only (default: each instrument of "
        "the export, in a folder of its own when there are several)",
    )
    parser.add_argument(
        "--wilcoxon",
        choices=list(WILCOXON_VARIANTS),
        default=DEFAULT_WILCOXON,
        help=f"signed-rank p-value (default: {DEFAULT_WILCOXON}, as R's wilcox.test): "
        + "; ".join(f"{name}: {text}" for name, text in WILCOXON_VARIANTS.items()),
    )
    parser.add_argument(
        "--trials",
        type=Path,
        default=None,
        metavar="TRIALS.csv",
        help="the study's trial export: joins the robot's behaviour with the ratings",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        choices=(1, 2),
        default=min(2, cores()),
        help="2: draw the figures in a second process, beside the statistics; 1: all in this "
        "one (default: 2 where this machine has a second core)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def instrument_of(value: str | None) -> str | Instrument | None:
    """``--instrument``: a shipped id, or an analyst's own YAML file (a path ending in .yaml or
    .yml). Files are read here, on the analyst's command, never by the library's ``load``: the
    service passes it ids only."""
    if value is not None and value.endswith((".yaml", ".yml")):
        from questionnaires import load_instrument_file

        return load_instrument_file(value)
    return value


def run(args: argparse.Namespace) -> int:
    """Run the analysis for parsed arguments; return the exit status.

    Every file written goes to stdout, one path a line (for scripts and for the analyst who
    looks for the results), the warnings and a count of the files to stderr.
    """
    with FigureProcess() if args.jobs == 2 else nullcontext() as helper:
        # Imported once the helper runs, so that both processes import at the same time.
        import pandas as pd

        from analysis.loading import TidyDataError
        from analysis.pipeline import Options, run_each
        from questionnaires import InstrumentError

        bad_input = (
            TidyDataError,
            InstrumentError,
            pd.errors.ParserError,
            UnicodeDecodeError,
            OSError,
        )
        try:
            result = run_each(
                args.export,
                args.out,
                Options(args.error_bar, args.points, args.wilcoxon, args.trials),
                instrument=instrument_of(args.instrument),
                planners=args.planners,
                progress=not args.quiet,
                helper=helper,
            )
        except bad_input as exc:
            source = getattr(exc, "source", None) or args.export
            print(f"navstudy analyze: error: {source}: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    for path in result.files:
        print(path)
    print(f"navstudy analyze: wrote {len(result.files)} files to {args.out}", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="navstudy analyze",
        description="Summary, tests, reliability, figures and a report from a tidy export.",
    )
    configure(parser)
    return run(parser.parse_args(argv))
