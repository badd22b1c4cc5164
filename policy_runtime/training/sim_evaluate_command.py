"""Drive seeded simulator trials with checkpoints and baselines (``navstudy sim-evaluate``).

Each planner (a checkpoint path, ``untrained:PATH`` for that architecture freshly initialized,
or ``classical``) drives ``--trials`` seeded trials of one approach through the runtime's planner,
safety layer and LiDAR handling; reports goals reached, distances to people and collisions, and
writes ``trials.csv`` and ``summary.csv``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from policy_runtime.protocol import APPROACHES
from policy_runtime.training.sim_record import DEFAULT_APPROACH


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "planners",
        nargs="+",
        metavar="PLANNER",
        help="CHECKPOINT, untrained:CHECKPOINT or classical",
    )
    parser.add_argument("--out", required=True, type=Path, help="folder for the CSV files")
    parser.add_argument("--approach", choices=sorted(APPROACHES), default=DEFAULT_APPROACH)
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--seed", type=int, default=2, help="trial k uses seed*10000 + k")
    parser.add_argument("--goal-distance", type=float, default=10.0)
    parser.add_argument("--timeout", type=float, default=40.0, help="seconds per trial")
    parser.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda[:K]")


def run(args: argparse.Namespace) -> int:
    import sys

    from policy_runtime.model import select_device
    from policy_runtime.training import sim_trials

    settings = sim_trials.TrialSettings(
        approach=args.approach,
        trials=args.trials,
        seed=args.seed,
        goal_distance_m=args.goal_distance,
        timeout_s=args.timeout,
    )

    def report(o: sim_trials.TrialOutcome) -> None:
        distance = "-" if o.min_person_distance_m is None else f"{o.min_person_distance_m:.2f} m"
        print(
            f"{o.planner:<20} seed {o.seed}: {'goal' if o.goal_reached else 'no goal'}, "
            f"nearest person {distance}, {o.collisions} collision(s)",
            flush=True,
        )

    try:
        outcomes = sim_trials.run_trials(
            args.planners, settings, select_device(args.device), report
        )
    except ValueError as exc:  # CheckpointError, device
        print(f"navstudy sim-evaluate: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    sim_trials.write_csv(args.out / "trials.csv", sim_trials.outcome_rows(outcomes))
    summary = sim_trials.summarize(outcomes)
    sim_trials.write_csv(args.out / "summary.csv", summary)
    for row in summary:
        print(
            f"{row['planner']}: goal in {row['goal_reached']}/{row['trials']}, median nearest "
            f"person {row['median_min_person_distance_m']}, collisions {row['collisions']}"
        )
    return 0
