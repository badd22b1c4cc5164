"""`navstudy sim-evaluate`: closed-loop simulator trials through the runtime's planners."""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import torch

from policy_runtime.model import FusionPolicy, save_checkpoint
from policy_runtime.training import sim_evaluate_command
from policy_runtime.training.trainer import COMPACT

torch.set_num_threads(2)


def test_trials_of_classical_and_learned_planners(tmp_path: Path) -> None:
    torch.manual_seed(0)
    checkpoint = tmp_path / "lidar.pt"
    save_checkpoint(checkpoint, FusionPolicy("lidar", COMPACT), {"trained_by": "test"})
    parser = argparse.ArgumentParser()
    sim_evaluate_command.configure(parser)
    args = parser.parse_args(
        [
            "classical",
            str(checkpoint),
            f"untrained:{checkpoint}",
            "--out",
            str(tmp_path / "out"),
            "--trials",
            "1",
            "--timeout",
            "2",
            "--goal-distance",
            "1.0",
        ]
    )
    assert sim_evaluate_command.run(args) == 0
    with open(tmp_path / "out" / "trials.csv") as handle:
        trials = list(csv.DictReader(handle))
    assert [t["planner"] for t in trials] == ["classical", "lidar", "untrained lidar"]
    assert all(t["seed"] == "20000" and t["approach"] == "frontal" for t in trials)
    # 1 m straight ahead on an empty start: the classical planner gets there within 2 s.
    assert trials[0]["goal_reached"] == "True"
    assert float(trials[0]["path_length_m"]) > 0.6
    with open(tmp_path / "out" / "summary.csv") as handle:
        summary = list(csv.DictReader(handle))
    assert [(s["planner"], s["trials"]) for s in summary] == [
        ("classical", "1"),
        ("lidar", "1"),
        ("untrained lidar", "1"),
    ]
