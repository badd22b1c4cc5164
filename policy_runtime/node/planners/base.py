"""What every planner gets each tick and what it gives back.

A planner is called only by the control loop, once per tick, and must return quickly: anything
slow (a neural encoder) happens in the encoder process through :class:`FeatureEncoder`, and the
tick only reads its cached result.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from policy_runtime.node.clearance import ClearanceField
from policy_runtime.protocol import PlannerKind

SensorKind = Literal["lidar", "image"]
"""The sensor frames a planner can have encoded off the control process: LiDAR scans, camera
images (not :data:`~policy_runtime.protocol.Modality`, the sensors a learned policy fuses)."""


@dataclass(frozen=True)
class Observation:
    """The robot's situation at a tick, in its own frame (``base_link``): obstacle points and
    their clearance field from the newest LiDAR frame.

    ``goal`` is None outside a trial; ``velocity`` is the last command sent, which is where the
    robot is heading dynamically (odometry lags it by the base controller's ramp).
    """

    now: float
    goal: tuple[float, float] | None
    obstacles: np.ndarray
    clearance: ClearanceField
    velocity: tuple[float, float]


@dataclass(frozen=True)
class Plan:
    """A velocity command and, when the planner has one, the waypoints it intends to follow."""

    v: float
    omega: float
    waypoints: np.ndarray | None = None


STOP = Plan(0.0, 0.0)


class Planner(Protocol):
    """One way of driving. ``needs_goal``: it drives only during a trial (it plans to a goal)."""

    kind: PlannerKind
    needs_goal: bool
    checkpoint_sha256: str | None
    untrained: bool

    def plan(self, observation: Observation) -> Plan: ...

    def activate(self) -> None:
        """Called by the control loop when it installs the planner (clear stale state)."""
        ...


class FrameExtractor(Protocol):
    """Turns one sensor frame into a feature vector. It must pickle (module-level class, plain
    fields): it runs in the encoder process, not beside the control loop."""

    def lidar(self, points: np.ndarray) -> np.ndarray: ...

    def image(self, jpeg: bytes) -> np.ndarray: ...


@runtime_checkable
class FeatureEncoder(Protocol):
    """A planner whose sensor frames are encoded off the control process, as they arrive: the
    encoder process runs ``extractor`` on each new frame of a sensor the planner ``uses_``, and
    the planner ``store``s the result for its next tick."""

    uses_lidar: bool
    uses_image: bool
    extractor: FrameExtractor

    def store(self, sensor: SensorKind, feature: np.ndarray) -> None: ...
