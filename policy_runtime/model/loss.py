"""The paper's behaviour-cloning loss: L2 on the global plan plus lambda times L1 on the action.

Only the waypoints the network predicts enter the plan term: the trailing ones that a policy
appends as its goal input (``PolicyConfig.goal_waypoints``) equal their targets by construction,
and counting them would only dilute the mean (by a fifth, for the paper's plan).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F


class BCLoss(NamedTuple):
    """``total = plan + lam * action``; the parts are kept for logging and learning curves."""

    total: torch.Tensor
    plan: torch.Tensor
    action: torch.Tensor


def bc_loss(
    pred: tuple[torch.Tensor, torch.Tensor],
    target: tuple[torch.Tensor, torch.Tensor],
    lam: float = 1.0,
    predicted: int | None = None,
) -> BCLoss:
    """``pred`` and ``target`` are ``(waypoints (B, 5, 2) m, action (B, 2) m/s, rad/s)``.

    plan = mean squared error over the coordinates of the first ``predicted`` waypoints (all of
    them when None); action = mean absolute error over (v, omega); both in physical units, so
    lam = 1 (the paper's value) weighs 1 m^2 against 1 m/s or 1 rad/s.
    """
    pred_waypoints, pred_action = pred
    target_waypoints, target_action = target
    if pred_waypoints.shape != target_waypoints.shape or pred_action.shape != target_action.shape:
        raise ValueError(
            f"bc_loss: prediction shapes {tuple(pred_waypoints.shape)}, {tuple(pred_action.shape)}"
            f" differ from target shapes {tuple(target_waypoints.shape)}, "
            f"{tuple(target_action.shape)}"
        )
    plan = F.mse_loss(pred_waypoints[:, :predicted], target_waypoints[:, :predicted])
    action = F.l1_loss(pred_action, target_action)
    return BCLoss(plan + lam * action, plan, action)
