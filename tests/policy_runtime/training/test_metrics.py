"""The metrics every planner is scored by, against values worked out by hand."""

from __future__ import annotations

import math

import pytest
import torch

from policy_runtime.model import bc_loss
from policy_runtime.training.labels import PlanSpec
from policy_runtime.training.metrics import MetricTotals, pooled, sample_metrics


def plans() -> tuple[tuple[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]:
    """Two samples: the first off by (3, 4) cm at every scored waypoint and (0.1, -0.2) on the
    action; the second exact but for a 1 m error on the (unscored) goal waypoint."""
    target = torch.stack([torch.arange(1, 6) * 0.5, torch.zeros(5)], 1).expand(2, 5, 2).clone()
    pred = target.clone()
    pred[0, :4] += torch.tensor([0.03, 0.04])
    pred[1, 4] += torch.tensor([0.0, 1.0])
    target_action = torch.tensor([[1.0, 0.3], [0.5, 0.0]])
    pred_action = target_action + torch.tensor([[0.1, -0.2], [0.0, 0.0]])
    return (pred, pred_action), (target, target_action)


def test_sample_metrics_by_hand() -> None:
    pred, target = plans()
    m = sample_metrics(pred, target, scored=4, lam=2.0)
    assert m["ade"].tolist() == pytest.approx([0.05, 0.0])  # |(0.03, 0.04)| = 0.05 m
    assert m["fde"].tolist() == pytest.approx([0.05, 0.0])  # at the 4th, last scored waypoint
    assert m["plan_l1"].tolist() == pytest.approx([0.035, 0.0])
    assert m["plan"].tolist() == pytest.approx([(0.03**2 + 0.04**2) / 2, 0.0])
    assert m["v_mae"].tolist() == pytest.approx([0.1, 0.0])
    assert m["omega_mae"].tolist() == pytest.approx([0.2, 0.0])
    assert m["action"].tolist() == pytest.approx([0.15, 0.0])
    assert m["total"].tolist() == pytest.approx([0.00125 + 2 * 0.15, 0.0])
    # per waypoint, every waypoint counts: the goal waypoint's error shows there only
    assert [m[f"wp{k}"][1].item() for k in range(1, 6)] == pytest.approx([0, 0, 0, 0, 1.0])


def test_batch_means_equal_the_training_loss() -> None:
    pred, target = plans()
    loss = bc_loss(pred, target, lam=2.0, predicted=4)
    m = sample_metrics(pred, target, scored=4, lam=2.0)
    for name in ("total", "plan", "action"):
        assert m[name].mean().item() == pytest.approx(getattr(loss, name).item())
    with pytest.raises(ValueError, match="scored waypoints"):
        sample_metrics(pred, target, scored=0)


def test_totals_and_pooling_weigh_every_sample_alike() -> None:
    pred, target = plans()
    one, both = MetricTotals(), MetricTotals()
    one.add(sample_metrics((pred[0][:1], pred[1][:1]), (target[0][:1], target[1][:1]), 4))
    both.add(sample_metrics(pred, target, 4))
    assert one.means()["ade"] == pytest.approx(0.05) and one.means()["samples"] == 1
    assert both.means()["ade"] == pytest.approx(0.025) and both.means()["samples"] == 2
    assert MetricTotals().means() == {"samples": 0.0} and not MetricTotals()
    per_bag = {"a": one.means(), "b": {**both.means(), "samples": 3.0}}
    assert pooled(per_bag, ["ade", "absent"]) == {"ade": pytest.approx((0.05 + 3 * 0.025) / 4)}


def test_the_paper_plan_scores_four_waypoints() -> None:
    assert PlanSpec().scored_waypoints == 4  # the fifth, 2.5 m along, is the goal
    assert PlanSpec(waypoint_spacing=0.4).scored_waypoints == 5  # 2.0 m: all before the goal
    assert math.isclose(PlanSpec().waypoint_distances[-1], PlanSpec().goal_distance)
