"""Robot status and the emergency stop."""

from __future__ import annotations

import re

from fastapi import APIRouter, Depends, Request
from pydantic import BaseModel, ConfigDict
from sqlmodel import Session

from service import audit
from service.auth import Actor, require
from service.deps import get_db
from service.errors import FieldError

router = APIRouter(prefix="/api/robots", tags=["robots"])
ROBOT_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class EstopBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    engage: bool


def _checked_id(robot_id: str) -> str:
    if not ROBOT_ID.match(robot_id):
        raise FieldError(["robot_id"], "must be 1-64 letters, digits, '-' or '_'")
    return robot_id


@router.get("/{robot_id}/status")
def robot_status(
    robot_id: str, request: Request, _: Actor = Depends(require("experimenter", "analyst"))
) -> dict:
    """Liveliness, active planner and the latest status the runtime published."""
    robot = request.app.state.robot
    if robot is None:
        return {
            "robot_id": _checked_id(robot_id),
            "link": "disabled",
            "alive": False,
            "status": None,
            "status_age_s": None,
            "last_event": None,
        }
    return robot.snapshot(_checked_id(robot_id))


@router.post("/{robot_id}/estop")
def estop(
    robot_id: str,
    body: EstopBody,
    request: Request,
    actor: Actor = Depends(require("experimenter")),
    db: Session = Depends(get_db),
) -> dict:
    """Engage or release the e-stop. Always answers; ``confirmed`` says if the runtime did."""
    robot = request.app.state.robot
    robot_id = _checked_id(robot_id)
    if robot is None:
        result = {
            "robot_id": robot_id,
            "engage": body.engage,
            "confirmed": False,
            "error": "the robot link is disabled (NAVSTUDY_ZENOH_CONFIG is not set)",
        }
    else:
        result = robot.estop(robot_id, body.engage)
    audit.record(
        db,
        actor.name,
        "robot.estop",
        "robot",
        None,
        robot_id=robot_id,
        engage=body.engage,
        confirmed=result["confirmed"],
    )
    db.commit()
    return result
