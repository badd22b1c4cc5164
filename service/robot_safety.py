"""The robot's safety state as every console page shows it, read from the runtime's status.

The e-stop is latched in the runtime, not in a page: after a reload, on another page or in
another browser the console must still say that it is latched and offer to release it. So the
state is derived from what the robot link heard last (:meth:`service.robot_link.RobotLink.
snapshot`: the runtime's liveliness token and its ~5 Hz status), never from page memory. A status
older than :data:`STALE_S` counts as a lost runtime, so a runtime that died without saying so
(killed, unplugged) shows as lost within about a second, not after zenoh's lease runs out.
"""

from __future__ import annotations

from typing import Any, Literal, TypedDict

STALE_S = 1.0
"""A status older than this (five missed publications) means the runtime is lost."""

SafetyState = Literal["no_link", "lost", "estop", "fault", "moving", "idle"]


class Safety(TypedDict):
    state: SafetyState
    headline: str
    action: str


_SAFETY: dict[SafetyState, tuple[str, str]] = {
    "no_link": ("", ""),
    "lost": (
        "Runtime lost: the robot is not reporting.",
        "Start the runtime on the robot or check the network. In danger, use the robot's "
        "hardware stop.",
    ),
    "estop": (
        "E-stop latched: the robot will not move.",
        "Check that the way is clear, then release the e-stop. Arm and Start are off until then.",
    ),
    "fault": (
        "Robot fault: the runtime stopped the robot.",
        "Read the runtime's log on the robot before the next trial.",
    ),
    "moving": ("Robot moving.", "Keep the walkway clear; Emergency stop halts it at once."),
    "idle": ("", ""),
}


def safety_of(snapshot: dict[str, Any]) -> Safety:
    """What the console warns about for one robot snapshot, and the action it needs."""
    state = _state(snapshot)
    headline, action = _SAFETY[state]
    return {"state": state, "headline": headline, "action": action}


def _state(snapshot: dict[str, Any]) -> SafetyState:
    if snapshot.get("link") == "disabled":
        return "no_link"
    status = snapshot.get("status")
    age = snapshot.get("status_age_s")
    if not snapshot.get("alive") or status is None or age is None or age > STALE_S:
        return "lost"
    if status.get("estop"):
        return "estop"
    if status.get("state") == "faulted":
        return "fault"
    return "moving" if status.get("state") == "driving" else "idle"


def latched(snapshot: dict[str, Any]) -> bool:
    """The runtime's latest fresh status says the e-stop is engaged."""
    return _state(snapshot) == "estop"
