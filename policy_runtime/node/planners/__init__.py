"""The planners the runtime hosts, built from the configuration.

A planner that cannot be used (a learned one without a checkpoint, or whose checkpoint does not
load) is still listed, with the reason, so that the experimenter sees why switching to it fails.
A planner that raises at run time is marked faulted and stays refused until the runtime restarts:
a model that failed once in front of a participant is not silently given another go.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from policy_runtime.node.config import (
    ClassicalPlannerConfig,
    ExternalPlannerConfig,
    LearnedPlannerConfig,
    RuntimeConfig,
)
from policy_runtime.node.planners.base import Planner
from policy_runtime.node.planners.classical import DynamicWindowPlanner
from policy_runtime.node.planners.external import ExternalPlanner
from policy_runtime.node.planners.idle import IdlePlanner
from policy_runtime.protocol import PlannerInfo, PlannerKind

if TYPE_CHECKING:  # zenoh: the planners themselves run without it (training, the simulator)
    from policy_runtime.node.sensors import SensorHub


@dataclass
class PlannerEntry:
    """A configured planner: its instance when usable, else why not; ``fault`` once it raised."""

    name: str
    kind: PlannerKind
    planner: Planner | None
    reason: str | None = None
    fault: str | None = None

    @property
    def refusal(self) -> str | None:
        """Why switching to this planner is refused, or None when it is usable."""
        if self.fault is not None:
            return f"planner {self.name!r} faulted: {self.fault}"
        if self.planner is None:
            return f"planner {self.name!r} unavailable: {self.reason}"
        return None

    def info(self) -> PlannerInfo:
        usable = self.planner is not None and self.fault is None
        return PlannerInfo(
            name=self.name,
            kind=self.kind,
            available=usable,
            reason=None if usable else (f"faulted: {self.fault}" if self.fault else self.reason),
            checkpoint_sha256=getattr(self.planner, "checkpoint_sha256", None),
        )


def build_planners(
    config: RuntimeConfig, hub: SensorHub, *, allow_untrained: bool = False, device: str = "cpu"
) -> dict[str, PlannerEntry]:
    """One entry per configured planner, in the configuration's order."""
    entries: dict[str, PlannerEntry] = {}
    for name, spec in config.planners.items():
        if isinstance(spec, LearnedPlannerConfig):
            from policy_runtime.node.planners.learned import build_learned  # torch, only if used

            planner, reason = build_learned(
                spec,
                config,
                modality=config.modality(name),
                allow_untrained=allow_untrained,
                device=device,
            )
            entries[name] = PlannerEntry(name, "learned", planner, reason)
        elif isinstance(spec, ClassicalPlannerConfig):
            entries[name] = PlannerEntry(
                name, "classical", DynamicWindowPlanner(spec, config.safety)
            )
        elif isinstance(spec, ExternalPlannerConfig):
            topic = spec.topic or config.topics.external_cmd
            relay = ExternalPlanner(hub.external[topic], config.safety.watchdog_s)
            entries[name] = PlannerEntry(name, "external", relay)
        else:
            entries[name] = PlannerEntry(name, "idle", IdlePlanner())
    return entries
