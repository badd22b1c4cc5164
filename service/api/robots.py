"""Robot status and the emergency stop (the snapshots and the e-stop's audit:
:mod:`service.robots`)."""

from __future__ import annotations

import re
from typing import Any

import anyio
from fastapi import APIRouter, Depends, Request
from pydantic import BaseModel, ConfigDict

from policy_runtime.protocol import ROBOT_ID_PATTERN
from service.api.schemas import EstopOut, RobotStatusOut, SafetyOut
from service.auth import Actor, require
from service.errors import FieldError
from service.robot_safety import safety_of
from service.robots import audit_estop, estop_disabled, snapshot_of

router = APIRouter(prefix="/api/robots", tags=["robots"])
EXPERIMENTER = require("experimenter")
ROBOT_ID = re.compile(ROBOT_ID_PATTERN)


class EstopBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    engage: bool


def _checked_id(robot_id: str) -> str:
    if not ROBOT_ID.fullmatch(robot_id):
        raise FieldError(["robot_id"], "must be 1-64 letters, digits, '-' or '_'")
    return robot_id


@router.get("/{robot_id}/status", response_model=RobotStatusOut)
def robot_status(
    robot_id: str, request: Request, _: Actor = Depends(require("experimenter", "analyst"))
) -> RobotStatusOut:
    """Liveliness, active planner, the latest status the runtime published, and the safety
    state every console page shows from it (:func:`service.robot_safety.safety_of`)."""
    snapshot = snapshot_of(request.app.state.robot, _checked_id(robot_id))
    return RobotStatusOut(**snapshot, safety=SafetyOut(**safety_of(snapshot)))


async def _write_audit(app: Any, *args: Any) -> None:
    """The e-stop's audit event, written after the answer (its failure is logged by
    :class:`service.after_answer.AfterAnswer`, never raised to the e-stop)."""
    async with app.state.db_gate.slot():
        await anyio.to_thread.run_sync(audit_estop, app.state.engine, *args)


@router.post("/{robot_id}/estop", response_model=EstopOut, response_model_exclude_unset=True)
async def estop(
    robot_id: str, body: EstopBody, request: Request, actor: Actor = Depends(EXPERIMENTER)
) -> dict[str, Any]:
    """Engage or release the e-stop. Always answers; ``confirmed`` says if the runtime did.

    Who asks is read on the e-stop's own database lane (``service.deps.PRIORITY_ROUTES``: its
    own slots, never queued behind other requests; a read, which SQLite's WAL and PostgreSQL
    answer while another connection holds the write lock). The runtime is asked before anything
    is written: the audit event follows the answer, in the background, so a locked or slow
    database can neither delay nor fail the e-stop. The runtime is asked from the e-stop lane's
    own threads (``DatabaseGate.priority_threads``), never queued behind the shared pool."""
    robot = request.app.state.robot
    robot_id = _checked_id(robot_id)
    if robot is None:
        result = estop_disabled(robot_id, body.engage)
    else:
        result = await anyio.to_thread.run_sync(
            robot.estop, robot_id, body.engage, limiter=request.app.state.db_gate.priority_threads
        )
    request.app.state.after_answer.spawn(
        _write_audit(request.app, actor.name, robot_id, body.engage, result["confirmed"]),
        f"the audit event of {actor.name}'s e-stop (engage={body.engage}) on {robot_id}",
    )
    return result
