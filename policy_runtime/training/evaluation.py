"""Test loss and metrics per bag of trained checkpoints and of the classical planner, on the same
samples.

As in the paper's "Test Loss" figures, each planner is scored against the demonstrations with
the same definitions (:mod:`~policy_runtime.training.metrics`): the global plan by its L1 and L2
waypoint errors and ADE/FDE in metres, the local plan by the mean absolute error of (v, omega).
The classical planner (the runtime's dynamic-window planner)
sees what the models see: the occupied voxels' centres (robot frame) reduced to obstacles by the
runtime's own ``obstacle_points``, and the same local goal. Its global plan is the arc it chose,
continued at the same curvature to the plan's arc lengths (straight at the goal when it turns on
the spot) and ending at the goal's distance, since a dynamic-window planner's horizon is shorter
than the 2.5 m plan.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from policy_runtime.model import load_checkpoint
from policy_runtime.perception import VoxelSpec
from policy_runtime.training.batches import DemonstrationSamples
from policy_runtime.training.labels import PlanSpec
from policy_runtime.training.metrics import MetricTotals, sample_metrics
from policy_runtime.training.shards import Dataset, unique_name
from policy_runtime.training.trainer import evaluate_per_bag

CLASSICAL = "classical"
"""The name the runtime's dynamic-window planner goes by here and in the simulator's trials, on
the command line and in the results."""


@dataclass(frozen=True)
class BagResult:
    """One planner's metrics on one bag (the names of :mod:`~policy_runtime.training.metrics`,
    and ``samples``)."""

    planner: str
    checkpoint: str
    checkpoint_sha256: str
    bag: str
    metrics: dict[str, float]

    def row(self) -> dict[str, object]:
        """The flat CSV row: identity columns, then every metric."""
        identity = {k: v for k, v in asdict(self).items() if k != "metrics"}
        return {**identity, **self.metrics, "samples": int(self.metrics["samples"])}


def test_bags(dataset: Dataset, checkpoints: Sequence[Path], requested: Sequence[str]) -> list[str]:
    """The bags to score: as requested, else every bag that no given checkpoint trained on when
    the checkpoints come from this very dataset (the manifest's sha256 says so), else all."""
    names = list(dataset.shards)
    if requested:
        unknown = sorted(set(requested) - set(names))
        if unknown:
            raise ValueError(f"--bags not in the dataset: {', '.join(unknown)}")
        return [n for n in names if n in requested]
    trained: set[str] = set()
    for path in checkpoints:
        _policy, info = load_checkpoint(path)
        if info.metadata.get("dataset_manifest_sha256") == dataset.sha256:
            trained.update(info.metadata.get("split", {}).get("train", ()))
    chosen = [n for n in names if n not in trained]
    if not chosen:
        raise ValueError("every bag of the dataset trained a checkpoint; name --bags to score them")
    return chosen


def evaluate_checkpoints(
    dataset: Dataset,
    checkpoints: Sequence[Path],
    bags: Sequence[str],
    device: torch.device,
    batch_size: int = 16,
) -> list[BagResult]:
    """Metrics per bag of every checkpoint, labelled by modality (``lidar-2`` for a second)."""
    results: list[BagResult] = []
    scored = PlanSpec(**dataset.manifest["plan"]).scored_waypoints
    labels: set[str] = {CLASSICAL}
    shards = [dataset.shards[name] for name in bags]
    for path in checkpoints:
        policy, info = load_checkpoint(path, map_location=device)
        label = unique_name(info.modality, labels)
        samples = DemonstrationSamples(
            shards,
            lidar=policy.uses_lidar,
            image=policy.uses_image,
            history=policy.history,
            voxel_spec=policy.voxel_spec,
            image_spec=policy.image_spec,
        )
        per_bag = evaluate_per_bag(policy, samples, batch_size, 1.0, device, scored)
        results += [BagResult(label, str(path), info.sha256, n, m) for n, m in per_bag.items()]
    return results


def evaluate_classical(dataset: Dataset, bags: Sequence[str]) -> list[BagResult]:
    """:func:`classical_metrics` as results beside the checkpoints'."""
    return [BagResult(CLASSICAL, "", "", n, m) for n, m in classical_metrics(dataset, bags).items()]


def classical_metrics(dataset: Dataset, bags: Sequence[str]) -> dict[str, dict[str, float]]:
    """The runtime's dynamic-window planner, with its default parameters, on every sample of
    each bag: its metrics per bag, defined as for the checkpoints."""
    from policy_runtime.node.clearance import clearance_field
    from policy_runtime.node.config import ClassicalPlannerConfig, SafetyConfig
    from policy_runtime.node.obstacles import obstacle_points
    from policy_runtime.node.planners.base import Observation
    from policy_runtime.node.planners.classical import DynamicWindowPlanner

    safety = SafetyConfig()
    planner = DynamicWindowPlanner(ClassicalPlannerConfig(kind="classical"), safety)
    spec = VoxelSpec.from_dict(dataset.manifest["voxels"])
    plan_spec = PlanSpec(**dataset.manifest["plan"])
    results = {}
    for name in bags:
        shard = dataset.shards[name]
        waypoints, actions = [], []
        velocity = (0.0, 0.0)
        for index in range(len(shard)):
            points = voxel_centres(shard.voxel_indices(index), spec)
            obstacles = obstacle_points(points, np.eye(4), safety)
            goal = (float(shard.goal[index][0]), float(shard.goal[index][1]))
            observation = Observation(0.0, goal, obstacles, clearance_field(obstacles), velocity)
            plan = planner.plan(observation)
            actions.append((plan.v, plan.omega))
            waypoints.append(arc_plan(plan.v, plan.omega, goal, plan_spec))
            velocity = (float(shard.action[index][0]), float(shard.action[index][1]))
        totals = MetricTotals()
        if len(shard):
            totals.add(
                sample_metrics(
                    (torch.tensor(np.asarray(waypoints)), torch.tensor(np.asarray(actions))),
                    (torch.from_numpy(shard.waypoints), torch.from_numpy(shard.action)),
                    plan_spec.scored_waypoints,
                )
            )
        results[name] = totals.means()
    return results


def voxel_centres(indices: np.ndarray, spec: VoxelSpec) -> np.ndarray:
    """``(M, 3)`` float32 centres (robot frame, metres) of occupied cells."""
    return (
        (indices.astype(np.float32) + 0.5) * spec.cell + np.asarray(spec.lower, dtype=np.float32)
    ).astype(np.float32)


def arc_plan(v: float, omega: float, goal: tuple[float, float], spec: PlanSpec) -> np.ndarray:
    """Waypoints ``(K, 2)`` at the spec's arc lengths on the constant-curvature arc of (v, omega),
    none farther along than the goal is away (where the demonstration's plan ends near the end of
    a bag); straight towards the goal when the command does not move forward (turning on the
    spot)."""
    s = np.minimum(spec.waypoint_distances, math.hypot(*goal))
    if v <= 1e-3:
        heading = math.atan2(goal[1], goal[0])
        return np.stack([s * math.cos(heading), s * math.sin(heading)], axis=1)
    curvature = omega / v
    if abs(curvature) < 1e-9:
        return np.stack([s, np.zeros_like(s)], axis=1)
    return np.stack(
        [np.sin(curvature * s) / curvature, (1.0 - np.cos(curvature * s)) / curvature], axis=1
    )


def write_csv(path: Path, results: Sequence[BagResult]) -> None:
    rows = [result.row() for result in results]
    names = list(dict.fromkeys(name for row in rows for name in row))
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=names, restval="")
        writer.writeheader()
        writer.writerows(rows)


