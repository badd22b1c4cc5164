"""The smallest fusion policy the runtime tests load: the production architecture at a width
that builds, and runs a control step, in a moment on a CPU. A module of its own because the
runtime's tests and the runner page's tests both load it."""

from __future__ import annotations

from policy_runtime.model import PolicyConfig

TINY = PolicyConfig(
    lidar_channels=(2, 4, 4),
    lidar_reduced_channels=2,
    lidar_features=8,
    image_features=8,
    goal_features=4,
    rnn_hidden=8,
    fusion_hidden=8,
    plan_features=8,
    transformer_width=8,
    transformer_heads=2,
    transformer_layers=1,
    action_hidden=4,
)
