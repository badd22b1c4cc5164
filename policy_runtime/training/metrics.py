"""How far a planner's output is from the demonstration: the loss terms and the metrics people read.

One definition for every planner that is scored (trained checkpoints during training and after,
and the classical planner), so that a table or a figure compares like with like. All in physical
units, over the ``scored`` leading waypoints (those before the goal distance: the trailing
waypoint of the paper's plan is the goal itself, see :attr:`PlanSpec.scored_waypoints`):

- ``plan``: mean squared waypoint coordinate error, m² (the training loss's plan term);
- ``plan_l1``: mean absolute waypoint coordinate error, m (the paper's figures plot L1);
- ``ade`` / ``fde``: average and final (last scored waypoint) displacement error, m;
- ``wp1`` .. ``wpK``: mean displacement error of each waypoint, m, every waypoint included;
- ``action``: mean absolute error over (v, omega) (the loss's action term); ``v_mae`` (m/s) and
  ``omega_mae`` (rad/s) apart;
- ``total``: ``plan + lam * action``, the loss the model was trained on.

Means over a bag weigh every sample alike; ``samples`` says how many there were.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

LOSS_NAMES = ("total", "plan", "action")
METRIC_NAMES = (*LOSS_NAMES, "plan_l1", "ade", "fde", "v_mae", "omega_mae")


def waypoint_names(count: int) -> tuple[str, ...]:
    """The per-waypoint error columns, ``wp1`` nearest the robot."""
    return tuple(f"wp{k}" for k in range(1, count + 1))


def sample_metrics(
    pred: tuple[torch.Tensor, torch.Tensor],
    target: tuple[torch.Tensor, torch.Tensor],
    scored: int,
    lam: float = 1.0,
) -> dict[str, torch.Tensor]:
    """Every metric per sample, ``(B,)`` each; ``pred`` and ``target`` as :func:`bc_loss` takes.

    Averaged over a batch, ``plan``, ``action`` and ``total`` equal :func:`bc_loss`'s terms with
    ``predicted=scored``.
    """
    pred_waypoints, pred_action = (t.detach().double() for t in pred)
    target_waypoints, target_action = (t.detach().double() for t in target)
    if not 1 <= scored <= pred_waypoints.shape[1]:
        raise ValueError(f"scored waypoints must lie in [1, {pred_waypoints.shape[1]}]: {scored}")
    offsets = pred_waypoints - target_waypoints
    distances = torch.linalg.vector_norm(offsets, dim=2)  # (B, K)
    kept = offsets[:, :scored]
    action_error = (pred_action - target_action).abs()
    result = {
        "plan": kept.square().mean(dim=(1, 2)),
        "action": action_error.mean(dim=1),
        "plan_l1": kept.abs().mean(dim=(1, 2)),
        "ade": distances[:, :scored].mean(dim=1),
        "fde": distances[:, scored - 1],
        "v_mae": action_error[:, 0],
        "omega_mae": action_error[:, 1],
    }
    result["total"] = result["plan"] + lam * result["action"]
    for name, column in zip(waypoint_names(distances.shape[1]), distances.T, strict=True):
        result[name] = column
    return result


class MetricTotals:
    """Running sums of :func:`sample_metrics` over the batches of one bag (or any sample set)."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.count = 0

    def add(self, per_sample: dict[str, torch.Tensor]) -> None:
        for name, values in per_sample.items():
            self.sums[name] = self.sums.get(name, 0.0) + float(values.sum())
        self.count += len(next(iter(per_sample.values()), ()))

    def means(self) -> dict[str, float]:
        """Mean of every metric, and ``samples``; empty sums give no metric but ``samples`` 0."""
        result = {name: total / self.count for name, total in self.sums.items()} if self else {}
        result["samples"] = float(self.count)
        return result

    def __bool__(self) -> bool:
        return self.count > 0


def pooled(per_bag: dict[str, dict[str, float]], names: Sequence[str]) -> dict[str, float]:
    """Sample-weighted mean over bags of the named metrics (those every bag has)."""
    count = sum(r["samples"] for r in per_bag.values())
    return {
        name: sum(r[name] * r["samples"] for r in per_bag.values()) / max(count, 1.0)
        for name in names
        if all(name in r for r in per_bag.values())
    }
