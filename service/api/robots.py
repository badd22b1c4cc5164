"""Robot status and the emergency stop."""

from __future__ import annotations

import asyncio
import logging
import re
from typing import Any

import anyio
from fastapi import APIRouter, Depends, Request
from pydantic import BaseModel, ConfigDict
from sqlmodel import Session

from policy_runtime.protocol import ROBOT_ID_PATTERN
from service import audit
from service.auth import Actor, require
from service.errors import FieldError

log = logging.getLogger(__name__)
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


def _audit_estop(engine: Any, actor: str, robot_id: str, engage: bool, confirmed: bool) -> None:
    with Session(engine) as db:
        audit.record(
            db,
            actor,
            "robot.estop",
            "robot",
            None,
            robot_id=robot_id,
            engage=engage,
            confirmed=confirmed,
        )
        db.commit()


async def _write_audit(app: Any, *args: Any) -> None:
    """The e-stop's audit event, written after the answer; a failure is logged, never raised."""
    try:
        async with app.state.db_gate.slot():
            await anyio.to_thread.run_sync(_audit_estop, app.state.engine, *args)
    except Exception:
        log.exception("could not write the audit event of an e-stop %s", args)


@router.post("/{robot_id}/estop")
async def estop(
    robot_id: str, body: EstopBody, request: Request, actor: Actor = Depends(EXPERIMENTER)
) -> dict:
    """Engage or release the e-stop. Always answers; ``confirmed`` says if the runtime did.

    Who asks is read on the e-stop's own database lane (``service.deps.PRIORITY_ROUTES``: its
    own slots, never queued behind other requests; a read, which SQLite's WAL and PostgreSQL
    answer while another connection holds the write lock). The runtime is asked before anything
    is written: the audit event follows the answer, in the background, so a locked or slow
    database can neither delay nor fail the e-stop."""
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
        result = await anyio.to_thread.run_sync(robot.estop, robot_id, body.engage)
    task = asyncio.get_running_loop().create_task(
        _write_audit(request.app, actor.name, robot_id, body.engage, result["confirmed"])
    )
    _AUDITS.add(task)
    task.add_done_callback(_AUDITS.discard)
    return result


_AUDITS: set[asyncio.Task] = set()  # the audit writes under way (a task needs a reference)
