"""Re-run the paper's SCAND study (``navstudy reproduce --bags DIR --split FILE --out DIR``).

Builds one dataset from the bags the split file names, trains the multimodal, LiDAR and RGB
policies ``--runs`` times each (seed = run index) with the split's test bags held out and scored
every epoch, scores the classical planner on the same test bags, and writes the paper's per-bag
and averaged test-loss figures and a table of the last epoch's metrics into OUT/report. Rerun the
same command to resume: the dataset is reused, finished runs are not retrained, an interrupted
run continues from its last epoch. ``--split-template`` prints the shipped SCAND split (18
training and 8 test trials, placeholder names) to start a split file from.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from policy_runtime.training import train_command

if TYPE_CHECKING:
    from policy_runtime.training.reproduce_split import StudySplit


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bags", type=Path, metavar="DIR", help="folder holding the bags")
    parser.add_argument("--split", type=Path, metavar="FILE", help="split file (YAML)")
    parser.add_argument("--out", type=Path, metavar="DIR", help="study folder (reused on rerun)")
    parser.add_argument(
        "--split-template", action="store_true", help="print the shipped SCAND split and exit"
    )
    parser.add_argument("--runs", type=int, default=3, help="training runs per modality")
    parser.add_argument(
        "--val-fraction",
        type=float,
        default=0.0,
        help="of the training bags, validated on instead (default 0: the paper trains on all)",
    )
    parser.add_argument(
        "--arch",
        choices=("compact", "default"),
        default="default",
        help="network widths (default: the production size, the paper's network)",
    )
    train_command.training_options(parser)


def run(args: argparse.Namespace) -> int:
    from policy_runtime.training.reproduce_split import SplitError, load_split, shipped_split

    if args.split_template:
        print(shipped_split().read_text(encoding="utf-8"), end="")
        return 0
    problem = _usage_problem(args)
    if problem:
        print(f"navstudy reproduce: {problem}", file=sys.stderr)
        return 2
    try:
        split = load_split(args.split, args.bags)
    except SplitError as exc:
        print(f"navstudy reproduce: {exc}", file=sys.stderr)
        return 2
    return _run_study(args, split)


def _usage_problem(args: argparse.Namespace) -> str | None:
    """What is wrong with the options before any file is read, or None."""
    missing = [f"--{name}" for name in ("bags", "split", "out") if getattr(args, name) is None]
    if missing:
        return f"{', '.join(missing)} required (or --split-template)"
    if not args.bags.is_dir():
        return f"--bags {args.bags}: not a folder"
    if args.runs < 1:
        return f"--runs must be at least 1, got {args.runs}"
    if args.patience is not None:
        return "--patience: every run trains --epochs epochs, so that runs average epoch by epoch"
    return None


def _run_study(args: argparse.Namespace, split: StudySplit) -> int:
    from policy_runtime.training.reproduce import Study, run_study
    from policy_runtime.training.trainer import TrainSettings

    training = TrainSettings(
        dataset=args.out,  # each run's dataset, out, modality, seed and test bags are set per run
        out=args.out,
        val_fraction=args.val_fraction,
        **train_command.training_settings(args),
    )
    study = Study(split, args.out, args.runs, training, not args.no_progress, tuple(sys.argv))
    try:
        training.checks()
        files = run_study(study)
    except ValueError as exc:  # StudyError, TrainingError, DatasetError, bad settings
        print(f"navstudy reproduce: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0
