"""Robot status and the emergency stop."""

from __future__ import annotations

import re
from typing import Any

import anyio
from fastapi import APIRouter, Depends, Request
from pydantic import BaseModel, ConfigDict
from sqlmodel import Session, col, select

from policy_runtime.protocol import ROBOT_ID_PATTERN
from service import audit
from service.auth import Actor, require
from service.db.models import Study, Trial, TrialState
from service.errors import FieldError
from service.robot_safety import safety_of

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
    """Liveliness, active planner, the latest status the runtime published, and the safety
    state every console page shows from it (:func:`service.robot_safety.safety_of`)."""
    robot, robot_id = request.app.state.robot, _checked_id(robot_id)
    snapshot = disabled_snapshot(robot_id) if robot is None else robot.snapshot(robot_id)
    return {**snapshot, "safety": safety_of(snapshot)}


def disabled_snapshot(robot_id: str) -> dict[str, Any]:
    """What a snapshot says when the service has no robot link (no zenoh config); the id is
    checked already."""
    return {
        "robot_id": robot_id,
        "link": "disabled",
        "alive": False,
        "status": None,
        "status_age_s": None,
        "last_event": None,
    }


def _active_trial(db: Session, robot_id: str) -> Trial | None:
    """The trial armed or running on the robot, if any: the study an e-stop belongs to."""
    query = (
        select(Trial)
        .join(Study, Study.id == Trial.study_id)
        .where(
            Study.robot_id == robot_id, col(Trial.state).in_((TrialState.armed, TrialState.running))
        )
        .order_by(col(Trial.updated_at).desc())
    )
    return db.exec(query).first()


def _audit_estop(engine: Any, actor: str, robot_id: str, engage: bool, confirmed: bool) -> None:
    with Session(engine) as db:
        trial = _active_trial(db, robot_id)
        audit.record(
            db,
            actor,
            "robot.estop",
            "robot",
            None,
            study_id=trial.study_id if trial else None,
            robot_id=robot_id,
            engage=engage,
            confirmed=confirmed,
            trial_id=trial.id if trial else None,
        )
        db.commit()


async def _write_audit(app: Any, *args: Any) -> None:
    """The e-stop's audit event, written after the answer (its failure is logged by
    :class:`service.after_answer.AfterAnswer`, never raised to the e-stop)."""
    async with app.state.db_gate.slot():
        await anyio.to_thread.run_sync(_audit_estop, app.state.engine, *args)


@router.post("/{robot_id}/estop")
async def estop(
    robot_id: str, body: EstopBody, request: Request, actor: Actor = Depends(EXPERIMENTER)
) -> dict:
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
        result = {
            "robot_id": robot_id,
            "engage": body.engage,
            "confirmed": False,
            "error": "the robot link is disabled (NAVSTUDY_ZENOH_CONFIG is not set)",
        }
    else:
        result = await anyio.to_thread.run_sync(
            robot.estop, robot_id, body.engage, limiter=request.app.state.db_gate.priority_threads
        )
    request.app.state.after_answer.spawn(
        _write_audit(request.app, actor.name, robot_id, body.engage, result["confirmed"]),
        f"the audit event of {actor.name}'s e-stop (engage={body.engage}) on {robot_id}",
    )
    return result