PLOTTED = (
    ("plan_l1", "Global plan (waypoint L1, m)"),
    ("action", "Local plan ((v, ω) L1)"),
)
"""The two losses the paper's figures plot, with their titles."""


def plot(results: Sequence[BagResult], out: Path) -> list[Path]:
    """The paper's two figures as bar charts: test loss per bag, and averaged over the bags
    (error bars: standard deviation across bags), each for the global and the local plan."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    planners = list(dict.fromkeys(r.planner for r in results))
    bags = list(dict.fromkeys(r.bag for r in results))
    table = {(r.planner, r.bag): r.metrics for r in results}
    figures = []
    fig, axes = plt.subplots(2, 1, figsize=(max(6.0, 1.2 * len(bags) * len(planners) / 2), 7))
    width = 0.8 / len(planners)
    for ax, (field, title) in zip(axes, PLOTTED, strict=True):
        for k, planner in enumerate(planners):
            values = [
                table[planner, b].get(field, np.nan) if (planner, b) in table else np.nan
                for b in bags
            ]
            ax.bar(
                np.arange(len(bags)) + (k - (len(planners) - 1) / 2) * width,
                values,
                width,
                label=planner,
            )
        ax.set_xticks(np.arange(len(bags)), bags, rotation=30, ha="right")
        ax.set_title(title)
        ax.set_ylabel("test loss")
    axes[0].legend()
    fig.suptitle("Test Loss per bag")
    fig.tight_layout()
    figures.append(out / "test_loss_per_bag.png")
    fig.savefig(figures[-1], dpi=120)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    for ax, (field, title) in zip(axes, PLOTTED, strict=True):
        per_planner = [
            [r.metrics.get(field, np.nan) for r in results if r.planner == p] for p in planners
        ]
        ax.bar(
            planners,
            [np.mean(v) for v in per_planner],
            yerr=[np.std(v) for v in per_planner],
            color=[f"C{k}" for k in range(len(planners))],
            capsize=4,
        )
        ax.set_title(title)
        ax.set_ylabel("mean test loss over bags")
    fig.suptitle("Average Test Loss")
    fig.tight_layout()
    figures.append(out / "average_test_loss.png")
    fig.savefig(figures[-1], dpi=120)
    plt.close(fig)
    return figures


def plot_learning_curves(histories: dict[str, Path], out: Path) -> Path | None:
    """Loss per bag over the epochs, one line per (planner, bag), for the global and the local
    plan: the paper's learning-curve figure, from the ``history.csv`` that ``navstudy train``
    writes beside its checkpoints. The test bags' curves where a run had test bags (the paper's
    figure), else the validation bags'; None when no history has either."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves: dict[tuple[str, str], list[tuple[int, float, float]]] = {}
    splits: set[str] = set()
    for planner, path in histories.items():
        with open(path, newline="") as handle:
            rows = [row for row in csv.DictReader(handle) if row["split"] in ("val", "test")]
        split = "test" if any(row["split"] == "test" for row in rows) else "val"
        for row in rows:
            if row["split"] == split:
                splits.add(split)
                curves.setdefault((planner, row["bag"]), []).append(
                    (int(row["epoch"]), float(row["plan_l1"]), float(row["action"]))
                )
    if not curves:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    planners = list(histories)
    for (planner, _bag), points in curves.items():
        epochs, plan, action = zip(*sorted(points), strict=True)
        colour = f"C{planners.index(planner)}"
        axes[0].plot(epochs, plan, color=colour, alpha=0.7, label=planner)
        axes[1].plot(epochs, action, color=colour, alpha=0.7, label=planner)
    which = " and ".join({"test": "test", "val": "validation"}[s] for s in sorted(splits))
    for ax, (_field, title) in zip(axes, PLOTTED, strict=True):
        ax.set_title(title)
        ax.set_xlabel("epoch")
        ax.set_ylabel(f"{which} loss per bag")
    handles, labels = axes[0].get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    axes[0].legend(unique.values(), unique.keys())
    fig.suptitle(f"{which.capitalize()} loss per bag over training")
    fig.tight_layout()
    path = out / "learning_curves.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
