"""The planner that never moves the robot: active at start and between trials."""

from __future__ import annotations

from policy_runtime.node.planners.base import STOP, Observation, Plan
from policy_runtime.protocol import PlannerKind


class IdlePlanner:
    kind: PlannerKind = "idle"
    needs_goal = False
    checkpoint_sha256: str | None = None
    untrained = False

    def plan(self, observation: Observation) -> Plan:
        return STOP

    def activate(self) -> None:
        """Nothing to reset."""
