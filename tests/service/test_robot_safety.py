"""The safety state every console page shows, from what the robot link heard last."""

from __future__ import annotations

from typing import Any

import pytest

from service.robot_safety import STALE_S, safety_of


def snapshot(alive: bool = True, age: float | None = 0.1, **status: Any) -> dict[str, Any]:
    fields = {"state": "idle", "estop": False, **status}
    return {"link": "connected", "alive": alive, "status": fields, "status_age_s": age}


@pytest.mark.parametrize(
    ("view", "state"),
    [
        ({"link": "disabled", "alive": False, "status": None, "status_age_s": None}, "no_link"),
        (snapshot(alive=False), "lost"),
        (snapshot(age=STALE_S + 0.2), "lost"),  # a hung or killed runtime that said nothing
        (snapshot(age=STALE_S + 0.2, estop=True, state="estopped"), "lost"),
        (snapshot(estop=True, state="estopped"), "estop"),
        (snapshot(state="faulted"), "fault"),
        (snapshot(state="driving"), "moving"),
        (snapshot(), "idle"),
    ],
)
def test_the_safety_state_follows_the_runtime_status(view: dict[str, Any], state: str) -> None:
    safety = safety_of(view)
    assert safety["state"] == state
    assert bool(safety["headline"]) is (state not in ("no_link", "idle"))


def test_a_latched_estop_names_its_action() -> None:
    safety = safety_of(snapshot(estop=True, state="estopped"))
    assert safety["headline"].startswith("E-stop latched")
    assert "release the e-stop" in safety["action"]
