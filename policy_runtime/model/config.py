"""Architecture hyper-parameters of the fusion policy, and the modalities it comes in.

The modalities are the control plane's vocabulary (:data:`policy_runtime.protocol.Modality`),
which the study service and the runtime's configuration name as well.

A checkpoint stores :meth:`PolicyConfig.to_dict` next to the voxel and image specs, so that the
exact network can be rebuilt from the file alone. The defaults are the production model that
``bench/bench_policy.py`` measures; tests use smaller ones only where they train.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from policy_runtime.protocol import MODALITIES, Modality


def check_modality(modality: str) -> Modality:
    """``modality`` as one of :data:`MODALITIES`, or ValueError naming them."""
    for known in MODALITIES:
        if modality == known:
            return known
    raise ValueError(f"modality must be one of {', '.join(MODALITIES)}; got {modality!r}")


_ADDED_LATER: dict[str, Any] = {"goal_waypoints": 0}
"""Fields newer than the first checkpoints, with the value that reproduces those checkpoints."""


@dataclass(frozen=True)
class PolicyConfig:
    """Sizes of every stage; see :class:`~policy_runtime.model.policy.FusionPolicy`.

    ``goal_scale`` and ``plan_scale`` (metres) and ``action_scale`` (m/s, rad/s) map physical
    inputs and outputs to and from unit-sized network values, so the interface stays in physical
    units while the layers see well-conditioned numbers.

    ``goal_waypoints`` trailing waypoints of the ``waypoints`` are the goal by construction (the
    paper's fifth waypoint lies 2.5 m along the path, where the goal is): the network predicts
    the others and appends the goal input there, as the reference implementation does, so that
    nothing is spent on learning to copy an input. Checkpoints written before the field existed
    predicted every waypoint and load with 0.
    """

    history: int = 1
    lidar_channels: tuple[int, int, int] = (32, 64, 128)
    lidar_reduced_channels: int = 32
    lidar_features: int = 256
    image_features: int = 256
    goal_features: int = 64
    rnn_hidden: int = 256
    fusion_hidden: int = 512
    waypoints: int = 5
    goal_waypoints: int = 1
    plan_features: int = 128
    transformer_width: int = 128
    transformer_heads: int = 4
    transformer_layers: int = 2
    action_hidden: int = 64
    dropout: float = 0.1
    goal_scale: float = 2.5
    plan_scale: float = 2.5
    action_scale: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        if self.history < 1:
            raise ValueError(f"PolicyConfig.history must be at least 1 frame, got {self.history}")
        if self.transformer_width % self.transformer_heads:
            raise ValueError(
                f"PolicyConfig.transformer_width {self.transformer_width} must be divisible by "
                f"transformer_heads {self.transformer_heads}"
            )
        if len(self.lidar_channels) != 3 or min(self.lidar_channels) < 1:
            raise ValueError("PolicyConfig.lidar_channels must be three positive widths")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"PolicyConfig.dropout must be in [0, 1), got {self.dropout}")
        if not 0 <= self.goal_waypoints < self.waypoints:
            raise ValueError(
                f"PolicyConfig.goal_waypoints must lie in [0, waypoints={self.waypoints}), "
                f"got {self.goal_waypoints}"
            )

    @property
    def predicted_waypoints(self) -> int:
        """Waypoints the network predicts; the rest are the goal."""
        return self.waypoints - self.goal_waypoints

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in data.items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PolicyConfig:
        """Rebuild from :meth:`to_dict`; unknown or missing keys are an error, not a guess."""
        names = {f.name for f in fields(cls)}
        data = {**_ADDED_LATER, **data}
        unknown, missing = set(data) - names, names - set(data)
        if unknown or missing:
            raise ValueError(
                f"PolicyConfig: unknown keys {sorted(unknown)}, missing keys {sorted(missing)}"
            )
        values: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in data.items()
        }
        return cls(**values)
