"""Why a trial ended, as the service stores it (``Trial.end_reason``).

The runtime's reasons (:data:`policy_runtime.protocol.TrialEndReason`), and the two the service
gives a trial itself: the experimenter completed it, or the robot link found it driven by
another planner or checkpoint than the one its arming acknowledged. Of the runtime's reasons,
:data:`COMPLETING` complete a trial; the others abort it, except :data:`REQUESTED`, a stop the
service asked for itself (see :mod:`service.robot_events`).
"""

from __future__ import annotations

from typing import Literal

from policy_runtime.protocol import TrialEndReason

EndReason = Literal[TrialEndReason, "completed_by_experimenter", "planner_mismatch"]

COMPLETING: frozenset[TrialEndReason] = frozenset({"goal_reached", "timeout"})
"""The runtime's end reasons that complete a trial: it reached its goal or ran its time."""
REQUESTED: TrialEndReason = "stopped"
"""The runtime's end reason for a stop someone asked for (the service, for the experimenter)."""
