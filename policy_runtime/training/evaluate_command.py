"""Test loss per bag of checkpoints and the classical planner (``navstudy evaluate``).

For each checkpoint, and for the runtime's dynamic-window planner on the same inputs, every
metric of the global plan (waypoint L1 and MSE, ADE, FDE, per-waypoint error, in metres) and of
the local plan ((v, omega) L1, v and omega MAE) on each test bag; written as ``test_loss.csv``
and the paper's plots (``test_loss_per_bag.png``, ``average_test_loss.png``, and
``learning_curves.png`` from the ``history.csv`` beside checkpoints that ``navstudy train`` wrote).
Test bags default to those no given checkpoint trained on.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("checkpoints", nargs="+", type=Path, metavar="CHECKPOINT")
    parser.add_argument("--dataset", required=True, type=Path, help="a built dataset folder")
    parser.add_argument("--out", required=True, type=Path, help="folder for the CSV and plots")
    parser.add_argument("--bags", nargs="+", default=(), metavar="BAG", help="bags to score")
    parser.add_argument("--no-classical", action="store_true", help="skip the classical planner")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda[:K]")


def run(args: argparse.Namespace) -> int:
    from policy_runtime.model import select_device
    from policy_runtime.training import evaluation
    from policy_runtime.training.shards import Dataset

    try:
        dataset = Dataset(args.dataset)
        bags = evaluation.test_bags(dataset, args.checkpoints, args.bags)
        results = evaluation.evaluate_checkpoints(
            dataset, args.checkpoints, bags, select_device(args.device), args.batch_size
        )
        if not args.no_classical:
            results += evaluation.evaluate_classical(dataset, bags)
    except ValueError as exc:  # DatasetError, CheckpointError, unknown bags or device
        print(f"navstudy evaluate: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    evaluation.write_csv(args.out / "test_loss.csv", results)
    figures = evaluation.plot(results, args.out)
    histories = {
        row.planner: Path(row.checkpoint).parent / "history.csv"
        for row in results
        if row.checkpoint and (Path(row.checkpoint).parent / "history.csv").exists()
    }
    curves = evaluation.plot_learning_curves(histories, args.out)
    figures += [curves] if curves is not None else []
    shown = ("plan_l1", "ade", "fde", "v_mae", "omega_mae")
    print(f"{'planner':<14}{'bag':<24}{'samples':>8}" + "".join(f"{n:>10}" for n in shown))
    for row in results:
        m = row.metrics
        print(
            f"{row.planner:<14}{row.bag:<24}{int(m['samples']):>8}"
            + "".join(f"{m.get(n, math.nan):>10.4f}" for n in shown)
        )
    print(f"wrote {args.out / 'test_loss.csv'}, " + ", ".join(str(f) for f in figures))
    return 0
