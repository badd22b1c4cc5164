"""Relaying the robot's own planner (move_base on a Jackal) through the runtime's safety layer.

The external planner has its own goal, given to it outside the runtime, so it drives whenever it
is the active planner, not only during a trial. A relayed command older than the watchdog is not
relayed: a move_base that stopped talking must not leave the robot driving on its last word.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from policy_runtime.node.planners.base import STOP, Observation, Plan
from policy_runtime.protocol import PlannerKind

if TYPE_CHECKING:  # zenoh: the planners themselves run without it (training, the simulator)
    from policy_runtime.node.sensors import Latest


class ExternalPlanner:
    kind: PlannerKind = "external"
    needs_goal = False
    checkpoint_sha256: str | None = None
    untrained = False

    def __init__(self, commands: Latest[tuple[float, float]], max_age_s: float) -> None:
        self.commands = commands
        self.max_age_s = max_age_s

    def plan(self, observation: Observation) -> Plan:
        command, _, _ = self.commands.get()
        age = self.commands.age(observation.now)
        if command is None or age is None or age > self.max_age_s:
            return STOP
        return Plan(*command)

    def activate(self) -> None:
        """Nothing to reset: the newest relayed command is read at every tick."""
