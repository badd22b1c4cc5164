"""The robots as the console sees them: their snapshots, and the audit of an e-stop.

A snapshot is what the robot link heard last from a robot's runtime
(:meth:`service.robot_link.RobotLink.snapshot`); a service without a link (no zenoh config)
answers :func:`disabled_snapshot` instead, so the status endpoint and the runner page read one
shape either way.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from sqlalchemy import Engine
from sqlmodel import Session, col, select

from service import audit
from service.db.models import Study, Trial, TrialState

if TYPE_CHECKING:  # the link imports zenoh: a type here, never an import at run time
    from service.robot_link import RobotLink

LINK_DISABLED_ERROR = "the robot link is disabled (NAVSTUDY_ZENOH_CONFIG is not set)"


def disabled_snapshot(robot_id: str) -> dict[str, Any]:
    """What a snapshot says when the service has no robot link; the id is checked already."""
    return {
        "robot_id": robot_id,
        "link": "disabled",
        "alive": False,
        "status": None,
        "status_age_s": None,
        "last_event": None,
    }


def snapshot_of(robot: RobotLink | None, robot_id: str) -> dict[str, Any]:
    """The robot's snapshot from the link, or the disabled one without a link."""
    return disabled_snapshot(robot_id) if robot is None else robot.snapshot(robot_id)


def estop_disabled(robot_id: str, engage: bool) -> dict[str, Any]:
    """The e-stop's answer without a robot link: never confirmed, saying why."""
    return {
        "robot_id": robot_id,
        "engage": engage,
        "confirmed": False,
        "error": LINK_DISABLED_ERROR,
    }


def active_trial(db: Session, robot_id: str) -> Trial | None:
    """The trial armed or running on the robot, if any: the study an e-stop belongs to."""
    query = (
        select(Trial)
        .join(Study, col(Study.id) == col(Trial.study_id))
        .where(
            col(Study.robot_id) == robot_id,
            col(Trial.state).in_((TrialState.armed, TrialState.running)),
        )
        .order_by(col(Trial.updated_at).desc())
    )
    return db.exec(query).first()


def audit_estop(engine: Engine, actor: str, robot_id: str, engage: bool, confirmed: bool) -> None:
    """Write (and commit) the ``robot.estop`` event, under the study of the robot's trial."""
    with Session(engine) as db:
        trial = active_trial(db, robot_id)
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
